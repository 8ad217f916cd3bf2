//! Every controller family tuned the same way before it is compared (`madrc compare --tune`).
//!
//! The families: the modified ADRC (gamma, K0, w0 with the ESO's poles all at -w0, eq. 18), linear
//! ADRC (w_c, w_o, b0; reference feed-forward on, its natural form) and PID with a first-order
//! derivative filter (Kp, Ki, Kd, N with `Tf = Kd / (Kp N)`; no feed-forward, back-calculation
//! `1 / sqrt(Ti Td)`). Each is tuned on one objective:
//!
//! - **cost**: the worst rms tracking error over the plants of the scenario's `[uncertainty]` box
//!   (its vertices and the nominal plant), each simulated with the scenario's sensor (noise,
//!   quantisation), valve limits, dead-zone, disturbance and sample time;
//! - **constraint**: sampled-data stability of the linearised loop at every vertex and on a 3-point
//!   grid per axis of the box (the spectral radius of the loop as simulated, below 1);
//! - **optional limits**: on the control effort (rms of u_dot, V/s), on the sensor-induced
//!   command (the rms difference between u with and without the sensor's noise and quantisation on
//!   the nominal plant, V), and on the peak sensitivity Ms of the linearised sampled loop at every
//!   vertex and the nominal plant (a robustness margin: stability alone lets the optimum sit on
//!   the boundary).
//!
//! The optimiser is argmin's Nelder-Mead in the logarithm of the gains (every gain is positive),
//! from the untuned design (the rules of [`crate::compare`]; when it is unstable somewhere in the
//! box, first [`detuned`] until it is not) and from `restarts` further simplices
//! drawn from a seeded ChaCha8 stream; the best of all is kept. A violated constraint adds a
//! penalty that grows with the violation, so the simplex is pushed back inside. Deterministic for a
//! seed: the plants are evaluated in parallel but reduced in a fixed order.

use crate::analysis::robust;
use crate::compare;
use crate::plant::NthOrderPlant;
use crate::scenario::Model;
use crate::sim::{self, Settings};
use crate::uncertainty::{ParameterBox, PlantPoint};
use argmin::core::{CostFunction, Error as ArgminError, Executor, State};
use argmin::solver::neldermead::NelderMead;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use crate::controller::{ControllerSpec, Observer};
pub use crate::family::{Built, BuiltState, Design, Family};
use madrc_core::baseline::{LadrcConfig, PidConfig};

/// A PID start where Ziegler-Nichols has no ultimate point (orders 1 and 2): the ideal PID's
/// closed loop with the plant's a and b placed at (s + gamma)^3 (order 2: `b Kd = 3 g - a1`,
/// `b Kp = 3 g^2 - a0`, `b Ki = g^3`; order 1: a PI at (s + g)^2 with a small Kd), N = 10.
fn pid_pole_placement(model: &Model) -> Result<Vec<f64>, String> {
    let (a, b) = (model.plant.a(), model.plant.b_nominal().abs());
    let g = model.controller.gamma;
    let v = match a.len() {
        1 => {
            let kp = (2.0 * g - a[0]) / b;
            vec![kp, g * g / b, 0.01 * kp / g, 10.0]
        }
        2 => vec![
            (3.0 * g * g - a[0]) / b,
            g * g * g / b,
            (3.0 * g - a[1]) / b,
            10.0,
        ],
        n => {
            return Err(format!(
                "PID: no Ziegler-Nichols ultimate point for this order-{n} plant (no -180 deg phase crossing), \
                 and pole placement is for orders 1 and 2"
            ))
        }
    };
    if v.iter().all(|x| x.is_finite() && *x > 0.0) {
        Ok(v)
    } else {
        Err(format!(
            "PID: pole placement at -gamma = -{g} rad/s needs positive gains; got {v:?} (raise gamma)"
        ))
    }
}

