//! Integration of a plant over one zero-order-hold interval.
//!
//! Written here rather than taken from an ODE crate because each call integrates a small
//! fixed-size state over exactly one sample interval with the input held, must not allocate, and
//! must stop exactly at the sample instant; the ODE crates on crates.io allocate per solve and
//! would restart their step-size control at every sample.

use crate::model::plant::{Plant, MAX_ORDER};
pub(crate) use exponential::ValveFlowEtd;
pub(crate) use exponential3::ValveFlowEtd3;
use lanes::valve_flow_lanes;
pub(crate) use lanes::{valve_flow_rhs, Lanes};
use rk4::rk4;
pub use rk4::rk4_lanes;
use serde::Serialize;
pub(crate) use tolerance::{Check, ToleranceControl};
pub(crate) use valve_flow::{Prepared, ValveFlowCache, ValveFlowRk4};

/// `[f(0), .., f(L - 1)]` for the lane kernels: one value per lane.
macro_rules! each {
    (|$l:ident| $e:expr) => {
        std::array::from_fn(|$l| $e)
    };
}

mod exponential;
mod exponential3;
mod lanes;
mod rk4;
mod tolerance;
mod valve_flow;

/// Integration method between samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Classic fixed-step Runge-Kutta 4 with `substeps` equal steps per sample.
    Rk4 {
        /// Steps per sample interval (>= 1).
        substeps: usize,
    },
    /// RK4 with the substeps chosen to meet a position accuracy: checked intervals are also
    /// integrated with twice the substeps from the same start, and the Richardson estimates
    /// `16/15 d` of the intervals' errors, `d` the two results' distance one interval ahead
    /// ([`Plant::error_ahead`]: for `[y, y', ..]` the position error the state's error makes
    /// by the end of the next interval), added up (each standing for the intervals up to the
    /// next check), are held within `tolerance k / intervals` after `k` intervals, so that the
    /// sum over the run stays below `tolerance`. The substeps double when a check would exceed
    /// that budget (that interval then keeps the finer result) and halve when 64 times its
    /// estimate would still fit. After a change the next interval is
    /// checked, then the gap between checks doubles up to [`CHECK_EVERY`], so that a short
    /// burst of error costs a few fine intervals, not [`CHECK_EVERY`]. With the substeps
    /// unchanged the result is bit-identical to `Rk4` with the same substeps.
    Rk4Tolerance {
        /// Position accuracy of the whole run [m].
        tolerance: f64,
        /// Intervals in the run.
        intervals: u64,
    },
    /// The exponential integrator ETD2RK for the valve-flow EHA of eq. (1) (exact for the
    /// linear part with the command held, second order in the valve-flow root;
    /// `integrate/exponential.rs` in the source), `substeps` equal steps per sample. A plant of
    /// another form is integrated by RK4.
    Etd2 {
        /// Steps per sample interval (>= 1).
        substeps: usize,
    },
    /// `Etd2` with its substeps chosen to a position accuracy as in `Rk4Tolerance`, with the
    /// Richardson estimate of second order, `4/3 d`, and 16 (not 64) times it to halve (a plant
    /// of another form: RK4 and its estimate).
    Etd2Tolerance {
        /// Position accuracy of the whole run [m].
        tolerance: f64,
        /// Intervals in the run.
        intervals: u64,
    },
    /// The exponential integrator ETD3RK for the valve-flow EHA of eq. (1) (exact for the
    /// linear part with the command held, third order in the valve-flow root, three square
    /// roots a step; `integrate/exponential3.rs`), `substeps` equal steps per sample. A plant
    /// of another form is integrated by RK4.
    Etd3 {
        /// Steps per sample interval (>= 1).
        substeps: usize,
    },
    /// `Etd3` with its substeps chosen to a position accuracy as in `Rk4Tolerance`, with the
    /// Richardson estimate of third order, `8/7 d`, and 32 times it to halve.
    Etd3Tolerance {
        /// Position accuracy of the whole run [m].
        tolerance: f64,
        /// Intervals in the run.
        intervals: u64,
    },
    /// Adaptive Dormand-Prince 5(4), local error `<= atol + rtol |x|` per component, step clipped to
    /// land exactly on each sample instant.
    Dopri5 {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance [state units].
        atol: f64,
    },
}

/// Work counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Stats {
    /// Right-hand-side evaluations.
    pub rhs_evals: u64,
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps (adaptive only).
    pub rejected: u64,
    /// With a tolerance: the estimated global position error, the sum of the checked
    /// intervals' estimates, each counted for the intervals up to the next check [m].
    /// Zero for fixed schemes.
    pub error_estimate: f64,
    /// With a tolerance: the substeps per interval in use at the end.
    pub substeps: usize,
    /// With a tolerance (`Method::Rk4Tolerance`, `Method::Etd2Tolerance`,
    /// `Method::Etd3Tolerance`): the global position accuracy asked for [m]. Zero otherwise.
    pub tolerance: f64,
    /// The kernel of the last interval: `"rk4"`, `"etd2rk"` or `"etd3rk"` (the exponential
    /// integrators) or `"dopri5"` (empty before the first).
    pub kernel: &'static str,
}

impl Stats {
    /// Counts an interval of `substeps` steps of `scheme`.
    #[inline(always)]
    pub(crate) fn count(&mut self, scheme: Scheme, substeps: usize) {
        self.kernel = scheme.name;
        self.rhs_evals += scheme.evals * substeps as u64;
        self.steps += substeps as u64;
    }

