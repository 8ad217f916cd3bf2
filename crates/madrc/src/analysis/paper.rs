//! The paper's design procedure and stability analysis (section 5), evaluated numerically.

use super::poly;
use crate::control::controller::{ControllerSpec, Observer};
use madrc_core::{Discretization, Limits};
use nalgebra::Complex;
use serde::{Deserialize, Serialize};

/// Inputs of Algorithm 1 (a `BOUNDS.toml` file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Plant order n.
    pub order: usize,
    /// H > |h(t)| (eq. 4) [units of y^(n)].
    #[serde(default)]
    pub h_max: f64,
    /// D > |d(t)| (eq. 4) [units of y^(n)].
    #[serde(default)]
    pub d_max: f64,
    /// H_bar > |h'(t)| (eq. 4) [units of y^(n) per s].
    #[serde(default)]
    pub h_rate_max: f64,
    /// D_bar > |d'(t)| (eq. 4) [units of y^(n) per s].
    #[serde(default)]
    pub d_rate_max: f64,
    /// a_M > |a_i| (eq. 5).
    pub a_max: f64,
    /// b_m < |b| (eq. 6).
    pub b_min: f64,
    /// sign(b), +1 or -1 (Assumption 3).
    pub b_sign: f64,
    /// Upper bound of |b|, used only by the practical design's box; default 4 b_min.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_max: Option<f64>,
    /// Filter pole gamma [rad/s]; default 5 n (15 for n = 3, the paper's choice). Must exceed n.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f64>,
    /// Free constant l0 > 1 of eq. (31); default: 1.1 times the smallest value step 3 allows.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub l0: Option<f64>,
    /// Analysis constant c0 in ]0, 1[ (eq. 26); default 0.5 (Remark 3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c0: Option<f64>,
    /// w0 = w0_factor w_c; default 10 (the paper's "w0 > 10 w_c" taken at its boundary).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w0_factor: Option<f64>,
    /// Sample time for the discrete design [s]; default 1e-3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ts: Option<f64>,
}

/// Every value Algorithm 1 computes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Algorithm1 {
    /// Plant order n.
    pub order: usize,
    /// Filter pole gamma [rad/s] (Filter Q0, step 1).
    pub gamma: f64,
    /// Filter coefficients alpha (eq. 10).
    pub alpha: Vec<f64>,
    /// Largest speed w_c = max(H_bar, D_bar, 5 gamma) [rad/s] (ESO step 2).
    pub w_c: f64,
    /// Observer bandwidth w0 [rad/s] (ESO step 3).
    pub w0: f64,
    /// ESO gains L for A_m as written (ESO step 4).
    pub observer_gains: Vec<f64>,
    /// c0 (gain step 2).
    pub c0: f64,
    /// Lower limit of K0 from step 3: 20 gamma a_M / (n b_m).
    pub k0_min: f64,
    /// l0 (eq. 31).
    pub l0: f64,
    /// K0 = l0 a_M / b_m (eq. 31).
    pub k0: f64,
    /// beta = K0 sign(b) (eq. 31).
    pub beta: f64,
    /// Sample time [s].
    pub ts: f64,
}

/// A value of a bounds file out of range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("field `{field}` = {}: allowed {allowed}", madrc_core::error::Shown(*.value))]
pub struct BoundsError {
    /// Field.
    pub field: &'static str,
    /// Value.
    pub value: f64,
    /// What is allowed.
    pub allowed: &'static str,
}