impl Design {
    /// The untuned member of `family` for the scenario: the scenario's own modified ADRC (w0 from
    /// its first observer gain, `L1 = (n + 1) w0`), and LADRC and PID by [`crate::compare`]'s
    /// rules (LADRC with b0 = b nominal; PID by Ziegler-Nichols, or by pole placement at -gamma
    /// for plants of order 1 and 2, which have no ultimate point).
    pub fn untuned(model: &Model, family: Family) -> Result<Design, String> {
        let spec = &model.controller;
        let n = spec.order as f64;
        let gains = match family {
            Family::Madrc => {
                let w0 = match &spec.observer {
                    Observer::Bandwidth(w0) => *w0,
                    Observer::Explicit(l) => l[0] / (n + 1.0),
                };
                vec![spec.gamma, spec.k0, w0]
            }
            Family::Ladrc => Design::of_ladrc(&compare::ladrc_config(model, 1.0)).gains,
            Family::Pid => match compare::pid_config(model) {
                Ok(c) => Design::of_pid(&c).gains,
                Err(_) => pid_pole_placement(model)?,
            },
        };
        Ok(Design { family, gains })
    }

    /// The modified ADRC's specification (only for [`Family::Madrc`]) on the scenario's.
    pub fn madrc_spec(&self, model: &Model) -> ControllerSpec {
        self.madrc_spec_from(&model.controller)
    }

    /// The LADRC configuration (only for [`Family::Ladrc`]); b0 takes the sign of b.
    pub fn ladrc_config(&self, model: &Model) -> LadrcConfig {
        self.ladrc_config_for(model.plant.b_nominal(), model.controller.limits)
    }

    /// The PID configuration (only for [`Family::Pid`]), [`Design::pid_config_for`] with the
    /// scenario's limits.
    pub fn pid_config(&self, model: &Model) -> PidConfig {
        self.pid_config_for(model.controller.limits)
    }

    /// Discretises the design at the scenario's sample time.
    pub fn build(&self, model: &Model) -> Result<Built, String> {
        self.build_with(
            &model.controller,
            model.plant.b_nominal(),
            model.settings.ts,
        )
    }
}

/// What the tuner minimises over, and under which limits.
#[derive(Clone, Debug)]
pub struct Problem {
    /// The scenario (its duration possibly shortened to the tuning horizon).
    pub model: Model,
    /// Plants simulated for the cost: the box's distinct vertices, then the nominal plant.
    pub sim_points: Vec<PlantPoint>,
    /// Plants whose linearised loop must be stable: the distinct vertices and points of a 3-point
    /// grid per axis.
    pub stability_points: Vec<PlantPoint>,
    /// Limit on the rms of u_dot over every simulated plant [V/s].
    pub effort_limit: Option<f64>,
    /// Limit on the sensor-induced rms of u on the nominal plant [V].
    pub sensor_u_limit: Option<f64>,
    /// Limit on the peak sensitivity Ms of the linearised sampled loop at every simulated plant
    /// (the box's vertices and the nominal plant) [1].
    pub ms_max: Option<f64>,
}

impl Problem {
    /// For the scenario and its parameter box; `horizon` [s] shortens the simulated runs.
    pub fn new(model: &Model, bx: &ParameterBox, horizon: Option<f64>) -> Problem {
        let mut model = model.clone();
        if let Some(h) = horizon {
            model.settings.duration = h.min(model.settings.duration);
        }
        // A point interval repeats a plant: each distinct plant once.
        let unique = |pts: Vec<PlantPoint>| {
            let mut out: Vec<PlantPoint> = Vec::new();
            for p in pts {
                if !out.contains(&p) {
                    out.push(p);
                }
            }
            out
        };
        let mut sim_points = unique(robust::box_points(bx, 0));
        let nominal = PlantPoint {
            a: model.plant.a().to_vec(),
            b: model.plant.b_nominal(),
        };
        // The nominal plant last (the sensor-induced command is measured on it).
        sim_points.retain(|p| *p != nominal);
        sim_points.push(nominal);
        Problem {
            model,
            sim_points,
            stability_points: unique(robust::box_points(bx, 3)),
            effort_limit: None,
            sensor_u_limit: None,
            ms_max: None,
        }
    }

