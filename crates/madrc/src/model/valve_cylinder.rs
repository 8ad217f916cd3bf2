//! A valve-controlled cylinder of higher fidelity than eq. (1): a second-order servo-valve spool
//! with stroke limit and non-symmetric overlap, orifice flow per metering edge, two chamber
//! pressures with their own volumes, bulk modulus and leakage, an asymmetric piston, Stribeck
//! friction, a load force and end stops (the equations of docs/VALVE-CYLINDER.md, after Merritt,
//! "Hydraulic Control Systems", 1967, and Jelali and Kroll, "Hydraulic Servo-systems", 2003).
//!
//! The state is `[y, v, p1, p2, x_v, v_v, p_s]`: the piston's displacement y = x - x_op [m] from
//! the operating position x_op (so the paper's references apply unchanged), its velocity [m/s],
//! the chamber pressure states [Pa], the spool's position [m] and velocity [m/s], and the supply
//! pressure state [Pa] (constant unless a [`SupplyCircuit`] is given).
//!
//! # Cavitation
//! A chamber (or the supply volume) whose pressure falls to the cavitation pressure p_cav fills
//! the volume it loses with released gas and vapour at p_cav, and refills that void before its
//! pressure rises again: the discrete vapour cavity model of column separation (Wylie and Streeter,
//! "Fluid Transients in Systems", 1993), in a lumped volume; Hopsan's volumes likewise clamp the
//! pressure at zero and keep their wave variable, so that they refill. The pressure state p~ then
//! reads below p_cav by the void's share: V_void = V (p_cav - p~) / beta_e, and the pressure that
//! acts is p = max(p~, p_cav). Above p_cav, p~' = beta_e / V (Q - V') (liquid of density
//! rho0 exp(p / beta_e)); below, p~' = beta_e / V (Q - V') + (p_cav - p~) V' / V, which makes
//! the liquid volume V - V_void change by exactly the inflow Q. Mass is kept either way, and a
//! chamber refills as soon as its net inflow returns.
//! [`ValveCylinder::reduce`] derives the eq. (1) model of the same plant at the operating point.

use crate::model::plant::{DeadZone, EhaPhysical, Plant};
use serde::{Deserialize, Serialize};

/// State dimension of the valve-cylinder plant.
pub const DIM: usize = 7;

/// A supply circuit in place of a constant supply pressure: a fixed-displacement pump feeding a
/// supply volume that a relief valve (linear above its cracking pressure) bleeds to tank; the
/// servo valve draws from that volume, so that a fast stroke can be flow-limited. SI units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupplyCircuit {
    /// Pump delivery Q_p [m^3/s] (displacement times shaft speed).
    pub pump_flow: f64,
    /// Relief valve cracking pressure p_cr [Pa].
    pub relief_pressure: f64,
    /// Relief valve flow gradient above cracking K_r [m^3/(s Pa)]: Q_r = K_r max(p_s - p_cr, 0).
    pub relief_gradient: f64,
    /// Supply volume (pump line, hoses, accumulator-free) V_s [m^3].
    pub volume: f64,
    /// Supply pressure at t = 0 [Pa]; absent: `supply_pressure`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_pressure: Option<f64>,
}

impl SupplyCircuit {
    /// Field names (as in `[plant.valve_cylinder.supply]`) and their units.
    pub const FIELDS: [(&'static str, &'static str); 5] = [
        ("pump_flow", "m^3/s"),
        ("relief_pressure", "Pa"),
        ("relief_gradient", "m^3/(s Pa)"),
        ("volume", "m^3"),
        ("initial_pressure", "Pa"),
    ];
}

