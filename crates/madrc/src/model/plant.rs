//! Continuous-time plants `x' = f(t, x, v)` driven by the held valve command v.
//!
//! [`NthOrderPlant`] is the class of eq. (3), `y^(n) = -a0 y - .. - a(n-1) y^(n-1) + g(t) + b DZ(u)`,
//! written with the sign convention of eq. (1): the coefficients given here are the `a_i` of
//! eq. (1), i.e. the negated entries of eq. (3)'s vector. The EHA of eq. (1) is the case n = 3 with
//! the coefficients and the valve-flow gain derived from [`EhaPhysical`].

use crate::model::signal::{self, Signal};
use serde::{Deserialize, Serialize};

/// Largest plant order handled by the simulator.
pub const MAX_ORDER: usize = 8;

/// Continuous-time dynamics with a scalar input held between samples.
pub trait Plant: Sync {
    /// State dimension.
    fn dim(&self) -> usize;
    /// Measured output y [m] for state `x`.
    fn output(&self, x: &[f64]) -> f64 {
        x[0]
    }
    /// The static actuator map from the held command u [V] to the input the dynamics see (the
    /// valve dead-zone); evaluated once per sample interval. Identity by default.
    fn actuator(&self, u: f64) -> f64 {
        u
    }
    /// How far apart the outputs of states `a` and `b` will be `h` [s] on if each moves
    /// freely from where it is [m]: what an error left in the state costs the position by the
    /// end of the next interval. The outputs' distance by default.
    fn error_ahead(&self, a: &[f64], b: &[f64], h: f64) -> f64 {
        let _ = h;
        (self.output(a) - self.output(b)).abs()
    }
    /// `dx = f(t, x, v)` with `v = actuator(u)`.
    fn deriv(&self, t: f64, x: &[f64], v: f64, dx: &mut [f64]);
    /// The right-hand side's constants when it is exactly the valve-flow EHA of eq. (1) (order 3,
    /// valve-flow gain law, no disturbance), so that an integrator may use a kernel written for
    /// that form. `None` by default.
    fn valve_flow_rhs(&self) -> Option<ValveFlowRhs> {
        None
    }
}

/// Eq. (1) with the valve-flow gain, constants folded:
/// `y''' = -(a0 y + a1 y' + a2 y'') + k v sqrt(max(Ps - sgn(v) pl . Y, 0))`, where
/// `pl . Y = (k_s y + c y' + m y'')/A = P_L` and `k = 4 be A Kv/(Vt m)`. The one statement of
/// this right-hand side: the plant, [`EhaPhysical::gain`] and every integrator kernel build their
/// constants from it, and `madrc scenario show --rhs` exports it for other programs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ValveFlowRhs {
    /// `[a0, a1, a2]` of eq. (1) [1/s^3, 1/s^2, 1/s].
    pub a: [f64; 3],
    /// `[k_s, c, m]/A`, so that `P_L = pl . Y` [Pa].
    pub pl: [f64; 3],
    /// Supply pressure Ps [Pa].
    pub ps: f64,
    /// `4 be A Kv/(Vt m)` [m/(s^3 V sqrt(Pa))].
    pub k: f64,
}

impl ValveFlowRhs {
    /// The constants of the physical set `p`: `a = p.coefficients()`, `pl = [k_s, c, m]/A`,
    /// `k = 4 be A Kv/(Vt m)`.
    pub fn of(p: &EhaPhysical) -> Self {
        ValveFlowRhs {
            a: p.coefficients(),
            pl: [p.spring / p.area, p.damper / p.area, p.mass / p.area],
            ps: p.supply_pressure,
            k: 4.0 * p.bulk_modulus * p.area * p.valve_gain / (p.volume * p.mass),
        }
    }

    /// Load pressure `P_L = pl . Y` [Pa] for `Y = [y, y', y'']`.
    #[inline]
    pub fn load_pressure(&self, y: &[f64]) -> f64 {
        self.pl[0] * y[0] + (self.pl[1] * y[1] + self.pl[2] * y[2])
    }