    /// The scenario's plant moved to `p` (dead-zone, disturbance, b-law kept).
    pub fn plant_at(&self, p: &PlantPoint) -> NthOrderPlant {
        self.model.plant.with_a(&p.a).with_b(p.b)
    }
}

/// A design's figures on a [`Problem`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Evaluation {
    /// Worst rms tracking error over the simulated plants [m] (infinite when one diverged).
    pub worst_rms_error: f64,
    /// Mean rms tracking error over the simulated plants [m].
    pub mean_rms_error: f64,
    /// Largest |u| over the simulated plants [V].
    pub max_abs_u: f64,
    /// Largest rms of u_dot over the simulated plants [V/s] (control effort).
    pub rms_u_dot: f64,
    /// Largest total variation of u over the simulated plants [V].
    pub total_variation_u: f64,
    /// rms of u(with sensor) - u(ideal sensor) on the nominal plant [V].
    pub sensor_u_rms: f64,
    /// Largest spectral radius of the linearised sampled loop over the stability points; below 1
    /// is robustly stable (`1 - radius` is the margin).
    pub worst_radius: f64,
    /// Every stability point has radius < 1.
    pub robustly_stable: bool,
    /// Largest peak sensitivity Ms of the linearised sampled loop over the simulated plants
    /// (NaN when not computed: the tuner computes it only under an Ms limit).
    pub worst_ms: f64,
    /// Plants whose simulation diverged (or whose design could not be built).
    pub diverged: usize,
    /// The cost the tuner minimised (rms error with the penalties).
    pub cost: f64,
}

/// rms error [m], max |u| [V], rms u_dot [V/s], TV(u) [V] of one run.
type RunFigures = (f64, f64, f64, f64);

/// rms error, max |u|, rms u_dot, TV(u) of one run, or `None` when it diverged.
fn run_figures(
    c: &Built,
    plant: &NthOrderPlant,
    model: &Model,
    settings: &Settings,
    u_out: Option<&mut Vec<f64>>,
) -> Option<RunFigures> {
    let mut sum_du2 = 0.0;
    let mut n = 0usize;
    let mut us = u_out;
    let r = sim::simulate(plant, c, &model.reference, settings, &model.x0, |s| {
        sum_du2 += s.u_dot * s.u_dot;
        n += 1;
        if let Some(v) = us.as_deref_mut() {
            v.push(s.u);
        }
    })
    .ok()?;
    let m = r.metrics;
    Some((
        m.rms_error,
        m.max_abs_u,
        (sum_du2 / n.max(1) as f64).sqrt(),
        m.total_variation_u,
    ))
}

/// The largest spectral radius of the sampled loop of `c` over `points`.
pub fn worst_radius(c: &Built, points: &[PlantPoint], ts: f64) -> f64 {
    points
        .par_iter()
        .map(|p| crate::analysis::margins::controller_closed_radius(&p.a, p.b, c, ts))
        .collect::<Vec<f64>>()
        .into_iter()
        .fold(
            0.0,
            |a, r| if r.is_nan() { f64::INFINITY } else { a.max(r) },
        )
}

/// The largest peak sensitivity Ms of the sampled loop of `c` over `points` (their margins).
pub fn worst_ms(c: &Built, points: &[PlantPoint], ts: f64) -> f64 {
    points
        .par_iter()
        .map(|p| crate::analysis::margins::controller_margins(&p.a, p.b, c, ts).ms[0])
        .collect::<Vec<f64>>()
        .into_iter()
        .fold(
            0.0,
            |a, m| if m.is_nan() { f64::INFINITY } else { a.max(m) },
        )
}

