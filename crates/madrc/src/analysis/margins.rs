//! Stability margins of the loop broken at the plant input: every gain crossover with its phase
//! and delay margin, every phase crossover with its gain margin (upper and lower), the symmetric
//! disk margin (MATLAB's `diskmargin` with skew 0), the peaks Ms of S and Mt of T and the
//! closed-loop bandwidth.
//!
//! For a single-input single-output loop the loop gain broken at the measured output, P C, equals
//! the one broken at the plant input, C P: the margins are the same at both points.
//!
//! How: the loop gain is evaluated from the state space, `L = -C (zI - A)^-1 B` (never from
//! polynomial coefficients, which are hopelessly conditioned for these loops), on a dense
//! log-spaced grid of 4000 frequencies up to the Nyquist frequency pi/Ts (sampled loop) or 1e3
//! times the fastest pole (continuous loop); each crossing found between grid points is refined by
//! bisection in log frequency to 1e-12 relative.

use crate::control::controller::ControllerSpec;
use crate::control::linear;
use nalgebra::{Complex, DMatrix, DVector};
use serde::Serialize;

/// A gain crossover, |L| = 1.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GainCrossing {
    /// Frequency [rad/s].
    pub frequency: f64,
    /// Phase margin 180 deg + arg L, in (-180, 180] [deg].
    pub phase_margin_deg: f64,
    /// Extra pure delay that brings this crossing to -180 deg [s]: the phase lag to add,
    /// phase margin taken in [0, 360) deg, over the frequency.
    pub delay_margin_s: Option<f64>,
}

/// A phase crossover, arg L = -180 deg.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PhaseCrossing {
    /// Frequency [rad/s].
    pub frequency: f64,
    /// Gain factor that brings |L| to 1 here, 1/|L| (> 1: an upper margin, < 1: a lower one).
    pub gain_margin: f64,
}

/// The margins of one loop.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Margins {
    /// Smallest upper gain margin (factor > 1 on the loop gain, here on b) and its frequency
    /// [rad/s]; `None` when no phase crossover has |L| < 1.
    pub gain_margin: Option<[f64; 2]>,
    /// Largest lower gain margin (factor < 1) and its frequency; `None` when there is none.
    pub gain_margin_lower: Option<[f64; 2]>,
    /// Smallest phase margin [deg] and its frequency [rad/s].
    pub phase_margin_deg: Option<[f64; 2]>,
    /// Smallest delay margin [s] and its frequency [rad/s].
    pub delay_margin_s: Option<[f64; 2]>,
    /// The delay margin in samples (sampled loop; `None` for the continuous one).
    pub delay_margin_samples: Option<f64>,
    /// Symmetric disk margin alpha (skew 0) and its frequency: the loop tolerates simultaneous
    /// gain and phase changes inside the disk; 2 / max |(1 - L)/(1 + L)|.
    pub disk_margin: [f64; 2],
    /// The disk margin as a gain range [lo, hi] (factors on L).
    pub disk_gain_range: [f64; 2],
    /// The disk margin as a phase margin [deg].
    pub disk_phase_deg: f64,
    /// Peak of |S| = 1/|1 + L| and its frequency.
    pub ms: [f64; 2],
    /// Peak of |T| = |L/(1 + L)| and its frequency.
    pub mt: [f64; 2],
    /// Closed-loop bandwidth: the lowest frequency where |T| falls below 1/sqrt(2) [rad/s]
    /// (`None` when it stays above up to the highest frequency).
    pub bandwidth: Option<f64>,
    /// Every gain crossover.
    pub gain_crossings: Vec<GainCrossing>,
    /// Every phase crossover.
    pub phase_crossings: Vec<PhaseCrossing>,
    /// The frequency range searched [rad/s].
    pub frequency_range: [f64; 2],
    /// The closed loop (1 + L = 0) is stable: only then are the margins distances to
    /// instability. `None` when not checked ([`margins_of`] on a bare frequency response).
    pub closed_loop_stable: Option<bool>,
}