    /// The pressure drop across the valve's open path, `max(Ps - sgn(v) P_L, 0)` [Pa] (`Ps` for
    /// `v = 0`).
    #[inline]
    pub fn pressure_drop(&self, y: &[f64], v: f64) -> f64 {
        let dp = if v > 0.0 {
            self.ps - self.load_pressure(y)
        } else if v < 0.0 {
            self.ps + self.load_pressure(y)
        } else {
            self.ps
        };
        dp.max(0.0)
    }

    /// Control gain `b(Y, v) = k sqrt(max(Ps - sgn(v) P_L, 0))` [m/(s^3 V)].
    pub fn gain(&self, y: &[f64], v: f64) -> f64 {
        self.k * self.pressure_drop(y, v).sqrt()
    }

    /// The gain term `b(Y, v) v` [m/s^3], as every kernel forms it: `(k v) sqrt(drop)`.
    #[inline]
    pub fn flow(&self, y: &[f64], v: f64) -> f64 {
        if v == 0.0 {
            return 0.0;
        }
        (self.k * v) * self.pressure_drop(y, v).sqrt()
    }

    /// `y^(3) = -(a0 y + a1 y' + a2 y'') + b(Y, v) v` [m/s^3], eq. (1) without disturbance.
    #[inline]
    pub fn rate(&self, y: &[f64], v: f64) -> f64 {
        let lin = self.a[0] * y[0] + self.a[1] * y[1] + self.a[2] * y[2];
        self.flow(y, v) - lin
    }
}

/// Spool-overlap dead-zone (the project's EHA model): `DZ(u) = mr (u - dr)` for `u >= dr`, `0` between
/// the breakpoints, `ml (u - dl)` for `u <= dl`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeadZone {
    /// Left breakpoint dl [V], `dl <= dr`.
    pub left: f64,
    /// Right breakpoint dr [V].
    pub right: f64,
    /// Left slope ml [-], > 0.
    #[serde(default = "one")]
    pub slope_left: f64,
    /// Right slope mr [-], > 0.
    #[serde(default = "one")]
    pub slope_right: f64,
}

fn one() -> f64 {
    1.0
}

impl DeadZone {
    /// The symmetric +-0.05 V dead-zone of the paper scenario.
    pub fn paper() -> Self {
        DeadZone {
            left: -0.05,
            right: 0.05,
            slope_left: 1.0,
            slope_right: 1.0,
        }
    }

    /// DZ(u) [V].
    #[inline]
    pub fn apply(&self, u: f64) -> f64 {
        if u >= self.right {
            self.slope_right * (u - self.right)
        } else if u <= self.left {
            self.slope_left * (u - self.left)
        } else {
            0.0
        }
    }
}

/// Physical parameters of the EHA (the project's EHA model), SI units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EhaPhysical {
    /// Effective bulk modulus be [Pa].
    pub bulk_modulus: f64,
    /// Total actuator volume Vt [m^3].
    pub volume: f64,
    /// Total leakage coefficient Ctl [m^3/(s Pa)].
    pub leakage: f64,
    /// Load mass m [kg].
    pub mass: f64,
    /// Load spring k [N/m].
    pub spring: f64,
    /// Load damper c [N s/m].
    pub damper: f64,
    /// Piston area A [m^2].
    pub area: f64,
    /// Supply pressure Ps [Pa].
    pub supply_pressure: f64,
    /// Valve flow gain Kv [m^3/(s V sqrt(Pa))].
    pub valve_gain: f64,
}

impl Default for EhaPhysical {
    /// The project's default set, which reproduces the paper's a = [28, 16838, 93.73].
    fn default() -> Self {
        EhaPhysical {
            bulk_modulus: 7.0e8,
            volume: 4.0e-4,
            leakage: 2.0e-12,
            mass: 250.0,
            spring: 500.0,
            damper: 19932.5,
            area: 7.4928e-4,
            supply_pressure: 7.0e6,
            valve_gain: 1.8e-9,
        }
    }
}