/// Penalty base: a cost above any achievable rms error (the divergence bound).
fn penalty_base(p: &Problem) -> f64 {
    10.0 * p.model.settings.divergence_bound
}

/// Evaluates `d` on `p` as the tuner does: stability first (a design unstable somewhere in the box
/// is not simulated: its cost is a penalty falling with the spectral radius), then every plant.
pub fn evaluate(p: &Problem, d: &Design) -> Evaluation {
    evaluate_with(p, d, false)
}

/// Evaluates `d` on `p`, simulating every plant even when the loop is unstable somewhere in the
/// box (the figures of an untuned design; a clipped unstable loop may still track).
pub fn evaluate_all(p: &Problem, d: &Design) -> Evaluation {
    evaluate_with(p, d, true)
}

fn evaluate_with(p: &Problem, d: &Design, always_simulate: bool) -> Evaluation {
    let bad = |radius: f64, cost: f64| Evaluation {
        worst_rms_error: f64::INFINITY,
        mean_rms_error: f64::INFINITY,
        max_abs_u: f64::NAN,
        rms_u_dot: f64::NAN,
        total_variation_u: f64::NAN,
        sensor_u_rms: f64::NAN,
        worst_radius: radius,
        worst_ms: f64::NAN,
        robustly_stable: false,
        diverged: p.sim_points.len(),
        cost,
    };
    let base = penalty_base(p);
    let Ok(c) = d.build(&p.model) else {
        return bad(f64::INFINITY, 4.0 * base);
    };
    let radius = worst_radius(&c, &p.stability_points, p.model.settings.ts);
    let stable = radius < 1.0;
    // Pushed towards stability: the penalty falls with the radius.
    let excess = if radius.is_finite() {
        radius - 1.0
    } else {
        1e3
    };
    // Above every stable cost (those are at most the divergence bound), and in ln(cost), which
    // the simplex sees, rising linearly with the excess of the radius over 1.
    let unstable_cost = base * (2.0 * (1.0 + excess.min(1e3))).powi(4);
    if !stable && !always_simulate {
        return bad(radius, unstable_cost);
    }
    let settings = p.model.settings;
    let sensor_on = settings.measurement.noise_std > 0.0 || settings.measurement.quantization > 0.0;
    let last = p.sim_points.len() - 1;
    // Every plant with the real sensor; on the nominal plant (last) u is kept, and with a sensor
    // the nominal plant runs once more with an ideal one: their difference is the
    // sensor-induced command.
    let jobs: Vec<(usize, bool)> = (0..p.sim_points.len())
        .map(|i| (i, false))
        .chain(sensor_on.then_some((last, true)))
        .collect();
    let mut results: Vec<(Option<RunFigures>, Vec<f64>)> = jobs
        .par_iter()
        .map(|&(i, ideal)| {
            let mut st = settings;
            if ideal {
                st.measurement.noise_std = 0.0;
                st.measurement.quantization = 0.0;
            }
            let mut u = Vec::new();
            let keep = sensor_on && i == last;
            let r = run_figures(
                &c,
                &p.plant_at(&p.sim_points[i]),
                &p.model,
                &st,
                keep.then_some(&mut u),
            );
            (r, u)
        })
        .collect();
    let sensor = if sensor_on {
        let (ideal, u0) = results.pop().expect("the ideal-sensor run");
        let (real, u1) = &results[last];
        match (ideal, real) {
            (Some(_), Some(_)) => {
                let s: f64 = u0.iter().zip(u1).map(|(x, y)| (x - y) * (x - y)).sum();
                (s / u0.len().max(1) as f64).sqrt()
            }
            _ => f64::INFINITY,
        }
    } else {
        0.0
    };
    let runs: Vec<Option<RunFigures>> = results.into_iter().map(|(r, _)| r).collect();
    let diverged = runs.iter().filter(|r| r.is_none()).count();
    let ok: Vec<RunFigures> = runs.iter().flatten().copied().collect();
    let fold = |f: fn(&RunFigures) -> f64| ok.iter().map(f).fold(0.0, f64::max);
    let worst = if diverged > 0 {
        f64::INFINITY
    } else {
        fold(|r| r.0)
    };
    let mean = if diverged > 0 {
        f64::INFINITY
    } else {
        ok.iter().map(|r| r.0).sum::<f64>() / ok.len().max(1) as f64
    };
    let rms_u_dot = fold(|r| r.2);
    let mut cost = if diverged > 0 {
        base * (1.0 + diverged as f64 / p.sim_points.len() as f64)
    } else {
        worst
    };
    // Limits: the cost grows by 100x the relative violation.
    let violation = |v: f64, lim: Option<f64>| lim.map_or(0.0, |l| (v / l - 1.0).max(0.0));
    let worst_ms = if stable && (p.ms_max.is_some() || always_simulate) {
        worst_ms(&c, &p.sim_points, settings.ts)
    } else {
        f64::NAN
    };
    let viol = violation(rms_u_dot, p.effort_limit)
        + violation(sensor, p.sensor_u_limit)
        + violation(worst_ms, p.ms_max);
    if viol > 0.0 && diverged == 0 {
        cost = worst * (1.0 + 100.0 * viol.min(1e6));
    }
    Evaluation {
        worst_rms_error: worst,
        mean_rms_error: mean,
        max_abs_u: fold(|r| r.1),
        rms_u_dot,
        total_variation_u: fold(|r| r.3),
        sensor_u_rms: sensor,
        worst_radius: radius,
        worst_ms,
        robustly_stable: stable,
        diverged,
        cost: if stable { cost } else { unstable_cost },
    }
}

