//! `madrc identify`: eq. (1)'s `a_0 .. a_(n-1)` and `b` from a recorded experiment (the valve
//! command u [V] and the position y [m], evenly sampled), by an output-error fit of the
//! continuous-time model.
//!
//! - **Model**: `y^(n) = -a_0 y - .. - a_(n-1) y^(n-1) + b u` (eq. 1 without g and the dead-zone),
//!   u held over each sample (zero-order hold, exact discretisation); its initial state is
//!   fitted too (started at rest at the first measured y).
//! - **Start**: linear least squares on state-variable-filtered signals (each signal through
//!   `1/(s + lambda)^n`, which gives its first n derivatives without differencing noise), over a
//!   grid of filter poles lambda; the start whose simulation fits best is refined.
//! - **Refinement**: Levenberg-Marquardt on the simulation error `y - y_sim(theta)`, Jacobian
//!   by forward differences.
//! - **Noise assumption**: the measurement error is white, zero-mean and independent of u (the
//!   output-error model); the 95 % intervals are `theta +- 1.96 sqrt(diag(s^2 (J^T J)^-1))` with
//!   `s^2` the residual variance. They hold when the residual checks pass; with coloured noise
//!   or feedback of the noise (closed-loop data) they are too narrow, and the checks say so.
//!
//! ```
//! use madrc::study::identify::{identify, Record};
//!
//! // y'' = -4 y - 2 y' + 8 u, excited by a square wave, noise-free.
//! let ts = 1e-2;
//! let u: Vec<f64> = (0..2000).map(|k| if (k / 150) % 2 == 0 { 1.0 } else { -1.0 }).collect();
//! let y = madrc::study::identify::simulate(&[4.0, 2.0], 8.0, ts, &u, 0.0);
//! let fit = identify(&Record { ts, u, y }, 2).unwrap();
//! assert!((fit.b.value - 8.0).abs() < 1e-6);
//! assert!((fit.a[1].value - 2.0).abs() < 1e-6);
//! ```

use crate::control::linear::{companion, zoh};
use nalgebra::{DMatrix, DVector};

/// An evenly sampled experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    /// Sample time [s].
    pub ts: f64,
    /// Valve command [V], held over each sample.
    pub u: Vec<f64>,
    /// Measured position [m].
    pub y: Vec<f64>,
}

/// The names of a record's columns in a CSV file.
#[derive(Clone, Debug)]
pub struct Columns<'a> {
    /// Time [s].
    pub t: &'a str,
    /// Command [V].
    pub u: &'a str,
    /// Position [m].
    pub y: &'a str,
}

impl Default for Columns<'_> {
    /// The headers madrc writes: `t [s]`, `u [V]`, `y [m]`.
    fn default() -> Self {
        Columns {
            t: "t [s]",
            u: "u [V]",
            y: "y [m]",
        }
    }
}

/// How `madrc identify` names other columns: the end of [`read_csv`]'s message for a missing one.
const COLUMN_FLAGS: &str = "name it with --t-column, --u-column or --y-column";

/// Reads a record from CSV `text` (the file `file`, for messages): a header row, then one row
/// per sample. Refused, naming the line and the column: a missing column, a value that is not a
/// finite number, fewer than 3 rows, time that does not increase by one step (within 1e-6 of a
/// step).
pub fn read_csv(text: &str, file: &str, cols: &Columns) -> Result<Record, String> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, head) = lines
        .next()
        .ok_or_else(|| format!("{file}: empty: allowed a header row, then a row per sample"))?;
    let names: Vec<&str> = head.split(',').map(str::trim).collect();
    let col = |want: &str| {
        names.iter().position(|h| *h == want).ok_or_else(|| {
            format!(
                "{file}: no column `{want}` (the header has {}): {COLUMN_FLAGS}",
                names
                    .iter()
                    .map(|n| format!("`{n}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
    };
    let (it, iu, iy) = (col(cols.t)?, col(cols.u)?, col(cols.y)?);
    let (mut t, mut u, mut y) = (Vec::new(), Vec::new(), Vec::new());
    for (ln, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |i: usize, name: &str| -> Result<f64, String> {
            let s = f.get(i).copied().unwrap_or("");
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(format!(
                    "{file} line {}: column `{name}` is `{s}`: allowed a finite number",
                    ln + 1
                )),
            }
        };
        t.push(get(it, cols.t)?);
        u.push(get(iu, cols.u)?);
        y.push(get(iy, cols.y)?);
    }
    if t.len() < 3 {
        return Err(format!(
            "{file}: {} samples: allowed at least 3 (and enough to fit: see madrc identify --help)",
            t.len()
        ));
    }
    let ts = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    if ts.is_nan() || ts <= 0.0 {
        return Err(format!(
            "{file}: column `{}` does not increase: allowed evenly sampled time",
            cols.t
        ));
    }
    // The reference step: the median step, so that the message names the first odd one.
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let step = steps[steps.len() / 2];
    for (k, w) in t.windows(2).enumerate() {
        let dt = w[1] - w[0];
        if (dt - step).abs() > 1e-6 * step {
            return Err(format!(
                "{file} line {}: `{}` steps by {} s where the record steps by {} s: allowed evenly sampled data (resample it first)",
                k + 3,
                cols.t,
                crate::base::text::sig(dt, 6),
                crate::base::text::sig(step, 6)
            ));
        }
    }
    Ok(Record { ts, u, y })
}

/// Reads a command plan (`madrc experiment`'s CSV: `t [s]`, `u [V]`) from `text` (the file
/// `file`, for messages): its sample time [s] and commands [V], refused as [`read_csv`] refuses.
pub fn read_plan(text: &str, file: &str) -> Result<(f64, Vec<f64>), String> {
    let cols = Columns {
        y: "u [V]",
        ..Columns::default()
    };
    read_csv(text, file, &cols)
        .map(|r| (r.ts, r.u))
        .map_err(|e| {
            e.replace(
                COLUMN_FLAGS,
                "a plan has the columns `t [s]` and `u [V]`, as `madrc experiment` writes it",
            )
        })
}

/// An estimated parameter.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// The estimate.
    pub value: f64,
    /// The 95 % interval (see the module's notes).
    pub interval: [f64; 2],
}

/// A residual check over lags: the portmanteau statistic `Q = N sum rho(lag)^2` of the
/// normalised correlations, which is chi-squared with one degree of freedom per lag for white
/// residuals independent of u, against its 99 % quantile; and the largest |rho| against the
/// per-lag 99 % bound `2.58 / sqrt(N)` (MATLAB `resid`'s band).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Correlation {
    /// `N sum rho^2` [-].
    pub statistic: f64,
    /// The chi-squared 99 % quantile for [`Self::lags`] degrees of freedom [-].
    pub threshold: f64,
    /// Largest |rho| over the lags [-].
    pub max_abs: f64,
    /// The lag where it occurs [samples].
    pub at_lag: usize,
    /// The per-lag 99 % bound [-].
    pub bound: f64,
    /// Lags checked: 1 ..= 25 (25). Lag 0 of u is left out: in closed loop the measurement
    /// noise of a sample reaches that sample's u, and the model's y(k) depends on u(k - 1) and
    /// earlier only.
    pub lags: usize,
    /// `statistic <= threshold`: no evidence against white, independent residuals at 1 %.
    pub pass: bool,
}

/// A fitted dead-zone (slopes 1).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct DeadZoneEstimate {
    /// Left breakpoint dl [V].
    pub left: Estimate,
    /// Right breakpoint dr [V].
    pub right: Estimate,
}