/// Physical parameters of the valve-cylinder, SI units. The default set and the source of each
/// value are listed in `docs/VALVE-CYLINDER.md`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ValveCylinderParams {
    /// Spool natural frequency w_v [rad/s].
    pub spool_frequency: f64,
    /// Spool damping ratio zeta_v [-].
    pub spool_damping: f64,
    /// Spool position per volt of command K_v [m/V].
    pub spool_gain: f64,
    /// Spool stroke limit x_v,max [m]: the spool command and the metering position saturate here.
    pub spool_stroke: f64,
    /// Overlap of the positive metering edges (P to A, B to T) d+ [m]: they open for x_v > d+.
    /// Negative for an underlapped valve (both edge pairs open about the centre).
    pub overlap_positive: f64,
    /// Overlap of the negative metering edges (P to B, A to T) d- [m]: they open for x_v < -d-.
    pub overlap_negative: f64,
    /// Discharge coefficient C_d [-].
    pub discharge_coefficient: f64,
    /// Area gradient w of each metering edge [m] (orifice area = w x_e).
    pub area_gradient: f64,
    /// Oil density rho [kg/m^3].
    pub density: f64,
    /// Pressure drop below which the orifice flow is laminar (linear in dp) [Pa]; 0 for a purely
    /// turbulent orifice.
    pub laminar_pressure: f64,
    /// Supply pressure Ps [Pa] (with a [`SupplyCircuit`], its initial value unless given there).
    pub supply_pressure: f64,
    /// Tank pressure pT [Pa].
    pub tank_pressure: f64,
    /// Piston (cap side) area A1 [m^2].
    pub piston_area: f64,
    /// Annulus (rod side) area A2 [m^2].
    pub annulus_area: f64,
    /// Cylinder stroke [m]; the piston moves in [0, stroke].
    pub stroke: f64,
    /// Operating position x_op [m] in [0, stroke]: y = x - x_op, and the spring's rest position
    /// (0 or the stroke: the piston starts resting on an end stop).
    pub operating_position: f64,
    /// Dead volume of chamber 1 (hoses, valve ports) V01 [m^3].
    pub dead_volume_1: f64,
    /// Dead volume of chamber 2 V02 [m^3].
    pub dead_volume_2: f64,
    /// Effective bulk modulus beta_e [Pa].
    pub bulk_modulus: f64,
    /// Cavitation (vapour and gas release) pressure p_cav [Pa], absolute: no pressure falls below
    /// it; a chamber that loses more oil fills with vapour at p_cav and refills (module docs).
    pub vapour_pressure: f64,
    /// Internal (cross-piston) leakage C_il [m^3/(s Pa)].
    pub internal_leakage: f64,
    /// External leakage of each chamber C_el [m^3/(s Pa)].
    pub external_leakage: f64,
    /// Moving mass m [kg].
    pub mass: f64,
    /// Load spring k [N/m] about the operating position.
    pub spring: f64,
    /// Viscous friction sigma_2 [N s/m].
    pub viscous_friction: f64,
    /// Coulomb friction F_c [N].
    pub coulomb_friction: f64,
    /// Static (breakaway) friction F_s [N], >= F_c.
    pub static_friction: f64,
    /// Stribeck velocity v_s [m/s].
    pub stribeck_velocity: f64,
    /// Velocity of the smooth sign tanh(v / eps) of the dry friction eps [m/s].
    pub friction_smoothing: f64,
    /// External load force F_L [N] opposing extension, applied from `load_time` on.
    pub load_force: f64,
    /// Time the load force is applied [s].
    pub load_time: f64,
    /// Stiffness of the end stops at 0 and at the stroke [N/m].
    pub stop_stiffness: f64,
    /// Damping of the end stops while in contact [N s/m].
    pub stop_damping: f64,
    /// Chamber 1 pressure at t = 0 [Pa]; absent: the rest state's (see
    /// [`ValveCylinder::rest_state`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_pressure_1: Option<f64>,
    /// Chamber 2 pressure at t = 0 [Pa]; absent: the rest state's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_pressure_2: Option<f64>,
    /// `[plant.valve_cylinder.supply]`: a pump, relief valve and supply volume in place of the
    /// constant supply pressure; absent: constant `supply_pressure`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub supply: Option<SupplyCircuit>,
}

impl Default for ValveCylinderParams {
    /// The documented default set (`docs/VALVE-CYLINDER.md`): a 50/20 mm cylinder of 0.7 m stroke
    /// moving 100 kg at 20 MPa supply through a servo valve rated 38 L/min at 35 bar per land.
    fn default() -> Self {
        let piston = std::f64::consts::PI / 4.0 * 0.05 * 0.05;
        let rod = std::f64::consts::PI / 4.0 * 0.02 * 0.02;
        ValveCylinderParams {
            spool_frequency: 1070.0,
            spool_damping: 0.7,
            spool_gain: 1.0e-3,
            spool_stroke: 1.0e-2,
            overlap_positive: 2.0e-4,
            overlap_negative: 2.0e-4,
            discharge_coefficient: 0.67,
            area_gradient: 1.0536e-3,
            density: 870.0,
            laminar_pressure: 1.0e5,
            supply_pressure: 2.0e7,
            tank_pressure: 0.0,
            piston_area: piston,
            annulus_area: piston - rod,
            stroke: 0.7,
            operating_position: 0.35,
            dead_volume_1: 3.0e-4,
            dead_volume_2: 3.0e-4,
            bulk_modulus: 1.0e9,
            vapour_pressure: 0.0,
            internal_leakage: 1.0e-11,
            external_leakage: 0.0,
            mass: 100.0,
            spring: 0.0,
            viscous_friction: 200.0,
            coulomb_friction: 200.0,
            static_friction: 300.0,
            stribeck_velocity: 0.01,
            friction_smoothing: 1.0e-4,
            load_force: 0.0,
            load_time: 0.0,
            stop_stiffness: 1.0e8,
            stop_damping: 1.0e5,
            initial_pressure_1: None,
            initial_pressure_2: None,
            supply: None,
        }
    }
}

impl ValveCylinderParams {
    /// Field names (as in `[plant.valve_cylinder]`) and their SI units, in declaration order.
    pub const FIELDS: [(&'static str, &'static str); 33] = [
        ("spool_frequency", "rad/s"),
        ("spool_damping", "-"),
        ("spool_gain", "m/V"),
        ("spool_stroke", "m"),
        ("overlap_positive", "m"),
        ("overlap_negative", "m"),
        ("discharge_coefficient", "-"),
        ("area_gradient", "m"),
        ("density", "kg/m^3"),
        ("laminar_pressure", "Pa"),
        ("supply_pressure", "Pa"),
        ("tank_pressure", "Pa"),
        ("piston_area", "m^2"),
        ("annulus_area", "m^2"),
        ("stroke", "m"),
        ("operating_position", "m"),
        ("dead_volume_1", "m^3"),
        ("dead_volume_2", "m^3"),
        ("bulk_modulus", "Pa"),
        ("vapour_pressure", "Pa"),
        ("internal_leakage", "m^3/(s Pa)"),
        ("external_leakage", "m^3/(s Pa)"),
        ("mass", "kg"),
        ("spring", "N/m"),
        ("viscous_friction", "N s/m"),
        ("coulomb_friction", "N"),
        ("static_friction", "N"),
        ("stribeck_velocity", "m/s"),
        ("friction_smoothing", "m/s"),
        ("load_force", "N"),
        ("load_time", "s"),
        ("stop_stiffness", "N/m"),
        ("stop_damping", "N s/m"),
    ];