/// Tuner settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TuneOptions {
    /// Seed of the restart simplices.
    pub seed: u64,
    /// Nelder-Mead iterations per start.
    pub iterations: u64,
    /// Starts besides the untuned design.
    pub restarts: usize,
}

impl Default for TuneOptions {
    fn default() -> Self {
        TuneOptions {
            seed: 1,
            iterations: 60,
            restarts: 1,
        }
    }
}

/// One tuned family.
#[derive(Clone, Debug, Serialize)]
pub struct Tuned {
    /// Family.
    pub family: Family,
    /// Gain names with units.
    pub gain_names: Vec<String>,
    /// The untuned design and its evaluation.
    pub start: Design,
    /// Evaluation of the untuned design.
    pub start_evaluation: Evaluation,
    /// The tuned design.
    pub design: Design,
    /// Its evaluation.
    pub evaluation: Evaluation,
    /// Designs evaluated.
    pub evaluations: usize,
    /// The proof over the scenario's box (`madrc certify`) after the cutting planes; `None`
    /// until [`certified`] ran.
    pub certification: Option<Certification>,
}

/// A tuned design proven over the scenario's whole box: each failed proof adds its
/// destabilising plant to the tuner's stability set and the family is retuned from its last
/// design (a cutting plane), until the proof holds or [`CUT_ROUNDS`] tunings are spent.
#[derive(Clone, Debug, Serialize)]
pub struct Certification {
    /// `"certified"`, `"counterexample"` (rounds spent), `"undecided"` or `"not certifiable"`.
    pub verdict: String,
    /// The certified bound on the sampled loop's spectral radius over the box.
    pub worst_radius_bound: Option<f64>,
    /// The last destabilising plant, when not certified.
    pub counterexample: Option<crate::certify::certificate::PlantRecord>,
    /// Plants the failed proofs added to the stability set, in order.
    pub added_plants: Vec<PlantPoint>,
    /// Tunings run (1 when the first design was certified).
    pub rounds: usize,
    /// Why the scenario cannot be certified, for `"not certifiable"`.
    pub note: Option<String>,
}

