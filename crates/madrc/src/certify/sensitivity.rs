//! A certified upper bound on the peak sensitivity Ms over the whole box.
//!
//! On the unit circle `z = e^(j w Ts)` the sensitivity of the loop broken at the plant is
//! `S = 1/(1 + L) = D_p D_k / chi` (the delta-form polynomials of [`super::Loop`]; `chi` is
//! `D_p D_k (1 + L)`). `Ms <= M` on a sub-box and an arc when the enclosures give
//! `|D_p D_k| <= M |chi|`: the upper bound of the left side below the lower bound of the right,
//! both rounded outward. Targets from twice the largest Ms found in floats down to 1 %
//! above it are proven in turn by bisecting the box, the arcs bisected as the stability proof
//! bisects them, until one fails or the budget is spent. The bound holds for the loop as simulated only where the loop is stable,
//! so it is computed for certified boxes alone.

use super::interval::{Cx, Iv};
use super::search::worst_of;
use super::{bisect, cover_by, Loop, Params, PlantPolys};
use rayon::prelude::*;
use serde::Serialize;

/// Frequency points per chart of the float search for the peak.
const GRID: usize = 512;

/// The bound and what the float search found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MsBound {
    /// Certified upper bound on Ms over every plant of the box and every frequency [1]; `None`
    /// when the budget ran out before any target was proven.
    pub bound: Option<f64>,
    /// The largest Ms found in floats (a lower bound on the worst, up to rounding) [1].
    pub found: f64,
    /// The box coordinates where it was found.
    pub at: Vec<f64>,
    /// That plant's `a0 .. a(n-1)` [1/s^(n-i)].
    pub a: Vec<f64>,
    /// That plant's b [m/(s^n V)].
    pub b: f64,
    /// Its frequency [rad/s].
    pub frequency: f64,
    /// Sub-boxes examined by the proof.
    pub boxes: usize,
}

/// The angle of `z` on the unit circle at parameter `t` of `chart` [rad].
fn angle(chart: usize, t: f64) -> f64 {
    let a = 2.0 * t.atan();
    if chart == 0 {
        a
    } else {
        std::f64::consts::PI - a
    }
}

/// `|S|` at the point plant `pp` and parameter `t` of `chart`, in floats.
fn s_at(lp: &Loop, pp: &PlantPolys, chart: usize, t: f64) -> f64 {
    let (open, chi) = lp.sensitivity(pp, lp.gamma(chart, t, t, 1.0));
    open.re.mid().hypot(open.im.mid()) / chi.re.mid().hypot(chi.im.mid())
}

/// Ms at the box coordinates `p` in floats, and the angle of its peak [rad]: a grid in each
/// chart, then golden-section refinement around the best point.
pub fn ms_at(lp: &Loop, params: &Params, p: &[f64]) -> (f64, f64) {
    let point: Vec<Iv> = p.iter().map(|&x| Iv::point(x)).collect();
    let pp = PlantPolys::over(params, &point, lp.ts);
    let mut best = (f64::NEG_INFINITY, 0usize, 0.0f64);
    for chart in 0..2 {
        for k in 0..=GRID {
            let t = k as f64 / GRID as f64;
            let s = s_at(lp, &pp, chart, t);
            if s.is_nan() {
                return (f64::INFINITY, angle(chart, t));
            }
            if s > best.0 {
                best = (s, chart, t);
            }
        }
    }
    let (mut s, chart, t) = best;
    let h = 1.0 / GRID as f64;
    let (mut lo, mut hi) = ((t - h).max(0.0), (t + h).min(1.0));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..40 {
        let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        let (s1, s2) = (s_at(lp, &pp, chart, x1), s_at(lp, &pp, chart, x2));
        if s1 > s2 {
            hi = x2;
        } else {
            lo = x1;
        }
        s = s.max(s1).max(s2);
    }
    (s, angle(chart, 0.5 * (lo + hi)))
}

/// An upper bound on `|S|` over the plants of `plant` on the arc `[t0, t1]` of `chart`, the
/// smaller of two: `|D_p D_k|` over the lower bound of `|chi|`, and `1/|1 - b W|` with
/// `W = Q N_k / (D_p D_k)` (b then enters once, so its interval costs nothing); rounded up,
/// infinite when neither denominator excludes 0.
fn piece_bound(lp: &Loop, plant: &PlantPolys, chart: usize, t0: f64, t1: f64) -> f64 {
    let (open, fed) = lp.parts(plant, lp.gamma(chart, t0, t1, 1.0));
    let chi = open - fed.scale(plant.b);
    let m = chi.mig();
    let quotient = if m > 0.0 {
        (open.mag() / m).next_up()
    } else {
        f64::INFINITY
    };
    let d2 = open.re.sqr() + open.im.sqr();
    if d2.lo <= 0.0 {
        return quotient;
    }
    // W = fed conj(open) / |open|^2.
    let w = Cx::new(
        (fed.re * open.re + fed.im * open.im).div(&d2),
        (fed.im * open.re - fed.re * open.im).div(&d2),
    );
    let one_minus = Cx::new(Iv::ONE - w.re * plant.b, Iv::ZERO - w.im * plant.b);
    let m2 = one_minus.mig();
    if m2 > 0.0 {
        quotient.min((1.0 / m2).next_up())
    } else {
        quotient
    }
}

