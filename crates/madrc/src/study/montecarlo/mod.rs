//! Monte Carlo robustness: every uncertain quantity of the scenario's `[uncertainty]` section is
//! sampled per run, the plant is simulated under the scenario's (fixed) controller, in parallel.
//!
//! Reproducibility: run i draws from ChaCha8 seeded with the user's seed on stream i, so its
//! sample does not depend on which thread runs it; aggregates are sums of integer histograms and
//! sorted per-run scalars, so the whole result is identical for any number of threads.
//!
//! Memory: runs are processed in chunks; a run keeps no trajectory, only its metrics and e(t) at
//! [`ENVELOPE_POINTS`] instants, folded at once into a per-instant histogram. The envelope
//! quantiles are read from those histograms (bin ratio 1.1, i.e. within 10 %).

use crate::control::controller::AnyMadrc;
use crate::model::plant::{DeadZone, EhaPhysical};
use crate::scenario::{Model, Scenario};
use crate::solve::metrics::Metrics;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};

mod sampler;
mod statistics;
#[cfg(test)]
mod tests;

pub use sampler::Sampler;
pub use statistics::{percentiles, Envelope, Percentiles, ENVELOPE_POINTS};

/// The values drawn for one run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Draw {
    /// The physical EHA parameters, when `[uncertainty.eha]` samples them (a and b follow).
    pub eha: Option<EhaPhysical>,
    /// a0 .. a(n-1) [1/s^(n-i)].
    pub a: Vec<f64>,
    /// b (for a valve-flow EHA: b(0, v)) [m/(s^3 V)].
    pub b: f64,
    /// Dead-zone breakpoints [V] and slopes [-], if the plant has one.
    pub dead_zone: Option<DeadZone>,
    /// Factor on the disturbance terms [-].
    pub disturbance_scale: f64,
    /// Noise standard deviation [m].
    pub noise_std: f64,
    /// Initial state `[y, y', ..]` [m, m/s, ..].
    pub x0: Vec<f64>,
    /// Parameters of a plant FMU, by name (`[uncertainty.fmu]`; the FMU's units).
    pub fmu: Vec<(String, f64)>,
    /// Parameters of a valve-cylinder, by field name (`[uncertainty.valve_cylinder]`; SI).
    pub valve_cylinder: Vec<(String, f64)>,
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Status {
    /// Completed.
    Ok,
    /// Diverged at `time` [s] for `reason`.
    Diverged {
        /// Time [s].
        time: f64,
        /// What was seen.
        reason: String,
    },
}

/// One run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Run {
    /// Run index (0-based).
    pub index: usize,
    /// Sampled values.
    pub draw: Draw,
    /// Metrics (of the part simulated, for a diverged run).
    pub metrics: Option<Metrics>,
    /// The integrator's estimated global position error [m] (`Stats::error_estimate`): zero
    /// for the fixed schemes and for a diverged run.
    pub error_estimate: f64,
    /// Whether `error_estimate` is within `[simulation] tolerance` (`Stats::tolerance_met`);
    /// `None` without a tolerance and for a diverged run.
    pub tolerance_met: Option<bool>,
    /// Outcome.
    pub status: Status,
}

/// The Monte Carlo result.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// Runs in index order (only those finished when interrupted).
    pub runs: Vec<Run>,
    /// e(t) envelope histograms.
    pub envelope: Envelope,
    /// Stopped early by the stop flag.
    pub interrupted: bool,
}

/// The summary written as `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Runs finished.
    pub runs: usize,
    /// Runs requested.
    pub runs_requested: usize,
    /// Runs that diverged.
    pub diverged: usize,
    /// Stopped early (Ctrl-C).
    pub interrupted: bool,
    /// Seed.
    pub seed: u64,
    /// RMS error over completed runs [m].
    pub rms_error: Percentiles,
    /// Max |e| over completed runs [m].
    pub max_abs_error: Percentiles,
    /// RMS error over the second half [m].
    pub rms_error_second_half: Percentiles,
    /// Max |u| [V].
    pub max_abs_u: Percentiles,
    /// The largest estimated global position error of a completed run [m] (zero for the fixed
    /// schemes).
    pub error_estimate_max: f64,
    /// Completed runs whose estimate exceeds `[simulation] tolerance` (`Run::tolerance_met`).
    pub over_tolerance: usize,
}