impl EhaPhysical {
    /// `[a0, a1, a2]` of eq. (1): a0 = 4 be Ctl k/(Vt m) [1/s^3], a1 = k/m + 4 be (A^2 + Ctl c)/(Vt m)
    /// [1/s^2], a2 = c/m + 4 be Ctl/Vt [1/s].
    pub fn coefficients(&self) -> [f64; 3] {
        let g = 4.0 * self.bulk_modulus / self.volume;
        [
            g * self.leakage * self.spring / self.mass,
            self.spring / self.mass
                + g * (self.area * self.area + self.leakage * self.damper) / self.mass,
            self.damper / self.mass + g * self.leakage,
        ]
    }

    /// Field names (as in `[plant.eha]`) and their SI units, in declaration order.
    pub const FIELDS: [(&'static str, &'static str); 9] = [
        ("bulk_modulus", "Pa"),
        ("volume", "m^3"),
        ("leakage", "m^3/(s Pa)"),
        ("mass", "kg"),
        ("spring", "N/m"),
        ("damper", "N s/m"),
        ("area", "m^2"),
        ("supply_pressure", "Pa"),
        ("valve_gain", "m^3/(s V sqrt(Pa))"),
    ];

    /// The parameters in the order of [`Self::FIELDS`].
    pub fn values(&self) -> [f64; 9] {
        [
            self.bulk_modulus,
            self.volume,
            self.leakage,
            self.mass,
            self.spring,
            self.damper,
            self.area,
            self.supply_pressure,
            self.valve_gain,
        ]
    }

    /// The unit of the parameter named `name`, if it is one of [`Self::FIELDS`].
    pub fn unit(name: &str) -> Option<&'static str> {
        Self::FIELDS.iter().find(|f| f.0 == name).map(|f| f.1)
    }

    /// The parameter named `name` (one of [`Self::FIELDS`]).
    pub fn field_mut(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "bulk_modulus" => &mut self.bulk_modulus,
            "volume" => &mut self.volume,
            "leakage" => &mut self.leakage,
            "mass" => &mut self.mass,
            "spring" => &mut self.spring,
            "damper" => &mut self.damper,
            "area" => &mut self.area,
            "supply_pressure" => &mut self.supply_pressure,
            "valve_gain" => &mut self.valve_gain,
            _ => return None,
        })
    }

    /// Load pressure `P_L = (k_s y + c y' + m y'')/A` [Pa] for `Y = [y, y', y'']`
    /// ([`ValveFlowRhs::load_pressure`]).
    pub fn load_pressure(&self, y: &[f64]) -> f64 {
        ValveFlowRhs::of(self).load_pressure(y)
    }

    /// Control gain `b(Y, v) = (4 be A Kv/(Vt m)) sqrt(max(Ps - sgn(v) P_L, 0))` [m/(s^3 V)]
    /// ([`ValveFlowRhs::gain`]).
    pub fn gain(&self, y: &[f64], v: f64) -> f64 {
        ValveFlowRhs::of(self).gain(y, v)
    }

    /// `b(0, v)`, the gain at rest [m/(s^3 V)] (about 99.9 for the default set).
    pub fn gain_at_rest(&self) -> f64 {
        ValveFlowRhs::of(self).gain(&[0.0; 3], 0.0)
    }
}

/// Unit of `a_i` in a plant of order `n` (eq. 1): 1/s^(n-i).
pub fn a_unit(n: usize, i: usize) -> String {
    match n.saturating_sub(i) {
        1 => "1/s".into(),
        k => format!("1/s^{k}"),
    }
}

/// Unit of b in a plant of order `n`: y^(n) per V, m/(s^n V).
pub fn b_unit(n: usize) -> String {
    format!("m/(s^{n} V)")
}

/// Unit of the state component y^(i): m/s^i.
pub fn state_unit(i: usize) -> String {
    match i {
        0 => "m".into(),
        1 => "m/s".into(),
        k => format!("m/s^{k}"),
    }
}

/// How the control gain b is formed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GainLaw {
    /// Constant b [units of y^(n) per V].
    Constant(f64),
    /// The EHA valve-flow law b(Y, v) from the physical parameters.
    ValveFlow(EhaPhysical),
}

