//! Integration tests of `madrc`, one file per area (a failing test names its area:
//! `controller::eso::...`): the controller against exact linear references, analytic transfer
//! functions, and the paper scenario. Shared fixtures are here.

use madrc::control::controller::{AnyMadrc, ControllerSpec, Observer};
use madrc::control::linear;
use madrc::model::reference::Reference;
use madrc::scenario::Scenario;
use madrc::solve::integrate::Method;
use madrc::solve::sim::{simulate, Measurement, Sample, Settings};
use madrc::study::models::{linear_paper_plant, paper_controller};
use madrc_core::design::{filter_alpha, observer_matrix, place_observer};
use madrc_core::{Discretization, Eso, FilterQ0, Limits};
use nalgebra::{Complex, DMatrix, DVector};

fn settings(ts: f64, duration: f64, substeps: usize) -> Settings {
    Settings {
        ts,
        duration,
        method: Method::Rk4 { substeps },
        divergence_bound: 1.0,
        measurement: Measurement::default(),
        faults: Default::default(),
    }
}

fn run(
    plant: &madrc::model::plant::NthOrderPlant,
    spec: &ControllerSpec,
    r: &Reference,
    s: &Settings,
) -> Vec<Sample> {
    let ctrl = AnyMadrc::<f64>::build(spec, s.ts).unwrap();
    let mut out = Vec::new();
    simulate(plant, &ctrl, r, s, &[0.0; 8], |x| out.push(*x)).unwrap();
    out
}

/// A_m - L C as nalgebra matrix.
fn observer_error_matrix(alpha: &[f64], l: &[f64]) -> DMatrix<f64> {
    let a = observer_matrix(alpha);
    let m = alpha.len() + 1;
    DMatrix::from_fn(m, m, |i, j| a.a[i][j] - if j == 0 { l[i] } else { 0.0 })
}

mod analysis;
mod analysis_margins;
mod analysis_observer;
mod analysis_sign;
mod analysis_spectra;
mod baselines;
mod controller;
mod families;
mod hopsan;
mod measurement_faults;
mod montecarlo;
mod scenario_files;
mod simulation;
mod tolerance;
mod tune;
mod valve_cylinder;
