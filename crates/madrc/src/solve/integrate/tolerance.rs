//! The substep control of the tolerance methods: each checked interval is integrated again with
//! twice the substeps, and [`ToleranceControl::decide`] keeps the finer result, changes the
//! substeps and schedules the next check. The scalar integrator and the lanes share it.

use super::{Scheme, Stats, CHECK_EVERY, MAX_SUBSTEPS};

/// A checked interval, integrated with `n` substeps and again with `2n`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Check {
    /// How far apart the two results' positions will be an interval on
    /// ([`Plant::error_ahead`]) [m].
    pub(crate) apart: f64,
    /// The size of the `2n` result by the same measure, its distance from the zero state [m]:
    /// below a few ulps of it a difference is rounding, not error.
    pub(crate) scale: f64,
}

/// The substeps of `Method::Rk4Tolerance` (and `Etd2Tolerance`, `Etd3Tolerance`) and when to check them next. Shared by the scalar
/// integrator and the Monte Carlo lanes (one per lane), so both decide alike.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ToleranceControl {
    /// Substeps in use.
    pub(crate) n: usize,
    /// The next interval to check, and the gap before the one after it.
    next: u64,
    gap: u64,
    /// After a doubling: the substeps and the estimate before it, to see whether it paid.
    doubled_from: Option<(usize, f64)>,
    /// No doubling before this interval: the last one did not lower the estimate.
    hold_until: u64,
}

impl ToleranceControl {
    /// One substep, the first interval checked.
    pub(crate) fn new() -> Self {
        ToleranceControl {
            n: 1,
            next: 0,
            gap: 1,
            doubled_from: None,
            hold_until: 0,
        }
    }

    /// True when interval `k` is to be checked.
    #[inline]
    pub(crate) fn due(&self, k: u64) -> bool {
        k >= self.next
    }

    /// The next interval to check.
    #[inline]
    pub(crate) fn next(&self) -> u64 {
        self.next
    }

    /// The decision on checked interval `k`, integrated by `scheme` with `n` substeps and with
    /// `2n` (`check`): counts the `2n` run's work, adds the interval's error estimate (for the
    /// intervals up to the next check), updates `n` and schedules the next check. True when the
    /// interval keeps the finer result.
    pub(crate) fn decide(
        &mut self,
        stats: &mut Stats,
        scheme: Scheme,
        k: u64,
        check: Check,
        tolerance: f64,
        intervals: u64,
    ) -> bool {
        let m = self.n;
        stats.tolerance = tolerance;
        stats.rhs_evals += 2 * scheme.evals * m as u64;
        // Richardson: halving the step divides the error by 2^order.
        let gain = f64::from(1u32 << scheme.order);
        let est = check.apart * gain / (gain - 1.0);
        // Below a few ulps of the state's size the estimate is rounding, not error. Each of the
        // two runs' substeps adds its own rounding, so that floor grows as the substeps do, about
        // as their square root: without the growth a tolerance below rounding doubled the
        // substeps to MAX_SUBSTEPS, each doubling adding rounding rather than removing error.
        let roundoff = 64.0 * f64::EPSILON * check.scale * (m as f64).sqrt();
        // The budget: the estimates added up so far, with this one for the intervals up to the
        // next check, stay within the share of `tolerance` for the intervals run by then. A calm
        // stretch leaves budget for a short burst, which then need not double the substeps.
        let calm_gap = (2 * self.gap).min(CHECK_EVERY);
        let allowed = tolerance * ((k + calm_gap) as f64 / intervals.max(1) as f64).min(1.0);
        let projected = stats.error_estimate + est * calm_gap as f64;
        // A doubling that did not halve the estimate (where `gain` says 4, 8 or 16): the difference
        // is rounding, which more substeps only add to. Back to the substeps before it, and no
        // doubling for CHECK_EVERY intervals.
        if let Some((before, was)) = self.doubled_from.take() {
            if m == 2 * before && est > 0.5 * was {
                self.hold_until = k + CHECK_EVERY;
                self.n = before;
                self.gap = 1;
                self.next = k + 1;
                stats.error_estimate += est;
                return false;
            }
        }
        let finer =
            projected > allowed && est > roundoff && 2 * m <= MAX_SUBSTEPS && k >= self.hold_until;
        // Halving multiplies the error by about `gain`; a factor 4 to spare.
        let coarser =
            !finer && m > 1 && stats.error_estimate + 4.0 * gain * est * calm_gap as f64 <= allowed;
        // After a change look again at once; while nothing changes, less and less often.
        self.gap = if finer || coarser { 1 } else { calm_gap };
        self.next = k + self.gap;
        // The checked interval itself, then the unchecked ones up to the next check (none after
        // a change).
        if finer {
            stats.error_estimate += est / gain;
            stats.rejected += 1;
            self.n = 2 * m;
            self.doubled_from = Some((m, est));
        } else {
            stats.error_estimate += est * self.gap as f64;
            if coarser {
                self.n = m / 2;
            }
        }
        finer
    }
}