impl Certification {
    /// `"not certifiable"`, for the reason `note`.
    pub fn refused(note: impl Into<String>) -> Certification {
        Certification {
            verdict: "not certifiable".into(),
            worst_radius_bound: None,
            counterexample: None,
            added_plants: Vec::new(),
            rounds: 1,
            note: Some(note.into()),
        }
    }
}

/// Tunings at most in [`certified`]'s cutting-plane loop.
pub const CUT_ROUNDS: usize = 4;

/// Sub-boxes a tuned design's proof may examine.
pub const CERTIFY_BOXES: usize = 50_000;

/// Tunes `start`'s family on `p` and proves the result over the scenario's box, retuning with
/// each counterexample added to the stability set; returns the tuned design with its
/// [`Certification`] and the problem with the added plants.
pub fn certified(
    scenario: &crate::scenario::Scenario,
    p: &Problem,
    start: Design,
    opts: &TuneOptions,
    progress: &(dyn Fn(usize) + Sync),
    stop: &AtomicBool,
) -> Result<(Tuned, Problem), String> {
    use crate::certification;
    let base = match certification::problem(scenario, &p.model) {
        Ok(b) => b,
        Err(r) => {
            let mut t = tune_inner(p, start, opts, progress, stop)?;
            t.certification = Some(Certification::refused(format!(
                "{}: {}",
                r.section, r.message
            )));
            return Ok((t, p.clone()));
        }
    };
    let mut q = p.clone();
    let mut start = start;
    let mut added = Vec::new();
    let copts = crate::certify::Options {
        max_boxes: CERTIFY_BOXES,
        ..Default::default()
    };
    for round in 1..=CUT_ROUNDS {
        let mut t = tune_inner(&q, start.clone(), opts, progress, stop)?;
        let built = t.design.build(&q.model)?;
        let spec = if t.family == Family::Madrc {
            t.design.madrc_spec(&q.model)
        } else {
            q.model.controller.clone()
        };
        let prob = certification::with_controller(&base, &built, &spec, Some(&t.design));
        let (o, cert) = certification::certify_until(&prob, &copts, stop)?;
        if stop.load(Ordering::Relaxed) {
            return Err(INTERRUPTED.into());
        }
        let done = match o.verdict {
            crate::certify::Verdict::Certified => Some("certified"),
            crate::certify::Verdict::Undecided => Some("undecided"),
            crate::certify::Verdict::Counterexample if round == CUT_ROUNDS => {
                Some("counterexample")
            }
            crate::certify::Verdict::Counterexample => None,
        };
        if let Some(verdict) = done {
            t.certification = Some(Certification {
                verdict: verdict.into(),
                worst_radius_bound: (verdict == "certified").then_some(o.rho),
                counterexample: cert.counterexample.clone(),
                added_plants: added.clone(),
                rounds: round,
                note: None,
            });
            return Ok((t, q));
        }
        if let Some(c) = &cert.counterexample {
            let point = PlantPoint {
                a: c.a.clone(),
                b: c.b,
            };
            q.stability_points.push(point.clone());
            added.push(point);
        }
        start = t.design;
    }
    unreachable!("the last round returns")
}

struct Cost<'a> {
    problem: &'a Problem,
    family: Family,
    count: &'a AtomicUsize,
    progress: &'a (dyn Fn(usize) + Sync),
    stop: &'a AtomicBool,
}

/// A stop flag that is never set (the tuner without interruption).
static NEVER: AtomicBool = AtomicBool::new(false);

/// What a stopped tuning returns as its error.
pub const INTERRUPTED: &str = "interrupted";

/// Gains from log10 coordinates; N of the PID kept in [1, 1000].
fn design_of(family: Family, x: &[f64]) -> Design {
    let mut gains: Vec<f64> = x.iter().map(|v| 10f64.powf(v.clamp(-12.0, 12.0))).collect();
    if family == Family::Pid {
        gains[3] = gains[3].clamp(1.0, 1e3);
    }
    Design { family, gains }
}

