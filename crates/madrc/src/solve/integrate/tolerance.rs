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
    /// After a doubling: the substeps, the estimate and the held input before it, to see
    /// whether it paid.
    doubled_from: Option<(usize, f64, f64)>,
    /// No doubling before this interval: the last one did not lower the estimate.
    hold_until: u64,
    /// The held input of the interval now, of the last [`RECENT`] checked ones (a ring, the
    /// newest at `newest`), and the largest |v| of the run so far [V].
    input: f64,
    checked_inputs: [f64; RECENT],
    newest: usize,
    reach: f64,
}

/// Checked inputs remembered: a valve chattering between its limits (sensor noise through a
/// high-gain loop) moves by its whole range every interval; once both ends have been checked,
/// another swing to one of them is no burst.
const RECENT: usize = 4;

impl ToleranceControl {
    /// One substep, the first interval checked.
    pub(crate) fn new() -> Self {
        ToleranceControl {
            n: 1,
            next: 0,
            gap: 1,
            doubled_from: None,
            hold_until: 0,
            input: 0.0,
            checked_inputs: [0.0; RECENT],
            newest: 0,
            reach: 0.0,
        }
    }

    /// Takes the held input v of the interval about to run [V].
    #[inline(always)]
    pub(crate) fn input(&mut self, v: f64) {
        self.input = v;
        self.reach = self.reach.max(v.abs());
    }

    /// True when interval `k` is to be checked: as scheduled, or at once when the held input
    /// lies more than a quarter of the run's largest |v| from that of each of the last
    /// [`RECENT`] checks. The last check's estimate stands for the intervals up to the next
    /// only while the loop does what it did then: a limit cycle's onset or a valve slamming to
    /// its limit between two checks 64 intervals apart was integrated with the calm stretch's
    /// substeps unseen. Checking every swing of a chattering valve instead tripled the work of
    /// a run whose intervals are two kinds, both checked.
    #[inline]
    pub(crate) fn due(&self, k: u64) -> bool {
        k >= self.next
            || self
                .checked_inputs
                .iter()
                .all(|c| (self.input - c).abs() > 0.25 * self.reach)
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
        self.newest = (self.newest + 1) % RECENT;
        self.checked_inputs[self.newest] = self.input;
        stats.tolerance = tolerance;
        stats.rhs_evals += 2 * scheme.evals * m as u64;
        stats.checks += 1;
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
        let share = |n: u64| tolerance * (n as f64 / intervals.max(1) as f64);
        // What the intervals up to the next check may add: what is left of the share for the
        // intervals run by then, but never less than their own share. Once a burst has spent
        // more than its share (the estimate only ever grows) the rest of the run keeps to the
        // tolerance's rate: without the floor every later check doubled the substeps up to
        // MAX_SUBSTEPS, which cannot take back what is spent. The run then reports the
        // tolerance not met.
        let room = (share(k + calm_gap).min(tolerance) - stats.error_estimate).max(share(calm_gap));
        let projected = est * calm_gap as f64;
        // A doubling that did not halve the estimate (where `gain` says 4, 8 or 16), on an
        // interval like the one doubled (the held input within a sixteenth of the run's largest
        // |v| of what it was) and within 256 rounding floors: the difference is rounding,
        // which more substeps only add to. Back to the substeps before it, and no doubling for
        // CHECK_EVERY intervals. Where the input has moved (a valve slamming to its
        // limit) the interval checked next simply has more error than the one doubled, and that
        // is no reason to stop refining.
        if let Some((before, was, input)) = self.doubled_from.take() {
            let alike = (self.input - input).abs() <= self.reach / 16.0;
            if m == 2 * before && est > 0.5 * was && est < 256.0 * roundoff && alike {
                self.hold_until = k + CHECK_EVERY;
                self.n = before;
                self.gap = 1;
                self.next = k + 1;
                stats.error_estimate += est;
                return false;
            }
        }
        let finer =
            projected > room && est > roundoff && 2 * m <= MAX_SUBSTEPS && k >= self.hold_until;
        // Halving multiplies the error by about `gain`; a factor 4 to spare.
        let coarser = !finer && m > 1 && 4.0 * gain * projected <= room;
        // After a change look again at once; while nothing changes, less and less often.
        self.gap = if finer || coarser { 1 } else { calm_gap };
        self.next = k + self.gap;
        // The checked interval itself, then the unchecked ones up to the next check (none after
        // a change).
        if finer {
            stats.error_estimate += est / gain;
            stats.rejected += 1;
            self.n = 2 * m;
            self.doubled_from = Some((m, est, self.input));
        } else {
            stats.error_estimate += est * self.gap as f64;
            if coarser {
                self.n = m / 2;
            }
        }
        finer
    }
}
