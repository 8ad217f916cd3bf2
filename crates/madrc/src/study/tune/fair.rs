//! The fair comparison (`madrc compare --tune`): every family tuned the same way, then compared
//! on the box, a b sweep, a Monte Carlo and a Pareto front.

use super::*;
use crate::scenario::Model;
use crate::solve::sim;
use crate::study::compare;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::AtomicBool;

/// What `madrc compare --tune` does besides tuning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FairOptions {
    /// The tuner's settings.
    pub tune: TuneOptions,
    /// Simulated horizon while tuning [s] (the scenario's duration when `None`).
    pub horizon: Option<f64>,
    /// Limit on rms u_dot [V/s].
    pub effort_limit: Option<f64>,
    /// Limit on the sensor-induced rms of u [V].
    pub sensor_u_limit: Option<f64>,
    /// Limit on Ms at every vertex and the nominal plant [1].
    pub ms_max: Option<f64>,
    /// Limits of the Pareto fronts (0 for none), common to all families ([`pareto_levels`]).
    pub pareto_points: usize,
    /// Monte Carlo runs of each tuned design (0 for none).
    pub monte_carlo_runs: usize,
    /// Monte Carlo seed.
    pub monte_carlo_seed: u64,
}

impl FairOptions {
    /// Checks every setting for a scenario sampled at `ts` [s]; an error is `(field, value,
    /// allowed)`, for each front end to name the field its own way.
    pub fn check(&self, ts: f64) -> Result<(), (&'static str, String, String)> {
        let bad = |f: &'static str, v: &dyn std::fmt::Display, a: &str| {
            Err((f, v.to_string(), a.to_string()))
        };
        if !(1..=100_000).contains(&self.tune.iterations) {
            return bad("iterations", &self.tune.iterations, "1 ..= 100000");
        }
        if self.tune.restarts > 100 {
            return bad("restarts", &self.tune.restarts, "0 ..= 100");
        }
        if self.pareto_points > 20 {
            return bad("pareto", &self.pareto_points, "0 ..= 20");
        }
        if self.monte_carlo_runs > 100_000 {
            return bad("runs", &self.monte_carlo_runs, "0 ..= 100000");
        }
        for (f, v) in [
            ("horizon", self.horizon),
            ("effort_limit", self.effort_limit),
            ("sensor_u_limit", self.sensor_u_limit),
        ] {
            if let Some(x) = v {
                if !(x.is_finite() && x > 0.0) {
                    return bad(f, &x, "a finite number > 0");
                }
            }
        }
        if let Some(m) = self.ms_max {
            if !(m.is_finite() && m > 1.0) {
                return bad("ms_max", &m, "a finite number > 1 (Ms >= 1 for every loop)");
            }
        }
        if let Some(h) = self.horizon {
            if h < 10.0 * ts {
                return bad("horizon", &h, "at least 10 sample times");
            }
        }
        Ok(())
    }
}

/// One point of a Pareto front.
#[derive(Clone, Debug, Serialize)]
pub struct ParetoPoint {
    /// The sensor-u limit it was tuned under [V] (`None`: unconstrained).
    pub sensor_u_limit: Option<f64>,
    /// Its sensor-induced rms u [V].
    pub sensor_u_rms: f64,
    /// Its worst rms error over the box [m].
    pub worst_rms_error: f64,
    /// Its gains.
    pub gains: Vec<f64>,
}

/// Monte Carlo of one tuned design over the scenario's `[uncertainty]`.
#[derive(Clone, Debug, Serialize)]
pub struct MonteCarlo {
    /// Runs.
    pub runs: usize,
    /// Runs that diverged.
    pub diverged: usize,
    /// Percentiles of the rms error over completed runs [m].
    pub rms_error: crate::study::montecarlo::Percentiles,
    /// Percentiles of max |u| [V].
    pub max_abs_u: crate::study::montecarlo::Percentiles,
}

/// The fair comparison.
#[derive(Clone, Debug, Serialize)]
pub struct Fair {
    /// Tuning horizon [s].
    pub horizon: f64,
    /// Plants simulated per evaluation.
    pub sim_points: usize,
    /// Plants whose linearised loop was checked per evaluation.
    pub stability_points: usize,
    /// Per family, tuned.
    pub tuned: Vec<Tuned>,
    /// rms error of each tuned design against the true b (nominal a, full duration).
    pub b_sweep: compare::BSweep,
    /// Length of each Monte Carlo run and of the b sweep's runs: the scenario's duration [s].
    pub full_duration: f64,
    /// Per family (same order as `tuned`), the Monte Carlo of the tuned design.
    pub monte_carlo: Vec<Option<MonteCarlo>>,
    /// Per family, the Pareto front (worst rms error against sensor-induced u).
    pub pareto: Vec<Vec<ParetoPoint>>,
    /// Per family, the margins of the tuned design's sampled loop with the nominal plant
    /// linearised, broken at the plant input.
    pub margins: Vec<Option<crate::analysis::margins::Margins>>,
    /// When the scenario simulates a plant other than its eq. (1) model (`[plant.fmu]`,
    /// `[plant.valve_cylinder]`), per family the tuned design run on that plant (full duration):
    /// the designs are tuned on eq. (1), this is how they fare on the plant itself.
    pub own_plant: Vec<OwnPlantRun>,
}