impl CostFunction for Cost<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Vec<f64>) -> Result<f64, ArgminError> {
        if self.stop.load(Ordering::Relaxed) {
            return Err(ArgminError::msg(INTERRUPTED));
        }
        let e = evaluate(self.problem, &design_of(self.family, x));
        let k = self.count.fetch_add(1, Ordering::Relaxed) + 1;
        (self.progress)(k);
        // The simplex sees ln(cost): its spread is relative, whatever the scale of the error.
        Ok(e.cost.ln())
    }
}

/// Tunes `family` on `p`, calling `progress` with the number of designs evaluated so far.
///
/// ```
/// use madrc::scenario::Scenario;
/// use madrc::tune::{tune, Family, Problem, TuneOptions};
/// let mut s = Scenario::paper_uncertain();
/// s.simulation.duration = 0.5;
/// let m = s.build().unwrap();
/// let p = Problem::new(&m, &m.parameter_box(s.uncertainty.as_ref()), None);
/// let opts = TuneOptions { seed: 1, iterations: 3, restarts: 0 };
/// let t = tune(&p, Family::Pid, &opts, &|_| {}).unwrap();
/// // The untuned Ziegler-Nichols PID is not stable over the paper's box; the tuned one is.
/// assert!(!t.start_evaluation.robustly_stable && t.evaluation.robustly_stable);
/// assert_eq!(t.gain_names[0], "kp [V/m]");
/// ```
pub fn tune(
    p: &Problem,
    family: Family,
    opts: &TuneOptions,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Tuned, String> {
    tune_inner(
        p,
        Design::untuned(&p.model, family)?,
        opts,
        progress,
        &NEVER,
    )
}

fn tune_inner(
    p: &Problem,
    start: Design,
    opts: &TuneOptions,
    progress: &(dyn Fn(usize) + Sync),
    stop: &AtomicBool,
) -> Result<Tuned, String> {
    let family = start.family;
    let start_evaluation = evaluate_all(p, &start);
    // A start unstable somewhere in the box is first detuned until it is stable there, so the
    // simplex begins inside the feasible set.
    let feasible = if start_evaluation.robustly_stable {
        start.clone()
    } else {
        detuned(p, &start).unwrap_or_else(|| start.clone())
    };
    let x0: Vec<f64> = feasible.gains.iter().map(|g| g.log10()).collect();
    let dim = x0.len();
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    rng.set_stream(family as u64);
    let count = AtomicUsize::new(0);
    let mut best: (f64, Vec<f64>) = (start_evaluation.cost, x0.clone());
    for r in 0..=opts.restarts {
        // The first simplex: the untuned design and a factor of 3 up each gain; later ones: a
        // random point within a factor of 10 of the best so far, with random steps of 2x to 10x.
        let centre: Vec<f64> = if r == 0 {
            x0.clone()
        } else {
            best.1
                .iter()
                .map(|v| v + rng.gen_range(-1.0..1.0))
                .collect()
        };
        let mut simplex = vec![centre.clone()];
        for i in 0..dim {
            let mut v = centre.clone();
            v[i] += if r == 0 {
                0.477
            } else {
                rng.gen_range(0.3..1.0) * if rng.gen::<bool>() { 1.0 } else { -1.0 }
            };
            simplex.push(v);
        }
        let cost = Cost {
            problem: p,
            family,
            count: &count,
            progress,
            stop,
        };
        let solver = NelderMead::new(simplex)
            // A spread of 1e-4 in ln(cost): the simplex's costs agree to 0.01 %.
            .with_sd_tolerance(1e-4)
            .map_err(|e| e.to_string())?;
        let res = Executor::new(cost, solver)
            .configure(|s| s.max_iters(opts.iterations))
            .run()
            .map_err(|e| {
                if stop.load(Ordering::Relaxed) {
                    INTERRUPTED.to_string()
                } else {
                    format!("Nelder-Mead: {e}")
                }
            })?;
        let state = res.state();
        if let Some(x) = state.get_best_param() {
            if state.get_best_cost().exp() < best.0 {
                best = (state.get_best_cost().exp(), x.clone());
            }
        }
    }
    let design = design_of(family, &best.1);
    let design = if best.0 < start_evaluation.cost {
        design
    } else {
        start.clone()
    };
    let evaluation = evaluate_all(p, &design);
    Ok(Tuned {
        family,
        gain_names: family.gain_names().iter().map(|s| s.to_string()).collect(),
        start,
        start_evaluation,
        design,
        evaluation,
        evaluations: count.load(Ordering::Relaxed),
        certification: None,
    })
}

/// The first of `start` detuned by 2^-k (k = 1 ..= 40) that is stable over the box: the loop gain
/// lowered (the modified ADRC's K0, the PID's three gains, LADRC's b0 raised), then, when that
/// does not suffice, every rate too (gamma and w0; w_c and w_o).
pub fn detuned(p: &Problem, start: &Design) -> Option<Design> {
    let ts = p.model.settings.ts;
    for rates_too in [false, true] {
        for k in 1..=40 {
            let s = 0.5f64.powi(k);
            let mut g = start.gains.clone();
            match start.family {
                Family::Madrc => {
                    g[1] *= s;
                    if rates_too {
                        g[0] *= s;
                        g[2] *= s;
                    }
                }
                Family::Ladrc => {
                    g[2] /= s;
                    if rates_too {
                        g[0] *= s;
                        g[1] *= s;
                    }
                }
                Family::Pid => {
                    for x in &mut g[..3] {
                        *x *= s;
                    }
                    if rates_too {
                        g[1] *= s;
                    }
                }
            }
            let d = Design {
                family: start.family,
                gains: g,
            };
            if let Ok(c) = d.build(&p.model) {
                if worst_radius(&c, &p.stability_points, ts) < 1.0 {
                    return Some(d);
                }
            }
        }
    }
    None
}

/// Tunes `family` on `p` from `start` (instead of the untuned design), as [`tune`] does.
pub fn tune_from(
    p: &Problem,
    start: &Design,
    opts: &TuneOptions,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Tuned, String> {
    tune_inner(p, start.clone(), opts, progress, &NEVER)
}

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
    pub rms_error: crate::montecarlo::Percentiles,
    /// Percentiles of max |u| [V].
    pub max_abs_u: crate::montecarlo::Percentiles,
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
    pub metrics: Option<crate::metrics::Metrics>,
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
    let sampler = crate::montecarlo::Sampler::new(scenario, model, seed);
    let results: Vec<crate::montecarlo::Run> = (0..runs)
        .into_par_iter()
        .map(|i| {
            let mut env = crate::montecarlo::Envelope::over(Vec::new());
            // On the plant the scenario simulates.
            match (&model.plant_fmu, &model.valve) {
                (Some(fmu), _) => sampler.run_fmu(i, fmu, &ctrl, &mut env, 1),
                (None, Some(v)) => sampler.run_valve(i, v, &ctrl, &mut env, 1),
                (None, None) => sampler.run(i, &ctrl, &mut env, 1),
            }
        })
        .collect();
    let done: Vec<crate::metrics::Metrics> = results.iter().filter_map(|r| r.metrics).collect();
    let pick = |f: fn(&crate::metrics::Metrics) -> f64| {
        crate::montecarlo::percentiles(&done.iter().map(f).collect::<Vec<f64>>())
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
    let (lo, hi) = crate::numeric::extent(tops.iter().copied());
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
        // Descending common limits; one the optimum already meets is the optimum itself.
        for &limit in levels.iter().filter(|&&l| l < t.evaluation.sensor_u_rms) {
            let mut q = p.clone();
            q.sensor_u_limit = Some(limit);
            let r = tune_inner(
                &q,
                start.clone(),
                &opts.tune,
                &|n| progress(&label, n),
                stop,
            )?;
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
    let bs = crate::compare::default_b_values();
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