/// The fit.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Fit {
    /// Order n.
    pub order: usize,
    /// Sample time [s].
    pub ts: f64,
    /// Samples.
    pub samples: usize,
    /// `a_0 .. a_(n-1)` [1/s^(n-i)].
    pub a: Vec<Estimate>,
    /// b [m/(s^n V)].
    pub b: Estimate,
    /// The dead-zone's breakpoints, when fitted ([`identify_with`]).
    pub dead_zone: Option<DeadZoneEstimate>,
    /// `100 (1 - |y - y_sim| / |y - mean y|)` [%]: MATLAB's `compare` fit; 100 is exact.
    pub fit_percent: f64,
    /// RMS of the simulation error [m].
    pub residual_rms: f64,
    /// Whiteness of the residuals (autocorrelation, lags 1 ..= 25).
    pub whiteness: Correlation,
    /// Independence of the residuals from past u (cross-correlation, lags 1 ..= 25).
    pub input_correlation: Correlation,
    /// Levenberg-Marquardt iterations.
    pub iterations: usize,
    /// The simulated y of the fit [m], a value per sample.
    #[serde(skip)]
    pub y_sim: Vec<f64>,
}

/// eq. (1)'s response to `u` (held over each sample) from rest at `y0` [m]: the position at
/// each sample, `a = [a_0 .. a_(n-1)]`.
pub fn simulate(a: &[f64], b: f64, ts: f64, u: &[f64], y0: f64) -> Vec<f64> {
    let mut x0 = vec![0.0; a.len()];
    x0[0] = y0;
    simulate_from(a, b, ts, u, &x0)
}

/// [`simulate`] from the initial state `x0 = [y, y', .., y^(n-1)]` [m, m/s, ..].
fn simulate_from(a: &[f64], b: f64, ts: f64, u: &[f64], x0: &[f64]) -> Vec<f64> {
    let n = a.len();
    let (phi, gam) = discrete(a, b, ts);
    let mut x = DVector::from_column_slice(x0);
    let mut out = Vec::with_capacity(u.len());
    let mut next = DVector::zeros(n);
    for &uk in u {
        out.push(x[0]);
        next.gemv(1.0, &phi, &x, 0.0);
        next.axpy(uk, &gam, 1.0);
        std::mem::swap(&mut x, &mut next);
    }
    out
}

/// The ZOH discretisation of eq. (1)'s companion form at `ts`: `(Phi, Gamma)`, Gamma for u.
fn discrete(a: &[f64], b: f64, ts: f64) -> (DMatrix<f64>, DVector<f64>) {
    let n = a.len();
    let mut bm = DMatrix::zeros(n, 1);
    bm[(n - 1, 0)] = b;
    let (phi, gam) = zoh(&companion(a), &bm, ts);
    (phi, gam.column(0).into_owned())
}