    /// The unit of the parameter named `name`, if it is one of [`Self::FIELDS`].
    pub fn unit(name: &str) -> Option<&'static str> {
        Self::FIELDS.iter().find(|f| f.0 == name).map(|f| f.1)
    }

    /// The parameter named `name` (one of [`Self::FIELDS`]).
    pub fn field_mut(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "spool_frequency" => &mut self.spool_frequency,
            "spool_damping" => &mut self.spool_damping,
            "spool_gain" => &mut self.spool_gain,
            "spool_stroke" => &mut self.spool_stroke,
            "overlap_positive" => &mut self.overlap_positive,
            "overlap_negative" => &mut self.overlap_negative,
            "discharge_coefficient" => &mut self.discharge_coefficient,
            "area_gradient" => &mut self.area_gradient,
            "density" => &mut self.density,
            "laminar_pressure" => &mut self.laminar_pressure,
            "supply_pressure" => &mut self.supply_pressure,
            "tank_pressure" => &mut self.tank_pressure,
            "piston_area" => &mut self.piston_area,
            "annulus_area" => &mut self.annulus_area,
            "stroke" => &mut self.stroke,
            "operating_position" => &mut self.operating_position,
            "dead_volume_1" => &mut self.dead_volume_1,
            "dead_volume_2" => &mut self.dead_volume_2,
            "bulk_modulus" => &mut self.bulk_modulus,
            "vapour_pressure" => &mut self.vapour_pressure,
            "internal_leakage" => &mut self.internal_leakage,
            "external_leakage" => &mut self.external_leakage,
            "mass" => &mut self.mass,
            "spring" => &mut self.spring,
            "viscous_friction" => &mut self.viscous_friction,
            "coulomb_friction" => &mut self.coulomb_friction,
            "static_friction" => &mut self.static_friction,
            "stribeck_velocity" => &mut self.stribeck_velocity,
            "friction_smoothing" => &mut self.friction_smoothing,
            "load_force" => &mut self.load_force,
            "load_time" => &mut self.load_time,
            "stop_stiffness" => &mut self.stop_stiffness,
            "stop_damping" => &mut self.stop_damping,
            _ => return None,
        })
    }

    /// The parameters in the order of [`Self::FIELDS`].
    pub fn values(&self) -> Vec<f64> {
        let mut p = *self;
        Self::FIELDS
            .iter()
            .map(|(n, _)| *p.field_mut(n).expect("every listed field exists"))
            .collect()
    }

    /// The first parameter outside its allowed range, as `(field, value, what is allowed)`
    /// (`field` as written in the scenario, below `[plant.valve_cylinder]`).
    pub fn check(&self) -> Option<(&'static str, f64, String)> {
        let mut p = *self;
        for (name, _) in Self::FIELDS {
            let v = *p.field_mut(name).expect("every listed field exists");
            let nonneg = matches!(
                name,
                "laminar_pressure"
                    | "tank_pressure"
                    | "operating_position"
                    | "vapour_pressure"
                    | "internal_leakage"
                    | "external_leakage"
                    | "spring"
                    | "viscous_friction"
                    | "coulomb_friction"
                    | "static_friction"
                    | "load_time"
                    | "stop_damping"
            );
            let signed = matches!(name, "load_force" | "overlap_positive" | "overlap_negative");
            let ok = v.is_finite() && (signed || if nonneg { v >= 0.0 } else { v > 0.0 });
            if !ok {
                let allowed = if signed {
                    "a finite number"
                } else if nonneg {
                    "finite and >= 0"
                } else {
                    "finite and > 0"
                };
                return Some((name, v, allowed.into()));
            }
        }
        let rel = |name, v: f64, allowed: String| Some((name, v, allowed));
        if self.annulus_area > self.piston_area {
            return rel(
                "annulus_area",
                self.annulus_area,
                format!("<= piston_area = {} m^2", self.piston_area),
            );
        }
        if self.operating_position > self.stroke {
            return rel(
                "operating_position",
                self.operating_position,
                format!("<= stroke = {} m", self.stroke),
            );
        }
        if self.tank_pressure >= self.supply_pressure {
            return rel(
                "tank_pressure",
                self.tank_pressure,
                format!("< supply_pressure = {} Pa", self.supply_pressure),
            );
        }
        if self.vapour_pressure >= self.supply_pressure {
            return rel(
                "vapour_pressure",
                self.vapour_pressure,
                format!("< supply_pressure = {} Pa", self.supply_pressure),
            );
        }
        if self.static_friction < self.coulomb_friction {
            return rel(
                "static_friction",
                self.static_friction,
                format!(">= coulomb_friction = {} N", self.coulomb_friction),
            );
        }
        for (name, v) in [
            ("overlap_positive", self.overlap_positive),
            ("overlap_negative", self.overlap_negative),
        ] {
            if v.abs() >= self.spool_stroke {
                return rel(
                    name,
                    v,
                    format!(
                        "in (-spool_stroke, spool_stroke) = ({0}, {0}) m (negative: underlap)",
                        self.spool_stroke
                    ),
                );
            }
        }
        let pressures = [
            ("initial_pressure_1", self.initial_pressure_1),
            ("initial_pressure_2", self.initial_pressure_2),
        ];
        for (name, v) in pressures {
            if let Some(v) = v {
                if !(v.is_finite() && v >= self.vapour_pressure) {
                    return rel(
                        name,
                        v,
                        format!(
                            "finite and >= vapour_pressure = {} Pa (absolute)",
                            self.vapour_pressure
                        ),
                    );
                }
            }
        }
        if let Some(c) = &self.supply {
            let positive = [
                ("supply.pump_flow", c.pump_flow),
                ("supply.relief_gradient", c.relief_gradient),
                ("supply.volume", c.volume),
            ];
            for (name, v) in positive {
                if !(v.is_finite() && v > 0.0) {
                    return rel(name, v, "finite and > 0".into());
                }
            }
            if !(c.relief_pressure.is_finite() && c.relief_pressure > self.tank_pressure) {
                return rel(
                    "supply.relief_pressure",
                    c.relief_pressure,
                    format!("finite and > tank_pressure = {} Pa", self.tank_pressure),
                );
            }
            if let Some(v) = c.initial_pressure {
                if !(v.is_finite() && v >= self.vapour_pressure) {
                    return rel(
                        "supply.initial_pressure",
                        v,
                        format!(
                            "finite and >= vapour_pressure = {} Pa (absolute)",
                            self.vapour_pressure
                        ),
                    );
                }
            }
        }
        None
    }

    /// Orifice coefficient K_q = C_d w sqrt(2 / rho) [m^3/(s m sqrt(Pa))].
    pub fn orifice_coefficient(&self) -> f64 {
        self.discharge_coefficient * self.area_gradient * (2.0 / self.density).sqrt()
    }

    /// Chamber volumes `(V1, V2)` [m^3] at piston position x [m] (clamped to the stroke).
    pub fn volumes(&self, x: f64) -> (f64, f64) {
        let x = x.clamp(0.0, self.stroke);
        (
            self.dead_volume_1 + self.piston_area * x,
            self.dead_volume_2 + self.annulus_area * (self.stroke - x),
        )
    }

    /// Hydraulic natural frequency at the operating position,
    /// w_h = sqrt(beta_e (A1^2 / V1 + A2^2 / V2) / m) [rad/s].
    pub fn hydraulic_frequency(&self) -> f64 {
        let (v1, v2) = self.volumes(self.operating_position);
        (self.bulk_modulus * (self.piston_area.powi(2) / v1 + self.annulus_area.powi(2) / v2)
            / self.mass)
            .sqrt()
    }
}

