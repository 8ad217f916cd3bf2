//! Stability of the real loop: closed-loop poles in continuous time and sampled data, the stable
//! range of b, robust stability over an uncertainty box (vertices and a dense grid), Kharitonov's
//! theorem on the paper's interval polynomial, two-parameter stability maps, and a practical robust
//! design search.
//!
//! Everything here is for the linearised loop: b constant, no dead-zone, no limits.

use super::poly;
use crate::control::controller::{ControllerSpec, Observer};
use crate::control::linear::{self, LinearSystem};
pub use crate::model::uncertainty::{Distribution, Interval, ParameterBox, PlantPoint};
use nalgebra::Complex;
use serde::Serialize;

/// Poles and margins of one loop.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LoopPoles {
    /// Continuous-time closed-loop poles [rad/s], as [re, im].
    pub continuous: Vec<[f64; 2]>,
    /// Estimated absolute error of each continuous pole [rad/s] ([`crate::base::spectrum::Spectrum`]).
    pub continuous_uncertainty: Vec<f64>,
    /// Sampled-data closed-loop poles (z-plane), as [re, im].
    pub sampled: Vec<[f64; 2]>,
    /// Estimated absolute error of each sampled pole (z-plane).
    pub sampled_uncertainty: Vec<f64>,
    /// Largest real part of the continuous poles [rad/s] (< 0: stable).
    pub max_real_continuous: f64,
    /// Largest |z| of the sampled poles (< 1: stable).
    pub max_abs_sampled: f64,
    /// The continuous verdict cannot flip within the poles' estimated errors.
    pub continuous_verdict_trusted: bool,
    /// The sampled verdict cannot flip within the poles' estimated errors.
    pub sampled_verdict_trusted: bool,
}

fn pairs(v: &[Complex<f64>]) -> Vec<[f64; 2]> {
    v.iter().map(|z| [z.re, z.im]).collect()
}

/// Eigenvalues of a loop matrix (balanced); `None` when the matrix is not finite.
fn eigs(sys: &LinearSystem) -> Option<Vec<Complex<f64>>> {
    crate::base::spectrum::eigenvalues(&sys.a)
}

/// Largest real part of the continuous loop's poles (+infinity when they cannot be computed, so
/// that such a loop is never called stable).
pub fn continuous_margin(a: &[f64], b: f64, spec: &ControllerSpec) -> f64 {
    eigs(&linear::continuous_loop(a, b, spec)).map_or(f64::INFINITY, |e| {
        e.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max)
    })
}

/// Largest |z| of the sampled loop's poles at `ts` (+infinity when they cannot be computed).
pub fn sampled_margin(a: &[f64], b: f64, spec: &ControllerSpec, ts: f64) -> f64 {
    eigs(&linear::sampled_loop(a, b, spec, ts)).map_or(f64::INFINITY, |e| {
        e.iter().map(|z| z.norm()).fold(0.0, f64::max)
    })
}