impl Bounds {
    /// Runs Algorithm 1.
    pub fn algorithm1(&self) -> Result<Algorithm1, BoundsError> {
        let n = self.order;
        let err = |field, value: f64, allowed| {
            Err(BoundsError {
                field,
                value,
                allowed,
            })
        };
        if !(1..=crate::model::plant::MAX_ORDER).contains(&n) {
            return err("order", n as f64, "an integer in 1 ..= 8");
        }
        for (f, v) in [
            ("h_max", self.h_max),
            ("d_max", self.d_max),
            ("h_rate_max", self.h_rate_max),
            ("d_rate_max", self.d_rate_max),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return err(f, v, "finite and >= 0");
            }
        }
        if !(self.a_max.is_finite() && self.a_max > 0.0) {
            return err("a_max", self.a_max, "finite and > 0");
        }
        if !(self.b_min.is_finite() && self.b_min > 0.0) {
            return err("b_min", self.b_min, "finite and > 0");
        }
        if self.b_sign != 1.0 && self.b_sign != -1.0 {
            return err("b_sign", self.b_sign, "1 or -1");
        }
        if let Some(bm) = self.b_max {
            if !(bm.is_finite() && bm >= self.b_min) {
                return err("b_max", bm, "finite and >= b_min");
            }
        }
        let gamma = self.gamma.unwrap_or(5.0 * n as f64);
        if !(gamma.is_finite() && gamma > n as f64) {
            return err(
                "gamma",
                gamma,
                "finite and > n (Algorithm 1, Filter Q0 step 1)",
            );
        }
        let c0 = self.c0.unwrap_or(0.5);
        if !(c0 > 0.0 && c0 < 1.0) {
            return err("c0", c0, "in ]0, 1[ (eq. 26)");
        }
        let factor = self.w0_factor.unwrap_or(10.0);
        if !(factor.is_finite() && factor > 1.0) {
            return err("w0_factor", factor, "finite and > 1 (w0 >> w_c)");
        }
        let ts = self.ts.unwrap_or(1e-3);
        if !(ts.is_finite() && ts > 0.0) {
            return err("ts", ts, "finite and > 0 [s]");
        }
        let alpha = poly::binomial(gamma, n)[..n].to_vec();
        let w_c = self.h_rate_max.max(self.d_rate_max).max(5.0 * gamma);
        let w0 = factor * w_c;
        // Step 3: K0 > 20 gamma a_M / (n b_m), from B0 = c0 K0 b_m > 10 gamma / n (eq. 49), c0 = 0.5.
        let k0_min = 2.0 * 10.0 * gamma * self.a_max / (n as f64 * self.b_min) * (0.5 / c0);
        let l0_min = k0_min * self.b_min / self.a_max;
        let l0 = self.l0.unwrap_or(1.1 * l0_min);
        if !(l0.is_finite() && l0 > 1.0) {
            return err("l0", l0, "finite and > 1 (eq. 31)");
        }
        let k0 = l0 * self.a_max / self.b_min;
        let spec = ControllerSpec {
            order: n,
            gamma,
            k0,
            b_sign: self.b_sign,
            observer: Observer::Bandwidth(w0),
            limits: Limits::default(),
            discretization: Discretization::ZeroOrderHold,
        };
        let (_, l) = crate::control::linear::coefficients(&spec);
        // A design that overflows is no design: name the bound that drove it there.
        let driver = if w_c == self.h_rate_max {
            ("h_rate_max", self.h_rate_max)
        } else if w_c == self.d_rate_max {
            ("d_rate_max", self.d_rate_max)
        } else {
            ("gamma", gamma)
        };
        let limit = madrc_core::madrc::COEFFICIENT_MAX;
        if !(w0.is_finite() && l.iter().all(|x| x.abs() <= limit)) {
            return err(
                driver.0,
                driver.1,
                "small enough that w0 = w0_factor max(h_rate_max, d_rate_max, 5 gamma) gives observer gains below 1e100",
            );
        }
        if !(k0.is_finite() && k0_min.is_finite()) {
            return err(
                "a_max",
                self.a_max,
                "small enough against b_min that K0 = l0 a_max / b_min is finite",
            );
        }
        Ok(Algorithm1 {
            order: n,
            gamma,
            alpha,
            w_c,
            w0,
            observer_gains: l,
            c0,
            k0_min,
            l0,
            k0,
            beta: k0 * self.b_sign,
            ts,
        })
    }
}