/// Signed square root with a laminar region: `sign(dp) sqrt(|dp|)` for |dp| >= p_tr, and the
/// line `dp / sqrt(p_tr)` below it (continuous at p_tr), so the right-hand side stays smooth
/// where the pressure drop changes sign. `p_tr = 0` gives the pure square-root law (finite
/// everywhere, `sg(0) = 0`).
#[inline]
fn sg(dp: f64, p_tr: f64) -> f64 {
    if dp.abs() >= p_tr {
        dp.signum() * dp.abs().sqrt()
    } else {
        dp / p_tr.sqrt()
    }
}

/// One assumption of the reduction to eq. (1), and how far the plant is from it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Assumption {
    /// What the reduction assumes.
    pub name: &'static str,
    /// The measure of how well it holds (the ratio named in `measure`).
    pub value: f64,
    /// What `value` is.
    pub measure: &'static str,
    /// The value below (or, for `at_least`, above) which the assumption counts as holding.
    pub threshold: f64,
    /// True when `value >= threshold` is the condition (else `value <= threshold`).
    pub at_least: bool,
    /// Whether the plant meets it.
    pub holds: bool,
}

/// Where the loop holds the plant at rest: the spool position that feeds the leakage, the
/// chamber pressures that then balance the force, and the gain there against the null point's.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct OperatingPoint {
    /// Command holding the piston at rest [V].
    pub u: f64,
    /// Spool position [m].
    pub x_v: f64,
    /// Chamber pressures [Pa].
    pub p1: f64,
    /// Chamber 2 pressure [Pa].
    pub p2: f64,
    /// Load flow gain there, `d((Q1 - Q2)/2)/du` [m^3/(s V)].
    pub flow_gain: f64,
    /// Its b, `4 beta_e A flow_gain / (V_t m)` [m/(s^3 V)].
    pub b: f64,
    /// The null-point reduction's b(0, v) [m/(s^3 V)], for comparison.
    pub b_null_point: f64,
}

/// The eq. (1) model of a valve-cylinder at its operating point (Merritt's symmetric reduction).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Reduction {
    /// The eq. (1) physical set: beta_e, V_t, C_tl, m, k, c, A, Ps - pT, K_v.
    pub eha: EhaPhysical,
    /// The overlap as a valve dead-zone in volts.
    pub dead_zone: DeadZone,
    /// The assumptions the reduction makes, and whether this plant meets them.
    pub assumptions: Vec<Assumption>,
    /// The operating point the loop really uses at rest (the null-point model above is
    /// linearised at a centred spool), when the steady state is found.
    pub operating_point: Option<OperatingPoint>,
}