/// Both loops' poles for one plant, with error estimates. Continuous poles are sorted by
/// decreasing real part, sampled ones by decreasing |z|.
pub fn loop_poles(a: &[f64], b: f64, spec: &ControllerSpec, ts: f64) -> LoopPoles {
    let nan = |dim: usize| crate::base::spectrum::Spectrum {
        values: vec![Complex::new(f64::NAN, f64::NAN); dim],
        uncertainty: vec![f64::INFINITY; dim],
    };
    let cs = linear::continuous_loop(a, b, spec);
    let c = crate::base::spectrum::spectrum(&cs.a).unwrap_or_else(|| nan(cs.a.nrows()));
    let ss = linear::sampled_loop(a, b, spec, ts);
    let mut s = crate::base::spectrum::spectrum(&ss.a).unwrap_or_else(|| nan(ss.a.nrows()));
    let mut order: Vec<usize> = (0..s.values.len()).collect();
    order.sort_by(|&i, &j| {
        let (x, y) = (s.values[i], s.values[j]);
        y.norm().total_cmp(&x.norm()).then(y.im.total_cmp(&x.im))
    });
    s = crate::base::spectrum::Spectrum {
        values: order.iter().map(|&i| s.values[i]).collect(),
        uncertainty: order.iter().map(|&i| s.uncertainty[i]).collect(),
    };
    let nan_to_inf = |x: f64| if x.is_nan() { f64::INFINITY } else { x };
    let max_real = nan_to_inf(
        c.values
            .iter()
            .map(|z| z.re)
            .fold(f64::NEG_INFINITY, f64::max),
    );
    let max_abs = nan_to_inf(s.values.iter().map(|z| z.norm()).fold(0.0, f64::max));
    // A verdict is trusted when no pole's error disc reaches across the boundary.
    let c_trusted = c
        .values
        .iter()
        .zip(&c.uncertainty)
        .all(|(z, u)| z.re.abs() > *u);
    let s_trusted = s
        .values
        .iter()
        .zip(&s.uncertainty)
        .all(|(z, u)| (z.norm() - 1.0).abs() > *u);
    LoopPoles {
        max_real_continuous: max_real,
        max_abs_sampled: max_abs,
        continuous: pairs(&c.values),
        continuous_uncertainty: c.uncertainty,
        sampled: pairs(&s.values),
        sampled_uncertainty: s.uncertainty,
        continuous_verdict_trusted: c_trusted,
        sampled_verdict_trusted: s_trusted,
    }
}

/// Poles of the ESO error dynamics `A_m - L C` (eq. 20) [rad/s].
pub fn observer_poles(spec: &ControllerSpec) -> Vec<[f64; 2]> {
    let (alpha, l) = linear::coefficients(spec);
    let n = alpha.len();
    let m = nalgebra::DMatrix::from_fn(n + 1, n + 1, |i, j| {
        let mut v = if j == i + 1 { 1.0 } else { 0.0 };
        if i == n - 1 && j < n {
            v -= alpha[j];
        }
        if j == 0 {
            v -= l[i];
        }
        v
    });
    let e = crate::base::spectrum::eigenvalues(&m)
        .unwrap_or_else(|| vec![Complex::new(f64::NAN, f64::NAN); n + 1]);
    pairs(&e)
}

/// The connected stable range `[lo, hi]` of a scalar parameter around `nominal` (> 0, stable),
/// each end found by bisection in log space to `rel_tol` relative. An end is 0 or infinity when
/// the loop stays stable down to `nominal * 1e-9` or up to `nominal * 1e9`. `None` when the
/// nominal point is itself unstable.
pub fn stable_range(
    nominal: f64,
    rel_tol: f64,
    stable: impl Fn(f64) -> bool,
) -> Option<(f64, f64)> {
    if !stable(nominal) {
        return None;
    }
    let edge = |up: bool| -> f64 {
        let step: f64 = if up { 2.0 } else { 0.5 };
        let (mut good, mut bad) = (nominal, nominal * step);
        while stable(bad) {
            good = bad;
            bad *= step;
            if !(1e-9..=1e9).contains(&(bad / nominal)) {
                return if up { f64::INFINITY } else { 0.0 };
            }
        }
        while (bad / good - 1.0).abs() > rel_tol {
            let mid = (good * bad).sqrt();
            if stable(mid) {
                good = mid;
            } else {
                bad = mid;
            }
        }
        good
    };
    Some((edge(false), edge(true)))
}

