//! Tracking metrics, accumulated sample by sample without storing the trajectory.

use serde::Serialize;

pub use crate::numeric::extent;

/// Metrics of one run; every field in SI units (errors in m, u in V, times in s).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Metrics {
    /// RMS of e over all samples [m].
    pub rms_error: f64,
    /// max |e| over all samples [m].
    pub max_abs_error: f64,
    /// RMS of e over the samples with t >= duration/2 [m].
    pub rms_error_second_half: f64,
    /// max |e| over the second half [m].
    pub max_abs_error_second_half: f64,
    /// Integral of |e| dt, rectangle rule at Ts [m s].
    pub iae: f64,
    /// Integral of t |e| dt [m s^2].
    pub itae: f64,
    /// max |u| [V].
    pub max_abs_u: f64,
    /// Total variation of u, sum |u(k) - u(k-1)| [V].
    pub total_variation_u: f64,
    /// Controller samples taken.
    pub steps: u64,
}

/// Running accumulator for [`Metrics`].
#[derive(Clone, Debug)]
pub struct MetricsAccumulator {
    ts: f64,
    half: f64,
    sum_sq: f64,
    sum_sq_half: f64,
    n_half: u64,
    u_prev: f64,
    m: Metrics,
}

impl MetricsAccumulator {
    /// For sample time `ts` [s] and run length `duration` [s]; u starts at `u0` [V].
    pub fn new(ts: f64, duration: f64, u0: f64) -> Self {
        MetricsAccumulator {
            ts,
            half: 0.5 * duration,
            sum_sq: 0.0,
            sum_sq_half: 0.0,
            n_half: 0,
            u_prev: u0,
            m: Metrics::default(),
        }
    }

    /// Adds the sample at time `t` with error `e` and command `u`.
    #[inline]
    pub fn push(&mut self, t: f64, e: f64, u: f64) {
        let a = e.abs();
        self.sum_sq += e * e;
        self.m.max_abs_error = self.m.max_abs_error.max(a);
        if t >= self.half - 1e-9 * self.ts {
            self.sum_sq_half += e * e;
            self.n_half += 1;
            self.m.max_abs_error_second_half = self.m.max_abs_error_second_half.max(a);
        }
        self.m.iae += a * self.ts;
        self.m.itae += t * a * self.ts;
        self.m.max_abs_u = self.m.max_abs_u.max(u.abs());
        self.m.total_variation_u += (u - self.u_prev).abs();
        self.u_prev = u;
        self.m.steps += 1;
    }

    /// The metrics so far.
    pub fn finish(&self) -> Metrics {
        let mut m = self.m;
        if m.steps > 0 {
            m.rms_error = (self.sum_sq / m.steps as f64).sqrt();
        }
        if self.n_half > 0 {
            m.rms_error_second_half = (self.sum_sq_half / self.n_half as f64).sqrt();
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The smallest and the largest, and (inf, -inf) for nothing, so that any value extends it.
    #[test]
    fn extent_of_values() {
        assert_eq!(extent([3.0, -1.0, 2.0, 0.5]), (-1.0, 3.0));
        assert_eq!(extent([]), (f64::INFINITY, f64::NEG_INFINITY));
    }

    /// e = 1 for t < 1 and e = -2 after, u ramps: every metric by hand.
    #[test]
    fn metrics_by_hand() {
        let mut acc = MetricsAccumulator::new(0.5, 2.0, 0.0);
        for (k, (e, u)) in [(1.0, 1.0), (1.0, 2.0), (-2.0, 1.0), (-2.0, 3.0)]
            .iter()
            .enumerate()
        {
            acc.push(k as f64 * 0.5, *e, *u);
        }
        let m = acc.finish();
        assert!((m.rms_error - (10.0f64 / 4.0).sqrt()).abs() < 1e-15);
        assert_eq!(m.max_abs_error, 2.0);
        assert!((m.rms_error_second_half - 2.0).abs() < 1e-15);
        assert!((m.iae - 3.0).abs() < 1e-15);
        assert!((m.itae - (0.0 + 0.5 + 2.0 + 3.0) * 0.5).abs() < 1e-15);
        assert_eq!(m.max_abs_u, 3.0);
        assert_eq!(m.total_variation_u, 1.0 + 1.0 + 1.0 + 2.0);
        assert_eq!(m.steps, 4);
    }
}