/// Margins of a loop gain `l(w)` (negative-feedback convention: the closed loop's characteristic
/// equation is 1 + L = 0) on `[w_lo, w_hi]`; `ts` > 0 for a sampled loop (delay margin in
/// samples too).
pub fn margins_of(
    l: impl Fn(f64) -> Complex<f64>,
    w_lo: f64,
    w_hi: f64,
    ts: Option<f64>,
) -> Margins {
    const GRID: usize = 4000;
    let ws = crate::base::grid::logspace(w_lo, w_hi, GRID);
    let vals: Vec<Complex<f64>> = ws.iter().map(|&w| l(w)).collect();
    // Bisection in log w on a sign change of f between a and b.
    let refine = |f: &dyn Fn(Complex<f64>) -> f64, mut a: f64, mut b: f64| -> f64 {
        let fa0 = f(l(a));
        for _ in 0..200 {
            if b / a - 1.0 < 1e-13 {
                break;
            }
            let m = (a * b).sqrt();
            if (f(l(m)) > 0.0) == (fa0 > 0.0) {
                a = m;
            } else {
                b = m;
            }
        }
        (a * b).sqrt()
    };
    let mag = |z: Complex<f64>| z.norm() - 1.0;
    let imag = |z: Complex<f64>| z.im;
    let mut gain_crossings = Vec::new();
    let mut phase_crossings = Vec::new();
    for k in 0..GRID - 1 {
        let (z0, z1) = (vals[k], vals[k + 1]);
        if !(z0.re.is_finite() && z1.re.is_finite()) {
            continue;
        }
        if (mag(z0) > 0.0) != (mag(z1) > 0.0) {
            let w = refine(&mag, ws[k], ws[k + 1]);
            let pm = 180.0 + wrap(l(w).arg().to_degrees());
            let pm = if pm > 180.0 { pm - 360.0 } else { pm };
            gain_crossings.push(GainCrossing {
                frequency: w,
                phase_margin_deg: pm,
                delay_margin_s: Some(pm.rem_euclid(360.0).to_radians() / w),
            });
        }
        // arg L = -180 deg: Im L changes sign where Re L < 0.
        if (imag(z0) > 0.0) != (imag(z1) > 0.0) && (z0.re < 0.0 || z1.re < 0.0) {
            let w = refine(&imag, ws[k], ws[k + 1]);
            let z = l(w);
            if z.re < 0.0 {
                phase_crossings.push(PhaseCrossing {
                    frequency: w,
                    gain_margin: 1.0 / z.norm(),
                });
            }
        }
    }
    let best = |it: &mut dyn Iterator<Item = [f64; 2]>, smallest: bool| {
        it.fold(None, |acc: Option<[f64; 2]>, x| match acc {
            Some(a) if (smallest && a[0] <= x[0]) || (!smallest && a[0] >= x[0]) => Some(a),
            _ => Some(x),
        })
    };
    let gain_margin = best(
        &mut phase_crossings
            .iter()
            .filter(|p| p.gain_margin > 1.0)
            .map(|p| [p.gain_margin, p.frequency]),
        true,
    );
    let gain_margin_lower = best(
        &mut phase_crossings
            .iter()
            .filter(|p| p.gain_margin < 1.0)
            .map(|p| [p.gain_margin, p.frequency]),
        false,
    );
    let phase_margin_deg = best(
        &mut gain_crossings
            .iter()
            .map(|g| [g.phase_margin_deg, g.frequency]),
        true,
    );
    let delay_margin_s = best(
        &mut gain_crossings
            .iter()
            .filter_map(|g| g.delay_margin_s.map(|d| [d, g.frequency])),
        true,
    );
    // Peaks on the grid, refined by a golden-section search around the best grid point.
    let peak = |f: &dyn Fn(Complex<f64>) -> f64| -> [f64; 2] {
        let (mut k, mut v) = (0, f64::NEG_INFINITY);
        for (i, z) in vals.iter().enumerate() {
            let x = f(*z);
            if x > v {
                (k, v) = (i, x);
            }
        }
        let (mut a, mut b) = (ws[k.saturating_sub(1)].ln(), ws[(k + 1).min(GRID - 1)].ln());
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..80 {
            let (c, d) = (b - g * (b - a), a + g * (b - a));
            if f(l(c.exp())) > f(l(d.exp())) {
                b = d;
            } else {
                a = c;
            }
        }
        let w = (0.5 * (a + b)).exp();
        let x = f(l(w));
        if x >= v {
            [x, w]
        } else {
            [v, ws[k]]
        }
    };
    let one = Complex::new(1.0, 0.0);
    let ms = peak(&|z| 1.0 / (one + z).norm());
    let mt = peak(&|z| (z / (one + z)).norm());
    let dm = peak(&|z| ((one - z) / (one + z)).norm());
    let alpha = 2.0 / dm[0];
    let disk_gain_range = if alpha < 2.0 {
        [
            (1.0 - alpha / 2.0) / (1.0 + alpha / 2.0),
            (1.0 + alpha / 2.0) / (1.0 - alpha / 2.0),
        ]
    } else {
        [(1.0 - alpha / 2.0) / (1.0 + alpha / 2.0), f64::INFINITY]
    };
    let bandwidth = ws
        .iter()
        .zip(&vals)
        .find(|(_, z)| (**z / (one + **z)).norm() < std::f64::consts::FRAC_1_SQRT_2)
        .map(|(w, _)| *w);
    Margins {
        gain_margin,
        gain_margin_lower,
        phase_margin_deg,
        delay_margin_s,
        delay_margin_samples: ts.and_then(|t| delay_margin_s.map(|d| d[0] / t)),
        disk_margin: [alpha, dm[1]],
        disk_gain_range,
        disk_phase_deg: (2.0 * (alpha / 2.0).atan()).to_degrees(),
        ms,
        mt,
        bandwidth,
        gain_crossings,
        phase_crossings,
        frequency_range: [w_lo, w_hi],
        closed_loop_stable: None,
    }
}

