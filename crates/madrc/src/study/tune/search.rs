//! The tuner: Nelder-Mead ([`super::simplex`]) from the untuned design and seeded restarts, and the cutting-plane
//! loop that certifies what it returns.

use super::*;
use crate::model::uncertainty::PlantPoint;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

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

impl TuneOptions {
    /// The same without the seeded restarts: for a start that is already a neighbour's
    /// optimum (a Pareto point, a cutting-plane retuning), where the restart, there to leave
    /// the untuned design's basin, only costs time.
    pub(super) fn warm(&self) -> TuneOptions {
        TuneOptions {
            restarts: 0,
            ..*self
        }
    }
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

/// Adds to `active` (ascending indices of simulated plants) those of a full evaluation's `runs`
/// that set its cost above the active plants' figures: every diverged plant, the worst rms error
/// and, under an effort limit, the largest rms u_dot; true when one was added. With them, the
/// active plants' cost at that design is the full cost.
fn grow(p: &Problem, active: &mut Vec<usize>, runs: &Runs) -> bool {
    let figure = |i: usize, f: fn(&RunFigures) -> f64| runs[i].as_ref().map_or(f64::INFINITY, f);
    let top = |f: fn(&RunFigures) -> f64| {
        (0..runs.len()).fold(None::<usize>, |m, i| match m {
            Some(j) if figure(j, f) >= figure(i, f) => Some(j),
            _ => Some(i),
        })
    };
    if runs.iter().all(Option::is_none) {
        // Not simulated (unstable somewhere in the box, or not built): nothing to learn.
        return false;
    }
    let mut add: Vec<usize> = (0..runs.len()).filter(|&i| runs[i].is_none()).collect();
    add.extend(top(|r| r.0));
    if p.effort_limit.is_some() {
        add.extend(top(|r| r.2));
    }
    let before = active.len();
    for i in add {
        if !active.contains(&i) {
            active.push(i);
        }
    }
    active.sort_unstable();
    active.len() > before
}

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
    use crate::study::certification;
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
    let mut first: Option<(Design, Evaluation)> = None;
    let copts = crate::certify::Options {
        max_boxes: CERTIFY_BOXES,
        ..Default::default()
    };
    for round in 1..=CUT_ROUNDS {
        let round_opts = if round == 1 { *opts } else { opts.warm() };
        let mut t = tune_inner(&q, start.clone(), &round_opts, progress, stop)?;
        // A retuning starts from the last round's design; the report's start is the untuned
        // design of the first round (the retuning's start is the design before it).
        match &first {
            None => first = Some((t.start.clone(), t.start_evaluation.clone())),
            Some((s, e)) => (t.start, t.start_evaluation) = (s.clone(), e.clone()),
        }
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

/// A stop flag that is never set (the tuner without interruption).
pub(super) static NEVER: AtomicBool = AtomicBool::new(false);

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

/// Tunes `family` on `p`, calling `progress` with the number of designs evaluated so far.
///
/// ```
/// use madrc::scenario::Scenario;
/// use madrc::study::tune::{tune, Family, Problem, TuneOptions};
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

pub(super) fn tune_inner(
    p: &Problem,
    start: Design,
    opts: &TuneOptions,
    progress: &(dyn Fn(usize) + Sync),
    stop: &AtomicBool,
) -> Result<Tuned, String> {
    search(p, start, opts, progress, stop, false).map(|(t, _)| t)
}

/// The tuner. Its candidates are simulated on an active set of the plants (the box's
/// vertices and the nominal plant): the nominal plant and the start's worst at first. A
/// candidate whose cost on them is below its start's best so far is simulated on every plant,
/// its full cost is what the simplex sees, and the plants that set it (the worst rms error,
/// any diverged, under an effort limit the largest rms u_dot) join the set; the simplex is
/// then evaluated again on the grown set. On a subset the cost is a lower bound of the full
/// cost, so the simplex's best point is always fully evaluated and the others carry lower
/// bounds: the min-max problem is solved on the plants that matter, as an outer approximation
/// (cutting-plane) method does. On the fair comparison the set ends at 4 to 6 of 17 plants
/// and the tuned designs are the plain search's (docs/BENCHMARKS.md). Each tuning starts its
/// set afresh: carrying it from one cutting-plane round or Pareto point to the next made 17 068
/// runs of `compare --tune` where this makes 14 401. `every_plant` starts with every plant
/// active (the plain search). Returns the tuned design and the final active set.
fn search(
    p: &Problem,
    start: Design,
    opts: &TuneOptions,
    progress: &(dyn Fn(usize) + Sync),
    stop: &AtomicBool,
    every_plant: bool,
) -> Result<(Tuned, Vec<usize>), String> {
    let family = start.family;
    let every = p.every_plant();
    let (start_evaluation, start_runs) = evaluate_with(p, &start, &every, true, f64::INFINITY)
        .expect("an infinite bound stops no run");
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
    // The active set: the nominal plant and the start's worst, and each plant that set the
    // full cost of a point the search found best so far (below).
    let nominal = every.len() - 1;
    let active = RefCell::new(if every_plant {
        every.clone()
    } else {
        vec![nominal]
    });
    grow(p, &mut active.borrow_mut(), &start_runs);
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
        let mut points = vec![centre.clone()];
        for i in 0..dim {
            let mut v = centre.clone();
            v[i] += if r == 0 {
                0.477
            } else {
                rng.gen_range(0.3..1.0) * if rng.gen::<bool>() { 1.0 } else { -1.0 }
            };
            points.push(v);
        }
        // This start's best, always a full evaluation; whether the active set grew since the
        // simplex was last evaluated.
        let start_best: RefCell<(f64, Vec<f64>)> = RefCell::new((f64::INFINITY, Vec::new()));
        let grew = Cell::new(false);
        let evaluate = |x: &[f64], plants: &[usize], bound: f64| {
            if stop.load(Ordering::Relaxed) {
                return Err(INTERRUPTED.to_string());
            }
            let e = evaluate_with(p, &design_of(family, x), plants, false, bound);
            // A design counts once, when first simulated (on the active plants).
            if plants.len() < every.len() || active.borrow().len() == every.len() {
                let k = count.fetch_add(1, Ordering::Relaxed) + 1;
                progress(k);
            }
            Ok(e)
        };
        // The simplex sees ln(cost): its spread is relative, whatever the scale of the error.
        // A run stops once its worst rms error is above the cost that still matters
        // ([`simplex`]): the cost is at least that error. A point whose cost on the active
        // plants is below this start's best is evaluated on every plant, and its cost is the
        // full one: the simplex's best is always exact, the others' costs lower bounds.
        let mut cost = |x: &[f64], bound: f64| -> Result<f64, String> {
            let plants = active.borrow().clone();
            let Some((e, _)) = evaluate(x, &plants, bound.exp())? else {
                return Ok(f64::INFINITY);
            };
            let exact = if e.cost >= start_best.borrow().0 || plants.len() == every.len() {
                e.cost
            } else {
                let (full, runs) =
                    evaluate(x, &every, f64::INFINITY)?.expect("an infinite bound stops no run");
                if grow(p, &mut active.borrow_mut(), &runs) {
                    grew.set(true);
                }
                full.cost
            };
            if exact < start_best.borrow().0 {
                *start_best.borrow_mut() = (exact, x.to_vec());
            }
            Ok(exact.ln())
        };
        let mut simplex = super::simplex::Simplex::new(points, &mut cost)?;
        for _ in 0..opts.iterations {
            if grew.replace(false) {
                simplex.reevaluate(&mut cost)?;
            }
            // A spread of 1e-4 in ln(cost): the simplex's costs agree to 0.01 %.
            if simplex.run(1, 1e-4, &mut cost)? == 0 {
                break;
            }
        }
        let (c, x) = start_best.into_inner();
        if c < best.0 {
            best = (c, x);
        }
    }
    let design = design_of(family, &best.1);
    let design = if best.0 < start_evaluation.cost {
        design
    } else {
        start.clone()
    };
    let evaluation = evaluate_all(p, &design);
    let tuned = Tuned {
        family,
        gain_names: family.gain_names().iter().map(|s| s.to_string()).collect(),
        start,
        start_evaluation,
        design,
        evaluation,
        evaluations: count.load(Ordering::Relaxed),
        certification: None,
    };
    Ok((tuned, active.into_inner()))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    /// The paper's box (16 vertices and the nominal plant) on a short run with a sensor.
    fn paper_box() -> Problem {
        let mut s = Scenario::paper_uncertain();
        s.simulation.duration = 0.5;
        s.measurement.noise_std = 2e-6;
        let m = s.build().unwrap();
        Problem::new(&m, &m.parameter_box(s.uncertainty.as_ref()), None)
    }

    #[test]
    fn a_subset_bounds_the_cost_below_and_its_worst_plant_makes_it_exact() {
        let p = paper_box();
        let every = p.every_plant();
        assert_eq!(every.len(), 17);
        let d = Design::untuned(&p.model, Family::Ladrc).unwrap();
        let (full, runs) = evaluate_with(&p, &d, &every, false, f64::INFINITY).unwrap();
        assert!(full.robustly_stable && full.worst_rms_error.is_finite());
        let nominal = every.len() - 1;
        let mut active = vec![nominal];
        let (sub, _) = evaluate_with(&p, &d, &active, false, f64::INFINITY).unwrap();
        assert!(sub.cost < full.cost, "{} vs {}", sub.cost, full.cost);
        assert!(grow(&p, &mut active, &runs));
        assert_eq!(active.len(), 2, "{active:?}");
        let (exact, _) = evaluate_with(&p, &d, &active, false, f64::INFINITY).unwrap();
        assert_eq!(exact.cost, full.cost);
        assert_eq!(exact.worst_rms_error, full.worst_rms_error);
        // Nothing more to add at this design.
        assert!(!grow(&p, &mut active, &runs));
    }

    #[test]
    fn the_active_set_search_ends_where_the_plain_search_does() {
        let p = paper_box();
        let opts = TuneOptions {
            seed: 2,
            iterations: 40,
            restarts: 0,
        };
        for f in [Family::Ladrc, Family::Pid] {
            let start = Design::untuned(&p.model, f).unwrap();
            let (plain, all) = search(&p, start.clone(), &opts, &|_| {}, &NEVER, true).unwrap();
            let (active, set) = search(&p, start, &opts, &|_| {}, &NEVER, false).unwrap();
            assert_eq!(all.len(), 17);
            assert!(set.len() < 17, "{f:?}: {set:?}");
            // The reported figures are the full evaluation's.
            let again = evaluate_all(&p, &active.design);
            assert_eq!(format!("{:?}", active.evaluation), format!("{again:?}"));
            let (a, b) = (active.evaluation.cost, plain.evaluation.cost);
            assert!(a <= b * 1.01, "{f:?}: {a} against the plain search's {b}");
            assert!(a < active.start_evaluation.cost);
        }
    }
}
