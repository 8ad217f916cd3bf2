//! Branch and bound over the plant box, and the search for the worst plant in floats.

use super::interval::Iv;
use super::{
    bisect, leaf_partition, radius_at, winding, ControllerMatrices, Loop, Params, Partition,
    PlantPolys,
};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// Budgets and the circle of the proof.
#[derive(Clone, Debug)]
pub struct Options {
    /// The radius to prove; `None` picks halfway between the worst radius found and 1.
    pub rho: Option<f64>,
    /// Sub-boxes examined at most before the verdict is "undecided".
    pub max_boxes: usize,
    /// Bisections of one coordinate at most.
    pub max_depth: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            rho: None,
            max_boxes: 200_000,
            max_depth: 60,
        }
    }
}

/// The three verdicts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The spectral radius is below `rho` on the whole box.
    Certified,
    /// A plant of the box has a spectral radius of at least 1.
    Counterexample,
    /// The budget ran out first.
    Undecided,
}

impl Verdict {
    /// `"certified"`, `"counterexample"` or `"undecided"`.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Certified => "certified",
            Verdict::Counterexample => "counterexample",
            Verdict::Undecided => "undecided",
        }
    }
}

/// A node of the bisection tree, in preorder (a split is followed by its lower then upper half).
#[derive(Clone, Debug, PartialEq)]
pub enum Node {
    /// Coordinate `dim` split at `at`.
    Split {
        /// The coordinate.
        dim: usize,
        /// The split value (the halves share it).
        at: f64,
    },
    /// A proven sub-box and the partition of its proof.
    Leaf(Partition),
    /// A sub-box left undecided.
    Open,
}

/// The result of [`certify`].
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The verdict.
    pub verdict: Verdict,
    /// The radius proven (the certified bound on the worst radius when certified).
    pub rho: f64,
    /// The box's coordinates where the float search found the largest radius, and that radius.
    pub worst: (Vec<f64>, f64),
    /// The plant with radius >= 1, for a counterexample: coordinates and radius.
    pub counterexample: Option<(Vec<f64>, f64)>,
    /// The bisection tree in preorder (empty for a counterexample).
    pub nodes: Vec<Node>,
    /// The partition proving the winding number at the box's centre.
    pub winding: Option<Partition>,
    /// Sub-boxes examined.
    pub boxes: usize,
    /// The fraction of the box's volume proven (1 when certified).
    pub certified_fraction: f64,
    /// The smallest undecided sub-box, when undecided.
    pub smallest_undecided: Option<Vec<[f64; 2]>>,
}

enum Slot {
    Pending(Vec<Iv>, usize),
    Leaf(Partition),
    Split(usize, f64, usize, usize),
    Open(Vec<Iv>),
}

/// The centre of a box.
pub(crate) fn centre(bx: &[Iv]) -> Vec<f64> {
    bx.iter().map(|x| x.mid()).collect()
}

/// The spectral radius at the box coordinates `p`.
pub(crate) fn radius(ctrl: &ControllerMatrices, params: &Params, p: &[f64], ts: f64) -> f64 {
    let (a, b) = params.plant_at(p);
    let r = radius_at(ctrl, &a, b, ts);
    if r.is_nan() {
        f64::INFINITY
    } else {
        r
    }
}

/// The largest radius over the box in floats: its corners, its centre, a grid when small, then a
/// pattern search (coordinate steps halved when none improves) from the best four.
pub fn worst_plant(
    ctrl: &ControllerMatrices,
    params: &Params,
    bounds: &[[f64; 2]],
    ts: f64,
) -> (Vec<f64>, f64) {
    worst_of(bounds, &|p: &[f64]| radius(ctrl, params, p, ts))
}

