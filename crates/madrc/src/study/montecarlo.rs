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
use crate::model::plant::{DeadZone, EhaPhysical, NthOrderPlant};
use crate::model::signal::Signal;
use crate::model::uncertainty::Interval;
use crate::scenario::{Model, Scenario, UncertaintySection};
use crate::solve::metrics::Metrics;
use crate::solve::sim::{self, SimError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};

/// Instants at which e(t) enters the envelope.
pub const ENVELOPE_POINTS: usize = 600;
/// Smallest |e| resolved by the envelope histogram [m]; smaller values fall in the centre bin.
const E_MIN: f64 = 1e-12;
const RATIO: f64 = 1.1;
/// Bins per sign: E_MIN * RATIO^k up to about 10 m.
const HALF_BINS: usize = 300;
const BINS: usize = 2 * HALF_BINS + 1;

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

/// Per-instant histograms of e(t) over runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Envelope {
    /// Instants [s].
    pub times: Vec<f64>,
    counts: Vec<u32>,
}

impl Envelope {
    fn new(times: Vec<f64>) -> Self {
        let n = times.len();
        Envelope {
            times,
            counts: vec![0; n * BINS],
        }
    }

    fn bin(e: f64) -> usize {
        let a = e.abs();
        if !a.is_finite() {
            return if e > 0.0 { BINS - 1 } else { 0 };
        }
        if a < E_MIN {
            return HALF_BINS;
        }
        let k = ((a / E_MIN).ln() / RATIO.ln()).floor() as usize + 1;
        let k = k.min(HALF_BINS);
        if e > 0.0 {
            HALF_BINS + k
        } else {
            HALF_BINS - k
        }
    }

    fn value(bin: usize) -> f64 {
        if bin == HALF_BINS {
            return 0.0;
        }
        let (k, s) = if bin > HALF_BINS {
            (bin - HALF_BINS, 1.0)
        } else {
            (HALF_BINS - bin, -1.0)
        };
        // geometric centre of [E_MIN RATIO^(k-1), E_MIN RATIO^k)
        s * E_MIN * RATIO.powf(k as f64 - 0.5)
    }

    /// An empty envelope over the given instants (for custom drivers; none to keep no envelope).
    pub fn over(times: Vec<f64>) -> Self {
        Self::new(times)
    }

    fn add(&mut self, es: &[f64]) {
        for (i, &e) in es.iter().enumerate() {
            self.counts[i * BINS + Self::bin(e)] += 1;
        }
    }

    fn merge(&mut self, o: &Envelope) {
        for (a, b) in self.counts.iter_mut().zip(&o.counts) {
            *a += b;
        }
    }

    /// The `q` quantile (0..1) of e at every instant [m].
    pub fn quantile(&self, q: f64) -> Vec<f64> {
        (0..self.times.len())
            .map(|i| {
                let c = &self.counts[i * BINS..(i + 1) * BINS];
                let total: u64 = c.iter().map(|&x| x as u64).sum();
                if total == 0 {
                    return f64::NAN;
                }
                let target = (q * total as f64).ceil().max(1.0) as u64;
                let mut acc = 0u64;
                for (b, &x) in c.iter().enumerate() {
                    acc += x as u64;
                    if acc >= target {
                        return Self::value(b);
                    }
                }
                Self::value(BINS - 1)
            })
            .collect()
    }
}

/// Percentiles of a metric over the completed runs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Percentiles {
    /// 5th percentile.
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