impl Outcome {
    /// Aggregates.
    pub fn summary(&self, runs_requested: usize, seed: u64) -> Summary {
        let ok: Vec<&Metrics> = self
            .runs
            .iter()
            .filter(|r| r.status == Status::Ok)
            .filter_map(|r| r.metrics.as_ref())
            .collect();
        let col =
            |f: fn(&Metrics) -> f64| percentiles(&ok.iter().map(|m| f(m)).collect::<Vec<_>>());
        Summary {
            runs: self.runs.len(),
            runs_requested,
            diverged: self.runs.iter().filter(|r| r.status != Status::Ok).count(),
            interrupted: self.interrupted,
            seed,
            rms_error: col(|m| m.rms_error),
            max_abs_error: col(|m| m.max_abs_error),
            rms_error_second_half: col(|m| m.rms_error_second_half),
            max_abs_u: col(|m| m.max_abs_u),
            error_estimate_max: self
                .runs
                .iter()
                .filter(|r| r.status == Status::Ok)
                .map(|r| r.error_estimate)
                .fold(0.0, f64::max),
            over_tolerance: self
                .runs
                .iter()
                .filter(|r| r.tolerance_met == Some(false))
                .count(),
        }
    }
}

/// Runs simulated together in one lane group. Eight: two AVX registers a value, so that two
/// groups of four run interleaved and each hides the other's chain of dependent square roots
/// (ETD3RK's three a step most); with the kernels' states read by component they no longer
/// spill (the counts against four lanes: docs/BENCHMARKS.md).
pub const LANES: usize = 8;

/// Most runs one call accepts.
pub const MAX_RUNS: usize = 100_000_000;

/// Memory one finished run occupies, an upper estimate [bytes] (its draw, metrics and status).
pub const BYTES_PER_RUN: u64 = 1024;

/// Wall time one chunk aims at [s]: how soon a stop request is honoured.
const CHUNK_SECONDS: f64 = 0.5;

/// Why the scenario's Monte Carlo cannot run, if it cannot: with a plant FMU, only
/// `[uncertainty.fmu]` and `noise_std` reach the plant; with a valve-cylinder, only
/// `[uncertainty.valve_cylinder]`, `initial_position` and `noise_std`. Intervals of a, b, the
/// physical eq. (1) parameters, the dead-zone, the disturbance or the initial state are then
/// refused rather than silently ignored. Every front end calls this before [`run`].
pub fn check(scenario: &Scenario, model: &Model) -> Result<(), String> {
    let Some(u) = &scenario.uncertainty else {
        return Ok(());
    };
    let (why, position_reaches) = if model.valve.is_some() {
        ("[plant.valve_cylinder] (sample its physical parameters through [uncertainty.valve_cylinder], by field name; initial_position and noise_std apply as usual)", true)
    } else if model.plant_fmu.is_some() {
        ("[plant.fmu] (the FMU is sampled through [uncertainty.fmu], its parameters by name; noise_std applies as usual)", false)
    } else {
        return Ok(());
    };
    let named = [
        ("a", u.a.is_some()),
        ("b", u.b.is_some()),
        ("eha", u.eha.is_some()),
        ("dead_zone_left", u.dead_zone_left.is_some()),
        ("dead_zone_right", u.dead_zone_right.is_some()),
        ("dead_zone_slope", u.dead_zone_slope.is_some()),
        ("dead_zone_slope_left", u.dead_zone_slope_left.is_some()),
        ("dead_zone_slope_right", u.dead_zone_slope_right.is_some()),
        ("disturbance_scale", u.disturbance_scale.is_some()),
        (
            "initial_position",
            u.initial_position.is_some() && !position_reaches,
        ),
        ("initial_state", u.initial_state.is_some()),
    ];
    match named.iter().find(|(_, set)| *set) {
        Some((n, _)) => Err(format!("uncertainty.{n}: not with {why}")),
        None => Ok(()),
    }
}

