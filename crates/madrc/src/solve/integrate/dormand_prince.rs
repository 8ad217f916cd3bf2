//! Embedded explicit Runge-Kutta with adaptive steps (`Method::Dopri5`): the method is its tableau,
//! given as data; the step loop below runs any first-same-as-last (FSAL) pair.

use super::{IntegrationError, Stats, V};
use crate::model::plant::{Plant, MAX_ORDER};

/// The Butcher tableau of an FSAL embedded pair with `S` stages: the last row of `a` holds the
/// propagated solution's weights, and its stage is evaluated at that solution (first same as last).
pub(super) struct Tableau<const S: usize> {
    /// Nodes c_s (fractions of the step).
    pub c: [f64; S],
    /// Stage coefficients a_sj (row s uses the stages j < s); row S-1 holds the weights b.
    pub a: [[f64; S]; S],
    /// Error weights e_s = b_s - b*_s of the embedded lower-order solution.
    pub e: [f64; S],
    /// Order of the error estimate (the lower order of the pair).
    pub estimate_order: i32,
}

/// Dormand & Prince (1980), RK5(4)7FM: 5th-order solution, 4th-order error estimate.
pub(super) const DOPRI5: Tableau<7> = Tableau {
    c: [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0],
    a: [
        [0.0; 7],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
            0.0,
            0.0,
        ],
        [
            35.0 / 384.0,
            0.0,
            500.0 / 1113.0,
            125.0 / 192.0,
            -2187.0 / 6784.0,
            11.0 / 84.0,
            0.0,
        ],
    ],
    e: [
        71.0 / 57600.0,
        0.0,
        -71.0 / 16695.0,
        71.0 / 1920.0,
        -17253.0 / 339200.0,
        22.0 / 525.0,
        -1.0 / 40.0,
    ],
    estimate_order: 4,
};

/// Advances `x` over `span = [t0, t1]` with `u` held, by steps of `tab` whose length `h` is carried
/// between calls; the error per step, scaled by `tol = [rtol, atol]` per component, stays at most 1.
#[allow(clippy::too_many_arguments)]
pub(super) fn advance<P: Plant + ?Sized, const S: usize>(
    tab: &Tableau<S>,
    h_carried: &mut f64,
    stats: &mut Stats,
    plant: &P,
    [t0, t1]: [f64; 2],
    x: &mut [f64],
    u: f64,
    [rtol, atol]: [f64; 2],
) -> Result<(), IntegrationError> {
    let exponent = -1.0 / (tab.estimate_order + 1) as f64;
    let n = plant.dim();
    let span = t1 - t0;
    if *h_carried <= 0.0 || *h_carried > span {
        *h_carried = span;
    }
    let mut t = t0;
    let mut k: [V; S] = [[0.0; MAX_ORDER]; S];
    // The input jumps at the sample instant, so the first stage is always evaluated afresh.
    plant.deriv(t, &x[..n], u, &mut k[0]);
    stats.rhs_evals += 1;
    while t < t1 {
        let last = t + *h_carried >= t1 - 1e-12 * span;
        let h = if last { t1 - t } else { *h_carried };
        let mut xs = [0.0; MAX_ORDER];
        for s in 1..S {
            for i in 0..n {
                let mut acc = x[i];
                for (j, kj) in k.iter().enumerate().take(s) {
                    acc += h * tab.a[s][j] * kj[i];
                }
                xs[i] = acc;
            }
            plant.deriv(t + tab.c[s] * h, &xs[..n], u, &mut k[s]);
        }
        stats.rhs_evals += S as u64 - 1;
        // xs holds the propagated solution (the last stage is evaluated at it: FSAL).
        let mut err = 0.0f64;
        for i in 0..n {
            let mut e = 0.0;
            for (s, ks) in k.iter().enumerate() {
                e += tab.e[s] * ks[i];
            }
            let sc = atol + rtol * x[i].abs().max(xs[i].abs());
            err = err.max((h * e / sc).abs());
        }
        if err <= 1.0 {
            t = if last { t1 } else { t + h };
            x[..n].copy_from_slice(&xs[..n]);
            k[0] = k[S - 1];
            stats.steps += 1;
            let fac = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(exponent)).clamp(0.2, 5.0)
            };
            if !last {
                *h_carried = h * fac;
            } else {
                // keep the step that was planned, not the clipped remainder
                *h_carried = h_carried.max(h * fac).min(span);
            }
        } else {
            stats.rejected += 1;
            let fac = if err.is_finite() {
                (0.9 * err.powf(exponent)).clamp(0.1, 0.9)
            } else {
                0.1
            };
            *h_carried = h * fac;
            if *h_carried <= 1e-14 * (1.0 + t.abs()) {
                return Err(IntegrationError::StepSizeTooSmall { time: t });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tableau is consistent: each row of `a` sums to its node, the error weights sum to zero
    /// (both solutions integrate a constant exactly), and the weights have order 5 on
    /// quadrature (sum b_s c_s^(q-1) = 1/q for q = 1..5).
    #[test]
    fn the_tableau_satisfies_its_order_conditions() {
        let t = &DOPRI5;
        for s in 0..7 {
            let row: f64 = t.a[s].iter().sum();
            assert!(
                (row - t.c[s]).abs() < 1e-14,
                "row {s}: {row} against {}",
                t.c[s]
            );
        }
        assert!(t.e.iter().sum::<f64>().abs() < 1e-15);
        for q in 1..=5 {
            let quad: f64 = (0..7).map(|s| t.a[6][s] * t.c[s].powi(q - 1)).sum();
            assert!((quad - 1.0 / q as f64).abs() < 1e-14, "q = {q}: {quad}");
        }
        // The embedded solution b* = b - e has order 4 but not 5.
        let embedded = |q: i32| -> f64 {
            (0..7)
                .map(|s| (t.a[6][s] - t.e[s]) * t.c[s].powi(q - 1))
                .sum()
        };
        for q in 1..=4 {
            assert!((embedded(q) - 1.0 / q as f64).abs() < 1e-14, "q = {q}");
        }
        assert!((embedded(5) - 0.2).abs() > 1e-6);
    }
}