/// [`stable_range`] for a nominal value of either sign: the range is searched in |x| with the
/// sign of `nominal` kept, and returned as `[lo, hi]` with `lo < hi` (for a negative nominal,
/// `[-|hi|, -|lo|]`: the mirror of the positive case).
pub fn stable_range_signed(
    nominal: f64,
    rel_tol: f64,
    stable: impl Fn(f64) -> bool,
) -> Option<[f64; 2]> {
    let sign = if nominal < 0.0 { -1.0 } else { 1.0 };
    let (lo, hi) = stable_range(nominal.abs(), rel_tol, |m| stable(sign * m))?;
    Some(if sign > 0.0 {
        [lo, hi]
    } else {
        // 0 - lo: an end at 0 stays +0, never -0.
        [-hi, 0.0 - lo]
    })
}

/// Kharitonov's theorem for `sum [lo_i, hi_i] s^i` (ascending; the leading interval must not
/// contain 0): the four polynomials and whether all are Hurwitz (then, and only then, every member
/// of the family is).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Kharitonov {
    /// The four Kharitonov polynomials, ascending coefficients.
    pub polynomials: Vec<Vec<f64>>,
    /// Each one Hurwitz?
    pub hurwitz: Vec<bool>,
    /// The whole interval family is Hurwitz.
    pub robustly_stable: bool,
}

/// Applies Kharitonov's theorem.
pub fn kharitonov(lo: &[f64], hi: &[f64]) -> Kharitonov {
    // Patterns over i mod 4 (ascending powers): K1 = (l, l, h, h), K2 = (h, h, l, l),
    // K3 = (l, h, h, l), K4 = (h, l, l, h).
    const PAT: [[bool; 4]; 4] = [
        [false, false, true, true],
        [true, true, false, false],
        [false, true, true, false],
        [true, false, false, true],
    ];
    let polynomials: Vec<Vec<f64>> = PAT
        .iter()
        .map(|p| {
            (0..lo.len())
                .map(|i| if p[i % 4] { hi[i] } else { lo[i] })
                .collect()
        })
        .collect();
    let hurwitz: Vec<bool> = polynomials.iter().map(|c| poly::is_hurwitz(c)).collect();
    Kharitonov {
        robustly_stable: hurwitz.iter().all(|&h| h),
        polynomials,
        hurwitz,
    }
}

/// Coefficient intervals of the paper's P(s) (eq. 30) over the box, with c0 in `[c0_lo, c0_hi]`.
pub fn paper_interval_polynomial(
    bx: &ParameterBox,
    k0: f64,
    gamma: f64,
    c0: (f64, f64),
) -> (Vec<f64>, Vec<f64>) {
    let n = bx.a.len();
    let q = poly::binomial(gamma, n);
    // c0 beta b = c0 K0 |b| > 0 for b of the known sign.
    let bl = bx.b.lo.abs().min(bx.b.hi.abs());
    let bh = bx.b.lo.abs().max(bx.b.hi.abs());
    let (g_lo, g_hi) = (c0.0 * k0 * bl, c0.1 * k0 * bh);
    let mut lo = vec![0.0; n + 2];
    let mut hi = vec![0.0; n + 2];
    lo[n + 1] = 1.0;
    hi[n + 1] = 1.0;
    for k in 0..=n {
        let (al, ah) = if k >= 1 {
            (bx.a[k - 1].lo, bx.a[k - 1].hi)
        } else {
            (0.0, 0.0)
        };
        lo[k] = al + g_lo * q[k];
        hi[k] = ah + g_hi * q[k];
    }
    (lo, hi)
}

/// Result of a robust-stability check over a box.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Robust {
    /// Stable at every point checked, continuous-time loop.
    pub stable_continuous: bool,
    /// Stable at every point checked, sampled-data loop.
    pub stable_sampled: bool,
    /// Worst continuous margin (largest real part) [rad/s] and where.
    pub worst_continuous: f64,
    /// Plant where the continuous margin is worst.
    pub worst_continuous_point: PlantPoint,
    /// Worst sampled margin (largest |z|) and where.
    pub worst_sampled: f64,
    /// Plant where the sampled margin is worst.
    pub worst_sampled_point: PlantPoint,
    /// Points checked (for a box: the 2^(n+1) vertices and a grid of `grid^(n+1)`).
    pub points_checked: usize,
}