/// A tuned design run on the scenario's own simulated plant.
#[derive(Clone, Debug, Serialize)]
pub struct OwnPlantRun {
    /// Tracking metrics when the run completed.
    pub metrics: Option<crate::solve::metrics::Metrics>,
    /// `"completed"`, or why the run stopped.
    pub outcome: String,
}

/// Runs each design on the scenario's own simulated plant (empty when it is eq. (1)).
pub fn own_plant_runs(model: &Model, designs: &[Design]) -> Vec<OwnPlantRun> {
    if model.valve.is_none() && model.plant_fmu.is_none() {
        return Vec::new();
    }
    designs
        .par_iter()
        .map(|d| match d.build(model) {
            Err(e) => OwnPlantRun {
                metrics: None,
                outcome: format!("not built: {e}"),
            },
            Ok(c) => match model.simulate(&c, &model.settings, |_| {}) {
                Ok(o) => OwnPlantRun {
                    metrics: Some(o.metrics),
                    outcome: "completed".into(),
                },
                Err(e) => OwnPlantRun {
                    metrics: None,
                    outcome: e.to_string(),
                },
            },
        })
        .collect()
}

/// rms error of each design on the scenario's plant with |b| replaced by each of `bs` (full
/// duration); each design is built once.
pub fn b_sweep(model: &Model, designs: &[Design], bs: &[f64]) -> compare::BSweep {
    let built: Vec<Option<Built>> = designs.iter().map(|d| d.build(model).ok()).collect();
    let labels = designs.iter().map(|d| d.family.label().into()).collect();
    compare::BSweep::over(labels, bs, |c, b| {
        let ctrl = built[c].as_ref()?;
        let plant = model.plant.with_b(b * model.plant.b_nominal().signum());
        sim::simulate(
            &plant,
            ctrl,
            &model.reference,
            &model.settings,
            &model.x0,
            |_| {},
        )
        .ok()
        .map(|o| o.metrics.rms_error)
    })
}

/// Monte Carlo of `d` over the scenario's uncertainty (full duration; runs seeded per index).
pub fn monte_carlo(
    scenario: &crate::scenario::Scenario,
    model: &Model,
    d: &Design,
    runs: usize,
    seed: u64,
) -> Option<MonteCarlo> {
    let ctrl = d.build(model).ok()?;
    let sampler = crate::study::montecarlo::Sampler::new(scenario, model, seed);
    let results: Vec<crate::study::montecarlo::Run> = (0..runs)
        .into_par_iter()
        .map(|i| {
            let mut env = crate::study::montecarlo::Envelope::over(Vec::new());
            // On the plant the scenario simulates.
            match (&model.plant_fmu, &model.valve) {
                (Some(fmu), _) => sampler.run_fmu(i, fmu, &ctrl, &mut env, 1),
                (None, Some(v)) => sampler.run_valve(i, v, &ctrl, &mut env, 1),
                (None, None) => sampler.run(i, &ctrl, &mut env, 1),
            }
        })
        .collect();
    let done: Vec<crate::solve::metrics::Metrics> =
        results.iter().filter_map(|r| r.metrics).collect();
    let pick = |f: fn(&crate::solve::metrics::Metrics) -> f64| {
        crate::study::montecarlo::percentiles(&done.iter().map(f).collect::<Vec<f64>>())
    };
    Some(MonteCarlo {
        runs,
        diverged: runs - done.len(),
        rms_error: pick(|m| m.rms_error),
        max_abs_u: pick(|m| m.max_abs_u),
    })
}

/// The Pareto fronts' limits on the sensor-induced u, common to every family: `points` values
/// log-spaced from the largest unconstrained optimum's sensor-u down to a quarter of the smallest
/// (none without sensor noise).
pub fn pareto_levels(tuned: &[Tuned], points: usize) -> Vec<f64> {
    let tops: Vec<f64> = tuned
        .iter()
        .map(|t| t.evaluation.sensor_u_rms)
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    if tops.is_empty() || points == 0 {
        return Vec::new();
    }
    let (lo, hi) = crate::base::grid::extent(tops.iter().copied());
    let lo = lo / 4.0;
    // `points` levels strictly below hi: hi r, hi r^2, .., lo with r = (lo/hi)^(1/points).
    let r = (lo / hi).powf(1.0 / points as f64);
    (1..=points).map(|k| hi * r.powi(k as i32)).collect()
}