fn sum_sq(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// The simulation `y_sim(theta)`, `theta = [a_0 .. a_(n-1), b, x0 (n)]`, and with a dead-zone
/// `[.., dl, dr]` [V] (slopes 1: b carries the gain) through which each held command passes.
fn simulate_theta(theta: &[f64], n: usize, rec: &Record) -> Vec<f64> {
    let (a, b, x0) = (&theta[..n], theta[n], &theta[n + 1..2 * n + 1]);
    match theta.get(2 * n + 1..2 * n + 3) {
        Some(&[l, r]) => {
            let dz = crate::model::plant::DeadZone {
                left: l.min(r),
                right: l.max(r),
                slope_left: 1.0,
                slope_right: 1.0,
            };
            let u: Vec<f64> = rec.u.iter().map(|&v| dz.apply(v)).collect();
            simulate_from(a, b, rec.ts, &u, x0)
        }
        _ => simulate_from(a, b, rec.ts, &rec.u, x0),
    }
}

/// The simulation error `y - y_sim(theta)`; `None` when the model's response is not finite.
fn residual(theta: &[f64], n: usize, rec: &Record) -> Option<Vec<f64>> {
    let sim = simulate_theta(theta, n, rec);
    let r: Vec<f64> = rec.y.iter().zip(&sim).map(|(y, s)| y - s).collect();
    r.iter().all(|v| v.is_finite()).then_some(r)
}

/// Least squares on the signals filtered by `1/(s + lambda)^n`: the regression
/// `y_f^(n) = -sum a_i y_f^(i) + b u_f`.
fn svf_start(rec: &Record, n: usize, lambda: f64) -> Option<Vec<f64>> {
    // (s + lambda)^n's coefficients c_0 .. c_(n-1) (monic).
    let mut c = vec![1.0];
    for _ in 0..n {
        let mut next = vec![0.0; c.len() + 1];
        for (i, ci) in c.iter().enumerate() {
            next[i] += ci * lambda;
            next[i + 1] += ci;
        }
        c = next;
    }
    let (phi, gam) = discrete(&c[..n], 1.0, rec.ts);
    let filter = |w: &[f64]| -> Vec<Vec<f64>> {
        let mut x = DVector::zeros(n);
        let mut next = DVector::zeros(n);
        let mut rows = Vec::with_capacity(w.len());
        for &wk in w {
            let top = wk - (0..n).map(|i| c[i] * x[i]).sum::<f64>();
            let mut row: Vec<f64> = x.iter().copied().collect();
            row.push(top);
            rows.push(row);
            next.gemv(1.0, &phi, &x, 0.0);
            next.axpy(wk, &gam, 1.0);
            std::mem::swap(&mut x, &mut next);
        }
        rows
    };
    let y0 = rec.y[0];
    let yd: Vec<f64> = rec.y.iter().map(|y| y - y0).collect();
    let (yf, uf) = (filter(&yd), filter(&rec.u));
    // Skip the filter's start-up (about five time constants).
    let skip = ((5.0 * n as f64 / lambda / rec.ts) as usize).min(rec.y.len() / 2);
    let rows = rec.y.len() - skip;
    let mut m = DMatrix::zeros(rows, n + 1);
    let mut rhs = DVector::zeros(rows);
    for k in 0..rows {
        for i in 0..n {
            m[(k, i)] = -yf[k + skip][i];
        }
        m[(k, n)] = uf[k + skip][0];
        rhs[k] = yf[k + skip][n];
    }
    let theta = m.svd(true, true).solve(&rhs, 1e-12).ok()?;
    // The initial state: at rest at the first measured y.
    let mut x0 = vec![0.0; n];
    x0[0] = y0;
    theta
        .iter()
        .all(|v| v.is_finite())
        .then(|| theta.iter().copied().chain(x0).collect())
}

/// Why a record could not be fitted.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// Too few samples for the order.
    #[error("{samples} samples: allowed at least {need} for order {order} (50 per parameter)")]
    TooShort {
        /// Samples given.
        samples: usize,
        /// Samples needed.
        need: usize,
        /// Order asked for.
        order: usize,
    },
    /// The order is outside 1 ..= 8.
    #[error("--order {0}: allowed 1 ..= 8")]
    Order(usize),
    /// u or y does not vary.
    #[error("column `{0}` is constant: the record holds no experiment (excite the plant: madrc experiment)")]
    Constant(&'static str),
    /// No start produced a finite, better-than-constant fit.
    #[error("no model of order {0} fits: every start's simulation diverges or fits worse than a constant (check the order, the columns and that u drives y)")]
    NoFit(usize),
    /// The data leave a parameter undetermined.
    #[error("the record does not excite the plant enough to determine {name}: its 95 % interval [{lo:e}, {hi:e}] {why}; excite it around its bandwidth (madrc experiment --kind chirp) or record longer")]
    NotExcited {
        /// The parameter.
        name: String,
        /// Interval bounds.
        lo: f64,
        /// Interval bounds.
        hi: f64,
        /// What is wrong with it.
        why: &'static str,
    },
}

/// Fits eq. (1) of order `n` to `rec` (see the module's notes).
pub fn identify(rec: &Record, n: usize) -> Result<Fit, IdentifyError> {
    identify_with(rec, n, false)
}

/// [`identify`], and with `dead_zone` the valve's dead-zone too: its breakpoints dl, dr [V]
/// with slopes 1 (b carries the gain), started at zero. A command of two levels (a PRBS)
/// cannot tell the dead-zone from b; a chirp or a multi-level command can.
pub fn identify_with(rec: &Record, n: usize, dead_zone: bool) -> Result<Fit, IdentifyError> {
    if !(1..=8).contains(&n) {
        return Err(IdentifyError::Order(n));
    }
    // The model's parameters (a, b), and with the initial state (and the dead-zone) all that
    // is fitted.
    let (p, p_all) = (n + 1, 2 * n + 1 + if dead_zone { 2 } else { 0 });
    let samples = rec.y.len().min(rec.u.len());
    if samples < 50 * p_all {
        return Err(IdentifyError::TooShort {
            samples,
            need: 50 * p_all,
            order: n,
        });
    }
    let spread = |v: &[f64]| {
        let (lo, hi) = crate::base::grid::extent(v.iter().copied());
        hi - lo
    };
    if spread(&rec.u) == 0.0 {
        return Err(IdentifyError::Constant("u"));
    }
    if spread(&rec.y) == 0.0 {
        return Err(IdentifyError::Constant("y"));
    }
    let mean = rec.y.iter().sum::<f64>() / samples as f64;
    let total: f64 = rec.y.iter().map(|y| (y - mean).powi(2)).sum();
    // Starts: filter poles from ten per record length to a third of the sample rate.
    let (lo, hi) = (10.0 / (samples as f64 * rec.ts), 0.3 / rec.ts);
    let mut best: Option<(f64, Vec<f64>)> = None;
    for k in 0..16 {
        let lambda = lo * (hi / lo).powf(k as f64 / 15.0);
        let Some(mut theta) = svf_start(rec, n, lambda) else {
            continue;
        };
        if dead_zone {
            theta.extend([0.0, 0.0]);
        }
        if let Some(r) = residual(&theta, n, rec) {
            let c = sum_sq(&r);
            if c < total && best.as_ref().is_none_or(|(b, _)| c < *b) {
                best = Some((c, theta));
            }
        }
    }
    let (mut cost, mut theta) = best.ok_or(IdentifyError::NoFit(n))?;
    let (mut mu, mut iterations) = (1e-3, 0);
    let mut jac = jacobian(&theta, n, rec);
    // Written here: argmin 0.10 has Gauss-Newton but no Levenberg-Marquardt, and an undamped
    // Gauss-Newton step from a rough start can leave the stable models.
    while iterations < 200 {
        iterations += 1;
        let r = residual(&theta, n, rec).expect("the accepted theta simulates");
        let (jt_j, jt_r) = normal(&jac, &r);
        let mut improved = false;
        for _ in 0..30 {
            let mut h = jt_j.clone();
            for i in 0..p_all {
                h[(i, i)] += mu * jt_j[(i, i)].max(1e-300);
            }
            let Some(step) = h.cholesky().map(|c| c.solve(&jt_r)) else {
                mu *= 10.0;
                continue;
            };
            let trial: Vec<f64> = theta.iter().zip(step.iter()).map(|(t, s)| t + s).collect();
            match residual(&trial, n, rec).map(|r| sum_sq(&r)) {
                Some(c) if c < cost => {
                    let gain = (cost - c) / cost;
                    theta = trial;
                    cost = c;
                    mu = (mu / 3.0).max(1e-12);
                    improved = gain > 1e-12;
                    break;
                }
                _ => mu *= 4.0,
            }
        }
        if !improved {
            break;
        }
        jac = jacobian(&theta, n, rec);
    }
    let r = residual(&theta, n, rec).expect("the accepted theta simulates");
    let (jt_j, _) = normal(&jac, &r);
    let s2 = cost / (samples - p_all) as f64;
    // Covariance through the scaled matrix (columns normalised), for conditioning.
    let d: Vec<f64> = (0..p_all)
        .map(|i| jt_j[(i, i)].sqrt().max(1e-300))
        .collect();
    let scaled = DMatrix::from_fn(p_all, p_all, |i, j| jt_j[(i, j)] / (d[i] * d[j]));
    let inv = scaled.clone().try_inverse();
    let names: Vec<String> = (0..n)
        .map(|i| format!("a_{i}"))
        .chain(std::iter::once("b".to_string()))
        .collect();
    let Some(inv) = inv.filter(|m| m.iter().all(|v| v.is_finite())) else {
        return Err(IdentifyError::NotExcited {
            name: "the parameters".into(),
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
            why: "is unbounded (the information matrix is singular)",
        });
    };
    let est: Vec<Estimate> = (0..p)
        .chain(if dead_zone { 2 * n + 1..p_all } else { 0..0 })
        .map(|i| {
            let half = 1.96 * (s2 * inv[(i, i)]).max(0.0).sqrt() / d[i];
            Estimate {
                value: theta[i],
                interval: [theta[i] - half, theta[i] + half],
            }
        })
        .collect();
    let b = est[n];
    if b.interval[0] <= 0.0 && b.interval[1] >= 0.0 {
        return Err(IdentifyError::NotExcited {
            name: names[n].clone(),
            lo: b.interval[0],
            hi: b.interval[1],
            why: "holds zero, so even b's sign is open",
        });
    }
    for (i, e) in est.iter().enumerate().take(n) {
        let half = 0.5 * (e.interval[1] - e.interval[0]);
        let scale = est[..n].iter().map(|x| x.value.abs()).fold(0.0, f64::max);
        if half > (0.5 * e.value.abs()).max(1e-3 * scale) {
            return Err(IdentifyError::NotExcited {
                name: names[i].clone(),
                lo: e.interval[0],
                hi: e.interval[1],
                why: "reaches beyond half the value either side",
            });
        }
    }
    let y_sim: Vec<f64> = rec.y.iter().zip(&r).map(|(y, e)| y - e).collect();
    Ok(Fit {
        order: n,
        ts: rec.ts,
        samples,
        a: est[..n].to_vec(),
        b,
        dead_zone: dead_zone.then(|| {
            // Ordered as the model applies them.
            let (l, r) = (est[n + 1], est[n + 2]);
            if l.value <= r.value {
                DeadZoneEstimate { left: l, right: r }
            } else {
                DeadZoneEstimate { left: r, right: l }
            }
        }),
        fit_percent: 100.0 * (1.0 - (cost / total).sqrt()),
        residual_rms: (cost / samples as f64).sqrt(),
        whiteness: correlation(&r, &r, false),
        input_correlation: correlation(&r, &rec.u, true),
        iterations,
        y_sim,
    })
}

/// `J^T J` and `J^T r` of a Jacobian stored by columns.
fn normal(jac: &[Vec<f64>], r: &[f64]) -> (DMatrix<f64>, DVector<f64>) {
    let p = jac.len();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    (
        DMatrix::from_fn(p, p, |i, j| dot(&jac[i], &jac[j])),
        DVector::from_fn(p, |i, _| dot(&jac[i], r)),
    )
}

/// d y_sim / d theta by forward differences, a column per parameter.
fn jacobian(theta: &[f64], n: usize, rec: &Record) -> Vec<Vec<f64>> {
    let base = simulate_theta(theta, n, rec);
    let scale = theta[..=n].iter().map(|t| t.abs()).fold(0.0, f64::max);
    let y_scale = crate::base::grid::extent(rec.y.iter().copied());
    let y_scale = (y_scale.1 - y_scale.0).max(1e-300);
    let u_scale = crate::base::grid::extent(rec.u.iter().copied());
    let u_scale = (u_scale.1 - u_scale.0).max(1e-300);
    (0..theta.len())
        .map(|i| {
            // The initial state's entries in their own units: steps relative to y's range; the
            // dead-zone's relative to u's.
            let floor = if i <= n {
                1e-6 * scale
            } else if i <= 2 * n {
                1e-6 * y_scale
            } else {
                1e-6 * u_scale
            };
            let h = 1e-6 * theta[i].abs().max(floor).max(1e-12);
            let mut t = theta.to_vec();
            t[i] += h;
            let s = simulate_theta(&t, n, rec);
            s.iter().zip(&base).map(|(a, b)| (a - b) / h).collect()
        })
        .collect()
}

/// The normalised correlations of `r(k)` with `w(k - lag)` (means removed) over lags
/// `1 ..= 25`, as a [`Correlation`] check. Unweighted (the autocorrelation, `w = r`) the
/// statistic is Ljung-Box's `N sum rho^2`; weighted (the input) it is
/// `N rho^T R^-1 rho` with `R` the input's own autocorrelation over the lags, since the
/// cross-correlations of white residuals with a coloured input (a held PRBS, a chirp) are
/// correlated across lags as the input is (Ljung, System Identification, 16.6).
fn correlation(r: &[f64], w: &[f64], weighted: bool) -> Correlation {
    let first = 1;
    let n = r.len().min(w.len());
    let centred = |v: &[f64]| {
        let m = v[..n].iter().sum::<f64>() / n as f64;
        v[..n].iter().map(|x| x - m).collect::<Vec<f64>>()
    };
    let (rc, wc) = (centred(r), centred(w));
    let norm = (sum_sq(&rc) * sum_sq(&wc)).sqrt().max(1e-300);
    let lags = 26 - first;
    let rho: Vec<f64> = (first..=25)
        .map(|lag| (lag..n).map(|k| rc[k] * wc[k - lag]).sum::<f64>() / norm)
        .collect();
    let (at, max_abs) =
        rho.iter().enumerate().fold(
            (0, 0.0),
            |(bi, bv), (i, v)| if v.abs() > bv { (i, v.abs()) } else { (bi, bv) },
        );
    let input_weighted = if weighted {
        let ww = sum_sq(&wc).max(1e-300);
        let auto: Vec<f64> = (0..lags)
            .map(|lag| (lag..n).map(|k| wc[k] * wc[k - lag]).sum::<f64>() / ww)
            .collect();
        let big_r = DMatrix::from_fn(lags, lags, |i, j| auto[i.abs_diff(j)]);
        big_r.cholesky().map(|c| {
            rho.iter()
                .zip(c.solve(&DVector::from_column_slice(&rho)).iter())
                .map(|(a, b)| a * b)
                .sum::<f64>()
        })
    } else {
        None
    };
    let sum2 = input_weighted.unwrap_or_else(|| rho.iter().map(|c| c * c).sum());
    // The chi-squared distribution's 99 % quantile for 25 degrees of freedom.
    debug_assert_eq!(lags, 25);
    let threshold = 44.314;
    let statistic = n as f64 * sum2;
    Correlation {
        statistic,
        threshold,
        max_abs,
        at_lag: first + at,
        bound: 2.58 / (n as f64).sqrt(),
        lags,
        pass: statistic <= threshold,
    }
}

/// The box of a scenario's `[uncertainty]` from the intervals, each widened `widen` times about
/// its estimate; b's box keeps b's sign (its lower magnitude at least a tenth of |b|).
pub fn scenario_sections(fit: &Fit, widen: f64) -> String {
    let n = fit.order;
    let fmt = |v: f64| format!("{v:e}");
    let mut s = format!(
        "# madrc identify: order {n}, {} samples at Ts = {} s, fit {:.2} %; the box is the 95 % intervals widened {widen}x\n[plant]\norder = {n}\na = [{}]\nb = {}\nb_law = \"constant\"\n",
        fit.samples,
        fit.ts,
        fit.fit_percent,
        fit.a.iter().map(|e| fmt(e.value)).collect::<Vec<_>>().join(", "),
        fmt(fit.b.value),
    );
    if let Some(dz) = &fit.dead_zone {
        s += &format!(
            "\n[plant.dead_zone]   # [V], fitted (slopes 1)\nleft = {}\nright = {}\nslope_left = 1.0\nslope_right = 1.0\n",
            fmt(dz.left.value),
            fmt(dz.right.value)
        );
    }
    let widened = |e: &Estimate| {
        let half = 0.5 * (e.interval[1] - e.interval[0]) * widen;
        (e.value - half, e.value + half)
    };
    for (i, e) in fit.a.iter().enumerate() {
        let (lo, hi) = widened(e);
        s += &format!(
            "\n[[uncertainty.a]]   # a_{i} [{}]\nlo = {}\nhi = {}\ndistribution = \"uniform\"\n",
            crate::model::plant::a_unit(n, i),
            fmt(lo),
            fmt(hi)
        );
    }
    let (lo, hi) = widened(&fit.b);
    let v = fit.b.value;
    let (lo, hi) = if v > 0.0 {
        (lo.max(0.1 * v), hi)
    } else {
        (lo, hi.min(0.1 * v))
    };
    s += &format!(
        "\n[uncertainty.b]   # [{}]\nlo = {}\nhi = {}\ndistribution = \"uniform\"\n",
        crate::model::plant::b_unit(n),
        fmt(lo),
        fmt(hi)
    );
    s
}

/// A whole scenario for the identified plant: `base` (TOML text of a scenario, `base_name` naming
/// it in errors) with its `[plant]` and `[uncertainty]` replaced by [`scenario_sections`]`(fit,
/// widen)`, every other section (controller, reference, simulation, sensor) kept. A modified ADRC
/// whose `observer_gains` are for another order is moved to the identified order when they place
/// every observer pole at one `-w0` (eq. 18, as the paper's do: `w0` is then written instead);
/// otherwise it is refused, naming the field. The result parses and builds as a scenario, so
/// `certify`, `compare --tune` and `montecarlo` run on the identified box directly.
///
/// ```
/// use madrc::scenario::Scenario;
/// use madrc::study::identify::{identify, into_scenario, simulate, Record};
/// let u: Vec<f64> = (0..4000).map(|k| if (k / 37) % 3 == 0 { 1.0 } else { -1.0 }).collect();
/// let y = simulate(&[400.0, 20.0], 900.0, 1e-3, &u, 0.0);
/// let fit = identify(&Record { ts: 1e-3, u, y }, 2).unwrap();
/// let base = Scenario::paper_uncertain().to_toml();
/// let text = into_scenario(&base, "paper-uncertain", &fit, 3.0).unwrap();
/// let s = Scenario::from_toml(&text, "identified").unwrap();
/// assert_eq!(s.plant.order, 2);
/// assert_eq!(s.controller.w0, Some(100.0)); // the paper's ESO, all four poles at -100 rad/s
/// ```
pub fn into_scenario(base: &str, base_name: &str, fit: &Fit, widen: f64) -> Result<String, String> {
    let parse = |text: &str, name: &str| {
        text.parse::<toml::Table>()
            .map_err(|e| format!("{name}: not TOML: {}", e.to_string().trim_end()))
    };
    let mut table = parse(base, base_name)?;
    // The base without its plant and box, then the identified sections as written (with their
    // units), which take their place.
    let sections = scenario_sections(fit, widen);
    for key in ["plant", "uncertainty"] {
        table.remove(key);
    }
    let n = fit.order;
    if let Some(toml::Value::Table(c)) = table.get_mut("controller") {
        if let Some(toml::Value::Array(g)) = c.get("observer_gains") {
            let gains: Vec<f64> = g
                .iter()
                .filter_map(|v| v.as_float().or(v.as_integer().map(|i| i as f64)))
                .collect();
            if gains.len() != n + 1 {
                let w0 = binomial_w0(&gains).ok_or_else(|| {
                    format!(
                        "{base_name}: [controller] observer_gains has {} gains, not {} for the identified plant of order {n}, and they do not place every observer pole at one -w0: give `w0` [rad/s] instead",
                        gains.len(),
                        n + 1
                    )
                })?;
                c.remove("observer_gains");
                c.insert("w0".into(), toml::Value::Float(w0));
            }
        }
    }
    let text = format!(
        "# {base_name} with its [plant] and [uncertainty] replaced by madrc identify's\n{}\n{sections}",
        toml::to_string(&table).map_err(|e| format!("{base_name}: {e}"))?
    );
    let s = crate::scenario::Scenario::from_toml(&text, base_name).map_err(|e| e.to_string())?;
    s.build()
        .map_err(|e| format!("{base_name} with the identified plant: {e}"))?;
    Ok(text)
}

/// `w0` when `g` are the coefficients of `(s + w0)^m` after the leading 1 (m = `g.len()`), each to
/// 1e-9 relative; `None` otherwise.
fn binomial_w0(g: &[f64]) -> Option<f64> {
    let m = g.len();
    let w0 = *g.first()? / m as f64;
    let mut c = 1.0;
    for (i, gi) in g.iter().enumerate() {
        let k = i + 1;
        c = c * (m + 1 - k) as f64 / k as f64;
        let want = c * w0.powi(k as i32);
        if !(w0 > 0.0 && ((gi - want) / want).abs() < 1e-9) {
            return None;
        }
    }
    Some(w0)
}

/// A maximum-length Fibonacci linear-feedback shift register of `m` bits (5 ..= 16): period
/// `2^m - 1`. The taps are those of primitive polynomials (Xilinx XAPP052's table).
struct Lfsr {
    state: u32,
    m: u32,
    taps: &'static [u32],
}

impl Lfsr {
    const TAPS: [&'static [u32]; 12] = [
        &[5, 3],
        &[6, 5],
        &[7, 6],
        &[8, 6, 5, 4],
        &[9, 5],
        &[10, 7],
        &[11, 9],
        &[12, 6, 4, 1],
        &[13, 4, 3, 1],
        &[14, 5, 3, 1],
        &[15, 14],
        &[16, 15, 13, 4],
    ];

    fn new(m: u32) -> Self {
        Lfsr {
            state: 1,
            m,
            taps: Self::TAPS[(m - 5) as usize],
        }
    }

    fn next_bit(&mut self) -> bool {
        let out = (self.state >> (self.m - 1)) & 1 == 1;
        let fb = self
            .taps
            .iter()
            .fold(0, |acc, t| acc ^ ((self.state >> (t - 1)) & 1));
        self.state = ((self.state << 1) | fb) & ((1 << self.m) - 1);
        out
    }
}

/// An excitation for `madrc experiment`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Excitation {
    /// A logarithmic sine sweep from the band's low to its high frequency.
    Chirp,
    /// A maximum-length pseudo-random binary sequence (a linear-feedback shift register), its
    /// clock from the band's high frequency, its period covering the low one.
    Prbs,
}