/// Checks every vertex of the box and a `grid^(n+1)` grid (`grid >= 2`; 0 for vertices only).
pub fn robust_check(bx: &ParameterBox, spec: &ControllerSpec, ts: f64, grid: usize) -> Robust {
    robust_check_points(&box_points(bx, grid), spec, ts)
}

/// The vertices of the box and a `grid^(n+1)` grid (`grid >= 2`; 0 for vertices only), as plants.
pub fn box_points(bx: &ParameterBox, grid: usize) -> Vec<PlantPoint> {
    let dims = bx.a.len() + 1;
    let interval = |d: usize| if d < bx.a.len() { bx.a[d] } else { bx.b };
    let mut points: Vec<Vec<f64>> = Vec::new();
    for v in 0..(1usize << dims) {
        points.push(
            (0..dims)
                .map(|d| interval(d).at(((v >> d) & 1) as f64))
                .collect(),
        );
    }
    if grid >= 2 {
        let total = grid.pow(dims as u32);
        for idx in 0..total {
            let mut r = idx;
            points.push(
                (0..dims)
                    .map(|d| {
                        let i = r % grid;
                        r /= grid;
                        interval(d).at(i as f64 / (grid - 1) as f64)
                    })
                    .collect(),
            );
        }
    }
    let points: Vec<PlantPoint> = points
        .into_iter()
        .map(|p| PlantPoint {
            b: p[dims - 1],
            a: p[..dims - 1].to_vec(),
        })
        .collect();
    points
}

/// Checks the continuous and sampled-data loops at each of `points` (for instance physical
/// parameter sets mapped to a and b).
pub fn robust_check_points(points: &[PlantPoint], spec: &ControllerSpec, ts: f64) -> Robust {
    robust_check_points_progress(points, spec, ts, &|_| {})
}

/// [`robust_check_points`], calling `progress(done)` every 256 points.
pub fn robust_check_points_progress(
    points: &[PlantPoint],
    spec: &ControllerSpec,
    ts: f64,
    progress: &dyn Fn(usize),
) -> Robust {
    let mut out = Robust {
        stable_continuous: true,
        stable_sampled: true,
        worst_continuous: f64::NEG_INFINITY,
        worst_continuous_point: PlantPoint { a: vec![], b: 0.0 },
        worst_sampled: 0.0,
        worst_sampled_point: PlantPoint { a: vec![], b: 0.0 },
        points_checked: points.len(),
    };
    for (k, p) in points.iter().enumerate() {
        if k % 256 == 0 {
            progress(k);
        }
        let (a, b) = (&p.a[..], p.b);
        let c = continuous_margin(a, b, spec);
        let s = sampled_margin(a, b, spec, ts);
        if c > out.worst_continuous {
            out.worst_continuous = c;
            out.worst_continuous_point = PlantPoint { a: a.to_vec(), b };
        }
        if s > out.worst_sampled {
            out.worst_sampled = s;
            out.worst_sampled_point = PlantPoint { a: a.to_vec(), b };
        }
    }
    out.stable_continuous = out.worst_continuous < 0.0;
    out.stable_sampled = out.worst_sampled < 1.0;
    out
}

/// A parameter a stability map can vary.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapParam {
    /// Plant gain b.
    B,
    /// Output gain K0.
    K0,
    /// Observer bandwidth w0 (gains placed).
    W0,
    /// Filter pole gamma.
    Gamma,
}