/// The largest value of `f` over the box in floats, as [`worst_plant`] searches it.
pub(crate) fn worst_of(bounds: &[[f64; 2]], f: &(dyn Fn(&[f64]) -> f64 + Sync)) -> (Vec<f64>, f64) {
    let d = bounds.len();
    let mut starts: Vec<Vec<f64>> = Vec::new();
    let grid: usize = if 3usize.pow(d as u32) <= 729 { 3 } else { 2 };
    let total = grid.pow(d.min(12) as u32);
    for idx in 0..total {
        let mut r = idx;
        starts.push(
            bounds
                .iter()
                .map(|b| {
                    let i = r % grid;
                    r /= grid;
                    b[0] + (b[1] - b[0]) * i as f64 / (grid - 1) as f64
                })
                .collect(),
        );
    }
    starts.push(bounds.iter().map(|b| 0.5 * (b[0] + b[1])).collect());
    let mut scored: Vec<(Vec<f64>, f64)> = starts
        .into_par_iter()
        .map(|p| {
            let r = f(&p);
            (p, r)
        })
        .collect();
    scored.sort_by(|x, y| y.1.total_cmp(&x.1));
    scored.truncate(4);
    scored
        .into_par_iter()
        .map(|(p, r)| climb_of(bounds, f, p, r))
        .collect::<Vec<_>>()
        .into_iter()
        .fold((Vec::new(), f64::NEG_INFINITY), |a, b| {
            if b.1 > a.1 {
                b
            } else {
                a
            }
        })
}

/// Pattern search for a larger radius from `p` inside `bounds`.
pub(crate) fn climb(
    ctrl: &ControllerMatrices,
    params: &Params,
    bounds: &[[f64; 2]],
    ts: f64,
    p: Vec<f64>,
    r: f64,
) -> (Vec<f64>, f64) {
    climb_of(bounds, &|q: &[f64]| radius(ctrl, params, q, ts), p, r)
}