/// `y^(n) = -sum a_i y^(i) + g(t) + b DZ(u)`, state `[y, y', .., y^(n-1)]`.
#[derive(Clone, Debug, PartialEq)]
pub struct NthOrderPlant {
    n: usize,
    a: [f64; MAX_ORDER],
    gain: GainLaw,
    /// The valve-flow law's constants (order 3); `None` for a constant b.
    valve: Option<ValveFlowRhs>,
    /// Nominal b: the constant, or b(0, v) of the valve-flow law (the gain of a valve-flow law at
    /// an order other than 3).
    b: f64,
    dead_zone: Option<DeadZone>,
    disturbance: Vec<Signal>,
}

impl NthOrderPlant {
    /// Plant with coefficients `a = [a0, .., a(n-1)]` of eq. (1) and a gain law; `1 <= n <= MAX_ORDER`
    /// (callers validate; longer inputs are truncated). The valve-flow law needs order 3 (scenarios
    /// enforce it); at another order its gain is the constant b(0, v).
    pub fn new(a: &[f64], gain: GainLaw) -> Self {
        let n = a.len().clamp(1, MAX_ORDER);
        let mut arr = [0.0; MAX_ORDER];
        arr[..n].copy_from_slice(&a[..n]);
        NthOrderPlant {
            n,
            a: arr,
            gain,
            valve: match &gain {
                GainLaw::ValveFlow(p) if n == 3 => Some(ValveFlowRhs {
                    a: [arr[0], arr[1], arr[2]],
                    ..ValveFlowRhs::of(p)
                }),
                _ => None,
            },
            b: match gain {
                GainLaw::Constant(b) => b,
                GainLaw::ValveFlow(p) => p.gain_at_rest(),
            },
            dead_zone: None,
            disturbance: Vec::new(),
        }
    }

    /// The EHA of eq. (1) from physical parameters, with the valve-flow gain law.
    pub fn eha(p: EhaPhysical) -> Self {
        Self::new(&p.coefficients(), GainLaw::ValveFlow(p))
    }

    /// Adds the dead-zone between the command and the valve.
    pub fn with_dead_zone(mut self, dz: DeadZone) -> Self {
        self.dead_zone = Some(dz);
        self
    }

    /// Adds the disturbance g(t), the sum of `terms`.
    pub fn with_disturbance(mut self, terms: Vec<Signal>) -> Self {
        self.disturbance = terms;
        self
    }

    /// The same plant with coefficients `a` (same order).
    pub fn with_a(&self, a: &[f64]) -> Self {
        let mut p = Self::new(a, self.gain);
        p.dead_zone = self.dead_zone;
        p.disturbance = self.disturbance.clone();
        p
    }

    /// The same plant with gain `b`: the constant, or for the valve-flow law the valve gain scaled
    /// so that `b(0, v) = b`.
    pub fn with_b(&self, b: f64) -> Self {
        let gain = match self.gain {
            GainLaw::Constant(_) => GainLaw::Constant(b),
            GainLaw::ValveFlow(p) => {
                let mut q = p;
                q.valve_gain *= b / p.gain_at_rest();
                GainLaw::ValveFlow(q)
            }
        };
        let mut p = Self::new(self.a(), gain);
        p.dead_zone = self.dead_zone;
        p.disturbance = self.disturbance.clone();
        p
    }

    /// The same kind of plant (gain law, dead-zone, disturbance) derived from the physical set
    /// `p`: order 3, a = `p.coefficients()`, and b(Y, v) from `p` (valve-flow law) or the constant
    /// b(0, v) of `p`.
    pub fn with_physical(&self, p: EhaPhysical) -> Self {
        let mut q = match self.gain {
            GainLaw::ValveFlow(_) => Self::eha(p),
            GainLaw::Constant(_) => {
                Self::new(&p.coefficients(), GainLaw::Constant(p.gain_at_rest()))
            }
        };
        q.dead_zone = self.dead_zone;
        q.disturbance = self.disturbance.clone();
        q
    }

    /// The same plant with another dead-zone (or none).
    pub fn with_dead_zone_opt(mut self, dz: Option<DeadZone>) -> Self {
        self.dead_zone = dz;
        self
    }

    /// Coefficients `[a0, .., a(n-1)]` (eq. 1 convention).
    pub fn a(&self) -> &[f64] {
        &self.a[..self.n]
    }