    /// With a tolerance: whether [`Stats::error_estimate`] is within it. False where rounding
    /// sets a floor above the tolerance, or where [`MAX_SUBSTEPS`] were not enough. `None` for
    /// the fixed schemes and Dopri5.
    ///
    /// ```
    /// use madrc::solve::integrate::Stats;
    /// let s = Stats { tolerance: 1e-9, error_estimate: 3e-10, ..Stats::default() };
    /// assert_eq!(s.tolerance_met(), Some(true));
    /// assert_eq!(Stats::default().tolerance_met(), None);
    /// ```
    pub fn tolerance_met(&self) -> Option<bool> {
        (self.tolerance > 0.0).then_some(self.error_estimate <= self.tolerance)
    }
}

/// Longest gap between two checked intervals of `Method::Rk4Tolerance`.
pub const CHECK_EVERY: u64 = 64;

/// Most substeps `Method::Rk4Tolerance` takes per interval.
pub const MAX_SUBSTEPS: usize = 4096;

/// Why an interval could not be integrated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IntegrationError {
    /// The adaptive step fell below `1e-14 (1 + |t|)` at time t [s].
    StepSizeTooSmall {
        /// Time [s].
        time: f64,
    },
}

type V = [f64; MAX_ORDER];

/// What an integrator reads of a plant's right-hand side once rather than at every interval.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PlantForm {
    /// The valve-flow form ([`Plant::valve_flow_rhs`]), when the plant has it.
    rhs: Option<crate::model::plant::ValveFlowRhs>,
    /// True when the plant does not change between intervals (its form is not compared again).
    fixed: bool,
}

impl PlantForm {
    /// The form of a plant that stays the same for every interval it is used for.
    pub(crate) fn of<P: Plant + ?Sized>(plant: &P) -> Self {
        PlantForm {
            rhs: plant.valve_flow_rhs(),
            fixed: true,
        }
    }
}

/// An integrator with its work counters and, for Dopri5, the step size carried between intervals.
#[derive(Clone, Debug)]
pub struct Integrator {
    method: Method,
    h: f64,
    /// Substeps in use and the check schedule (`Rk4Tolerance`, `Etd2Tolerance`,
    /// `Etd3Tolerance`).
    control: ToleranceControl,
    /// Intervals advanced so far.
    k: u64,
    /// Work done so far.
    pub stats: Stats,
    /// The valve-flow kernels' constants, kept between intervals.
    rk4: ValveFlowCache<ValveFlowRk4<1>>,
    etd: ValveFlowCache<ValveFlowEtd<1>>,
    etd3: ValveFlowCache<ValveFlowEtd3<1>>,
}

/// How a kernel's error shrinks and what a step costs: what a tolerance's decisions need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Scheme {
    /// Order of the global error in the step length.
    pub(crate) order: i32,
    /// Right-hand-side evaluations a step.
    pub(crate) evals: u64,
    /// Its name in [`Stats::kernel`].
    pub(crate) name: &'static str,
}

impl Scheme {
    /// RK4.
    pub(crate) const RK4: Scheme = Scheme {
        order: 4,
        evals: 4,
        name: "rk4",
    };

    /// The scheme of the valve-flow kernel `K`.
    pub(crate) const fn of<K: Prepared<L>, const L: usize>() -> Scheme {
        Scheme {
            order: K::ORDER,
            evals: K::EVALS,
            name: K::NAME,
        }
    }
}

/// `substeps` steps over `[t0, t1]` with the actuator's output `v` held: the valve-flow kernel
/// `K` with its constants from `cache` (one slot for each substep count) when the plant has the
/// valve-flow form `vf`, the generic RK4 for other plants. Returns the scheme
/// that ran.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn steps<K: Prepared<1>, P: Plant + ?Sized>(
    cache: &mut ValveFlowCache<K>,
    plant: &P,
    vf: &PlantForm,
    t0: f64,
    t1: f64,
    substeps: usize,
    x: &mut [f64],
    v: f64,
) -> Scheme {
    if let (Some(rhs), 3) = (&vf.rhs, x.len()) {
        let mut y = [[x[0], x[1], x[2]]];
        let rhs = std::array::from_ref(rhs);
        let span = t1 - t0;
        // A constant flag in each branch: each call inlines a look-up without the other's test.
        let prepared = if vf.fixed {
            cache.get(rhs, span, substeps, false)
        } else {
            cache.get(rhs, span, substeps, true)
        };
        prepared.run(&mut y, [v]);
        x.copy_from_slice(&y[0]);
        return Scheme::of::<K, 1>();
    }
    rk4(plant, t0, t1, substeps, x, v);
    Scheme::RK4
}

/// What one interval to a tolerance works with: the kernel's constants, the substeps and the
/// check schedule, the counters and the interval's index.
struct ToTolerance<'a, K> {
    cache: &'a mut ValveFlowCache<K>,
    control: &'a mut ToleranceControl,
    stats: &'a mut Stats,
    k: &'a mut u64,
}