/// Largest |z| of `A + B C^T` (the loop closed).
/// The spectral radius of the sampled loop of any controller with the plant `a`, constant `b`
/// (exact ZOH at `ts`), closed: below 1 is stable; infinite when the eigenvalues fail.
pub fn controller_closed_radius<C: crate::control::controller::Controller>(
    a: &[f64],
    b: f64,
    ctrl: &C,
    ts: f64,
) -> f64 {
    let (am, bm, cm) = linear::controller_loop_broken(a, b, ctrl, ts);
    closed_radius(&am, &bm, &cm)
}

fn closed_radius(a: &DMatrix<f64>, b: &DVector<f64>, c: &DVector<f64>) -> f64 {
    crate::base::spectrum::eigenvalues(&(a + b * c.transpose())).map_or(f64::INFINITY, |e| {
        e.iter().map(|z| z.norm()).fold(0.0, f64::max)
    })
}

/// A phase in (-180, 180] deg.
fn wrap(deg: f64) -> f64 {
    let mut d = deg % 360.0;
    if d <= -180.0 {
        d += 360.0;
    }
    if d > 180.0 {
        d -= 360.0;
    }
    d
}

/// `-C (s I - A)^-1 B` at complex `s`.
fn response(a: &DMatrix<f64>, b: &DVector<f64>, c: &DVector<f64>, s: Complex<f64>) -> Complex<f64> {
    let n = a.nrows();
    let m = DMatrix::from_fn(n, n, |i, j| {
        let d = if i == j { s } else { Complex::new(0.0, 0.0) };
        d - Complex::new(a[(i, j)], 0.0)
    });
    let rhs = b.map(|x| Complex::new(x, 0.0));
    match m.lu().solve(&rhs) {
        Some(x) => -c
            .iter()
            .zip(x.iter())
            .map(|(ci, xi)| xi * *ci)
            .sum::<Complex<f64>>(),
        None => Complex::new(f64::NAN, f64::NAN),
    }
}

/// The sampled-data loop gain `L(e^(j w Ts))` (broken at the plant input, negative-feedback
/// convention) at each frequency of `ws` [rad/s].
pub fn sampled_loop_gain(
    a: &[f64],
    b: f64,
    spec: &ControllerSpec,
    ts: f64,
    ws: &[f64],
) -> Vec<Complex<f64>> {
    let (am, bm, cm) = linear::sampled_loop_broken(a, b, spec, ts);
    ws.iter()
        .map(|&w| response(&am, &bm, &cm, Complex::from_polar(1.0, w * ts)))
        .collect()
}

/// Margins of the sampled-data loop exactly as simulated (controller's discrete state space at
/// `ts`, plant by exact ZOH), broken at the plant input, for plant `a` (eq. 1) and constant `b`.
pub fn sampled_margins(a: &[f64], b: f64, spec: &ControllerSpec, ts: f64) -> Margins {
    let (am, bm, cm) = linear::sampled_loop_broken(a, b, spec, ts);
    discrete_margins(&am, &bm, &cm, ts)
}

/// Margins of the discrete loop `L(z) = -C (zI - A)^-1 B` at `ts`, up to the Nyquist frequency,
/// with the closed loop's stability.
fn discrete_margins(am: &DMatrix<f64>, bm: &DVector<f64>, cm: &DVector<f64>, ts: f64) -> Margins {
    let nyquist = std::f64::consts::PI / ts;
    let mut m = margins_of(
        |w| response(am, bm, cm, Complex::from_polar(1.0, w * ts)),
        nyquist * 1e-6,
        nyquist * (1.0 - 1e-9),
        Some(ts),
    );
    m.closed_loop_stable = Some(closed_radius(am, bm, cm) < 1.0);
    m
}

/// Margins of the sampled-data loop of any controller (LADRC, PID, the modified ADRC) with the
/// plant `a`, constant `b` (exact ZOH at `ts`), broken at the plant input; the controller's
/// linear map is identified from its step function ([`linear::identify`]).
pub fn controller_margins<C: crate::control::controller::Controller>(
    a: &[f64],
    b: f64,
    ctrl: &C,
    ts: f64,
) -> Margins {
    let (am, bm, cm) = linear::controller_loop_broken(a, b, ctrl, ts);
    discrete_margins(&am, &bm, &cm, ts)
}