    /// The gain law.
    pub fn gain_law(&self) -> &GainLaw {
        &self.gain
    }

    /// The dead-zone, if any.
    pub fn dead_zone(&self) -> Option<&DeadZone> {
        self.dead_zone.as_ref()
    }

    /// The disturbance terms.
    pub fn disturbance(&self) -> &[Signal] {
        &self.disturbance
    }

    /// Nominal b: the constant, or b(0, v) for the valve-flow law.
    pub fn b_nominal(&self) -> f64 {
        self.b
    }
}

impl Plant for NthOrderPlant {
    fn dim(&self) -> usize {
        self.n
    }

    /// The Taylor bound for the state `[y, y', .., y^(n-1)]`:
    /// `sum_i h^i / i! |a_i - b_i|`.
    #[inline]
    fn error_ahead(&self, a: &[f64], b: &[f64], h: f64) -> f64 {
        let (mut sum, mut w) = (0.0, 1.0);
        for (i, (a, b)) in a.iter().zip(b).enumerate() {
            sum += w * (a - b).abs();
            w *= h / (i + 1) as f64;
        }
        sum
    }

    #[inline]
    fn actuator(&self, u: f64) -> f64 {
        match &self.dead_zone {
            Some(dz) => dz.apply(u),
            None => u,
        }
    }

    #[inline(always)]
    fn deriv(&self, t: f64, x: &[f64], v: f64, dx: &mut [f64]) {
        // The state length is the plant order; written with `x.len()` so that a caller with a
        // fixed-size state (the RK4 kernel) gets fully unrolled loops.
        let n = x.len();
        // The linear part is summed apart from the gain term, so the two dependency chains
        // (one through a square root) overlap.
        let mut lin = 0.0;
        for i in 0..n {
            lin += self.a[i] * x[i];
        }
        let bv = match &self.valve {
            Some(vf) => vf.flow(x, v),
            None => self.b * v,
        };
        let mut top = bv - lin;
        if !self.disturbance.is_empty() {
            top += signal::sum(&self.disturbance, t);
        }
        // An element loop rather than copy_from_slice: with a run-time length the latter is a
        // memmove call, three times slower here.
        #[allow(clippy::manual_memcpy)]
        for i in 0..n - 1 {
            dx[i] = x[i + 1];
        }
        dx[n - 1] = top;
    }

