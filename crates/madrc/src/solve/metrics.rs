//! Tracking metrics, accumulated sample by sample without storing the trajectory.

use serde::Serialize;

pub use crate::base::grid::extent;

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
pub struct MetricsAccumulator(MetricsLanes<1>);

impl MetricsAccumulator {
    /// For sample time `ts` [s] and run length `duration` [s]; u starts at `u0` [V].
    pub fn new(ts: f64, duration: f64, u0: f64) -> Self {
        MetricsAccumulator(MetricsLanes::new(ts, duration, u0))
    }

    /// Adds the sample at time `t` [s] with error `e` [m] and command `u` [V].
    #[inline]
    pub fn push(&mut self, t: f64, e: f64, u: f64) {
        self.0.push(t, &[e], &[u]);
    }

    /// The metrics so far.
    pub fn finish(&self) -> Metrics {
        self.0.finish(0)
    }
}

/// [`MetricsAccumulator`] for `L` runs sampled at the same instants (lock-step lanes), by field,
/// so that one operation serves every lane; each lane's numbers are the bits a
/// [`MetricsAccumulator`] of its own would give.
#[derive(Clone, Debug)]
pub struct MetricsLanes<const L: usize> {
    ts: f64,
    half: f64,
    steps: u64,
    n_half: u64,
    sum_sq: [f64; L],
    sum_sq_half: [f64; L],
    u_prev: [f64; L],
    max_abs_error: [f64; L],
    max_abs_error_second_half: [f64; L],
    iae: [f64; L],
    itae: [f64; L],
    max_abs_u: [f64; L],
    total_variation_u: [f64; L],
}

impl<const L: usize> MetricsLanes<L> {
    /// For sample time `ts` [s] and run length `duration` [s]; u starts at `u0` [V] in every lane.
    pub fn new(ts: f64, duration: f64, u0: f64) -> Self {
        MetricsLanes {
            ts,
            half: 0.5 * duration,
            steps: 0,
            n_half: 0,
            sum_sq: [0.0; L],
            sum_sq_half: [0.0; L],
            u_prev: [u0; L],
            max_abs_error: [0.0; L],
            max_abs_error_second_half: [0.0; L],
            iae: [0.0; L],
            itae: [0.0; L],
            max_abs_u: [0.0; L],
            total_variation_u: [0.0; L],
        }
    }

    /// Adds every lane's sample at time `t` [s]: errors `e` [m] and commands `u` [V].
    #[inline(always)]
    pub fn push(&mut self, t: f64, e: &[f64; L], u: &[f64; L]) {
        let ts = self.ts;
        let a: [f64; L] = std::array::from_fn(|l| e[l].abs());
        for l in 0..L {
            self.sum_sq[l] += e[l] * e[l];
            self.max_abs_error[l] = self.max_abs_error[l].max(a[l]);
        }
        if t >= self.half - 1e-9 * ts {
            for l in 0..L {
                self.sum_sq_half[l] += e[l] * e[l];
                self.max_abs_error_second_half[l] = self.max_abs_error_second_half[l].max(a[l]);
            }
            self.n_half += 1;
        }
        for l in 0..L {
            self.iae[l] += a[l] * ts;
            self.itae[l] += t * a[l] * ts;
            self.max_abs_u[l] = self.max_abs_u[l].max(u[l].abs());
            self.total_variation_u[l] += (u[l] - self.u_prev[l]).abs();
        }
        self.u_prev = *u;
        self.steps += 1;
    }

    /// Lane `lane`'s metrics so far (`lane < L`).
    pub fn finish(&self, lane: usize) -> Metrics {
        let l = lane;
        let rms = |sum: f64, n: u64| if n > 0 { (sum / n as f64).sqrt() } else { 0.0 };
        Metrics {
            rms_error: rms(self.sum_sq[l], self.steps),
            max_abs_error: self.max_abs_error[l],
            rms_error_second_half: rms(self.sum_sq_half[l], self.n_half),
            max_abs_error_second_half: self.max_abs_error_second_half[l],
            iae: self.iae[l],
            itae: self.itae[l],
            max_abs_u: self.max_abs_u[l],
            total_variation_u: self.total_variation_u[l],
            steps: self.steps,
        }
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

    /// Three lanes give, bit for bit, the metrics of three accumulators of their own, across the
    /// second half's start.
    #[test]
    fn lanes_match_accumulators() {
        let (ts, duration) = (1e-3, 0.05);
        let mut lanes = MetricsLanes::<3>::new(ts, duration, 0.25);
        let mut one: [_; 3] = std::array::from_fn(|_| MetricsAccumulator::new(ts, duration, 0.25));
        for k in 0..50 {
            let t = k as f64 * ts;
            let e = [
                1e-3 * (k as f64).sin(),
                -2e-4 * k as f64,
                3e-5 * (0.3 * k as f64).cos(),
            ];
            let u = [(k as f64).cos(), 0.01 * k as f64, -0.5];
            lanes.push(t, &e, &u);
            for l in 0..3 {
                one[l].push(t, e[l], u[l]);
            }
        }
        for l in 0..3 {
            let (a, b) = (lanes.finish(l), one[l].finish());
            assert_eq!(a, b, "lane {l}");
            assert!(a.rms_error_second_half > 0.0 && a.steps == 50);
        }
    }
}
