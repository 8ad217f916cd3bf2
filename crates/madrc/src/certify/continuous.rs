//! The continuous-time loop (eq. 1 with the modified ADRC's eqs. 7, 9, 18 and 21 unsampled)
//! proven Hurwitz over the box.
//!
//! With the controller `u = K(s) y`, `K = N_k / D_k` (exact rationals of its float matrices) and
//! `P(s) = s^n + a(n-1) s^(n-1) + .. + a0`, the characteristic polynomial is
//! `chi(s) = P(s) D_k(s) - b N_k(s)`: affine in (a, b) at every fixed s. Zero exclusion on the
//! imaginary axis over the box, in two charts (`s = i Omega t` and, through `w = 1/s`, the reversed
//! polynomial at `s = i Omega / t`, t in [0, 1]), and at the box's centre the argument of
//! `chi(i w)` rising by `N pi/2` from w = 0 to infinity (Mikhailov's criterion), prove every plant
//! of the box stable, by the same continuity argument as the sampled loop's.

use super::exact::{enclose, rational, transfer};
use super::interval::{horner, Cx, Iv};
use super::search::centre;
use super::{arg_sum, bisect, ControllerMatrices, Params};
use nalgebra::DMatrix;
use num_rational::BigRational;

/// A continuous controller `x' = A x + B y`, `u = C x + D y` and its polynomials.
#[derive(Clone, Debug)]
pub struct ContinuousLoop {
    n: usize,
    m: usize,
    den_k: Vec<Iv>,
    num_k: Vec<Iv>,
    omega: f64,
    ctrl: ControllerMatrices,
}

/// The result over a box.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ContinuousOutcome {
    /// `"certified"`, `"counterexample"` or `"undecided"`.
    pub verdict: &'static str,
    /// A plant of the box (its coordinates) with a pole in the closed right half-plane, and that
    /// pole's real part [1/s].
    pub counterexample: Option<(Vec<f64>, f64)>,
    /// The largest real part the float search found [1/s].
    pub worst_real_part: f64,
    /// Sub-boxes examined.
    pub boxes: usize,
}

impl ContinuousLoop {
    /// The loop of the controller `ctrl` (continuous matrices) with plants of order `n`.
    pub fn new(ctrl: &ControllerMatrices, n: usize) -> ContinuousLoop {
        let m = ctrl.order();
        let a: Vec<Vec<BigRational>> = ctrl
            .a
            .iter()
            .map(|r| r.iter().map(|&x| rational(x)).collect())
            .collect();
        let b: Vec<BigRational> = ctrl.b.iter().map(|&x| rational(x)).collect();
        let c: Vec<BigRational> = ctrl.c.iter().map(|&x| rational(x)).collect();
        let (den, num) = transfer(&a, &b, &c, &rational(ctrl.d));
        // The frequency scale: a power of two near the controller's root scale.
        let d0 = den.first().map(enclose).map_or(1.0, |x| x.mag()).max(1.0);
        let omega = 2f64.powi((d0.log2() / m.max(1) as f64).round() as i32);
        ContinuousLoop {
            n,
            m,
            den_k: den.iter().map(enclose).collect(),
            num_k: num.iter().map(enclose).collect(),
            omega,
            ctrl: ctrl.clone(),
        }
    }

    /// `chi` over the plants `(a, b)` on `chart` for t in [t0, t1]: chart 0 is `chi(i Omega t)`,
    /// chart 1 the reversed `w^N chi(1/w)` at `w = -i t / Omega`.
    pub fn chi(&self, a: &[Iv], b: Iv, chart: usize, t0: f64, t1: f64) -> Cx {
        let n = self.n;
        let t = Iv::new(t0, t1);
        if chart == 0 {
            let s = Cx::new(Iv::ZERO, t.scale(self.omega));
            // P(s) = s^n + sum a_i s^i.
            let mut p: Vec<Iv> = a.to_vec();
            p.push(Iv::ONE);
            horner(&p, s) * horner(&self.den_k, s) - horner(&self.num_k, s).scale(b)
        } else {
            let w = Cx::new(Iv::ZERO, -t.scale(1.0 / self.omega));
            // w^n P(1/w) = 1 + sum a_i w^(n-i); w^m D_k(1/w); w^m N_k(1/w).
            let mut p = vec![Iv::ZERO; n + 1];
            p[0] = Iv::ONE;
            for (i, ai) in a.iter().enumerate() {
                p[n - i] = *ai;
            }
            let rev = |c: &[Iv]| -> Vec<Iv> {
                let mut r = vec![Iv::ZERO; self.m + 1];
                for (k, x) in c.iter().enumerate() {
                    r[self.m - k] = *x;
                }
                r
            };
            let mut wn = Cx::real(Iv::ONE);
            for _ in 0..n {
                wn = wn * w;
            }
            horner(&p, w) * horner(&rev(&self.den_k), w)
                - (wn * horner(&rev(&self.num_k), w)).scale(b)
        }
    }

    /// The largest real part of the loop's poles at the plant `(a, b)` (floats).
    pub fn max_real_part(&self, a: &[f64], b: f64) -> f64 {
        let (n, m) = (self.n, self.m);
        let mut mat = DMatrix::zeros(n + m, n + m);
        for i in 0..n - 1 {
            mat[(i, i + 1)] = 1.0;
        }
        for j in 0..n {
            mat[(n - 1, j)] = -a[j];
        }
        mat[(n - 1, 0)] += b * self.ctrl.d;
        for j in 0..m {
            mat[(n - 1, n + j)] = b * self.ctrl.c[j];
        }
        for i in 0..m {
            mat[(n + i, 0)] = self.ctrl.b[i];
            for j in 0..m {
                mat[(n + i, n + j)] = self.ctrl.a[i][j];
            }
        }
        crate::base::spectrum::eigenvalues(&mat).map_or(f64::INFINITY, |e| {
            e.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max)
        })
    }
}

