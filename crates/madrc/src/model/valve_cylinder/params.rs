//! The valve-cylinder's physical parameters (SI units), their check, and the supply circuit.

use serde::{Deserialize, Serialize};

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