impl MapParam {
    /// Parses `b`, `k0`, `w0`, `gamma`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "b" => Some(MapParam::B),
            "k0" => Some(MapParam::K0),
            "w0" => Some(MapParam::W0),
            "gamma" => Some(MapParam::Gamma),
            _ => None,
        }
    }

    /// Axis label with unit.
    pub fn label(&self) -> &'static str {
        match self {
            MapParam::B => "|b| [m/(s^3 V)]",
            MapParam::K0 => "K0 [V/m]",
            MapParam::W0 => "w0 [rad/s]",
            MapParam::Gamma => "gamma [rad/s]",
        }
    }

    fn apply(&self, v: f64, b: &mut f64, spec: &mut ControllerSpec) {
        match self {
            // The map's axis is |b|; b keeps the sign of the scenario's b.
            MapParam::B => *b = v.copysign(*b),
            MapParam::K0 => spec.k0 = v,
            MapParam::W0 => spec.observer = Observer::Bandwidth(v),
            MapParam::Gamma => spec.gamma = v,
        }
    }
}

/// A stability map: the sampled-data margin `max |z|` on a log-spaced grid of two parameters.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StabilityMap {
    /// X values.
    pub x: Vec<f64>,
    /// Y values.
    pub y: Vec<f64>,
    /// `margin[j][i]` = largest |z| at (x[i], y[j]) (< 1 stable).
    pub margin: Vec<Vec<f64>>,
}

/// Computes a map over `px` in `[x0, x1]` and `py` in `[y0, y1]`, `res` points each (log-spaced).
#[allow(clippy::too_many_arguments)]
pub fn stability_map(
    a: &[f64],
    b: f64,
    spec: &ControllerSpec,
    ts: f64,
    px: MapParam,
    (x0, x1): (f64, f64),
    py: MapParam,
    (y0, y1): (f64, f64),
    res: usize,
) -> StabilityMap {
    let x = crate::base::grid::logspace(x0, x1, res);
    let y = crate::base::grid::logspace(y0, y1, res);
    let margin = y
        .iter()
        .map(|&yv| {
            x.iter()
                .map(|&xv| {
                    let (mut bb, mut s) = (b, spec.clone());
                    px.apply(xv, &mut bb, &mut s);
                    py.apply(yv, &mut bb, &mut s);
                    sampled_margin(a, bb, &s, ts)
                })
                .collect()
        })
        .collect();
    StabilityMap { x, y, margin }
}

/// RMS tracking error [m] of the sampled-data linearised loop of `plant` under `spec` for the
/// reference samples `r` (one per sample of `ts`), from rest.
pub fn nominal_rms(plant: &PlantPoint, spec: &ControllerSpec, ts: f64, r: &[f64]) -> f64 {
    let sys = linear::sampled_loop(&plant.a, plant.b, spec, ts);
    let y = linear::discrete_response(&sys, |i| r[i], r.len());
    let e2: f64 = y.iter().zip(r).map(|(y, r)| (y - r) * (y - r)).sum();
    (e2 / r.len().max(1) as f64).sqrt()
}

/// Options of the practical robust design search.
#[derive(Clone, Debug, PartialEq)]
pub struct PracticalOptions {
    /// Sample time [s].
    pub ts: f64,
    /// Required decay rate: every sampled pole inside `|z| <= exp(-sigma ts)` over the box [1/s].
    pub sigma: f64,
    /// Grid points per parameter for the final robust verification.
    pub grid: usize,
}

/// The design found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Practical {
    /// Filter pole [rad/s].
    pub gamma: f64,
    /// Output gain K0.
    pub k0: f64,
    /// Observer bandwidth [rad/s].
    pub w0: f64,
    /// Objective: RMS tracking error of the nominal linearised loop on the reference [m].
    pub rms_error_nominal: f64,
    /// Worst sampled |z| over vertices and grid.
    pub worst_abs_z: f64,
    /// Candidates evaluated.
    pub candidates: usize,
}