fn cover(f: impl Fn(f64, f64) -> Cx) -> Option<Vec<f64>> {
    super::cover(f)
}

/// Certifies the continuous loop of `ctrl` Hurwitz over `bounds` of `params`, within
/// `max_boxes` sub-boxes.
pub fn certify_continuous(
    ctrl: &ControllerMatrices,
    params: &Params,
    bounds: &[[f64; 2]],
    max_boxes: usize,
) -> ContinuousOutcome {
    let lp = ContinuousLoop::new(ctrl, params.order());
    let re = |p: &[f64]| {
        let (a, b) = params.plant_at(p);
        let r = lp.max_real_part(&a, b);
        if r.is_nan() {
            f64::INFINITY
        } else {
            r
        }
    };
    // Corners and the centre first.
    let d = bounds.len();
    let mut worst = (Vec::new(), f64::NEG_INFINITY);
    for idx in 0..(1usize << d.min(12)) {
        let p: Vec<f64> = (0..d).map(|i| bounds[i][(idx >> i) & 1]).collect();
        let r = re(&p);
        if r > worst.1 {
            worst = (p, r);
        }
    }
    let c: Vec<f64> = bounds.iter().map(|b| 0.5 * (b[0] + b[1])).collect();
    let rc = re(&c);
    if rc > worst.1 {
        worst = (c.clone(), rc);
    }
    let outcome = |verdict, counterexample, boxes| ContinuousOutcome {
        verdict,
        counterexample,
        worst_real_part: worst.1,
        boxes,
    };
    if worst.1 >= 0.0 {
        return outcome("counterexample", Some(worst.clone()), 0);
    }
    // All n + m zeros in the open left half-plane at the centre.
    let ci: Vec<Iv> = c.iter().map(|&x| Iv::point(x)).collect();
    let (a, b) = params.plant_of(&ci);
    let at = |a: &[Iv], b: Iv| -> Option<[Vec<f64>; 2]> {
        Some([
            cover(|t0, t1| lp.chi(a, b, 0, t0, t1))?,
            cover(|t0, t1| lp.chi(a, b, 1, t0, t1))?,
        ])
    };
    // Mikhailov: the argument rises by N pi/2 along 0 <= w < infinity; the sum is a multiple of
    // pi/2 within its slack.
    let centred = at(&a, b).and_then(|part| {
        arg_sum(|ch, t0, t1| lp.chi(&a, b, ch, t0, t1), &part)
            .ok()
            .map(|(total, slack)| {
                (
                    total / std::f64::consts::FRAC_PI_2,
                    slack / std::f64::consts::FRAC_PI_2,
                )
            })
    });
    match centred {
        Some((k, s)) if (k - (lp.n + lp.m) as f64).abs() + s < 0.5 => {}
        _ => return outcome("undecided", None, 0),
    }
    let root: Vec<Iv> = bounds.iter().map(|b| Iv::new(b[0], b[1])).collect();
    let full: Vec<f64> = bounds.iter().map(|b| b[1] - b[0]).collect();
    let mut queue = std::collections::VecDeque::from([root]);
    let mut boxes = 0;
    while let Some(bx) = queue.pop_front() {
        boxes += 1;
        let (a, b) = params.plant_of(&bx);
        if at(&a, b).is_some() {
            continue;
        }
        let cen = centre(&bx);
        let r = re(&cen);
        if r >= 0.0 {
            return outcome("counterexample", Some((cen, r)), boxes);
        }
        let Some((_, _, lo, hi)) = bisect(&bx, &full) else {
            return outcome("undecided", None, boxes);
        };
        if boxes + queue.len() + 2 > max_boxes {
            return outcome("undecided", None, boxes);
        }
        queue.push_back(lo);
        queue.push_back(hi);
    }
    outcome("certified", None, boxes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y' + a0 y = b u under the integral controller u = -k x, x' = y (K(s) = -k/s): chi =
    /// s^2 + a0 s + b k, Hurwitz for every a0 > 0, b k > 0; with a0 in [-2, -1] never.
    #[test]
    fn an_integral_loop_has_its_routh_verdict() {
        let ctrl = ControllerMatrices {
            a: vec![vec![0.0]],
            b: vec![1.0],
            c: vec![-3.0],
            d: 0.0,
        };
        let params = Params::Plant { order: 1 };
        let o = certify_continuous(&ctrl, &params, &[[1.0, 50.0], [0.5, 20.0]], 10_000);
        assert_eq!(o.verdict, "certified", "{o:?}");
        let o = certify_continuous(&ctrl, &params, &[[-2.0, -1.0], [0.5, 20.0]], 10_000);
        assert_eq!(o.verdict, "counterexample");
        // Routh: a0 = 0.1 > 0 is still stable, a0 in [-0.1, 0.1] reaches the boundary.
        let o = certify_continuous(&ctrl, &params, &[[-0.1, 0.1], [1.0, 2.0]], 10_000);
        assert_eq!(o.verdict, "counterexample");
    }
}