/// True when `Ms <= m` over the sub-box `bx`: both charts covered by arcs on each of which
/// [`piece_bound`] is at most `m` (bisected as the stability proof's cover is).
fn box_below(lp: &Loop, params: &Params, bx: &[Iv], m: f64) -> bool {
    let plant = PlantPolys::over(params, bx, lp.ts);
    (0..2).all(|chart| cover_by(|t0, t1| piece_bound(lp, &plant, chart, t0, t1) <= m).is_some())
}

/// Proves `Ms <= m` over `bounds` within `budget` sub-boxes: `Ok(boxes)` or `Err(boxes)`.
fn prove(
    lp: &Loop,
    params: &Params,
    bounds: &[[f64; 2]],
    m: f64,
    budget: usize,
) -> Result<usize, usize> {
    let full: Vec<f64> = bounds.iter().map(|b| b[1] - b[0]).collect();
    let mut queue: Vec<Vec<Iv>> = vec![bounds.iter().map(|b| Iv::new(b[0], b[1])).collect()];
    let mut boxes = 0usize;
    while !queue.is_empty() {
        let batch: Vec<Vec<Iv>> = queue.drain(..queue.len().min(256)).collect();
        let proven: Vec<bool> = batch
            .par_iter()
            .map(|bx| box_below(lp, params, bx, m))
            .collect();
        for (bx, ok) in batch.into_iter().zip(proven) {
            boxes += 1;
            if ok {
                continue;
            }
            let Some((_, _, lo, hi)) = bisect(&bx, &full) else {
                return Err(boxes);
            };
            if boxes + queue.len() + 2 > budget {
                return Err(boxes);
            }
            queue.push(lo);
            queue.push(hi);
        }
    }
    Ok(boxes)
}

/// The targets tried, as factors on the largest Ms found, loosest first [1].
const TARGETS: [f64; 9] = [2.0, 1.5, 1.35, 1.25, 1.18, 1.12, 1.06, 1.03, 1.01];

/// A certified upper bound on Ms over the box `bounds` of `params` for the loop `lp`, which the
/// caller has certified stable there, within `max_boxes` sub-boxes in all: targets from twice the
/// largest Ms found in floats down to 1 % above it, each proven by bisecting the box, until one
/// fails or the budget is spent; the tightest proven is the bound.
pub fn ms_bound(lp: &Loop, params: &Params, bounds: &[[f64; 2]], max_boxes: usize) -> MsBound {
    let (at, found) = worst_of(bounds, &|p: &[f64]| ms_at(lp, params, p).0);
    let mut boxes = 0;
    let mut bound = None;
    if found.is_finite() {
        for k in TARGETS {
            let m = found * k;
            match prove(lp, params, bounds, m, max_boxes.saturating_sub(boxes)) {
                Ok(b) => {
                    boxes += b;
                    bound = Some(m);
                }
                Err(b) => {
                    boxes += b;
                    break;
                }
            }
        }
    }
    let frequency = ms_at(lp, params, &at).1 / lp.ts;
    let (a, b) = params.plant_at(&at);
    MsBound {
        bound,
        found,
        a,
        b,
        at,
        frequency,
        boxes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::certify::ControllerMatrices;

    /// `y' + a0 y = b u` under `u = -K y` at 10 ms over a box of b: the prover refuses a target
    /// 1 % below the Ms a plant of the box attains (a prover that accepted any target would pass
    /// the bound's other tests) and proves the bound it returns, which holds at every plant of a
    /// fine grid of the box, whose peak the float search finds.
    #[test]
    fn targets_below_an_attained_ms_are_refused() {
        let ctrl = ControllerMatrices {
            a: vec![],
            b: vec![],
            c: vec![],
            d: -5.0,
        };
        let params = Params::Plant { order: 1 };
        let bounds = [[20.0, 20.0], [1.0, 30.0]];
        let lp = Loop::new(&ctrl, 1, 0.01);
        let r = ms_bound(&lp, &params, &bounds, 20_000);
        let bound = r.bound.expect("proven");
        assert!(prove(&lp, &params, &bounds, r.found * 0.99, 20_000).is_err());
        assert!(prove(&lp, &params, &bounds, bound, 20_000).is_ok());
        // |S| = |z - e| / |z - e + K b (1 - e)/a0| on |z| = 1, e = exp(-a0 Ts).
        let e = (-0.2f64).exp();
        let mut worst = 0.0f64;
        for i in 0..=200 {
            let b = 1.0 + 29.0 * i as f64 / 200.0;
            let g = 5.0 * b * (1.0 - e) / 20.0;
            for k in 0..=2000 {
                let w = std::f64::consts::PI * k as f64 / 2000.0;
                let (c, s) = (w.cos(), w.sin());
                let num = (c - e).hypot(s);
                let den = (c - e + g).hypot(s);
                assert!(
                    num / den <= bound,
                    "b {b}, w Ts {w}: {} above {bound}",
                    num / den
                );
                worst = worst.max(num / den);
            }
        }
        // The float search finds the closed form's peak (at b = 30, z = -1: about 3.96).
        assert!(
            (worst - r.found).abs() < 1e-9 * worst,
            "{worst} vs {}",
            r.found
        );
    }
}