/// Margins of the continuous-time loop, broken at the plant input.
pub fn continuous_margins(a: &[f64], b: f64, spec: &ControllerSpec) -> Margins {
    let (am, bm, cm) = linear::continuous_loop_broken(a, b, spec);
    let fastest = crate::base::spectrum::eigenvalues(&am)
        .map(|e| e.iter().map(|z| z.norm()).fold(1.0, f64::max))
        .unwrap_or(1e3);
    let mut m = margins_of(
        |w| response(&am, &bm, &cm, Complex::new(0.0, w)),
        1e-4,
        fastest * 1e3,
        None,
    );
    m.closed_loop_stable = Some(
        crate::base::spectrum::eigenvalues(&(&am + &bm * cm.transpose()))
            .is_some_and(|e| e.iter().all(|z| z.re < 0.0)),
    );
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An integrator with a proportional gain, L = k/s: gain crossover at k, 90 deg of phase
    /// margin, delay margin pi/(2k), no phase crossover (infinite gain margin).
    #[test]
    fn integrator_with_p_by_hand() {
        let k = 7.0;
        let m = margins_of(
            |w| Complex::new(k, 0.0) / Complex::new(0.0, w),
            1e-3,
            1e4,
            None,
        );
        let pm = m.phase_margin_deg.unwrap();
        assert!(
            (pm[1] - k).abs() < 1e-9 * k && (pm[0] - 90.0).abs() < 1e-9,
            "{pm:?}"
        );
        let dm = m.delay_margin_s.unwrap();
        assert!((dm[0] - std::f64::consts::PI / (2.0 * k)).abs() < 1e-9 * dm[0]);
        assert!(m.gain_margin.is_none() && m.phase_crossings.is_empty());
        // |S| peaks at 1 at high frequency; the disk margin of k/s is 2 (alpha = 2: any gain up).
        assert!((m.ms[0] - 1.0).abs() < 1e-6);
    }

    /// L = k e^(-s tau)/s: the phase crosses -180 deg at w = pi/(2 tau), where the gain margin is
    /// pi/(2 k tau); the phase margin is 90 deg - k tau.
    #[test]
    fn integrator_with_delay_by_hand() {
        let (k, tau) = (2.0, 0.1);
        let m = margins_of(
            |w| Complex::new(k, 0.0) * Complex::from_polar(1.0, -w * tau) / Complex::new(0.0, w),
            1e-3,
            40.0,
            None,
        );
        let gm = m.gain_margin.unwrap();
        let want = std::f64::consts::PI / (2.0 * k * tau);
        assert!((gm[0] - want).abs() < 1e-9 * want, "{gm:?} vs {want}");
        assert!((gm[1] - std::f64::consts::PI / (2.0 * tau)).abs() < 1e-9 * gm[1]);
        let pm = m.phase_margin_deg.unwrap();
        assert!(
            (pm[0] - (90.0 - (k * tau).to_degrees())).abs() < 1e-9,
            "{pm:?}"
        );
    }

    /// A second-order loop, L = k/(s (s + a)): the crossover solves w sqrt(w^2 + a^2) = k and the
    /// phase margin is 90 deg - atan(w_c / a).
    #[test]
    fn second_order_by_hand() {
        let (k, a) = (30.0, 4.0);
        let m = margins_of(
            |w| Complex::new(k, 0.0) / (Complex::new(0.0, w) * Complex::new(a, w)),
            1e-3,
            1e4,
            None,
        );
        // w^4 + a^2 w^2 - k^2 = 0
        let wc = ((-a * a + (a.powi(4) + 4.0 * k * k).sqrt()) / 2.0).sqrt();
        let pm = m.phase_margin_deg.unwrap();
        assert!((pm[1] - wc).abs() < 1e-9 * wc, "{pm:?} vs {wc}");
        assert!((pm[0] - (90.0 - (wc / a).atan().to_degrees())).abs() < 1e-9);
        // Ms by hand on a fine grid.
        let ms = (0..200_000)
            .map(|i| 1e-2 * 1.0001f64.powi(i))
            .map(|w| {
                1.0 / (Complex::new(1.0, 0.0)
                    + Complex::new(k, 0.0) / (Complex::new(0.0, w) * Complex::new(a, w)))
                .norm()
            })
            .fold(0.0, f64::max);
        assert!((m.ms[0] - ms).abs() < 1e-6 * ms, "{} vs {ms}", m.ms[0]);
    }
}