/// Searches K0, gamma and w0 for the smallest RMS tracking error of `reference` on the nominal
/// linearised plant, subject to sampled-data robust stability with decay rate `sigma` over the box
/// (vertices and the plants `extra` during the search; vertices, `extra` and a dense grid for the
/// design returned). A coarse log-spaced grid is followed by a coordinate pattern search around
/// the best feasible point.
pub fn practical_design(
    nominal: &PlantPoint,
    bx: &ParameterBox,
    base: &ControllerSpec,
    reference: &crate::model::reference::Reference,
    horizon: f64,
    opt: &PracticalOptions,
    extra: &[PlantPoint],
) -> Option<Practical> {
    let n = nominal.a.len();
    let ts = opt.ts;
    let zmax = (-opt.sigma * ts).exp();
    let steps = (horizon / ts).round() as usize;
    let r: Vec<f64> = (0..steps).map(|k| reference.value(k as f64 * ts)).collect();
    let mut count = 0usize;
    let spec_of = |g: f64, k: f64, w: f64| {
        let mut s = base.clone();
        s.gamma = g;
        s.k0 = k;
        s.observer = Observer::Bandwidth(w);
        s
    };
    let mut eval = |g: f64, k: f64, w: f64| -> Option<f64> {
        count += 1;
        if g <= n as f64 * 0.5 || k <= 0.0 || w <= 0.0 {
            return None;
        }
        let s = spec_of(g, k, w);
        let rb = robust_check(bx, &s, ts, 0);
        if rb.worst_sampled > zmax
            || extra
                .iter()
                .any(|p| sampled_margin(&p.a, p.b, &s, ts) > zmax)
        {
            return None;
        }
        Some(nominal_rms(nominal, &s, ts, &r))
    };
    let mut best: Option<(f64, f64, f64, f64)> = None;
    let gammas =
        crate::base::grid::logspace(n as f64 + 0.5, (0.3 / ts).max(2.0 * n as f64 + 1.0), 8);
    let k0s = crate::base::grid::logspace(0.05, 200.0, 10);
    let w0s = crate::base::grid::logspace(10.0, 0.6 / ts, 9);
    for &g in &gammas {
        for &k in &k0s {
            for &w in &w0s {
                if let Some(j) = eval(g, k, w) {
                    if best.is_none_or(|b| j < b.3) {
                        best = Some((g, k, w, j));
                    }
                }
            }
        }
    }
    let (mut g, mut k, mut w, mut j) = best?;
    let mut step = 1.5f64;
    while step > 1.01 {
        let mut improved = false;
        for (dg, dk, dw) in [
            (step, 1.0, 1.0),
            (1.0 / step, 1.0, 1.0),
            (1.0, step, 1.0),
            (1.0, 1.0 / step, 1.0),
            (1.0, 1.0, step),
            (1.0, 1.0, 1.0 / step),
        ] {
            if let Some(jj) = eval(g * dg, k * dk, w * dw) {
                if jj < j {
                    (g, k, w, j) = (g * dg, k * dk, w * dw, jj);
                    improved = true;
                }
            }
        }
        if !improved {
            step = step.sqrt();
        }
    }
    // Final verification on the dense grid; back off K0 until it holds.
    let mut s = spec_of(g, k, w);
    let worst = |s: &ControllerSpec| {
        extra
            .iter()
            .map(|p| sampled_margin(&p.a, p.b, s, ts))
            .fold(robust_check(bx, s, ts, opt.grid).worst_sampled, f64::max)
    };
    let mut rb = worst(&s);
    while rb > zmax && s.k0 > 1e-6 {
        s.k0 *= 0.9;
        rb = worst(&s);
        j = nominal_rms(nominal, &s, ts, &r);
    }
    Some(Practical {
        gamma: s.gamma,
        k0: s.k0,
        w0: w,
        rms_error_nominal: j,
        worst_abs_z: rb,
        candidates: count,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bisection recovers the Routh-Hurwitz boundary of s^3 + 3 s^2 + 2 s + K (0 < K < 6) to 1e-6.
    #[test]
    fn stable_range_recovers_routh_boundary() {
        let (lo, hi) = stable_range(1.0, 1e-7, |k| poly::is_hurwitz(&[k, 2.0, 3.0, 1.0])).unwrap();
        assert_eq!(lo, 0.0, "stable down to K -> 0+");
        assert!((hi - 6.0).abs() / 6.0 < 1e-6, "upper end {hi}");
        // A range closed on both sides: K (s + 1)^2 + s^3 - s... use s^2 + (K - 1) s + (4 - K):
        // stable for 1 < K < 4.
        let (lo, hi) =
            stable_range(2.0, 1e-8, |k| poly::is_hurwitz(&[4.0 - k, k - 1.0, 1.0])).unwrap();
        assert!(
            (lo - 1.0).abs() < 1e-6 && (hi - 4.0).abs() / 4.0 < 1e-6,
            "[{lo}, {hi}]"
        );
        assert!(stable_range(5.0, 1e-6, |k| poly::is_hurwitz(&[4.0 - k, k - 1.0, 1.0])).is_none());
    }

    /// Kharitonov on a textbook family: s^3 + [3, 4] s^2 + [2, 3] s + [1, 5] is robustly stable
    /// (the worst corner 3 * 2 > 5 still holds), while [1, 7] in the constant term is not (3 * 2 < 7).
    #[test]
    fn kharitonov_textbook_verdicts() {
        let k = kharitonov(&[1.0, 2.0, 3.0, 1.0], &[5.0, 3.0, 4.0, 1.0]);
        assert!(k.robustly_stable, "{k:?}");
        let k = kharitonov(&[1.0, 2.0, 3.0, 1.0], &[7.0, 3.0, 4.0, 1.0]);
        assert!(!k.robustly_stable);
        assert_eq!(
            k.hurwitz.iter().filter(|h| !**h).count(),
            1,
            "only the (h, l, l, h) polynomial fails"
        );
    }

    /// Independent of the Routh test inside `kharitonov`: the four patterns by hand on six
    /// coefficients, 500 seeded members of a robustly stable box all with roots in the open left
    /// half-plane (by the companion matrix's eigenvalues), and the failing corner of an unstable
    /// box with a root in the right half-plane.
    #[test]
    fn kharitonov_patterns_and_members() {
        let (l, h) = (
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            [10.0, 20.0, 30.0, 40.0, 50.0, 60.0],
        );
        let k = kharitonov(&l, &h);
        assert_eq!(k.polynomials[0], vec![1.0, 2.0, 30.0, 40.0, 5.0, 6.0]);
        assert_eq!(k.polynomials[1], vec![10.0, 20.0, 3.0, 4.0, 50.0, 60.0]);
        assert_eq!(k.polynomials[2], vec![1.0, 20.0, 30.0, 4.0, 5.0, 60.0]);
        assert_eq!(k.polynomials[3], vec![10.0, 2.0, 3.0, 40.0, 50.0, 6.0]);
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let (lo, hi) = ([1.0, 2.0, 3.0, 1.0], [5.0, 3.0, 4.0, 1.0]);
        assert!(kharitonov(&lo, &hi).robustly_stable);
        for _ in 0..500 {
            let c: Vec<f64> = (0..4).map(|i| rng.gen_range(lo[i]..=hi[i])).collect();
            let max_re = poly::roots(&c)
                .iter()
                .map(|z| z.re)
                .fold(f64::MIN, f64::max);
            assert!(max_re < 0.0, "{c:?}: max Re {max_re}");
        }
        let bad = kharitonov(&lo, &[7.0, 3.0, 4.0, 1.0]);
        let corner = &bad.polynomials[bad.hurwitz.iter().position(|h| !h).unwrap()];
        let max_re = poly::roots(corner)
            .iter()
            .map(|z| z.re)
            .fold(f64::MIN, f64::max);
        assert!(max_re > 0.0, "{corner:?}: max Re {max_re}");
    }
}
