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
//! The optimiser is Nelder-Mead (argmin's algorithm, in `simplex`) in the logarithm of the gains
//! (every gain is positive),
//! from the untuned design (the rules of [`crate::study::compare`]; when it is unstable somewhere in the
//! box, first [`detuned`] until it is not) and from `restarts` further simplices
//! drawn from a seeded ChaCha8 stream; the best of all is kept. Candidates are simulated on an
//! active set of the plants (the nominal plant and those that set the cost of a best point so
//! far); one that beats its start's best on them is simulated on every plant, so the best point
//! is always fully evaluated. A violated constraint adds a
//! penalty that grows with the violation, so the simplex is pushed back inside. Deterministic for a
//! seed: the plants are evaluated in parallel but reduced in a fixed order.

//!
//! The rooms: this file holds the families' starting designs, the problem and its objective;
//! `search` the optimiser and the cutting-plane certification; `fair` the fair comparison
//! (`compare --tune`) built on them.

mod fair;
mod search;
mod simplex;

pub use fair::*;
pub use search::*;

use crate::analysis::robust;
use crate::model::plant::NthOrderPlant;
use crate::model::uncertainty::{ParameterBox, PlantPoint};
use crate::scenario::Model;
use crate::solve::sim::{self, Settings};
use crate::study::compare;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::control::controller::{ControllerSpec, Observer};
pub use crate::control::family::{Built, BuiltState, Design, Family};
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
    /// its first observer gain, `L1 = (n + 1) w0`), and LADRC and PID by [`crate::study::compare`]'s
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

    /// Indices of every simulated plant.
    pub(super) fn every_plant(&self) -> Vec<usize> {
        (0..self.sim_points.len()).collect()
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

/// rms error, max |u|, rms u_dot, TV(u) of one run, or `None` when it diverged or was cut
/// off: every run sharing `cut` stops once one of them knows its rms error exceeds `above` [m]
/// (the sum of e^2 only grows, so its partial sum is a lower bound) and sets `cut`.
fn run_figures(
    c: &Built,
    plant: &NthOrderPlant,
    model: &Model,
    settings: &Settings,
    u_out: Option<&mut Vec<f64>>,
    above: f64,
    cut: &AtomicBool,
) -> Option<RunFigures> {
    let mut sum_du2 = 0.0;
    let mut n = 0usize;
    let mut us = u_out;
    // rms > above once sum e^2 > above^2 N; the factor keeps the rounding of the square root
    // and of the tuner's logarithm on the safe side.
    let limit = above * above * settings.steps() as f64 * (1.0 + 1e-8);
    let mut sum_e2 = 0.0;
    let mut stepper = sim::Integrated::new(plant, settings.method, &model.x0);
    let mut stoppable = sim::Stoppable {
        inner: &mut stepper,
        stop: cut,
    };
    let r = sim::simulate_stepped(&mut stoppable, c, &model.reference, settings, |s| {
        sum_du2 += s.u_dot * s.u_dot;
        n += 1;
        if let Some(v) = us.as_deref_mut() {
            v.push(s.u);
        }
        let e = s.y - s.y_ref;
        sum_e2 += e * e;
        if sum_e2 > limit {
            cut.store(true, Ordering::Relaxed);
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
/// Without a sensor-u limit on `p`, the nominal plant is not run a second time with an ideal
/// sensor: `sensor_u_rms` is then NaN.
pub fn evaluate(p: &Problem, d: &Design) -> Evaluation {
    evaluate_below(p, d, f64::INFINITY).expect("an infinite bound stops no run")
}

/// [`evaluate`], or `None` as soon as the design's worst rms error is known to exceed `above`
/// [m] (its cost, at least that error, then exceeds it too): the runs stop there.
pub(super) fn evaluate_below(p: &Problem, d: &Design, above: f64) -> Option<Evaluation> {
    evaluate_with(p, d, &p.every_plant(), false, above).map(|(e, _)| e)
}

/// Evaluates `d` on `p`, simulating every plant even when the loop is unstable somewhere in the
/// box (the figures of an untuned design; a clipped unstable loop may still track).
pub fn evaluate_all(p: &Problem, d: &Design) -> Evaluation {
    evaluate_with(p, d, &p.every_plant(), true, f64::INFINITY)
        .expect("an infinite bound stops no run")
        .0
}

/// The figures of each run of an evaluation, in the order of its plants (`None`: diverged, or
/// the design could not be built or was unstable and not simulated).
pub(super) type Runs = Vec<Option<RunFigures>>;

/// Evaluates `d` on the simulated plants `plants` (indices into [`Problem::sim_points`],
/// ascending, the nominal plant among them when a sensor-u limit is set), or `None` once its
/// worst rms error is known to exceed `above` [m]. The stability constraint and the Ms limit
/// are always checked at every point. On a subset, every figure and so the cost is at most the
/// full evaluation's: the tuner's active-set search ([`search`]) minimises such lower bounds.
pub(super) fn evaluate_with(
    p: &Problem,
    d: &Design,
    plants: &[usize],
    always_simulate: bool,
    above: f64,
) -> Option<(Evaluation, Runs)> {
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
        diverged: plants.len(),
        cost,
    };
    let base = penalty_base(p);
    let none = || vec![None; plants.len()];
    let Ok(c) = d.build(&p.model) else {
        return Some((bad(f64::INFINITY, 4.0 * base), none()));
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
        return Some((bad(radius, unstable_cost), none()));
    }
    let settings = p.model.settings;
    let real_sensor =
        settings.measurement.noise_std > 0.0 || settings.measurement.quantization > 0.0;
    // The sensor-induced command only where it is reported or limited.
    let sensor_on = real_sensor && (always_simulate || p.sensor_u_limit.is_some());
    let nominal = p.sim_points.len() - 1;
    // Nominal last, so the sensor's pair is the last run and the one before it.
    let sensor_on = sensor_on && plants.last() == Some(&nominal);
    let last = plants.len() - 1;
    // Every plant with the real sensor; on the nominal plant (last) u is kept, and with a sensor
    // the nominal plant runs once more with an ideal one: their difference is the
    // sensor-induced command.
    let jobs: Vec<(usize, bool)> = plants
        .iter()
        .map(|&i| (i, false))
        .chain(sensor_on.then_some((nominal, true)))
        .collect();
    let cut = AtomicBool::new(false);
    let mut results: Vec<(Option<RunFigures>, Vec<f64>)> = jobs
        .par_iter()
        .map(|&(i, ideal)| {
            let mut st = settings;
            if ideal {
                st.measurement.noise_std = 0.0;
                st.measurement.quantization = 0.0;
            }
            let mut u = Vec::new();
            let keep = sensor_on && i == nominal;
            let r = run_figures(
                &c,
                &p.plant_at(&p.sim_points[i]),
                &p.model,
                &st,
                keep.then_some(&mut u),
                above,
                &cut,
            );
            (r, u)
        })
        .collect();
    if cut.load(Ordering::Relaxed) {
        return None;
    }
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
    } else if real_sensor {
        f64::NAN
    } else {
        0.0
    };
    let runs: Runs = results.into_iter().map(|(r, _)| r).collect();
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
        // Counted against every simulated plant, so that on a subset it stays a lower bound.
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
    let e = Evaluation {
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
    };
    Some((e, runs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    #[test]
    fn a_run_stops_only_above_its_bound_and_changes_nothing_below_it() {
        let mut s = Scenario::paper_uncertain();
        s.simulation.duration = 0.5;
        s.measurement.noise_std = 2e-6;
        let m = s.build().unwrap();
        let p = Problem::new(&m, &m.parameter_box(s.uncertainty.as_ref()), None);
        let d = Design::untuned(&p.model, Family::Ladrc).unwrap();
        let e = evaluate(&p, &d);
        assert!(e.robustly_stable && e.worst_rms_error.is_finite());
        // Without a sensor-u limit the tuner's evaluation skips the ideal-sensor run.
        assert!(e.sensor_u_rms.is_nan());
        let all = evaluate_all(&p, &d);
        assert!(all.sensor_u_rms > 0.0);
        assert_eq!(all.worst_rms_error, e.worst_rms_error);
        // Every field the same (compared as printed: NaN is not equal to itself).
        let below = evaluate_below(&p, &d, e.worst_rms_error * 1.001);
        assert_eq!(format!("{below:?}"), format!("{:?}", Some(e.clone())));
        assert_eq!(evaluate_below(&p, &d, e.worst_rms_error * 0.999), None);
    }
}