/// Tunes every family on the scenario's box, then sweeps b, runs the Monte Carlo and traces the
/// Pareto fronts. `progress(family, designs evaluated)`.
pub fn fair(
    scenario: &crate::scenario::Scenario,
    model: &Model,
    opts: &FairOptions,
    progress: &(dyn Fn(&str, usize) + Sync),
) -> Result<Fair, String> {
    fair_until(scenario, model, opts, progress, &NEVER)
}

/// [`fair`], stopping with the error [`INTERRUPTED`] at the next design evaluated once `stop`
/// is set.
pub fn fair_until(
    scenario: &crate::scenario::Scenario,
    model: &Model,
    opts: &FairOptions,
    progress: &(dyn Fn(&str, usize) + Sync),
    stop: &AtomicBool,
) -> Result<Fair, String> {
    opts.check(model.settings.ts)
        .map_err(|(field, value, allowed)| format!("{field} = {value}: allowed {allowed}"))?;
    let bx = model.parameter_box(scenario.uncertainty.as_ref());
    let mut p = Problem::new(model, &bx, opts.horizon);
    p.effort_limit = opts.effort_limit;
    p.sensor_u_limit = opts.sensor_u_limit;
    p.ms_max = opts.ms_max;
    let mut tuned = Vec::new();
    let mut problems = Vec::new();
    for f in Family::ALL {
        let label = f.label();
        let start = Design::untuned(&p.model, f)?;
        let (t, q) = certified(
            scenario,
            &p,
            start,
            &opts.tune,
            &|k| progress(label, k),
            stop,
        )?;
        tuned.push(t);
        problems.push(q);
    }
    let levels = pareto_levels(&tuned, opts.pareto_points);
    let mut pareto = Vec::new();
    for (t, p) in tuned.iter().zip(&problems) {
        let label = format!("{} (Pareto)", t.family.label());
        let mut front = vec![ParetoPoint {
            sensor_u_limit: opts.sensor_u_limit,
            sensor_u_rms: t.evaluation.sensor_u_rms,
            worst_rms_error: t.evaluation.worst_rms_error,
            gains: t.design.gains.clone(),
        }];
        let mut start = t.design.clone();
        // Each point starts from its neighbour's optimum, so without the seeded restart: it
        // took a quarter of `compare --tune`'s time (152 to 114 s) and moved the fronts by at
        // most 1.2 %, PID's last point (docs/BENCHMARKS.md).
        let warm = opts.tune.warm();
        // Descending common limits; one the optimum already meets is the optimum itself.
        for &limit in levels.iter().filter(|&&l| l < t.evaluation.sensor_u_rms) {
            let mut q = p.clone();
            q.sensor_u_limit = Some(limit);
            let r = tune_inner(&q, start.clone(), &warm, &|n| progress(&label, n), stop)?;
            if r.evaluation.sensor_u_rms <= limit * 1.001 && r.evaluation.robustly_stable {
                front.push(ParetoPoint {
                    sensor_u_limit: Some(limit),
                    sensor_u_rms: r.evaluation.sensor_u_rms,
                    worst_rms_error: r.evaluation.worst_rms_error,
                    gains: r.design.gains.clone(),
                });
            }
            start = r.design;
        }
        pareto.push(front);
    }
    let designs: Vec<Design> = tuned.iter().map(|t| t.design.clone()).collect();
    let bs = crate::study::compare::default_b_values();
    let sweep = b_sweep(model, &designs, &bs);
    let mc = designs
        .iter()
        .map(|d| {
            (opts.monte_carlo_runs > 0)
                .then(|| {
                    monte_carlo(
                        scenario,
                        model,
                        d,
                        opts.monte_carlo_runs,
                        opts.monte_carlo_seed,
                    )
                })
                .flatten()
        })
        .collect();
    let (a, b, ts) = (model.plant.a(), model.plant.b_nominal(), model.settings.ts);
    let margins = designs
        .iter()
        .map(|d| {
            d.build(model)
                .ok()
                .map(|c| crate::analysis::margins::controller_margins(a, b, &c, ts))
        })
        .collect();
    let own_plant = own_plant_runs(model, &designs);
    Ok(Fair {
        own_plant,
        full_duration: model.settings.duration,
        margins,
        horizon: p.model.settings.duration,
        sim_points: p.sim_points.len(),
        stability_points: p.stability_points.len(),
        tuned,
        b_sweep: sweep,
        monte_carlo: mc,
        pareto,
    })
}