    fn valve_flow_rhs(&self) -> Option<ValveFlowRhs> {
        self.valve.filter(|_| self.disturbance.is_empty())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every physical parameter's unit by name, as the CSV headers print them; none for others.
    #[test]
    fn physical_units_by_name() {
        assert_eq!(EhaPhysical::unit("bulk_modulus"), Some("Pa"));
        assert_eq!(EhaPhysical::unit("valve_gain"), Some("m^3/(s V sqrt(Pa))"));
        assert_eq!(EhaPhysical::unit("mass"), Some("kg"));
        assert_eq!(EhaPhysical::unit("gamma"), None);
    }

    /// The default physical set gives a = [28, 16838, 93.73] to four significant figures,
    /// and b(0, v) of about 99.9.
    #[test]
    fn default_physical_set_gives_paper_coefficients() {
        let p = EhaPhysical::default();
        let a = p.coefficients();
        for (got, want) in a.iter().zip([28.0, 16838.0, 93.73]) {
            assert!(
                ((got - want) / want).abs() < 5e-4,
                "a = {a:?}, want {want} to 4 significant figures"
            );
        }
        assert!(
            (p.gain_at_rest() - 99.9).abs() < 0.05,
            "{}",
            p.gain_at_rest()
        );
    }

    /// The dead-zone with non-symmetric breakpoints and slopes, at each branch.
    #[test]
    fn dead_zone_branches() {
        let dz = DeadZone {
            left: -0.1,
            right: 0.05,
            slope_left: 2.0,
            slope_right: 0.5,
        };
        assert_eq!(dz.apply(0.0), 0.0);
        assert_eq!(dz.apply(0.05), 0.0);
        assert!((dz.apply(1.05) - 0.5).abs() < 1e-15);
        assert!((dz.apply(-1.1) + 2.0).abs() < 1e-15);
        assert_eq!(dz.apply(-0.1), 0.0);
    }

    /// The one statement of eq. (1) with b(Y, v): the plant's right-hand side is `ValveFlowRhs`'s
    /// rate bit for bit at seeded random states and commands of both signs, and that rate is the
    /// physical formula written from the parameters (HYDRAULICS.md's reduction) to 1e-12.
    #[test]
    fn the_plant_states_eq1_through_its_one_right_hand_side() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let mut p = EhaPhysical::default();
            p.mass *= rng.gen_range(0.5..2.0);
            p.bulk_modulus *= rng.gen_range(0.5..2.0);
            p.valve_gain *= rng.gen_range(0.5..2.0);
            let plant = NthOrderPlant::eha(p);
            let rhs = plant.valve_flow_rhs().expect("the valve-flow form");
            assert_eq!(rhs, ValveFlowRhs::of(&p));
            let y = [
                rng.gen_range(-0.05..0.05),
                rng.gen_range(-0.5..0.5),
                rng.gen_range(-50.0..50.0),
            ];
            let v = rng.gen_range(-10.0..10.0);
            let mut dx = [0.0; 3];
            plant.deriv(0.0, &y, v, &mut dx);
            assert_eq!(dx, [y[1], y[2], rhs.rate(&y, v)]);
            let pl = (p.spring * y[0] + p.damper * y[1] + p.mass * y[2]) / p.area;
            let drop = (p.supply_pressure - v.signum() * pl).max(0.0);
            let b =
                4.0 * p.bulk_modulus * p.area * p.valve_gain / (p.volume * p.mass) * drop.sqrt();
            let a = p.coefficients();
            let want = b * v - (a[0] * y[0] + a[1] * y[1] + a[2] * y[2]);
            let scale = (b * v).abs() + a[1] * y[1].abs() + a[2] * y[2].abs() + a[0] * y[0].abs();
            assert!((dx[2] - want).abs() <= 1e-12 * scale, "{} vs {want}", dx[2]);
        }
    }

    /// Pushing against the load lowers b: the valve sees Ps - P_L.
    #[test]
    fn valve_flow_gain_follows_load_pressure() {
        let p = EhaPhysical::default();
        let y = [0.01, 0.0, 0.0]; // spring compressed: P_L = k y / A > 0
        let pl = p.load_pressure(&y);
        assert!((pl - 500.0 * 0.01 / 7.4928e-4).abs() < 1e-9);
        let b_pos = p.gain(&y, 1.0);
        let b_neg = p.gain(&y, -1.0);
        assert!(b_pos < p.gain_at_rest() && b_neg > p.gain_at_rest());
        let k = p.gain_at_rest() / p.supply_pressure.sqrt();
        assert!((b_pos - k * (p.supply_pressure - pl).sqrt()).abs() < 1e-12);
    }
}

/// A plant whose parameters jump at `time` [s]: `before` until then, `after` from then on (a step
/// in b or in any a_i). Both must have the same state dimension.
#[derive(Clone, Debug)]
pub struct SwitchedPlant<'a, P> {
    /// Plant before the jump.
    pub before: &'a P,
    /// Plant after the jump.
    pub after: &'a P,
    /// Switching instant [s].
    pub time: f64,
}

impl<P: Plant> Plant for SwitchedPlant<'_, P> {
    fn dim(&self) -> usize {
        self.before.dim()
    }
    fn output(&self, x: &[f64]) -> f64 {
        self.before.output(x)
    }
    fn error_ahead(&self, a: &[f64], b: &[f64], h: f64) -> f64 {
        self.before.error_ahead(a, b, h)
    }
    fn actuator(&self, u: f64) -> f64 {
        // The dead-zone is the valve's and does not jump.
        self.before.actuator(u)
    }
    #[inline]
    fn deriv(&self, t: f64, x: &[f64], v: f64, dx: &mut [f64]) {
        if t < self.time {
            self.before.deriv(t, x, v, dx)
        } else {
            self.after.deriv(t, x, v, dx)
        }
    }
}