impl Reduction {
    /// The reduction as text: the eq. (1) parameters with units, then each assumption, its
    /// measure and whether it holds.
    pub fn report(&self) -> String {
        use std::fmt::Write;
        let mut s = String::from("eq. (1) parameters of the reduction (Merritt's symmetric model at the operating point):\n");
        for ((name, unit), v) in EhaPhysical::FIELDS.iter().zip(self.eha.values()) {
            let _ = writeln!(
                s,
                "  {name:<18}{:>14}  [{unit}]",
                crate::base::text::sig(v, 6)
            );
        }
        let a = self.eha.coefficients();
        let _ = writeln!(
            s,
            "  a = [{}, {}, {}] [1/s^3, 1/s^2, 1/s], b(0, v) = {} [m/(s^3 V)], dead-zone [{}, {}] [V]",
            crate::base::text::sig(a[0], 6),
            crate::base::text::sig(a[1], 6),
            crate::base::text::sig(a[2], 6),
            crate::base::text::sig(self.eha.gain_at_rest(), 6),
            crate::base::text::sig(self.dead_zone.left, 6),
            crate::base::text::sig(self.dead_zone.right, 6)
        );
        match &self.operating_point {
            None => s.push_str("operating point at rest: the null point (no leakage to feed)\n"),
            Some(o) => {
                let _ = writeln!(
                s,
                "operating point at rest: u = {} [V], x_v = {} [m], p1 = {} [Pa], p2 = {} [Pa]; b there {} [m/(s^3 V)] against {} at the null point ({:+.1} %)",
                crate::base::text::sig(o.u, 4),
                crate::base::text::sig(o.x_v, 4),
                crate::base::text::sig(o.p1, 5),
                crate::base::text::sig(o.p2, 5),
                crate::base::text::sig(o.b, 5),
                crate::base::text::sig(o.b_null_point, 5),
                100.0 * (o.b / o.b_null_point - 1.0)
            );
            }
        }
        s.push_str("assumptions:\n");
        for a in &self.assumptions {
            let _ = writeln!(
                s,
                "  {:<22}{:<8}{} = {} (holds when {} {})",
                a.name,
                if a.holds { "holds" } else { "FAILS" },
                a.measure,
                crate::base::text::sig(a.value, 3),
                if a.at_least { ">=" } else { "<=" },
                a.threshold
            );
        }
        s
    }
}

/// The valve-cylinder plant: [`ValveCylinderParams`] with the constants the right-hand side uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValveCylinder {
    /// The physical parameters.
    pub params: ValveCylinderParams,
    kq: f64,
}

impl ValveCylinder {
    /// The plant of `params` (checked with [`ValveCylinderParams::check`] by the caller).
    pub fn new(params: ValveCylinderParams) -> Self {
        ValveCylinder {
            kq: params.orifice_coefficient(),
            params,
        }
    }

    /// The load force F_L(t) [N].
    #[inline]
    pub fn load(&self, t: f64) -> f64 {
        if t >= self.params.load_time {
            self.params.load_force
        } else {
            0.0
        }
    }

    /// Supply pressure at t = 0 [Pa]: the supply circuit's initial pressure, else
    /// `supply_pressure`.
    pub fn initial_supply_pressure(&self) -> f64 {
        let p = &self.params;
        p.supply
            .and_then(|c| c.initial_pressure)
            .unwrap_or(p.supply_pressure)
    }

    /// The state at rest at displacement `y0` [m]: zero velocity, spool centred, the supply at
    /// [`Self::initial_supply_pressure`], and the chamber pressures given as
    /// `initial_pressure_1` and `_2`, else those that balance the spring and the load force at
    /// t = 0 with `p1 + p2 = p_s + pT` (the mean a zero-lapped valve holds at rest).
    pub fn rest_state(&self, y0: f64) -> [f64; DIM] {
        let p = &self.params;
        let force = p.spring * y0 + self.load(0.0);
        let ps = self.initial_supply_pressure();
        // A1 p1 - A2 p2 = force, p1 + p2 = Ps + pT.
        let sum = ps + p.tank_pressure;
        let p2 = (p.piston_area * sum - force) / (p.piston_area + p.annulus_area);
        let p1 = sum - p2;
        [
            y0,
            0.0,
            p.initial_pressure_1.unwrap_or(p1),
            p.initial_pressure_2.unwrap_or(p2),
            0.0,
            0.0,
            ps,
        ]
    }

    /// The pressure [Pa] that acts for a pressure state `s` [Pa]: `max(s, p_cav)` (module docs).
    #[inline]
    pub fn pressure(&self, s: f64) -> f64 {
        s.max(self.params.vapour_pressure)
    }

    /// Void volume [m^3] of vapour and released gas in a volume `v` [m^3] of pressure state `s`.
    #[inline]
    pub fn void_volume(&self, s: f64, v: f64) -> f64 {
        (self.params.vapour_pressure - s).max(0.0) * v / self.params.bulk_modulus
    }

    /// Friction force F_f(v) [N]: Stribeck curve with a smooth sign, plus viscous friction.
    #[inline]
    pub fn friction(&self, v: f64) -> f64 {
        let p = &self.params;
        let dry = p.coulomb_friction
            + (p.static_friction - p.coulomb_friction) * (-(v / p.stribeck_velocity).powi(2)).exp();
        dry * (v / p.friction_smoothing).tanh() + p.viscous_friction * v
    }

    /// The metering openings `(x_pos, x_neg)` [m] at spool position `xv` [m] (stroke-limited):
    /// of the positive edges (P to A, B to T), `max(x_v - d+, 0)`, and of the negative edges
    /// (P to B, A to T), `max(-x_v - d-, 0)`. With an underlap (d < 0) both are open about the
    /// centre.
    #[inline]
    pub fn openings(&self, xv: f64) -> (f64, f64) {
        let p = &self.params;
        let xv = xv.clamp(-p.spool_stroke, p.spool_stroke);
        (
            (xv - p.overlap_positive).max(0.0),
            (-xv - p.overlap_negative).max(0.0),
        )
    }

    /// The flows through the four metering edges `[P->A, A->T, P->B, B->T]` [m^3/s] at spool
    /// position `xv` [m] and chamber, supply pressures `p1`, `p2`, `ps` [Pa] (acting pressures,
    /// not states): `K_q x sg(dp)` per edge, positive in the direction named.
    #[inline]
    pub fn edge_flows(&self, xv: f64, p1: f64, p2: f64, ps: f64) -> [f64; 4] {
        let p = &self.params;
        let (pt, tr) = (p.tank_pressure, p.laminar_pressure);
        let (xp, xn) = self.openings(xv);
        let (kp, kn) = (self.kq * xp, self.kq * xn);
        [
            kp * sg(ps - p1, tr),
            kn * sg(p1 - pt, tr),
            kn * sg(ps - p2, tr),
            kp * sg(p2 - pt, tr),
        ]
    }