/// Runs `runs` samples in parallel on the current rayon pool, in chunks of `chunk` at first, then
/// sized to take about half a second each, calling `progress(done)` after each chunk and stopping
/// early (keeping finished runs) once `stop` is set. Chunks do not change results.
pub fn run(
    scenario: &Scenario,
    model: &Model,
    runs: usize,
    seed: u64,
    chunk: usize,
    stop: &AtomicBool,
    progress: impl FnMut(usize),
) -> Outcome {
    run_range(scenario, model, 0..runs, seed, chunk, stop, progress)
}

/// [`run`] over the runs with indices `range` only: run i is the same draw, noise and result
/// as row i of the full study, so slices run anywhere (other processes, other machines) merge,
/// in index order, into exactly the full run's rows. `progress(done)` counts runs of the slice.
pub fn run_range(
    scenario: &Scenario,
    model: &Model,
    range: std::ops::Range<usize>,
    seed: u64,
    chunk: usize,
    stop: &AtomicBool,
    mut progress: impl FnMut(usize),
) -> Outcome {
    let runs = range.end;
    let sampler = Sampler::new(scenario, model, seed);
    // The modified ADRC runs in lanes; another family (`[controller] family`) run by run.
    let ctrl = match &model.design {
        None => Some(
            AnyMadrc::<f64>::build(&model.controller, model.settings.ts)
                .expect("the controller was validated when the model was built"),
        ),
        Some(_) => None,
    };
    let built = model
        .built()
        .expect("the controller was validated when the model was built");
    let steps = model.settings.steps() as usize;
    let stride = steps.div_ceil(ENVELOPE_POINTS).max(1);
    let points = steps.div_ceil(stride);
    let times: Vec<f64> = (0..points)
        .map(|k| (k * stride) as f64 * model.settings.ts)
        .collect();
    let mut envelope = Envelope::new(times.clone());
    let mut all = Vec::new();
    let mut interrupted = false;
    let first = range.start;
    let mut start = range.start;
    let mut chunk = chunk.max(1);
    let min_chunk = LANES * rayon::current_num_threads();
    while start < runs {
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            break;
        }
        let began = std::time::Instant::now();
        let end = (start + chunk).min(runs);
        let groups: Vec<Vec<usize>> = (start..end)
            .step_by(LANES)
            .map(|g| (g..(g + LANES).min(end)).collect())
            .collect();
        let (mut rows, env) = groups
            .into_par_iter()
            .fold(
                || (Vec::new(), Envelope::new(times.clone())),
                |(mut rows, mut env), g| {
                    match (&model.plant_fmu, &model.valve) {
                        (Some(fmu), _) => rows.extend(
                            g.iter()
                                .map(|&i| sampler.run_fmu(i, fmu, &built, &mut env, stride)),
                        ),
                        (None, Some(v)) => rows.extend(
                            g.iter()
                                .map(|&i| sampler.run_valve(i, v, &built, &mut env, stride)),
                        ),
                        (None, None) => match &ctrl {
                            Some(c) => rows.extend(sampler.run_group(&g, c, &mut env, stride)),
                            None => rows.extend(
                                g.iter()
                                    .map(|&i| sampler.run_plain(i, &built, &mut env, stride)),
                            ),
                        },
                    }
                    (rows, env)
                },
            )
            .reduce(
                || (Vec::new(), Envelope::new(times.clone())),
                |(mut ra, mut ea), (rb, eb)| {
                    ra.extend(rb);
                    ea.merge(&eb);
                    (ra, ea)
                },
            );
        rows.sort_by_key(|r| r.index);
        all.extend(rows);
        envelope.merge(&env);
        // The next chunk sized from this one's speed, in whole lane groups for every thread: a
        // chunk of 9 runs on 1 thread ran a group of 8 and a group of 1, which costs a full one.
        let per_run = began.elapsed().as_secs_f64() / (end - start) as f64;
        if per_run > 0.0 {
            chunk = ((CHUNK_SECONDS / per_run) as usize)
                .clamp(min_chunk, 65_536)
                .next_multiple_of(min_chunk);
        }
        start = end;
        progress(start - first);
    }
    Outcome {
        runs: all,
        envelope,
        interrupted,
    }
}