/// Lemma 1 for `(d0, n, B0)`: its conditions and how well `P0(s) = s^(n+1) + B0 (s + d0)^n`
/// (eq. 38) is approximated by `(s + B0)(s + d0)^n` (eq. 39).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Lemma1 {
    /// d0 > 2.
    pub d0_gt_2: bool,
    /// d0 > n.
    pub d0_gt_n: bool,
    /// B0 > 10 d0 / n (eq. 37).
    pub b0_condition: bool,
    /// Roots of eq. (38) as [re, im].
    pub roots_exact: Vec<[f64; 2]>,
    /// Roots of eq. (39): -B0 and -d0 (n times).
    pub roots_approx: Vec<[f64; 2]>,
    /// Largest distance between matched roots, relative to the magnitude of the approximate root.
    pub max_relative_root_distance: f64,
}

/// Evaluates Lemma 1.
pub fn lemma1(d0: f64, n: usize, b0: f64) -> Lemma1 {
    let q = poly::binomial(d0, n);
    let mut p0 = poly::mul(&q, &[b0]);
    p0.push(0.0);
    p0[n + 1] += 1.0;
    let exact = poly::roots(&p0);
    let mut approx = vec![Complex::new(-b0, 0.0)];
    approx.extend(std::iter::repeat_n(Complex::new(-d0, 0.0), n));
    // Greedy matching of each approximate root to the nearest unused exact root.
    let mut used = vec![false; exact.len()];
    let mut worst: f64 = 0.0;
    for a in &approx {
        let (j, d) = exact
            .iter()
            .enumerate()
            .filter(|(j, _)| !used[*j])
            .map(|(j, e)| (j, (e - a).norm()))
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap_or((0, f64::INFINITY));
        used[j] = true;
        worst = worst.max(d / a.norm());
    }
    Lemma1 {
        d0_gt_2: d0 > 2.0,
        d0_gt_n: d0 > n as f64,
        b0_condition: b0 > 10.0 * d0 / n as f64,
        roots_exact: exact.iter().map(|z| [z.re, z.im]).collect(),
        roots_approx: approx.iter().map(|z| [z.re, z.im]).collect(),
        max_relative_root_distance: worst,
    }
}

/// `P(s) = s (s^n + a(n-1) s^(n-1) + .. + a0) + c0 beta b (s + gamma)^n` (eq. 29), ascending, for the
/// plant coefficients `a` (eq. 1 convention).
pub fn paper_polynomial(a: &[f64], b: f64, beta: f64, gamma: f64, c0: f64) -> Vec<f64> {
    let n = a.len();
    let mut plant = vec![0.0];
    plant.extend_from_slice(a);
    plant.push(1.0);
    let q = poly::binomial(gamma, n);
    poly::add(&plant, &poly::mul(&q, &[c0 * beta * b]))
}

/// One point of a frequency response.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FreqPoint {
    /// Angular frequency [rad/s].
    pub w: f64,
    /// Magnitude [-].
    pub magnitude: f64,
    /// Magnitude [dB].
    pub magnitude_db: f64,
    /// Phase [deg].
    pub phase_deg: f64,
}

fn point(w: f64, g: Complex<f64>) -> FreqPoint {
    FreqPoint {
        w,
        magnitude: g.norm(),
        magnitude_db: 20.0 * g.norm().log10(),
        phase_deg: g.arg().to_degrees(),
    }
}

/// `M(jw) = (w0 / (jw + w0))^(n+1)` (eq. 25) on `ws`.
pub fn m_response(w0: f64, n: usize, ws: &[f64]) -> Vec<FreqPoint> {
    ws.iter()
        .map(|&w| {
            point(
                w,
                (Complex::new(w0, 0.0) / Complex::new(w0, w)).powi(n as i32 + 1),
            )
        })
        .collect()
}

/// `G(jw) = 1 - M(jw)` (eq. 24), the transfer from Omega to its estimation error.
pub fn g_response(w0: f64, n: usize, ws: &[f64]) -> Vec<FreqPoint> {
    ws.iter()
        .map(|&w| {
            point(
                w,
                Complex::new(1.0, 0.0)
                    - (Complex::new(w0, 0.0) / Complex::new(w0, w)).powi(n as i32 + 1),
            )
        })
        .collect()
}