    /// The chamber flows `(Q1, Q2)` [m^3/s] into chambers 1 and 2 (see [`Self::edge_flows`]).
    #[inline]
    pub fn flows(&self, xv: f64, p1: f64, p2: f64, ps: f64) -> (f64, f64) {
        let e = self.edge_flows(xv, p1, p2, ps);
        (e[0] - e[1], e[2] - e[3])
    }

    /// Merritt's symmetric reduction at the operating point, with the assumptions it makes:
    /// area `A = (A1 + A2) / 2`; total volume `V_t = 4 A^2 / (A1^2/V1 + A2^2/V2)`, which keeps
    /// the hydraulic natural frequency; `C_tl = C_il + C_el / 2`; damper `c = sigma_2` (dry
    /// friction dropped); supply `Ps - pT`; flow gain `K_v = C_d w K_spool / sqrt(rho)`, from
    /// `Q_L = C_d w x_v sqrt((Ps - sgn(x_v) P_L) / rho)` with the spool at `K_spool u` (fast
    /// valve); the overlap as a dead-zone of `d / K_spool` volts. `amplitude` [m] is the motion
    /// the run asks for (the reference's largest |y|), for the small-motion assumption.
    pub fn reduce(&self, amplitude: f64) -> Reduction {
        let p = &self.params;
        let (v1, v2) = p.volumes(p.operating_position);
        let (a1, a2) = (p.piston_area, p.annulus_area);
        let area = 0.5 * (a1 + a2);
        let volume = 4.0 * area * area / (a1 * a1 / v1 + a2 * a2 / v2);
        let eha = EhaPhysical {
            bulk_modulus: p.bulk_modulus,
            volume,
            leakage: p.internal_leakage + 0.5 * p.external_leakage,
            mass: p.mass,
            spring: p.spring,
            damper: p.viscous_friction,
            area,
            supply_pressure: p.supply_pressure - p.tank_pressure,
            valve_gain: p.discharge_coefficient * p.area_gradient * p.spool_gain / p.density.sqrt(),
        };
        let dead_zone = DeadZone {
            // An underlap has no dead-zone (its null-point gain is larger; not modelled here).
            left: -p.overlap_negative.max(0.0) / p.spool_gain,
            right: p.overlap_positive.max(0.0) / p.spool_gain,
            slope_left: 1.0,
            slope_right: 1.0,
        };
        let wh = p.hydraulic_frequency();
        let stall = area * (p.supply_pressure - p.tank_pressure);
        let margin = p.operating_position.min(p.stroke - p.operating_position);
        let mk = |name, value: f64, measure, threshold: f64, at_least: bool| Assumption {
            name,
            value,
            measure,
            threshold,
            at_least,
            holds: if at_least {
                value >= threshold
            } else {
                value <= threshold
            },
        };
        let assumptions = vec![
            mk(
                "symmetric cylinder",
                1.0 - a2 / a1,
                "1 - A2/A1",
                0.02,
                false,
            ),
            mk(
                "fast valve",
                p.spool_frequency / wh,
                "w_v / w_h",
                10.0,
                true,
            ),
            mk(
                "no dry friction",
                p.static_friction.max(p.coulomb_friction) / stall,
                "max(F_s, F_c) / (A (Ps - pT))",
                0.005,
                false,
            ),
            mk(
                "small motion",
                amplitude * a1.max(a2) / v1.min(v2),
                "A |y|max / min(V1, V2)",
                0.02,
                false,
            ),
            mk(
                "no end stop reached",
                amplitude / margin,
                "|y|max / distance to the nearer end stop",
                1.0,
                false,
            ),
            mk(
                "no load force",
                p.load_force.abs() / stall,
                "|F_L| / (A (Ps - pT))",
                0.005,
                false,
            ),
            // The Stribeck curve's steepest fall, (F_s - F_c) sqrt(2) e^(-1/2) / v_s at
            // v = v_s / sqrt(2), against the viscous friction: above 1, slow sliding has
            // negative damping (stick-slip; the plant is open-loop unstable there).
            mk(
                "damped slow sliding",
                (p.static_friction - p.coulomb_friction)
                    * std::f64::consts::SQRT_2
                    * (-0.5f64).exp()
                    / p.stribeck_velocity
                    / p.viscous_friction.max(f64::MIN_POSITIVE),
                "max Stribeck slope / sigma_2",
                1.0,
                false,
            ),
        ];
        let operating_point = self.operating_point().map(|(x_v, p1, p2)| {
            let ps = self.initial_supply_pressure();
            let load = |x: f64| {
                let (q1, q2) = self.flows(x, p1, p2, ps);
                0.5 * (q1 - q2)
            };
            let h = 1e-6 * p.spool_stroke;
            let flow_gain = (load(x_v + h) - load(x_v - h)) / (2.0 * h) * p.spool_gain;
            let g = 4.0 * eha.bulk_modulus * eha.area / (eha.volume * eha.mass);
            OperatingPoint {
                u: x_v / p.spool_gain,
                x_v,
                p1,
                p2,
                flow_gain,
                b: g * flow_gain,
                b_null_point: eha.gain_at_rest(),
            }
        });
        Reduction {
            eha,
            dead_zone,
            assumptions,
            operating_point,
        }
    }

