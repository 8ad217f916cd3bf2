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

mod params;
mod reduction;
#[cfg(test)]
mod tests;

pub use params::{SupplyCircuit, ValveCylinderParams};
pub use reduction::{Assumption, OperatingPoint, Reduction};

use crate::model::plant::Plant;

/// State dimension of the valve-cylinder plant.
pub const DIM: usize = 7;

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