/// `G(jw)` of the real observer, eq. (23) evaluated from the state space: the transfer from the
/// total disturbance Omega to its estimation error, `G(s) = s C_Omega (sI - (A_m - L C))^-1 e_(n+1)`
/// (Omega enters the extended state's derivative; C_Omega = e_(n+1)^T), for the filter
/// coefficients `alpha` (A_m of eq. 17) and gains `l`. Eq. (24)'s formula is this G only when the
/// ESO poles are all at -w0 *and* A_m has no alpha row; with the published gains it is neither.
pub fn observer_g_response(alpha: &[f64], l: &[f64], ws: &[f64]) -> Vec<FreqPoint> {
    ws.iter()
        .map(|&w| point(w, observer_g(alpha, l, w)))
        .collect()
}

/// `M(jw) = 1 - G(jw)` of the real observer ([`observer_g_response`]): the transfer from Omega
/// to its estimate zeta_hat(n+1) (eq. 25 for the real gains).
pub fn observer_m_response(alpha: &[f64], l: &[f64], ws: &[f64]) -> Vec<FreqPoint> {
    ws.iter()
        .map(|&w| point(w, Complex::new(1.0, 0.0) - observer_g(alpha, l, w)))
        .collect()
}

/// `G(jw)` of the real observer at one frequency ([`observer_g_response`]).
pub fn observer_g(alpha: &[f64], l: &[f64], w: f64) -> Complex<f64> {
    let n = alpha.len();
    let s = Complex::new(0.0, w);
    let zero = Complex::new(0.0, 0.0);
    // sI - (A_m - L C), A_m of eq. (17).
    let m = nalgebra::DMatrix::from_fn(n + 1, n + 1, |i, j| {
        let mut v = if j == i + 1 { 1.0 } else { 0.0 };
        if i + 1 == n && j < n {
            v -= alpha[j];
        }
        if j == 0 {
            v -= l[i];
        }
        if i == j {
            s - v
        } else {
            zero - v
        }
    });
    let mut rhs = nalgebra::DVector::from_element(n + 1, zero);
    rhs[n] = Complex::new(1.0, 0.0);
    m.lu()
        .solve(&rhs)
        .map_or(Complex::new(f64::NAN, f64::NAN), |x| s * x[n])
}

pub use crate::base::grid::logspace;