    /// The steady state at the operating position with the piston at rest: `(x_v [m], p1, p2
    /// [Pa])` with the valve's flows feeding the leakage and `A1 p1 - A2 p2` balancing the load
    /// at t = 0 (nested bisections; each residual is monotone in its unknown). `None` without
    /// leakage (a centred spool holds it: the null point is the operating point) and when no
    /// spool position in the stroke holds it.
    pub fn operating_point(&self) -> Option<(f64, f64, f64)> {
        let p = &self.params;
        let ps = self.initial_supply_pressure();
        let force = self.load(0.0);
        let p2_of = |p1: f64| (p.piston_area * p1 - force) / p.annulus_area;
        let leak = |p1: f64, p2: f64| p.internal_leakage * (p1 - p2);
        if p.internal_leakage == 0.0 && p.external_leakage == 0.0 {
            // Any centred spool holds it: the null point is the operating point.
            return None;
        }
        let bisect = |mut lo: f64, mut hi: f64, f: &dyn Fn(f64) -> f64| -> Option<f64> {
            let (flo, fhi) = (f(lo), f(hi));
            if !(flo.is_finite() && fhi.is_finite()) || flo.signum() == fhi.signum() {
                return None;
            }
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if f(mid).signum() == flo.signum() {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            Some(0.5 * (lo + hi))
        };
        // For a chamber 1 pressure (chamber 2's follows from the force), the spool position that
        // feeds chamber 1's leakage; then chamber 2's balance, over the pressures in [pT, Ps].
        let stroke = p.spool_stroke;
        let xv_of = |p1: f64| {
            let p2 = p2_of(p1);
            bisect(-stroke, stroke, &|xv: f64| {
                self.flows(xv, p1, p2, ps).0 - leak(p1, p2) - p.external_leakage * p1
            })
        };
        let chamber2 = |p1: f64| match xv_of(p1) {
            Some(xv) => {
                let p2 = p2_of(p1);
                self.flows(xv, p1, p2, ps).1 + leak(p1, p2) - p.external_leakage * p2
            }
            None => f64::NAN,
        };
        let pt = p.tank_pressure;
        let lo = ((force + p.annulus_area * pt) / p.piston_area).max(pt);
        let hi = ((force + p.annulus_area * ps) / p.piston_area).min(ps);
        let span = hi - lo;
        let p1 = bisect(lo + 1e-9 * span, hi - 1e-9 * span, &chamber2)?;
        Some((xv_of(p1)?, p1, p2_of(p1)))
    }
}

impl Plant for ValveCylinder {
    fn dim(&self) -> usize {
        DIM
    }