/// Pattern search for a larger value of `f` from `p` (where it is `r`) inside `bounds`.
fn climb_of(
    bounds: &[[f64; 2]],
    f: &(dyn Fn(&[f64]) -> f64 + Sync),
    mut p: Vec<f64>,
    mut r: f64,
) -> (Vec<f64>, f64) {
    let mut step = 0.25;
    let mut evals = 0;
    while step > 1e-5 && evals < 600 {
        let mut improved = false;
        for i in 0..p.len() {
            let w = bounds[i][1] - bounds[i][0];
            if w <= 0.0 {
                continue;
            }
            for s in [1.0, -1.0] {
                let mut q = p.clone();
                q[i] = (q[i] + s * step * w).clamp(bounds[i][0], bounds[i][1]);
                if q[i] == p[i] {
                    continue;
                }
                evals += 1;
                let rq = f(&q);
                if rq > r {
                    p = q;
                    r = rq;
                    improved = true;
                    break;
                }
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    (p, r)
}

enum Run {
    Done(Outcome),
    Raise(Vec<f64>, f64),
}

/// A stop flag never set.
static NEVER: AtomicBool = AtomicBool::new(false);

/// Certifies, over the box `bounds` of `params` (each `[lo, hi]`), that the sampled loop of
/// `ctrl` at `ts` has all poles in `|z| < rho`, or finds a plant with radius >= 1.
///
/// ```
/// use madrc::certify::{certify, ControllerMatrices, Options, Params, Verdict};
/// // y' + 20 y = b u under u = -5 y, sampled at 10 ms: stable for b below 40.13.
/// let ctrl = ControllerMatrices { a: vec![], b: vec![], c: vec![], d: -5.0 };
/// let params = Params::Plant { order: 1 };
/// let o = certify(&ctrl, &params, &[[20.0, 20.0], [1.0, 39.0]], 0.01, &Options::default()).unwrap();
/// assert_eq!(o.verdict, Verdict::Certified);
/// let o = certify(&ctrl, &params, &[[20.0, 20.0], [1.0, 41.0]], 0.01, &Options::default()).unwrap();
/// assert_eq!(o.verdict, Verdict::Counterexample);
/// ```
pub fn certify(
    ctrl: &ControllerMatrices,
    params: &Params,
    bounds: &[[f64; 2]],
    ts: f64,
    opts: &Options,
) -> Result<Outcome, String> {
    certify_until(ctrl, params, bounds, ts, opts, &NEVER)
}

/// [`certify`], ending "undecided" at the next batch of sub-boxes once `stop` is set.
pub fn certify_until(
    ctrl: &ControllerMatrices,
    params: &Params,
    bounds: &[[f64; 2]],
    ts: f64,
    opts: &Options,
    stop: &AtomicBool,
) -> Result<Outcome, String> {
    params.validate(bounds.len())?;
    if !ctrl.is_valid() {
        return Err("the controller's matrices are not finite or not square".into());
    }
    for (k, b) in bounds.iter().enumerate() {
        if !(b[0].is_finite() && b[1].is_finite() && b[0] <= b[1]) {
            return Err(format!(
                "interval {k} [{}, {}]: allowed finite lo <= hi",
                b[0], b[1]
            ));
        }
    }
    if !(ts.is_finite() && ts > 0.0) {
        return Err(format!("ts {ts}: allowed > 0"));
    }
    let lp = Loop::new(ctrl, params.order(), ts);
    let worst = worst_plant(ctrl, params, bounds, ts);
    if worst.1 >= 1.0 {
        return Ok(counterexample(worst.clone(), worst, 0));
    }
    let mut rho = match opts.rho {
        Some(r) => r,
        None => 0.5 * (worst.1 + 1.0),
    };
    let mut seen = worst.clone();
    for _ in 0..12 {
        match run(ctrl, params, bounds, ts, &lp, rho, opts, &seen, stop) {
            Run::Done(o) => return Ok(o),
            Run::Raise(p, r) => {
                let (p, r) = climb(ctrl, params, bounds, ts, p, r);
                if r >= 1.0 {
                    return Ok(counterexample((p, r), seen, 0));
                }
                if r > seen.1 {
                    seen = (p, r);
                }
                if opts.rho.is_some() {
                    break;
                }
                rho = 0.5 * (seen.1 + 1.0);
            }
        }
    }
    Ok(Outcome {
        verdict: Verdict::Undecided,
        rho,
        worst: seen,
        counterexample: None,
        nodes: vec![Node::Open],
        winding: None,
        boxes: 0,
        certified_fraction: 0.0,
        smallest_undecided: Some(bounds.to_vec()),
    })
}

fn counterexample(found: (Vec<f64>, f64), worst: (Vec<f64>, f64), boxes: usize) -> Outcome {
    Outcome {
        verdict: Verdict::Counterexample,
        rho: 1.0,
        worst,
        counterexample: Some(found),
        nodes: Vec::new(),
        winding: None,
        boxes,
        certified_fraction: 0.0,
        smallest_undecided: None,
    }
}

#[allow(clippy::too_many_arguments)]
fn run(
    ctrl: &ControllerMatrices,
    params: &Params,
    bounds: &[[f64; 2]],
    ts: f64,
    lp: &Loop,
    rho: f64,
    opts: &Options,
    worst: &(Vec<f64>, f64),
    stop: &AtomicBool,
) -> Run {
    let root: Vec<Iv> = bounds.iter().map(|b| Iv::new(b[0], b[1])).collect();
    let full: Vec<f64> = bounds.iter().map(|b| b[1] - b[0]).collect();
    let volume = |bx: &[Iv]| -> f64 {
        bx.iter()
            .zip(&full)
            .filter(|(_, w)| **w > 0.0)
            .map(|(x, w)| (x.hi - x.lo) / w)
            .product()
    };
    // The winding number at the centre first: all n + m zeros inside |z| < rho there.
    let c = centre(&root);
    let point: Vec<Iv> = c.iter().map(|&x| Iv::point(x)).collect();
    let pp = PlantPolys::over(params, &point, ts);
    let wpart = match leaf_partition(lp, &pp, rho) {
        Some(p) if winding(lp, &pp, rho, &p) == Ok(lp.degree()) => p,
        _ => return Run::Raise(c.clone(), radius(ctrl, params, &c, ts).max(rho)),
    };
    let mut slots = vec![Slot::Pending(root, 0)];
    let mut queue: std::collections::VecDeque<usize> = [0].into();
    let mut boxes = 0usize;
    let mut proven = 0.0f64;
    while !queue.is_empty() {
        if stop.load(Ordering::Relaxed) {
            for id in queue.drain(..) {
                if let Slot::Pending(bx, _) =
                    std::mem::replace(&mut slots[id], Slot::Open(Vec::new()))
                {
                    slots[id] = Slot::Open(bx);
                }
            }
            break;
        }
        let batch: Vec<usize> = queue.drain(..queue.len().min(256)).collect();
        let results: Vec<(Option<Partition>, f64)> = batch
            .par_iter()
            .map(|&id| {
                let Slot::Pending(bx, _) = &slots[id] else {
                    unreachable!("the queue holds pending slots")
                };
                let plant = PlantPolys::over(params, bx, ts);
                match leaf_partition(lp, &plant, rho) {
                    Some(p) => (Some(p), 0.0),
                    None => (None, radius(ctrl, params, &centre(bx), ts)),
                }
            })
            .collect();
        for (id, (part, r)) in batch.into_iter().zip(results) {
            boxes += 1;
            let Slot::Pending(bx, depth) =
                std::mem::replace(&mut slots[id], Slot::Open(Vec::new()))
            else {
                unreachable!("the queue holds pending slots")
            };
            if let Some(p) = part {
                proven += volume(&bx);
                slots[id] = Slot::Leaf(p);
                continue;
            }
            if r >= rho {
                return Run::Raise(centre(&bx), r);
            }
            let split = bisect(&bx, &full);
            let Some((d, m, lo, hi)) = split
                .filter(|_| depth < opts.max_depth && boxes + queue.len() + 2 <= opts.max_boxes)
            else {
                slots[id] = Slot::Open(bx);
                continue;
            };
            let (il, ih) = (slots.len(), slots.len() + 1);
            slots.push(Slot::Pending(lo, depth + 1));
            slots.push(Slot::Pending(hi, depth + 1));
            queue.push_back(il);
            queue.push_back(ih);
            slots[id] = Slot::Split(d, m, il, ih);
        }
    }
    // Preorder, and the smallest open box.
    let mut nodes = Vec::with_capacity(slots.len());
    let mut smallest: Option<(f64, Vec<Iv>)> = None;
    let mut stack = vec![0usize];
    while let Some(id) = stack.pop() {
        match &slots[id] {
            Slot::Leaf(p) => nodes.push(Node::Leaf(p.clone())),
            Slot::Split(d, m, l, h) => {
                nodes.push(Node::Split { dim: *d, at: *m });
                stack.push(*h);
                stack.push(*l);
            }
            Slot::Open(bx) => {
                nodes.push(Node::Open);
                let v = volume(bx);
                if smallest.as_ref().is_none_or(|(s, _)| v < *s) {
                    smallest = Some((v, bx.clone()));
                }
            }
            Slot::Pending(..) => unreachable!("the queue is empty"),
        }
    }
    let verdict = if smallest.is_none() {
        Verdict::Certified
    } else {
        Verdict::Undecided
    };
    Run::Done(Outcome {
        verdict,
        rho,
        worst: worst.clone(),
        counterexample: None,
        nodes,
        winding: Some(wpart),
        boxes,
        certified_fraction: if verdict == Verdict::Certified {
            1.0
        } else {
            proven.min(1.0)
        },
        smallest_undecided: smallest.map(|(_, b)| b.iter().map(|x| [x.lo, x.hi]).collect()),
    })
}