/// The bound of Theorem 1 (ii) / eq. (54) for k = 1..n, with the worst case |1 - c0_bar| -> 1:
/// `(H + D) / gamma^(n-k+1) + ||y*^(k)||_inf`.
pub fn theorem1_bound(gamma: f64, n: usize, h_plus_d: f64, ref_bounds: &[f64]) -> Vec<f64> {
    (1..=n)
        .map(|k| {
            h_plus_d / gamma.powi((n - k + 1) as i32) + ref_bounds.get(k).copied().unwrap_or(0.0)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Algorithm 1 on the paper's plant with b_m = 50: every step by hand.
    #[test]
    fn algorithm1_by_hand() {
        let b = Bounds {
            order: 3,
            h_max: 0.0,
            d_max: 0.0,
            h_rate_max: 0.0,
            d_rate_max: 0.0,
            a_max: 17000.0,
            b_min: 50.0,
            b_sign: 1.0,
            b_max: None,
            gamma: None,
            l0: None,
            c0: None,
            w0_factor: None,
            ts: None,
        };
        let d = b.algorithm1().unwrap();
        assert_eq!(d.gamma, 15.0);
        assert_eq!(d.alpha, vec![3375.0, 675.0, 45.0]);
        assert_eq!(d.w_c, 75.0);
        assert_eq!(d.w0, 750.0);
        assert!((d.k0_min - 20.0 * 15.0 * 17000.0 / (3.0 * 50.0)).abs() < 1e-9);
        assert!((d.k0 - 1.1 * d.k0_min).abs() < 1e-6 * d.k0);
        let mut bad = b.clone();
        bad.gamma = Some(2.0);
        assert_eq!(bad.algorithm1().unwrap_err().field, "gamma");
        // L0 > 1 strictly (eq. 31): 1 is refused, just above 1 is taken as given.
        let mut edge = b.clone();
        edge.l0 = Some(1.0);
        assert_eq!(edge.algorithm1().unwrap_err().field, "l0");
        edge.l0 = Some(1.0 + 1e-12);
        let d = edge.algorithm1().unwrap();
        assert!((d.k0 - (1.0 + 1e-12) * 17000.0 / 50.0).abs() < 1e-9);
    }

    /// Lemma 1's approximation improves as B0 grows, but only as B0^(-1/n): eq. (38) minus
    /// eq. (39) is -s((s + d0)^n - s^n), which splits the n-fold root -d0 by about
    /// d0 (d0 / B0)^(1/n). A thousandfold B0 shrinks the error tenfold for n = 3.
    #[test]
    fn lemma1_accuracy_follows_its_condition() {
        let good = lemma1(5.0, 3, 1000.0);
        assert!(good.d0_gt_2 && good.d0_gt_n && good.b0_condition);
        let poor = lemma1(5.0, 3, 5.0);
        assert!(!poor.b0_condition);
        assert!(poor.max_relative_root_distance > 0.5, "{poor:?}");
        assert!(good.max_relative_root_distance < 0.3, "{good:?}");
        let (b4, b7) = (lemma1(5.0, 3, 1.0e4), lemma1(5.0, 3, 1.0e7));
        let ratio = b4.max_relative_root_distance / b7.max_relative_root_distance;
        assert!((ratio - 10.0).abs() < 1.5, "ratio {ratio}");
    }

    /// Lemma 1's condition B0 > 10 d0 / n holds exactly from its threshold on (probed 1 % either
    /// side, for two orders), and the other two conditions at theirs.
    #[test]
    fn lemma1_condition_thresholds() {
        for (d0, n) in [(5.0, 3usize), (12.0, 2)] {
            let t = 10.0 * d0 / n as f64;
            assert!(lemma1(d0, n, 1.01 * t).b0_condition);
            assert!(!lemma1(d0, n, 0.99 * t).b0_condition);
        }
        assert!(!lemma1(2.0, 3, 1e3).d0_gt_2 && lemma1(2.01, 3, 1e3).d0_gt_2);
        assert!(!lemma1(3.0, 3, 1e3).d0_gt_n && lemma1(3.01, 3, 1e3).d0_gt_n);
    }

    /// Theorem 1's bound (eq. 54) by hand: (H + D) / gamma^(n-k+1) + ||y*^(k)||.
    #[test]
    fn theorem1_bound_by_hand() {
        let b = theorem1_bound(2.0, 3, 8.0, &[0.0, 0.5, 0.25, 0.125]);
        assert_eq!(
            b,
            vec![8.0 / 8.0 + 0.5, 8.0 / 4.0 + 0.25, 8.0 / 2.0 + 0.125]
        );
        let b = theorem1_bound(10.0, 2, 1.0, &[]);
        assert_eq!(b, vec![1.0 / 100.0, 1.0 / 10.0]);
    }

    /// P(s) of eq. (30): leading coefficients by hand.
    #[test]
    fn paper_polynomial_coefficients() {
        let p = paper_polynomial(&[28.0, 16838.0, 93.73], 100.0, 2.7, 15.0, 0.5);
        let k = 0.5 * 2.7 * 100.0;
        assert_eq!(p.len(), 5);
        assert!((p[4] - 1.0).abs() < 1e-15);
        assert!((p[3] - (93.73 + k)).abs() < 1e-9);
        assert!((p[2] - (16838.0 + 45.0 * k)).abs() < 1e-9);
        assert!((p[1] - (28.0 + 675.0 * k)).abs() < 1e-9);
        assert!((p[0] - 3375.0 * k).abs() < 1e-9);
    }

    /// M(jw0) has magnitude 2^(-(n+1)/2) (for n = 1, 0.5: Remark 3's c0), and G = 1 - M.
    #[test]
    fn m_and_g_at_w0() {
        let m = m_response(100.0, 1, &[100.0])[0];
        assert!((m.magnitude - 0.5).abs() < 1e-15);
        assert!((m.phase_deg + 90.0).abs() < 1e-12);
        let g = g_response(100.0, 3, &[1e-3])[0];
        assert!(g.magnitude < 1e-4);
    }
}