    /// `[y, y', p1~', p2~', x_v', v_v', p_s~']` from the equations of the module docs; the command
    /// u [V] drives the spool (the overlap is in the flow, not in the command).
    fn deriv(&self, t: f64, s: &[f64], u: f64, ds: &mut [f64]) {
        let p = &self.params;
        let (y, v, xv, vv) = (s[0], s[1], s[4], s[5]);
        let (p1, p2, ps) = (
            self.pressure(s[2]),
            self.pressure(s[3]),
            self.pressure(s[6]),
        );
        let x = p.operating_position + y;
        // Spool: second order towards the saturated command.
        let cmd = (p.spool_gain * u).clamp(-p.spool_stroke, p.spool_stroke);
        let wv = p.spool_frequency;
        ds[4] = vv;
        ds[5] = wv * wv * (cmd - xv) - 2.0 * p.spool_damping * wv * vv;
        // Orifices and continuity, with the void term below the cavitation pressure.
        let e = self.edge_flows(xv, p1, p2, ps);
        let (v1, v2) = p.volumes(x);
        let (dv1, dv2) = (p.piston_area * v, -p.annulus_area * v);
        let pc = p.vapour_pressure;
        let void = |st: f64, vol: f64, dvol: f64| {
            if st < pc {
                (pc - st) * dvol / vol
            } else {
                0.0
            }
        };
        let beta = p.bulk_modulus;
        let leak = p.internal_leakage * (p1 - p2);
        let q1 = e[0] - e[1] - leak - p.external_leakage * p1;
        let q2 = e[2] - e[3] + leak - p.external_leakage * p2;
        ds[2] = beta / v1 * (q1 - dv1) + void(s[2], v1, dv1);
        ds[3] = beta / v2 * (q2 - dv2) + void(s[3], v2, dv2);
        ds[6] = match &p.supply {
            None => 0.0,
            Some(c) => {
                let relief = c.relief_gradient * (ps - c.relief_pressure).max(0.0);
                beta / c.volume * (c.pump_flow - relief - e[0] - e[2])
            }
        };
        // Motion, with end stops as stiff damped contacts.
        let stop = if x < 0.0 {
            -p.stop_stiffness * x - p.stop_damping * v
        } else if x > p.stroke {
            -p.stop_stiffness * (x - p.stroke) - p.stop_damping * v
        } else {
            0.0
        };
        let force = p.piston_area * p1
            - p.annulus_area * p2
            - self.friction(v)
            - p.spring * y
            - self.load(t)
            + stop;
        ds[0] = v;
        ds[1] = force / p.mass;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default set passes its own check; each field's unit is listed.
    #[test]
    fn default_is_valid() {
        let p = ValveCylinderParams::default();
        assert_eq!(p.check(), None);
        assert_eq!(p.values().len(), ValveCylinderParams::FIELDS.len());
        assert_eq!(ValveCylinderParams::unit("mass"), Some("kg"));
    }

    /// At rest the pressures balance the load: v' = 0, and with the spool centred no flow.
    #[test]
    fn rest_state_is_an_equilibrium() {
        let p = ValveCylinderParams {
            load_force: 5000.0,
            spring: 1.0e5,
            internal_leakage: 0.0,
            ..Default::default()
        };
        let plant = ValveCylinder::new(p);
        let s = plant.rest_state(2e-3);
        let mut ds = [0.0; DIM];
        plant.deriv(0.0, &s, 0.0, &mut ds);
        for (i, d) in ds.iter().enumerate() {
            assert!(d.abs() < 1e-9, "ds[{i}] = {d}");
        }
        assert!((s[2] + s[3] - p.supply_pressure).abs() < 1e-6);
    }

    /// The orifice flow is the square-root law above the laminar pressure and continuous at it.
    #[test]
    fn orifice_flow_law() {
        let plant = ValveCylinder::new(ValveCylinderParams::default());
        let p = &plant.params;
        let mut p0 = *p;
        p0.overlap_positive = 0.0;
        let plant = ValveCylinder::new(p0);
        let (q1, q2) = plant.flows(1e-3, 0.5e7, 0.5e7, p.supply_pressure);
        let want = p.orifice_coefficient() * 1e-3 * (1.5e7f64).sqrt();
        assert!(
            (q1 / want - 1.0).abs() < 1e-12
                && (q2 + p.orifice_coefficient() * 1e-3 * (0.5e7f64).sqrt()).abs() < 1e-15
        );
        let tr = p.laminar_pressure;
        assert!((sg(tr * (1.0 + 1e-12), tr) - sg(tr * (1.0 - 1e-12), tr)).abs() < 1e-6);
        // Rated flow of the default valve: 38 L/min at 35 bar per land, full stroke.
        let rated = p.orifice_coefficient() * p.spool_stroke * (3.5e6f64).sqrt() * 60_000.0;
        assert!((rated - 38.0).abs() < 0.1, "{rated} L/min");
    }

    /// The overlap is a dead-zone of the spool position with separate widths.
    #[test]
    fn overlap_dead_zone() {
        let p = ValveCylinderParams {
            overlap_positive: 1e-4,
            overlap_negative: 3e-4,
            ..Default::default()
        };
        let plant = ValveCylinder::new(p);
        assert_eq!(plant.openings(0.5e-4), (0.0, 0.0));
        assert_eq!(plant.openings(-2.5e-4), (0.0, 0.0));
        assert!((plant.openings(5e-4).0 - 4e-4).abs() < 1e-15 && plant.openings(5e-4).1 == 0.0);
        assert!((plant.openings(-5e-4).1 - 2e-4).abs() < 1e-15 && plant.openings(-5e-4).0 == 0.0);
        assert!((plant.openings(1.0).0 - (p.spool_stroke - 1e-4)).abs() < 1e-15);
        // An underlap opens both edge pairs about the centre.
        let under = ValveCylinder::new(ValveCylinderParams {
            overlap_positive: -1e-4,
            overlap_negative: -1e-4,
            ..Default::default()
        });
        let (a, b) = under.openings(0.0);
        assert!((a - 1e-4).abs() < 1e-18 && (b - 1e-4).abs() < 1e-18);
    }

    /// Symmetric, at mid-stroke: the reduction keeps w_h and gives Merritt's flow gain.
    #[test]
    fn reduction_of_a_symmetric_cylinder() {
        let mut p = ValveCylinderParams::default();
        p.annulus_area = p.piston_area;
        let plant = ValveCylinder::new(p);
        let r = plant.reduce(5e-3);
        let (v1, v2) = p.volumes(p.operating_position);
        assert!((v1 - v2).abs() < 1e-15);
        assert!((r.eha.volume / (v1 + v2) - 1.0).abs() < 1e-12);
        let wh =
            (4.0 * r.eha.bulk_modulus * r.eha.area.powi(2) / (r.eha.volume * r.eha.mass)).sqrt();
        assert!((wh / p.hydraulic_frequency() - 1.0).abs() < 1e-12);
        assert!(r.assumptions[0].holds && !r.assumptions[2].holds);
    }

    /// The operating point is a steady state of the full plant: at its spool position and
    /// pressures, with u holding the spool there, every derivative vanishes; for the default
    /// plant the leakage across the piston puts it at -0.37 V, outside the 0.2 V overlap, where
    /// b is 4.4 % below the null point's.
    #[test]
    fn operating_point_is_a_steady_state() {
        let plant = ValveCylinder::new(ValveCylinderParams::default());
        let r = plant.reduce(5e-3);
        let o = r.operating_point.expect("found");
        let mut s = plant.rest_state(0.0);
        (s[2], s[3], s[4]) = (o.p1, o.p2, o.x_v);
        let mut d = [0.0; DIM];
        plant.deriv(0.0, &s, o.u, &mut d);
        // Scales: 1 Pa/s of a 1e7 Pa pressure, 1e-9 m/s^2.
        assert!(
            d[1].abs() < 1e-9 && d[2].abs() < 1.0 && d[3].abs() < 1.0,
            "{d:?}"
        );
        assert!(d[4] == 0.0 && d[5].abs() < 1e-6, "{d:?}");
        assert!((o.u + 0.370).abs() < 0.001, "u = {} V", o.u);
        assert!((o.b / o.b_null_point - 1.0 + 0.044).abs() < 0.002);
        // Without leakage the null point is the operating point.
        let tight = ValveCylinder::new(ValveCylinderParams {
            internal_leakage: 0.0,
            ..Default::default()
        });
        assert!(tight.reduce(5e-3).operating_point.is_none());
    }
}