/// The band [rad/s] an experiment for a loop of filter pole `gamma` and observer bandwidth `w0`
/// [rad/s] at sample time `ts` [s] should excite: `0.1 gamma` to `2 w0`, at most a fifth of
/// the Nyquist frequency.
pub fn experiment_band(gamma: f64, w0: f64, ts: f64) -> (f64, f64) {
    let hi = (2.0 * w0).min(std::f64::consts::PI / ts / 5.0);
    ((0.1 * gamma).min(0.1 * hi), hi)
}

/// A command sequence [V] of `amplitude` at sample time `ts` [s] over `duration` [s] exciting
/// `band` [rad/s].
pub fn experiment(
    kind: Excitation,
    amplitude: f64,
    band: (f64, f64),
    ts: f64,
    duration: f64,
) -> Vec<f64> {
    let len = (duration / ts).round() as usize;
    let (w_lo, w_hi) = band;
    match kind {
        Excitation::Chirp => {
            // phase(t) = w_lo T / ln(r) (r^(t/T) - 1), r = w_hi / w_lo: the instantaneous
            // frequency w_lo r^(t/T) runs from w_lo to w_hi over T.
            let r = (w_hi / w_lo).ln();
            (0..len)
                .map(|k| {
                    let t = k as f64 * ts;
                    amplitude * (w_lo * duration / r * ((r * t / duration).exp() - 1.0)).sin()
                })
                .collect()
        }
        Excitation::Prbs => {
            // Clock: a bit holds for about 2.5 / w_hi (the PRBS's power is flat to ~0.4 of its
            // clock frequency); register length: one period spans 2 pi / w_lo.
            let hold = ((2.5 / w_hi / ts).round() as usize).max(1);
            let bits_needed = (2.0 * std::f64::consts::PI / w_lo / (hold as f64 * ts)).ceil();
            let m = (5..=16)
                .find(|m| ((1u64 << m) - 1) as f64 >= bits_needed)
                .unwrap_or(16);
            let mut lfsr = Lfsr::new(m);
            let mut out = Vec::with_capacity(len);
            while out.len() < len {
                let level = if lfsr.next_bit() {
                    amplitude
                } else {
                    -amplitude
                };
                out.extend(std::iter::repeat_n(level, hold));
            }
            out.truncate(len);
            out
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn a_plan_without_its_command_column_is_told_what_a_plan_holds() {
        let text = "t [s],v [V]\n0,1\n0.001,2\n0.002,3\n";
        let e = read_plan(text, "plan.csv").unwrap_err();
        assert!(e.starts_with("plan.csv: no column `u [V]`"), "{e}");
        assert!(
            e.contains("`t [s]` and `u [V]`") && !e.contains("--u-column"),
            "{e}"
        );
        // identify's own reader still names its flags.
        let e = read_csv(text, "rec.csv", &Columns::default()).unwrap_err();
        assert!(e.contains("--u-column"), "{e}");
        let (ts, u) = read_plan("t [s],u [V]\n0,1\n0.001,2\n0.002,3\n", "plan.csv").unwrap();
        assert!((ts - 1e-3).abs() < 1e-15 && u == [1.0, 2.0, 3.0]);
    }

    /// A pseudo-random binary sequence (seeded), switching at most every `hold` samples.
    fn prbs(len: usize, hold: usize, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut u = Vec::with_capacity(len);
        let mut level = 1.0;
        while u.len() < len {
            if rand::Rng::gen::<bool>(&mut rng) {
                level = -level;
            }
            u.extend(std::iter::repeat_n(level, hold));
        }
        u.truncate(len);
        u
    }

    /// A third-order plant of the paper's EHA's shape (a = [28, 16838, 93.7]), noise-free,
    /// excited by a PRBS: recovered to 1e-6 relative.
    #[test]
    fn noise_free_third_order_is_recovered() {
        let (a, b, ts) = ([28.0, 16838.0, 93.7], 1.0e5, 1e-3);
        let u = prbs(20_000, 10, 1);
        let y = simulate(&a, b, ts, &u, 0.0);
        let fit = identify(&Record { ts, u, y }, 3).unwrap();
        for (e, want) in fit.a.iter().zip(a) {
            assert!((e.value - want).abs() <= 1e-6 * want, "{e:?} vs {want}");
        }
        assert!((fit.b.value - b).abs() <= 1e-6 * b, "{:?}", fit.b);
        assert!(fit.fit_percent > 99.99, "{}", fit.fit_percent);
    }

    /// A plant behind an asymmetric dead-zone (-0.05, 0.08 V), a multi-level command (uniform
    /// in +-1 V, held 20 samples) and noise: with the dead-zone fitted every interval holds the
    /// truth and the residuals are white; without it, the residual checks say the model misses
    /// something.
    #[test]
    fn a_dead_zone_is_fitted_with_the_plant() {
        let (a, b, ts) = ([400.0, 20.0], 900.0, 1e-3);
        let dz = crate::model::plant::DeadZone {
            left: -0.05,
            right: 0.08,
            slope_left: 1.0,
            slope_right: 1.0,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut u = Vec::new();
        while u.len() < 8000 {
            let level = rand::Rng::gen_range(&mut rng, -1.0..1.0);
            u.extend(std::iter::repeat_n(level, 20));
        }
        let through: Vec<f64> = u.iter().map(|&v| dz.apply(v)).collect();
        let clean = simulate(&a, b, ts, &through, 0.0);
        let noise = Normal::new(0.0, 1e-5).unwrap();
        let y: Vec<f64> = clean.iter().map(|v| v + noise.sample(&mut rng)).collect();
        let rec = Record { ts, u, y };
        let fit = identify_with(&rec, 2, true).unwrap();
        let got = fit.dead_zone.unwrap();
        let inside = |e: &Estimate, want: f64| e.interval[0] <= want && want <= e.interval[1];
        for (e, want) in fit.a.iter().zip(a).chain([(&fit.b, b)]) {
            assert!(
                inside(e, want) && (e.value / want - 1.0).abs() < 1e-3,
                "{e:?} {want}"
            );
        }
        for (e, want) in [(got.left, dz.left), (got.right, dz.right)] {
            assert!(
                inside(&e, want) && (e.value - want).abs() < 1e-3,
                "{e:?} {want}"
            );
        }
        assert!(fit.whiteness.pass && fit.input_correlation.pass, "{fit:?}");
        let sections = scenario_sections(&fit, 3.0);
        assert!(sections.contains("[plant.dead_zone]"), "{sections}");
        // Without the dead-zone: a biased fit, which the checks flag.
        let plain = identify(&rec, 2).unwrap();
        assert!(plain.dead_zone.is_none());
        assert!(!(plain.whiteness.pass && plain.input_correlation.pass));
    }

    /// With white measurement noise the 95 % intervals hold the truth (in at least 17 of 20
    /// seeded records per parameter: 95 % coverage gives 19 on average) and the residual
    /// checks (1 % false alarms each) pass in at least 17.
    #[test]
    fn intervals_hold_the_truth_under_white_noise() {
        let (a, b, ts) = ([4.0, 3.0], 50.0, 2e-3);
        let mut hits = [0usize; 3];
        let mut white = 0;
        for seed in 0..20u64 {
            let u = prbs(5_000, 25, seed);
            let clean = simulate(&a, b, ts, &u, 0.0);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(100 + seed);
            let noise = Normal::new(0.0, 0.05).unwrap();
            let y: Vec<f64> = clean.iter().map(|v| v + noise.sample(&mut rng)).collect();
            let fit = identify(&Record { ts, u, y }, 2).unwrap();
            for (i, want) in a.iter().chain(std::iter::once(&b)).enumerate() {
                let e = if i < 2 { fit.a[i] } else { fit.b };
                if e.interval[0] <= *want && *want <= e.interval[1] {
                    hits[i] += 1;
                }
            }
            white += usize::from(fit.whiteness.pass && fit.input_correlation.pass);
        }
        assert!(hits.iter().all(|h| *h >= 17), "coverage {hits:?} of 20");
        // Each check fails white residuals 1 % of the time.
        assert!(white >= 17, "residual checks passed in {white} of 20");
    }

    /// A slow, smooth command (no step, no start-up transient) excites only the low-frequency
    /// gain of a second-order plant: refused, not a confident wrong fit.
    #[test]
    fn too_little_excitation_is_refused() {
        let ts = 1e-3;
        let u: Vec<f64> = (0..10_000)
            .map(|k| 1.0 - (0.2 * k as f64 * ts).cos())
            .collect();
        let y = simulate(&[400.0, 30.0], 400.0, ts, &u, 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 1e-3).unwrap();
        let y: Vec<f64> = y.iter().map(|v| v + noise.sample(&mut rng)).collect();
        match identify(&Record { ts, u, y }, 2) {
            Err(IdentifyError::NotExcited { .. }) => {}
            Err(e) => panic!("another refusal: {e}"),
            Ok(f) => panic!("a fit: a {:?}, b {:?}", f.a, f.b),
        }
    }

    /// Every register length's sequence has the full period 2^m - 1 (the taps are primitive):
    /// the state returns to its start first after 2^m - 1 steps.
    #[test]
    fn prbs_registers_have_maximum_length() {
        for m in 5..=16u32 {
            let mut l = Lfsr::new(m);
            let start = l.state;
            let mut period = 0u64;
            loop {
                l.next_bit();
                period += 1;
                if l.state == start || period > 1 << 17 {
                    break;
                }
            }
            assert_eq!(period, (1 << m) - 1, "m = {m}");
        }
    }

    /// The chirp's instantaneous frequency runs from the band's low to its high edge (zero
    /// crossings near the start and the end); an identification from a PRBS experiment of the
    /// band recovers the plant.
    #[test]
    fn experiments_excite_their_band() {
        let (ts, t) = (1e-3, 40.0);
        let (lo, hi) = (2.0, 200.0);
        let c = experiment(Excitation::Chirp, 1.5, (lo, hi), ts, t);
        assert_eq!(c.len(), 40_000);
        assert!(c.iter().all(|u| u.abs() <= 1.5));
        // Upward zero crossings before t count the whole cycles of the phase
        // lo T / ln r (r^(t/T) - 1), r = hi / lo: the sweep law over the whole record.
        let r: f64 = hi / lo;
        let phase = |t1: f64| lo * t / r.ln() * (r.powf(t1 / t) - 1.0);
        for secs in [5usize, 10, 20, 30, 40] {
            let k_end = secs * 1000;
            let ups = (1..k_end)
                .filter(|&k| c[k - 1] < 0.0 && c[k] >= 0.0)
                .count() as f64;
            let want = (phase(secs as f64) / (2.0 * std::f64::consts::PI)).floor();
            assert!(
                (ups - want).abs() <= 1.0,
                "{secs} s: {ups} cycles vs {want}"
            );
        }
        let u = experiment(Excitation::Prbs, 1.0, (1.0, 60.0), 2e-3, 20.0);
        assert!(u.iter().all(|v| v.abs() == 1.0));
        let y = simulate(&[400.0, 20.0], 900.0, 2e-3, &u, 0.0);
        let fit = identify(&Record { ts: 2e-3, u, y }, 2).unwrap();
        assert!((fit.b.value / 900.0 - 1.0).abs() < 1e-6, "{:?}", fit.b);
    }

    /// Refusals: uneven time, a non-finite value, a missing column, a constant u, too short.
    #[test]
    fn bad_records_are_refused_by_name() {
        let cols = Columns::default();
        let e = read_csv(
            "t [s],u [V],y [m]\n0,1,0\n0.1,1,0\n0.2,1,0\n0.35,1,0\n0.45,1,0\n",
            "d.csv",
            &cols,
        )
        .unwrap_err();
        assert!(
            e.contains("d.csv line 5: `t [s]` steps by 0.15 s where the record steps by 0.1 s"),
            "{e}"
        );
        let e = read_csv(
            "t [s],u [V],y [m]\n0,1,0\n0.1,nan,0\n0.2,1,0\n",
            "d.csv",
            &cols,
        )
        .unwrap_err();
        assert!(e.contains("d.csv line 3: column `u [V]` is `nan`"), "{e}");
        let e = read_csv("time,u [V],y [m]\n0,1,0\n", "d.csv", &cols).unwrap_err();
        assert!(
            e.contains("no column `t [s]`") && e.contains("`time`"),
            "{e}"
        );
        let rec = Record {
            ts: 1e-3,
            u: vec![1.0; 500],
            y: (0..500).map(|k| k as f64).collect(),
        };
        assert_eq!(identify(&rec, 2).unwrap_err(), IdentifyError::Constant("u"));
        let rec = Record {
            ts: 1e-3,
            u: vec![1.0; 10],
            y: vec![0.0; 10],
        };
        assert!(matches!(
            identify(&rec, 2).unwrap_err(),
            IdentifyError::TooShort { .. }
        ));
    }
}