/// Linear-interpolation percentiles (the usual "type 7") of `v`, NaN when empty.
pub fn percentiles(v: &[f64]) -> Percentiles {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    let q = |p: f64| {
        if s.is_empty() {
            return f64::NAN;
        }
        let h = p * (s.len() - 1) as f64;
        let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
        s[lo] + (h - lo as f64) * (s[hi] - s[lo])
    };
    Percentiles {
        p5: q(0.05),
        p50: q(0.5),
        p95: q(0.95),
        max: s.last().copied().unwrap_or(f64::NAN),
    }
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

/// The sampler: the scenario's nominal model and its uncertainty.
#[derive(Clone, Debug)]
pub struct Sampler {
    model: Model,
    u: UncertaintySection,
    seed: u64,
}

impl Sampler {
    /// For a built scenario; absent `[uncertainty]` means every run is the nominal plant.
    pub fn new(scenario: &Scenario, model: &Model, seed: u64) -> Self {
        Sampler {
            model: model.clone(),
            u: scenario.uncertainty.clone().unwrap_or_default(),
            seed,
        }
    }

    /// The draw of run `i` (a pure function of the seed and i).
    pub fn draw(&self, i: usize) -> Draw {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(i as u64);
        let p = &self.model.plant;
        // Each quantity draws only when it is uncertain, in a fixed order.
        let eha = match (&self.u.eha, &self.model.physical) {
            (Some(e), Some(nominal)) => Some(e.apply(nominal, |_, iv| iv.sample(&mut rng))),
            _ => None,
        };
        let mut pick = |iv: Option<&Interval>, nominal: f64| match iv {
            Some(iv) => iv.sample(&mut rng),
            None => nominal,
        };
        let (a, b) = match &eha {
            Some(e) => (e.coefficients().to_vec(), e.gain_at_rest()),
            None => (
                p.a()
                    .iter()
                    .enumerate()
                    .map(|(k, &x)| pick(self.u.a.as_ref().map(|v| &v[k]), x))
                    .collect(),
                pick(self.u.b.as_ref(), p.b_nominal().abs()) * p.b_nominal().signum(),
            ),
        };
        let dead_zone = p.dead_zone().map(|dz| {
            // One draw for both slopes, or one per side, or the nominal ones.
            let both = self
                .u
                .dead_zone_slope
                .as_ref()
                .map(|iv| pick(Some(iv), 0.0));
            let left = pick(self.u.dead_zone_left.as_ref(), dz.left);
            let right = pick(self.u.dead_zone_right.as_ref(), dz.right).max(left);
            DeadZone {
                left,
                right,
                slope_left: pick(
                    self.u.dead_zone_slope_left.as_ref(),
                    both.unwrap_or(dz.slope_left),
                ),
                slope_right: pick(
                    self.u.dead_zone_slope_right.as_ref(),
                    both.unwrap_or(dz.slope_right),
                ),
            }
        });
        let disturbance_scale = pick(self.u.disturbance_scale.as_ref(), 1.0);
        let noise_std = pick(
            self.u.noise_std.as_ref(),
            self.model.settings.measurement.noise_std,
        );
        let mut x0 = self.model.x0.clone();
        x0[0] = pick(self.u.initial_position.as_ref(), x0[0]);
        if let Some(ivs) = &self.u.initial_state {
            for (x, iv) in x0.iter_mut().zip(ivs) {
                *x = pick(Some(iv), *x);
            }
        }
        // Drawn last, in name order: the draws of the other quantities do not change.
        let fmu = self
            .u
            .fmu
            .iter()
            .map(|(name, iv)| (name.clone(), iv.sample(&mut rng)))
            .collect();
        let valve_cylinder = self
            .u
            .valve_cylinder
            .iter()
            .map(|(name, iv)| (name.clone(), iv.sample(&mut rng)))
            .collect();
        Draw {
            valve_cylinder,
            eha,
            a,
            b,
            dead_zone,
            disturbance_scale,
            noise_std,
            x0,
            fmu,
        }
    }

    /// Simulates run `i` on the scenario's plant FMU with the run's `[uncertainty.fmu]` draws
    /// as start values (runs of one FMU take turns).
    pub fn run_fmu<C: crate::control::controller::Controller>(
        &self,
        i: usize,
        fmu: &crate::solve::fmu_plant::FmuPlantSpec,
        ctrl: &C,
        env: &mut Envelope,
        stride: usize,
    ) -> Run {
        self.run_stepped(i, env, stride, |draw, settings, sink| {
            fmu.with_starts(&draw.fmu)
                .with_instance(|inst| {
                    sim::simulate_stepped(inst, ctrl, &self.model.reference, settings, sink)
                })
                .unwrap_or_else(|e| Err(SimError::Plant(e.to_string())))
        })
    }

    /// Run `i` on a plant that `simulate` steps itself, given the run's draw, its settings (the
    /// run's noise seed and level) and the sink that records e(t) for the envelope.
    fn run_stepped(
        &self,
        i: usize,
        env: &mut Envelope,
        stride: usize,
        simulate: impl FnOnce(
            &Draw,
            &crate::solve::sim::Settings,
            &mut dyn FnMut(&crate::solve::sim::Sample),
        ) -> Result<crate::solve::sim::Outcome, SimError>,
    ) -> Run {
        let draw = self.draw(i);
        let mut settings = self.model.settings;
        settings.measurement.seed = self.noise_seed(i);
        settings.measurement.noise_std = draw.noise_std;
        let mut trace = EnvelopeTrace::new(stride);
        let res = simulate(&draw, &settings, &mut |s| trace.push(s.e));
        finish(i, draw, res, &mut trace.es, env)
    }

    /// Simulates run `i` on its eq. (1) plant under any controller, alone (what
    /// [`Sampler::run_group`] does in lanes for the modified ADRC).
    pub fn run_plain<C: crate::control::controller::Controller>(
        &self,
        i: usize,
        ctrl: &C,
        env: &mut Envelope,
        stride: usize,
    ) -> Run {
        self.run_stepped(i, env, stride, |draw, settings, sink| {
            let plant = self.plant(draw);
            sim::simulate(
                &plant,
                ctrl,
                &self.model.reference,
                settings,
                &draw.x0,
                sink,
            )
        })
    }

    /// Simulates run `i` on the scenario's valve-cylinder with the run's
    /// `[uncertainty.valve_cylinder]` draws, initial position and noise.
    pub fn run_valve<C: crate::control::controller::Controller>(
        &self,
        i: usize,
        valve: &crate::scenario::ValveModel,
        ctrl: &C,
        env: &mut Envelope,
        stride: usize,
    ) -> Run {
        self.run_stepped(i, env, stride, |draw, settings, sink| {
            let mut params = valve.plant.params;
            for (name, v) in &draw.valve_cylinder {
                if let Some(f) = params.field_mut(name) {
                    *f = *v;
                }
            }
            let vm = crate::scenario::ValveModel::new(params, draw.x0[0], valve.tolerance);
            crate::solve::stiff::with_stepper(&vm.plant, vm.stiff, vm.x0, |st| {
                sim::simulate_stepped(st, ctrl, &self.model.reference, settings, sink)
            })
            .unwrap_or_else(Err)
        })
    }

    /// The plant of a draw: for a valve-flow EHA the valve gain is scaled so that b(0, v) = b.
    pub fn plant(&self, d: &Draw) -> NthOrderPlant {
        let base = &self.model.plant;
        let scaled: Vec<Signal> = base
            .disturbance()
            .iter()
            .map(|s| s.scaled(d.disturbance_scale))
            .collect();
        let plant = match &d.eha {
            Some(p) => base.with_physical(*p),
            None => base.with_a(&d.a).with_b(d.b),
        };
        plant
            .with_disturbance(scaled)
            .with_dead_zone_opt(d.dead_zone)
    }

    /// Simulates run `i` under `ctrl`, adding e(t) at the envelope instants to `env`.
    ///
    /// One run through the scalar simulator ([`sim::simulate`]), independent of the lane kernel.
    pub fn run<C: crate::control::controller::Controller>(
        &self,
        i: usize,
        ctrl: &C,
        env: &mut Envelope,
        stride: usize,
    ) -> Run {
        let draw = self.draw(i);
        let plant = self.plant(&draw);
        let mut settings = self.model.settings;
        settings.measurement.seed = self.noise_seed(i);
        settings.measurement.noise_std = draw.noise_std;
        let x0 = draw.x0.clone();
        let mut trace = EnvelopeTrace::new(stride);
        let res = sim::simulate(&plant, ctrl, &self.model.reference, &settings, &x0, |s| {
            trace.push(s.e)
        });
        finish(i, draw, res, &mut trace.es, env)
    }

    /// Measurement-noise seed of run `i`.
    fn noise_seed(&self, i: usize) -> u64 {
        self.model.settings.measurement.seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
    }

    /// Simulates runs `idx` (at most [`LANES`]) under `ctrl`; with RK4 they share one lock-step
    /// lane integration (bit-identical to running them one by one, and faster).
    pub fn run_group(
        &self,
        idx: &[usize],
        ctrl: &AnyMadrc<f64>,
        env: &mut Envelope,
        stride: usize,
    ) -> Vec<Run> {
        let draws: Vec<Draw> = idx.iter().map(|&i| self.draw(i)).collect();
        let plants: Vec<NthOrderPlant> = draws.iter().map(|d| self.plant(d)).collect();
        let n = plants[0].a().len();
        let seed_of = |i: usize| self.noise_seed(i);
        let mut traces: Vec<EnvelopeTrace> =
            idx.iter().map(|_| EnvelopeTrace::new(stride)).collect();
        let mut record = |lane: usize, s: &crate::solve::sim::Sample| traces[lane].push(s.e);
        let results: Vec<Result<crate::solve::sim::Outcome, SimError>> = {
            macro_rules! lanes {
                ($($n:literal)*) => {
                    match n {
                        $($n => {
                            let l = idx.len();
                            // Pad to LANES with copies of the last run; extra lanes are dropped.
                            let pick = |j: usize| j.min(l - 1);
                            let ps: [&NthOrderPlant; LANES] = std::array::from_fn(|j| &plants[pick(j)]);
                            let x0: [[f64; $n]; LANES] = std::array::from_fn(|j| {
                                let mut x = [0.0; $n];
                                x.copy_from_slice(&draws[pick(j)].x0[..$n]);
                                x
                            });
                            let seeds: [u64; LANES] = std::array::from_fn(|j| seed_of(idx[pick(j)]));
                            let noise: [f64; LANES] = std::array::from_fn(|j| draws[pick(j)].noise_std);
                            let out = sim::simulate_lanes::<AnyMadrc<f64>, NthOrderPlant, _, $n, LANES>(
                                ps, ctrl, &self.model.reference, &self.model.settings, x0, seeds, noise,
                                |lane, s| if lane < l { record(lane, s) },
                            );
                            out.into_iter().take(l).collect()
                        })*
                        _ => unreachable!("plant order is validated to 1 ..= 8"),
                    }
                };
            }
            lanes!(1 2 3 4 5 6 7 8)
        };
        idx.iter()
            .zip(draws)
            .zip(results)
            .zip(traces.iter_mut())
            .map(|(((&i, draw), res), tr)| finish(i, draw, res, &mut tr.es, env))
            .collect()
    }
}

/// e(t) of one run at the envelope instants: every `stride`-th sample from the first, up to
/// [`ENVELOPE_POINTS`] of them (NaN where the run did not reach).
struct EnvelopeTrace {
    es: [f64; ENVELOPE_POINTS],
    stride: usize,
    /// Samples until the next instant; a count down rather than a division every sample.
    until: usize,
    point: usize,
}

impl EnvelopeTrace {
    fn new(stride: usize) -> Self {
        EnvelopeTrace {
            es: [f64::NAN; ENVELOPE_POINTS],
            stride: stride.max(1),
            until: 0,
            point: 0,
        }
    }

    /// The next sample's tracking error e [m].
    #[inline(always)]
    fn push(&mut self, e: f64) {
        if self.until == 0 {
            if let Some(slot) = self.es.get_mut(self.point) {
                *slot = e;
            }
            self.point += 1;
            self.until = self.stride;
        }
        self.until -= 1;
    }
}

/// Folds one finished simulation into its [`Run`] and the envelope. A diverged run enters the
/// envelope with +inf after it stopped: it counts as outside every band.
fn finish(
    index: usize,
    draw: Draw,
    res: Result<crate::solve::sim::Outcome, SimError>,
    es: &mut [f64; ENVELOPE_POINTS],
    env: &mut Envelope,
) -> Run {
    let (error_estimate, tolerance_met) = res.as_ref().map_or((0.0, None), |o| {
        (o.integrator.error_estimate, o.integrator.tolerance_met())
    });
    let (metrics, status) = match res {
        Ok(o) => (Some(o.metrics), Status::Ok),
        Err(SimError::Diverged { time, reason, .. }) => (None, Status::Diverged { time, reason }),
        Err(SimError::StepSizeTooSmall { time, .. }) => (
            None,
            Status::Diverged {
                time,
                reason: "integrator step size too small".into(),
            },
        ),
        Err(SimError::Design(reason) | SimError::Plant(reason)) => {
            (None, Status::Diverged { time: 0.0, reason })
        }
        Err(e @ (SimError::Stopped { time } | SimError::PlantFailed { time, .. })) => (
            None,
            Status::Diverged {
                time,
                reason: e.to_string(),
            },
        ),
    };
    let used = env.times.len();
    for e in es[..used].iter_mut() {
        if e.is_nan() {
            *e = f64::INFINITY;
        }
    }
    env.add(&es[..used]);
    Run {
        index,
        draw,
        metrics,
        error_estimate,
        tolerance_met,
        status,
    }
}

/// Runs simulated together in one lane group. Eight: two AVX registers a value, so that two
/// groups of four run interleaved and each hides the other's chain of dependent square roots
/// (ETD3RK's three a step most); with the kernels' states read by component they no longer
/// spill. Against four, 16 runs on one job (callgrind): 389 M instructions with ETD3RK and
/// 374 M with ETD2RK against 403 M (docs/BENCHMARKS.md).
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The trace keeps sample k exactly when k is a multiple of the stride and k / stride is
    /// below ENVELOPE_POINTS, at slot k / stride; the other slots stay NaN.
    #[test]
    fn envelope_trace_keeps_every_stride_th_sample() {
        for (stride, samples) in [(1, 10), (1, 700), (3, 100), (7, 5000), (100, 60_001)] {
            let mut tr = EnvelopeTrace::new(stride);
            for k in 0..samples {
                tr.push(k as f64);
            }
            for (slot, &e) in tr.es.iter().enumerate() {
                let k = slot * stride;
                if k < samples {
                    assert_eq!(e, k as f64, "stride {stride}, slot {slot}");
                } else {
                    assert!(e.is_nan(), "stride {stride}, slot {slot}: {e}");
                }
            }
        }
    }

    /// Percentiles by hand on 1..=101.
    #[test]
    fn percentiles_by_hand() {
        let v: Vec<f64> = (1..=101).map(|x| x as f64).collect();
        let p = percentiles(&v);
        assert_eq!((p.p5, p.p50, p.p95, p.max), (6.0, 51.0, 96.0, 101.0));
        // Between samples: numpy.percentile([0, 10, 20, 40], [5, 50, 95]) = 1.5, 15, 37.
        let p = percentiles(&[40.0, 0.0, 20.0, 10.0]);
        for (g, w) in [(p.p5, 1.5), (p.p50, 15.0), (p.p95, 37.0), (p.max, 40.0)] {
            assert!((g - w).abs() < 1e-12, "{g} vs {w}");
        }
    }

    /// The histogram envelope reproduces quantiles to within its bin ratio.
    #[test]
    fn envelope_quantiles_within_bin_ratio() {
        let mut env = Envelope::new(vec![0.0]);
        for i in 1..=1000 {
            env.add(&[i as f64 * 1e-6 - 2e-4]);
        }
        let q95 = env.quantile(0.95)[0];
        let want = 950.0 * 1e-6 - 2e-4;
        assert!((q95 / want - 1.0).abs() < 0.1, "{q95} vs {want}");
        let q5 = env.quantile(0.05)[0];
        let want = 50.0 * 1e-6 - 2e-4;
        assert!((q5 / want - 1.0).abs() < 0.1, "{q5} vs {want}");
    }
}