impl<K: Prepared<1>> ToTolerance<'_, K> {
    /// One interval to `tolerance` [m] over a run of `intervals` (`Rk4Tolerance`,
    /// `Etd2Tolerance`).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn advance<P: Plant + ?Sized>(
        self,
        plant: &P,
        vf: &PlantForm,
        t0: f64,
        t1: f64,
        x: &mut [f64],
        u: f64,
        tolerance: f64,
        intervals: u64,
    ) {
        let n = self.control.n;
        let k = *self.k;
        // The interval's start, kept only when the interval is checked.
        let start = self.control.due(k).then(|| {
            let mut s = [0.0; MAX_ORDER];
            s[..x.len()].copy_from_slice(x);
            s
        });
        *self.k += 1;
        let scheme = steps(self.cache, plant, vf, t0, t1, n, x, u);
        self.stats.kernel = scheme.name;
        self.stats.rhs_evals += scheme.evals * n as u64;
        self.stats.steps += n as u64;
        if let Some(mut fine) = start {
            let fine = &mut fine[..x.len()];
            steps(self.cache, plant, vf, t0, t1, 2 * n, fine, u);
            let apart = plant.error_ahead(x, fine, t1 - t0);
            let check = Check {
                apart,
                scale: plant.error_ahead(fine, &[0.0; MAX_ORDER][..fine.len()], t1 - t0),
            };
            if self
                .control
                .decide(self.stats, scheme, k, check, tolerance, intervals)
            {
                x.copy_from_slice(fine);
            }
        }
        self.stats.substeps = self.control.n;
    }
}

impl Integrator {
    /// A fresh integrator.
    pub fn new(method: Method) -> Self {
        Integrator {
            method,
            h: 0.0,
            control: ToleranceControl::new(),
            k: 0,
            stats: Stats::default(),
            rk4: ValveFlowCache::default(),
            etd: ValveFlowCache::default(),
            etd3: ValveFlowCache::default(),
        }
    }

    /// Integrates `x` from `t0` to `t1` with the command `u` held (the plant's actuator map is
    /// applied once).
    #[inline]
    pub fn advance<P: Plant + ?Sized>(
        &mut self,
        plant: &P,
        t0: f64,
        t1: f64,
        x: &mut [f64],
        u: f64,
    ) -> Result<(), IntegrationError> {
        let vf = PlantForm {
            rhs: plant.valve_flow_rhs(),
            fixed: false,
        };
        self.advance_as(plant, &vf, t0, t1, x, u)
    }

