//! Merritt's reduction of the valve-cylinder to eq. (1) at its operating point, with the
//! assumptions it makes and how far the plant is from each.

use super::ValveCylinder;
use crate::model::plant::{DeadZone, EhaPhysical};
use serde::Serialize;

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

impl ValveCylinder {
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
