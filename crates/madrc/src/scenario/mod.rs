//! Scenario files: one TOML document describing plant, controller, reference, limits, noise and
//! simulation settings. Unknown fields are rejected. [`Scenario::paper`] is the project's paper
//! scenario, exactly.
//!
//! Two stages, as the user wrote it ([`Scenario`], serde) and validated and built ([`Model`]).
//!
//! One room per concern: [`schema`] holds the sections as written (serde), `validate` the
//! checks shared by several sections, `build` the validation and building of a whole scenario,
//! [`builtin`] the paper's scenarios, [`model`] what a built scenario does (run, boxes, physical
//! sets). The section types are re-exported here.

use crate::control::controller::{AnyMadrc, ControllerSpec, Observer, SpecError};
use crate::control::family::{Design, Family};
use crate::model::plant::{
    DeadZone, EhaPhysical, GainLaw, NthOrderPlant, SwitchedPlant, MAX_ORDER,
};
use crate::model::reference::Reference;
use crate::model::signal::Signal;
use crate::model::uncertainty::{Distribution, Interval, ParameterBox, PlantPoint};
use crate::solve::integrate::Method;
use crate::solve::sim::{self, Faults, Measurement, Outcome, Sample, Settings, SimError};
use madrc_core::{Discretization, Limits};
use serde::{Deserialize, Serialize};
use std::path::Path;

mod build;
pub mod builtin;
mod controller;
pub mod model;
pub mod schema;
mod validate;

pub use schema::*;

/// A scenario exactly as written in its TOML file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The plant.
    pub plant: PlantSection,
    /// The modified ADRC.
    pub controller: ControllerSection,
    /// The reference trajectory y*(t).
    pub reference: Reference,
    /// Sampling, integration and stopping.
    pub simulation: SimulationSection,
    /// Sensor noise and quantisation.
    #[serde(default)]
    pub measurement: MeasurementSection,
    /// Uncertain quantities: intervals for robust analysis, distributions for Monte Carlo.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintySection>,
    /// Faults injected into the loop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub faults: Option<FaultsSection>,
}

/// A field that failed validation: its dotted path, its value and what is allowed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("field `{field}` = {value}: {allowed}")]
pub struct FieldError {
    /// Dotted path, e.g. `controller.w0`.
    pub field: String,
    /// The value as written.
    pub value: String,
    /// What is allowed.
    pub allowed: String,
}

fn invalid(
    field: impl Into<String>,
    value: impl std::fmt::Display,
    allowed: impl Into<String>,
) -> FieldError {
    // A number is shown with its shortest round-trip digits, in exponent form when plain
    // notation would be long (1e-300, 1e102).
    let value = value.to_string();
    let value = match value.parse::<f64>() {
        Ok(x) if value.len() > 17 => madrc_core::error::Shown(x).to_string(),
        _ => value,
    };
    FieldError {
        field: field.into(),
        value,
        allowed: allowed.into(),
    }
}

/// Loading a scenario file failed.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{path}: cannot read: {cause}")]
    Io {
        /// File.
        path: String,
        /// Cause (shown in the message, not chained again).
        cause: std::io::Error,
    },
    /// Malformed TOML, an unknown field or a wrong type (the message has line and column).
    #[error("{path}: {message}")]
    Parse {
        /// File.
        path: String,
        /// Parser's message.
        message: String,
    },
    /// A value out of range.
    #[error("{path}: {error}")]
    Invalid {
        /// File.
        path: String,
        /// The field.
        error: FieldError,
    },
}

/// A validated scenario, ready to run.
#[derive(Clone, Debug)]
pub struct Model {
    /// Plant.
    pub plant: NthOrderPlant,
    /// The modified ADRC's configuration: the scenario's controller with `family = "madrc"`;
    /// with another family, its limits and order, and the modified ADRC's gains when the
    /// scenario gives them too (else NaN: see [`Model::madrc`]).
    pub controller: ControllerSpec,
    /// The scenario's controller when its family is not the modified ADRC (LADRC or PID).
    pub design: Option<Design>,
    /// Reference.
    pub reference: Reference,
    /// Simulation settings.
    pub settings: Settings,
    /// Initial plant state.
    pub x0: Vec<f64>,
    /// Controller arithmetic.
    pub precision: Precision,
    /// The plant after a parameter jump, and the jump time [s].
    pub plant_after: Option<(NthOrderPlant, f64)>,
    /// The physical parameters the plant was derived from, when `[plant.eha]` gave them.
    pub physical: Option<EhaPhysical>,
    /// The simulated plant as an FMU (`[plant.fmu]`), in place of `plant` in every run.
    pub plant_fmu: Option<crate::solve::fmu_plant::FmuPlantSpec>,
    /// The simulated plant as a valve-cylinder (`[plant.valve_cylinder]`), in place of `plant`
    /// (then its eq. (1) reduction) in every run.
    pub valve: Option<ValveModel>,
}

/// A valve-cylinder plant as a scenario runs it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValveModel {
    /// The plant.
    pub plant: crate::model::valve_cylinder::ValveCylinder,
    /// The stiff integrator's tolerances.
    pub stiff: crate::solve::stiff::StiffSettings,
    /// The position accuracy they were derived from [m].
    pub tolerance: f64,
    /// Initial state `[y, v, p1, p2, x_v, v_v, p_s]`: at rest at the initial position.
    pub x0: [f64; crate::model::valve_cylinder::DIM],
}

impl ValveModel {
    /// The model of `params` (valid), started at rest at `y0` [m], integrated to `tolerance` [m].
    pub fn new(
        params: crate::model::valve_cylinder::ValveCylinderParams,
        y0: f64,
        tolerance: f64,
    ) -> Self {
        let plant = crate::model::valve_cylinder::ValveCylinder::new(params);
        ValveModel {
            stiff: crate::solve::stiff::StiffSettings::for_position(&plant, tolerance),
            x0: plant.rest_state(y0),
            tolerance,
            plant,
        }
    }
}

impl Scenario {
    /// Parses TOML text; `path` only names the source in errors.
    pub fn from_toml(text: &str, path: &str) -> Result<Self, ScenarioError> {
        toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path.to_string(),
            // The parser quotes the offending line: at most 160 characters of each line of its
            // message, control characters escaped (a 400 KB line is not echoed).
            message: e
                .to_string()
                .trim_end()
                .lines()
                .map(|l| crate::base::text::clip_to(l, 160))
                .collect::<Vec<_>>()
                .join("\n"),
        })
    }

    /// Reads, parses and validates a scenario file.
    pub fn load(path: &Path) -> Result<(Self, Model), ScenarioError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|cause| ScenarioError::Io {
            path: p.clone(),
            cause,
        })?;
        let mut s = Self::from_toml(&text, &p)?;
        // A plant FMU's path is relative to the scenario file.
        if let Some(f) = s.plant.fmu.as_mut() {
            let fp = Path::new(&f.path);
            if fp.is_relative() {
                if let Some(dir) = path.parent() {
                    f.path = dir.join(fp).display().to_string();
                }
            }
        }
        let m = s
            .build()
            .map_err(|error| ScenarioError::Invalid { path: p, error })?;
        Ok((s, m))
    }

    /// The scenario as TOML that [`Scenario::from_toml`] accepts unchanged.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scenario always serialises to TOML")
    }
}