    /// [`Integrator::advance`] for a plant of the form `vf` (from [`PlantForm::of`]).
    #[inline(always)]
    pub(crate) fn advance_as<P: Plant + ?Sized>(
        &mut self,
        plant: &P,
        vf: &PlantForm,
        t0: f64,
        t1: f64,
        x: &mut [f64],
        u: f64,
    ) -> Result<(), IntegrationError> {
        let u = plant.actuator(u);
        // One interval to a tolerance with the kernel cache `$cache`.
        macro_rules! to_tolerance {
            ($cache:ident, $tolerance:expr, $intervals:expr) => {
                ToTolerance {
                    cache: &mut self.$cache,
                    control: &mut self.control,
                    stats: &mut self.stats,
                    k: &mut self.k,
                }
                .advance(plant, vf, t0, t1, x, u, $tolerance, $intervals)
            };
        }
        match self.method {
            Method::Rk4 { substeps } => {
                steps(&mut self.rk4, plant, vf, t0, t1, substeps, x, u);
                self.stats.kernel = Scheme::RK4.name;
                self.stats.rhs_evals += 4 * substeps as u64;
                self.stats.steps += substeps as u64;
            }
            Method::Etd2 { substeps } => {
                let scheme = steps(&mut self.etd, plant, vf, t0, t1, substeps, x, u);
                self.stats.count(scheme, substeps);
            }
            Method::Etd3 { substeps } => {
                let scheme = steps(&mut self.etd3, plant, vf, t0, t1, substeps, x, u);
                self.stats.count(scheme, substeps);
            }
            Method::Rk4Tolerance {
                tolerance,
                intervals,
            } => to_tolerance!(rk4, tolerance, intervals),
            Method::Etd2Tolerance {
                tolerance,
                intervals,
            } => to_tolerance!(etd, tolerance, intervals),
            Method::Etd3Tolerance {
                tolerance,
                intervals,
            } => to_tolerance!(etd3, tolerance, intervals),
            Method::Dopri5 { rtol, atol } => return self.dopri5(plant, t0, t1, x, u, rtol, atol),
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn dopri5<P: Plant + ?Sized>(
        &mut self,
        plant: &P,
        t0: f64,
        t1: f64,
        x: &mut [f64],
        u: f64,
        rtol: f64,
        atol: f64,
    ) -> Result<(), IntegrationError> {
        // Dormand & Prince (1980) coefficients.
        const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
        const A: [[f64; 6]; 7] = [
            [0.0; 6],
            [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
            [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
            [
                19372.0 / 6561.0,
                -25360.0 / 2187.0,
                64448.0 / 6561.0,
                -212.0 / 729.0,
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
            ],
            [
                35.0 / 384.0,
                0.0,
                500.0 / 1113.0,
                125.0 / 192.0,
                -2187.0 / 6784.0,
                11.0 / 84.0,
            ],
        ];
        // 5th-order weights are A[6]; E = b5 - b4.
        const E: [f64; 7] = [
            71.0 / 57600.0,
            0.0,
            -71.0 / 16695.0,
            71.0 / 1920.0,
            -17253.0 / 339200.0,
            22.0 / 525.0,
            -1.0 / 40.0,
        ];
        let n = plant.dim();
        let span = t1 - t0;
        if self.h <= 0.0 || self.h > span {
            self.h = span;
        }
        let mut t = t0;
        let mut k: [V; 7] = [[0.0; MAX_ORDER]; 7];
        // The input jumps at the sample instant, so the first stage is always evaluated afresh.
        plant.deriv(t, &x[..n], u, &mut k[0]);
        self.stats.rhs_evals += 1;
        while t < t1 {
            let last = t + self.h >= t1 - 1e-12 * span;
            let h = if last { t1 - t } else { self.h };
            let mut xs = [0.0; MAX_ORDER];
            for s in 1..7 {
                for i in 0..n {
                    let mut acc = x[i];
                    for (j, kj) in k.iter().enumerate().take(s) {
                        acc += h * A[s][j] * kj[i];
                    }
                    xs[i] = acc;
                }
                plant.deriv(t + C[s] * h, &xs[..n], u, &mut k[s]);
            }
            self.stats.rhs_evals += 6;
            // xs holds the 5th-order solution (stage 7 is evaluated at it: FSAL).
            let mut err = 0.0f64;
            for i in 0..n {
                let mut e = 0.0;
                for (s, ks) in k.iter().enumerate() {
                    e += E[s] * ks[i];
                }
                let sc = atol + rtol * x[i].abs().max(xs[i].abs());
                err = err.max((h * e / sc).abs());
            }
            if err <= 1.0 {
                t = if last { t1 } else { t + h };
                x[..n].copy_from_slice(&xs[..n]);
                k[0] = k[6];
                self.stats.steps += 1;
                let fac = if err == 0.0 {
                    5.0
                } else {
                    (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
                };
                if !last {
                    self.h = h * fac;
                } else {
                    // keep the step that was planned, not the clipped remainder
                    self.h = self.h.max(h * fac).min(span);
                }
            } else {
                self.stats.rejected += 1;
                let fac = if err.is_finite() {
                    (0.9 * err.powf(-0.2)).clamp(0.1, 0.9)
                } else {
                    0.1
                };
                self.h = h * fac;
                if self.h <= 1e-14 * (1.0 + t.abs()) {
                    return Err(IntegrationError::StepSizeTooSmall { time: t });
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::plant::{EhaPhysical, GainLaw, NthOrderPlant};

    /// A kernel that counts how often it is prepared.
    struct Counted(usize);
    thread_local!(static PREPARED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) });
    impl Prepared<1> for Counted {
        const ORDER: i32 = 2;
        const EVALS: u64 = 2;
        const NAME: &'static str = "counted";
        fn new(_: [crate::model::plant::ValveFlowRhs; 1], _: f64, substeps: usize) -> Self {
            PREPARED.with(|c| c.set(c.get() + 1));
            Counted(substeps)
        }
        fn fits(
            &self,
            _: &[crate::model::plant::ValveFlowRhs; 1],
            substeps: usize,
            _: bool,
        ) -> bool {
            self.0 == substeps
        }
        fn run(&self, _: &mut [[f64; 3]; 1], _: valve_flow::Lanes<1>) {}
    }

    /// Lanes at different substeps and their checks at twice as many, interval after
    /// interval, prepare each count once (with one slot for the interval and one for the check,
    /// every interval rebuilt them); a new span prepares again.
    #[test]
    fn the_cache_keeps_every_substep_count_in_use() {
        let plant = NthOrderPlant::eha(EhaPhysical::default());
        let rhs = [plant.valve_flow_rhs().expect("valve-flow form")];
        let mut cache = ValveFlowCache::<Counted>::default();
        for _ in 0..100 {
            for n in [1, 4, 2, 8, 4096, 8192, 10] {
                assert_eq!(cache.get(&rhs, 1e-3, n, false).0, n);
            }
        }
        assert_eq!(PREPARED.with(|c| c.get()), 7);
        cache.get(&rhs, 2e-3, 1, false);
        assert_eq!(PREPARED.with(|c| c.get()), 8);
    }

    /// Drives [`ToleranceControl`] over `intervals` intervals at `tol` [m], where a checked
    /// interval with `n` substeps has the error estimate `est(k) / 16^log2(n)` (RK4's fourth
    /// order). Returns the substeps of each interval and the final statistics.
    fn drive(intervals: u64, tol: f64, est: impl Fn(u64) -> f64) -> (Vec<usize>, Stats) {
        let mut c = ToleranceControl::new();
        let mut stats = Stats::default();
        let mut used = Vec::new();
        for k in 0..intervals {
            loop {
                if !c.due(k) {
                    break;
                }
                let e = est(k) / 16f64.powi(c.n.trailing_zeros() as i32);
                // The estimate is |coarse - fine| 16/15.
                let check = Check {
                    apart: e * 15.0 / 16.0,
                    scale: 5e-3,
                };
                if !c.decide(&mut stats, Scheme::RK4, k, check, tol, intervals) {
                    break;
                }
                // Finer: the interval is integrated again with twice the substeps, and that
                // is checked too (as the simulators do when the doubled run is the new coarse).
                if c.n >= MAX_SUBSTEPS {
                    break;
                }
            }
            used.push(c.n);
        }
        (used, stats)
    }

    /// An estimate that more substeps do not lower (rounding) above the budget: each doubling
    /// is undone at the next check and held for CHECK_EVERY intervals, so the substeps stay at
    /// one or two (they went to MAX_SUBSTEPS), and the estimate says the tolerance was missed.
    #[test]
    fn a_doubling_that_does_not_pay_is_undone() {
        let (intervals, tol) = (2000, 1e-12);
        let mut c = ToleranceControl::new();
        let mut stats = Stats::default();
        let mut most = 0;
        for k in 0..intervals {
            while c.due(k) {
                let check = Check {
                    apart: 1e-14,
                    scale: 5e-3,
                };
                if !c.decide(&mut stats, Scheme::RK4, k, check, tol, intervals) {
                    break;
                }
            }
            most = most.max(c.n);
        }
        assert!(most <= 2, "{most}");
        assert_eq!(stats.tolerance_met(), Some(false));
        assert!(stats.error_estimate > 1e-11, "{stats:?}");
    }

    /// The budget rule: one sharp interval among calm ones stays at one substep when the budget
    /// holds it (a per-interval rule, est <= tol / intervals, would have doubled), while the same
    /// estimate sustained doubles the substeps and keeps the sum within the tolerance.
    #[test]
    fn tolerance_budget_absorbs_a_burst_and_doubles_for_a_trend() {
        let (intervals, tol) = (2000, 1e-9);
        let calm = 1e-16;
        // 5e-12 > tol / intervals = 5e-13, but 64 times it fits in half the budget.
        let burst = 5e-12;
        // A burst as long as the longest gap, so that one check falls in it.
        let (used, stats) = drive(intervals, tol, |k| {
            if (1000..1000 + CHECK_EVERY).contains(&k) {
                burst
            } else {
                calm
            }
        });
        assert!(used.iter().all(|&n| n == 1), "a burst doubled the substeps");
        assert!(stats.error_estimate <= tol, "{}", stats.error_estimate);
        // Counted for the intervals up to the next check.
        let counted = burst * CHECK_EVERY as f64;
        assert!(stats.error_estimate >= counted, "{}", stats.error_estimate);
        let (used, stats) = drive(intervals, tol, |k| if k >= 1000 { burst } else { calm });
        assert!(used[..1000].iter().all(|&n| n == 1));
        assert!(
            used[1000..].iter().any(|&n| n >= 2),
            "a trend kept one substep"
        );
        assert!(stats.error_estimate <= tol, "{}", stats.error_estimate);
        // And halves again once the error is gone.
        let (used, _) = drive(intervals, tol, |k| {
            if (500..700).contains(&k) {
                1e-10
            } else {
                calm
            }
        });
        assert!(
            used[600] >= 2 && *used.last().unwrap() == 1,
            "{:?}",
            &used[590..610]
        );
    }

    /// x' = -2 x + 3 u has x(t) = 1.5 u + (x0 - 1.5 u) e^(-2t); both methods recover it, RK4 at
    /// fourth order (halving h divides the error by about 16).
    #[test]
    fn first_order_plant_against_analytic_solution() {
        let p = NthOrderPlant::new(&[2.0], GainLaw::Constant(3.0));
        let exact = |t: f64| 1.5 + (0.2 - 1.5) * (-2.0 * t).exp();
        let run = |m: Method| {
            let mut it = Integrator::new(m);
            let mut x = [0.2];
            for k in 0..10 {
                it.advance(&p, k as f64 * 0.1, (k + 1) as f64 * 0.1, &mut x, 1.0)
                    .unwrap();
            }
            (x[0] - exact(1.0)).abs()
        };
        let e1 = run(Method::Rk4 { substeps: 2 });
        let e2 = run(Method::Rk4 { substeps: 4 });
        assert!(e1 / e2 > 14.0 && e1 / e2 < 18.0, "order ratio {}", e1 / e2);
        let ed = run(Method::Dopri5 {
            rtol: 1e-10,
            atol: 1e-12,
        });
        assert!(ed < 1e-9, "dopri5 error {ed}");
    }

    /// An oscillator y'' = -w^2 y over many intervals: Dopri5 tracks cos(w t) within its tolerance
    /// and stops on every sample instant.
    #[test]
    fn dopri5_oscillator() {
        let w = 30.0;
        let p = NthOrderPlant::new(&[w * w, 0.0], GainLaw::Constant(0.0));
        let mut it = Integrator::new(Method::Dopri5 {
            rtol: 1e-9,
            atol: 1e-12,
        });
        let mut x = [1.0, 0.0];
        let ts = 1e-3;
        for k in 0..2000 {
            it.advance(&p, k as f64 * ts, (k + 1) as f64 * ts, &mut x, 0.0)
                .unwrap();
        }
        assert!((x[0] - (w * 2.0f64).cos()).abs() < 1e-6, "{}", x[0]);
        assert!(it.stats.steps >= 2000);
    }

    /// Dormand-Prince over one long interval, where it picks its own steps: the oscillator
    /// y'' = -9 y over 2 s to 1e-8 in at most 500 accepted steps (319 measured) (fifth order: h ~ tol^(1/5); a
    /// wrong tableau entry drops the order, and its embedded error estimate, built on the same
    /// stages, does not notice: the error or the step count does), and a time-dependent
    /// y' = -y + cos(t) (the nodes c_i matter only there) to its closed form. RK4's work is counted
    /// exactly: 4 evaluations per substep.
    #[test]
    fn dopri5_order_nodes_and_work() {
        let p = NthOrderPlant::new(&[9.0, 0.0], GainLaw::Constant(0.0));
        let mut it = Integrator::new(Method::Dopri5 {
            rtol: 1e-11,
            atol: 1e-13,
        });
        let mut x = [1.0, 0.0];
        it.advance(&p, 0.0, 2.0, &mut x, 0.0).unwrap();
        assert!(
            (x[0] - 6.0f64.cos()).abs() < 1e-8,
            "{}",
            x[0] - 6.0f64.cos()
        );
        assert!((x[1] + 3.0 * 6.0f64.sin()).abs() < 3e-8);
        assert!(it.stats.steps <= 500, "{} steps", it.stats.steps);
        assert!(it.stats.rhs_evals >= 6 * it.stats.steps);
        // y' = -y + cos t from 0: y(t) = (cos t + sin t) / 2 - e^(-t) / 2.
        let g = NthOrderPlant::new(&[1.0], GainLaw::Constant(0.0)).with_disturbance(vec![
            crate::model::signal::Signal::Sine {
                amplitude: 1.0,
                frequency: 1.0,
                phase: std::f64::consts::FRAC_PI_2,
            },
        ]);
        let mut it = Integrator::new(Method::Dopri5 {
            rtol: 1e-11,
            atol: 1e-13,
        });
        let mut y = [0.0];
        it.advance(&g, 0.0, 3.0, &mut y, 0.0).unwrap();
        let exact = (3.0f64.cos() + 3.0f64.sin()) / 2.0 - (-3.0f64).exp() / 2.0;
        assert!((y[0] - exact).abs() < 1e-9, "{}", y[0] - exact);
        // 138 measured; a wrong node c_2 keeps the error small at 1 539 steps.
        assert!(it.stats.steps <= 300, "{} steps", it.stats.steps);
        let mut it = Integrator::new(Method::Rk4 { substeps: 7 });
        let mut x = [1.0, 0.0];
        for k in 0..5 {
            it.advance(&p, k as f64, (k + 1) as f64, &mut x, 0.0)
                .unwrap();
        }
        assert_eq!(
            (it.stats.steps, it.stats.rhs_evals, it.stats.rejected),
            (35, 140, 0)
        );
    }

    /// The valve-flow EHA with its form hidden, so that the generic kernel integrates it.
    struct Generic<'a>(&'a NthOrderPlant);

    impl Plant for Generic<'_> {
        fn dim(&self) -> usize {
            self.0.dim()
        }
        fn deriv(&self, t: f64, x: &[f64], v: f64, dx: &mut [f64]) {
            self.0.deriv(t, x, v, dx)
        }
    }

    /// Plants, states and held inputs for the kernel comparisons: both signs of the valve input,
    /// zero (the dead-zone), and a load pressure above the supply pressure (the drop clamped at 0).
    fn valve_flow_cases() -> (Vec<NthOrderPlant>, Vec<[f64; 3]>, Vec<f64>) {
        let nominal = NthOrderPlant::eha(EhaPhysical::default());
        let plants = vec![
            nominal.clone(),
            nominal.with_b(180.0).with_a(&[20.0, 14000.0, 110.0]),
            nominal.with_b(55.0).with_a(&[33.0, 19000.0, 80.0]),
        ];
        // y'' = 40 m/s^2 gives P_L = m y''/A = 1.3e7 Pa > Ps.
        let states = vec![
            [0.0, 0.0, 0.0],
            [0.01, -0.02, 0.5],
            [-0.003, 0.01, -2.0],
            [0.0, 0.0, 40.0],
        ];
        let inputs = vec![0.4, -0.7, 0.0, 3.0, -1e-3];
        (plants, states, inputs)
    }

    /// `Integrator::advance` takes a plant per call: after intervals of one valve-flow plant, an
    /// interval of another is that of a fresh integrator for it, bit for bit (the prepared
    /// kernel is not reused for plants whose constants differ).
    #[test]
    fn advance_prepares_again_for_another_plant() {
        let (plants, _, _) = valve_flow_cases();
        let x0 = [0.01, -0.02, 0.5];
        let mut it = Integrator::new(Method::Rk4 { substeps: 2 });
        let mut x = x0;
        for k in 0..3 {
            let t = k as f64 * 1e-3;
            it.advance(&plants[0], t, t + 1e-3, &mut x, 0.4).unwrap();
        }
        let mut other = x;
        it.advance(&plants[1], 3e-3, 4e-3, &mut other, 0.4).unwrap();
        let mut fresh = x;
        Integrator::new(Method::Rk4 { substeps: 2 })
            .advance(&plants[1], 3e-3, 4e-3, &mut fresh, 0.4)
            .unwrap();
        assert_eq!(other, fresh);
        let mut same = x;
        Integrator::new(Method::Rk4 { substeps: 2 })
            .advance(&plants[0], 3e-3, 4e-3, &mut same, 0.4)
            .unwrap();
        assert_ne!(other, same, "the two plants differ over one interval");
    }

    /// The valve-flow kernel is the same RK4 as the generic one: over 50 intervals of 1 ms with
    /// 10 substeps, every case agrees to 1e-12 of the state's scale (a wrong coefficient anywhere
    /// in the rearranged stages shows at 1e-6 or more).
    #[test]
    fn valve_flow_kernel_matches_generic_rk4() {
        let (plants, states, inputs) = valve_flow_cases();
        for p in &plants {
            assert!(p.valve_flow_rhs().is_some());
            for x0 in &states {
                for &v in &inputs {
                    let (mut fast, mut slow) = ([*x0], [*x0]);
                    let mut scale = [1e-12f64; 3];
                    for k in 0..50 {
                        let (t0, t1) = (k as f64 * 1e-3, (k + 1) as f64 * 1e-3);
                        rk4_lanes::<_, 3, 1>([p], t0, t1, 10, &mut fast, [v]);
                        rk4_lanes::<_, 3, 1>([&Generic(p)], t0, t1, 10, &mut slow, [v]);
                        for i in 0..3 {
                            scale[i] = scale[i].max(slow[0][i].abs());
                        }
                    }
                    for i in 0..3 {
                        let d = (fast[0][i] - slow[0][i]).abs();
                        assert!(
                            d <= 1e-12 * scale[i],
                            "x0 {x0:?}, v {v}: component {i} differs by {d:e} \
                             (scale {:e})",
                            scale[i]
                        );
                    }
                }
            }
        }
    }

    /// Lanes are independent: eight different plants, states and inputs side by side give, lane
    /// for lane, the single-plant results bit for bit.
    #[test]
    fn valve_flow_lanes_equal_single_runs() {
        let (plants, states, inputs) = valve_flow_cases();
        let ps: [&NthOrderPlant; 8] = std::array::from_fn(|l| &plants[l % plants.len()]);
        let x0: [[f64; 3]; 8] = std::array::from_fn(|l| states[l % states.len()]);
        let v: [f64; 8] = std::array::from_fn(|l| inputs[l % inputs.len()]);
        let mut lanes = x0;
        let mut single: [[[f64; 3]; 1]; 8] = std::array::from_fn(|l| [x0[l]]);
        for k in 0..20 {
            let (t0, t1) = (k as f64 * 1e-3, (k + 1) as f64 * 1e-3);
            rk4_lanes::<_, 3, 8>(ps, t0, t1, 10, &mut lanes, v);
            for l in 0..8 {
                rk4_lanes::<_, 3, 1>([ps[l]], t0, t1, 10, &mut single[l], [v[l]]);
            }
        }
        for l in 0..8 {
            assert_eq!(lanes[l], single[l][0], "lane {l}");
        }
    }
}

#[cfg(test)]
mod exponential_tests {
    use super::*;
    use crate::model::plant::{EhaPhysical, NthOrderPlant};

    /// `n` intervals of 1 ms of `method` from `x0` with `v` held.
    fn run(p: &NthOrderPlant, method: Method, x0: [f64; 3], v: f64, n: usize) -> [f64; 3] {
        let mut it = Integrator::new(method);
        let mut x = x0;
        for k in 0..n {
            let t = k as f64 * 1e-3;
            it.advance(p, t, t + 1e-3, &mut x, v).unwrap();
        }
        x
    }

    /// In the dead-zone (the held input 0) the valve-flow EHA is linear, and one exponential
    /// step is its exact solution `e^(A h) Y`: against the eigen-decomposition-free reference
    /// of `spectrum::expm` (Pade, not the Taylor series the kernel's constants come from) over
    /// 200 intervals, to 1e-12 of the state's scale, where RK4 x 1 is off by far more.
    #[test]
    fn exact_for_the_linear_part() {
        let p = NthOrderPlant::eha(EhaPhysical::default());
        let a = p.a();
        let x0 = [0.004, -0.01, 0.3];
        let mut m = nalgebra::DMatrix::<f64>::zeros(3, 3);
        m[(0, 1)] = 1.0;
        m[(1, 2)] = 1.0;
        for j in 0..3 {
            m[(2, j)] = -a[j];
        }
        let e = crate::base::spectrum::expm(&(m * 0.2));
        let want = e * nalgebra::DVector::from_column_slice(&x0);
        let rk4 = run(&p, Method::Rk4 { substeps: 1 }, x0, 0.0, 200);
        let scale = x0.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for method in [Method::Etd2 { substeps: 1 }, Method::Etd3 { substeps: 1 }] {
            let got = run(&p, method, x0, 0.0, 200);
            let (mut d, mut d_rk4) = (0.0f64, 0.0f64);
            for i in 0..3 {
                d = d.max((got[i] - want[i]).abs());
                d_rk4 = d_rk4.max((rk4[i] - want[i]).abs());
            }
            assert!(d <= 1e-12 * scale, "{method:?}: {d:e}");
            assert!(d_rk4 > 100.0 * d, "{method:?}: RK4 {d_rk4:e} against {d:e}");
        }
    }

    /// With the valve open the root varies over a step and the scheme is second order: against
    /// RK4 x 64 on 50 intervals, doubling the substeps divides the error by about 4 (a wrong
    /// weight `p1`, `p2` or stage drops it to first order or worse), for both signs of the
    /// input, and the kernel counts two evaluations a step.
    #[test]
    fn second_order_with_the_valve_open() {
        let p = NthOrderPlant::eha(EhaPhysical::default()).with_b(180.0);
        for v in [2.0, -3.0] {
            let x0 = [0.001, 0.02, -0.5];
            let want = run(&p, Method::Rk4 { substeps: 64 }, x0, v, 50);
            let err = |n: usize| {
                let got = run(&p, Method::Etd2 { substeps: n }, x0, v, 50);
                (0..3)
                    .map(|i| (got[i] - want[i]).abs() / want[i].abs().max(1e-6))
                    .fold(0.0, f64::max)
            };
            let (e1, e2, e4) = (err(1), err(2), err(4));
            for r in [e1 / e2, e2 / e4] {
                assert!(
                    (3.5..4.5).contains(&r),
                    "v {v}: ratios {} {}",
                    e1 / e2,
                    e2 / e4
                );
            }
        }
        let mut it = Integrator::new(Method::Etd2 { substeps: 3 });
        let mut x = [0.0; 3];
        it.advance(&p, 0.0, 1e-3, &mut x, 1.0).unwrap();
        assert_eq!((it.stats.steps, it.stats.rhs_evals), (3, 6));
        assert_eq!(it.stats.kernel, "etd2rk");
    }

    /// ETD3RK is third order with the valve open: against RK4 x 256 on 50 intervals, doubling
    /// the substeps divides the error by about 8 (a wrong weight or stage, a `phi` at the wrong
    /// step, drops it to second order or worse), for both signs of the input; one step is ten
    /// times closer than ETD2RK's; the kernel counts three evaluations a step.
    #[test]
    fn third_order_with_the_valve_open() {
        let p = NthOrderPlant::eha(EhaPhysical::default()).with_b(180.0);
        for v in [2.0, -3.0] {
            let x0 = [0.001, 0.02, -0.5];
            let want = run(&p, Method::Rk4 { substeps: 256 }, x0, v, 50);
            let err = |method: Method| {
                let got = run(&p, method, x0, v, 50);
                (0..3)
                    .map(|i| (got[i] - want[i]).abs() / want[i].abs().max(1e-6))
                    .fold(0.0, f64::max)
            };
            let e = |n: usize| err(Method::Etd3 { substeps: n });
            let (e1, e2, e4) = (e(1), e(2), e(4));
            for r in [e1 / e2, e2 / e4] {
                assert!(
                    (7.0..9.0).contains(&r),
                    "v {v}: ratios {} {} ({e1:e} {e2:e} {e4:e})",
                    e1 / e2,
                    e2 / e4
                );
            }
            let etd2 = err(Method::Etd2 { substeps: 1 });
            assert!(etd2 > 10.0 * e1, "v {v}: ETD2RK {etd2:e}, ETD3RK {e1:e}");
        }
        let mut it = Integrator::new(Method::Etd3 { substeps: 3 });
        let mut x = [0.0; 3];
        it.advance(&p, 0.0, 1e-3, &mut x, 1.0).unwrap();
        assert_eq!((it.stats.steps, it.stats.rhs_evals), (3, 9));
        assert_eq!(it.stats.kernel, "etd3rk");
    }

    /// Lanes are independent: eight different plants, states and inputs side by side give, lane
    /// for lane, the single-plant results bit for bit (the lanes' sign is a multiply, the one
    /// lane's a branch).
    #[test]
    fn lanes_equal_single_runs() {
        let nominal = NthOrderPlant::eha(EhaPhysical::default());
        let plants = [
            nominal.clone(),
            nominal.with_b(180.0).with_a(&[20.0, 14000.0, 110.0]),
            nominal.with_b(55.0).with_a(&[33.0, 19000.0, 80.0]),
        ];
        // y'' = 40 m/s^2 gives a load pressure above the supply pressure (the drop clamped).
        let states = [
            [0.0, 0.0, 0.0],
            [0.01, -0.02, 0.5],
            [-0.003, 0.01, -2.0],
            [0.0, 0.0, 40.0],
        ];
        let inputs = [0.4, -0.7, 0.0, 3.0, -1e-3];
        let rhs: [_; 8] =
            std::array::from_fn(|l| plants[l % 3].valve_flow_rhs().expect("the valve-flow form"));
        let x0: [[f64; 3]; 8] = std::array::from_fn(|l| states[l % 4]);
        let v: [f64; 8] = std::array::from_fn(|l| inputs[l % 5]);
        for substeps in [1, 3] {
            let h = 1e-3 / substeps as f64;
            let (etd2, etd3) = (
                ValveFlowEtd::<8>::new(rhs, h, substeps),
                ValveFlowEtd3::<8>::new(rhs, h, substeps),
            );
            let (mut x2, mut x3) = (x0, x0);
            let mut single2: [[[f64; 3]; 1]; 8] = std::array::from_fn(|l| [x0[l]]);
            let mut single3 = single2;
            for _ in 0..20 {
                etd2.run(&mut x2, v);
                etd3.run(&mut x3, v);
                for l in 0..8 {
                    ValveFlowEtd::<1>::new([rhs[l]], h, substeps).run(&mut single2[l], [v[l]]);
                    ValveFlowEtd3::<1>::new([rhs[l]], h, substeps).run(&mut single3[l], [v[l]]);
                }
            }
            for l in 0..8 {
                assert_eq!(x2[l], single2[l][0], "ETD2RK lane {l}, {substeps} substeps");
                assert_eq!(x3[l], single3[l][0], "ETD3RK lane {l}, {substeps} substeps");
            }
        }
    }
}
