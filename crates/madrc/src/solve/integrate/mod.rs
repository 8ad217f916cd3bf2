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

mod dormand_prince;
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
    /// sum over the run stays below `tolerance`; a burst that has overspent its share leaves
    /// the rest of the run held to the tolerance's rate (`tolerance / intervals` an interval),
    /// not doubled to [`MAX_SUBSTEPS`]. The substeps double when a check would exceed
    /// that budget (that interval then keeps the finer result) and halve when 64 times its
    /// estimate would still fit. After a change the next interval is
    /// checked, then the gap between checks doubles up to [`CHECK_EVERY`], so that a short
    /// burst of error costs a few fine intervals, not [`CHECK_EVERY`]; an interval whose held
    /// input has moved by more than a quarter of the run's largest |v| since the last check is
    /// checked at once. With the substeps unchanged the result is bit-identical to `Rk4` with
    /// the same substeps.
    ///
    /// The accuracy asked is `max(tolerance, relative e_rms)`, `e_rms` the RMS tracking error
    /// so far ([`Integrator::observe`]): every metric of e is then kept to about `relative` of
    /// its size where that is coarser than `tolerance`. A loop in a limit cycle drifts in phase
    /// by every error left, so its position cannot be held to a fixed few 1e-11 m at any cost
    /// near a fixed step's, while its metrics converge (`docs/BENCHMARKS.md`).
    Rk4Tolerance {
        /// Position accuracy of the whole run [m].
        tolerance: f64,
        /// The share of the RMS tracking error allowed where it exceeds `tolerance` [-]
        /// (0: `tolerance` alone).
        relative: f64,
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
        /// As in `Rk4Tolerance` [-].
        relative: f64,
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
        /// As in `Rk4Tolerance` [-].
        relative: f64,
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
    /// With a tolerance: the intervals checked (integrated again with twice the substeps).
    pub checks: u64,
    /// With a tolerance: the estimated global position error, the sum of the checked
    /// intervals' estimates, each counted for the intervals up to the next check [m].
    /// Zero for fixed schemes.
    pub error_estimate: f64,
    /// With a tolerance: the substeps per interval in use at the end.
    pub substeps: usize,
    /// With a tolerance (`Method::Rk4Tolerance`, `Method::Etd2Tolerance`,
    /// `Method::Etd3Tolerance`): the global position accuracy asked for at the last check,
    /// `max(tolerance, relative e_rms)` [m]. Zero otherwise.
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

/// The RMS tracking error so far, which scales the relative part of a tolerance.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct ErrorScale {
    sum_sq: f64,
    count: u64,
}

impl ErrorScale {
    /// Adds a sample's tracking error e [m].
    #[inline(always)]
    pub(crate) fn push(&mut self, e: f64) {
        self.sum_sq += e * e;
        self.count += 1;
    }

    /// The accuracy asked now: `max(tolerance, relative e_rms)` [m] (non-finite errors are the
    /// divergence test's and leave `tolerance`).
    #[inline]
    pub(crate) fn tolerance(&self, tolerance: f64, relative: f64) -> f64 {
        if self.count == 0 || relative <= 0.0 {
            return tolerance;
        }
        let scaled = relative * (self.sum_sq / self.count as f64).sqrt();
        if scaled.is_finite() {
            tolerance.max(scaled)
        } else {
            tolerance
        }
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
    /// The tracking error so far ([`Integrator::observe`]).
    errors: ErrorScale,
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
    errors: &'a ErrorScale,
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
        [tolerance, relative]: [f64; 2],
        intervals: u64,
    ) {
        let n = self.control.n;
        let k = *self.k;
        self.control.input(u);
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
            let tolerance = self.errors.tolerance(tolerance, relative);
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
            errors: ErrorScale::default(),
            stats: Stats::default(),
            rk4: ValveFlowCache::default(),
            etd: ValveFlowCache::default(),
            etd3: ValveFlowCache::default(),
        }
    }

    /// Takes the tracking error e = y - r [m] of a sample, for the relative part of a
    /// tolerance (the RMS so far). Without calls the tolerance is absolute.
    #[inline(always)]
    pub fn observe(&mut self, e: f64) {
        self.errors.push(e);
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
            ($cache:ident, $tolerance:expr, $relative:expr, $intervals:expr) => {
                ToTolerance {
                    cache: &mut self.$cache,
                    control: &mut self.control,
                    errors: &self.errors,
                    stats: &mut self.stats,
                    k: &mut self.k,
                }
                .advance(plant, vf, t0, t1, x, u, [$tolerance, $relative], $intervals)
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
                relative,
                intervals,
            } => to_tolerance!(rk4, tolerance, relative, intervals),
            Method::Etd2Tolerance {
                tolerance,
                relative,
                intervals,
            } => to_tolerance!(etd, tolerance, relative, intervals),
            Method::Etd3Tolerance {
                tolerance,
                relative,
                intervals,
            } => to_tolerance!(etd3, tolerance, relative, intervals),
            Method::Dopri5 { rtol, atol } => {
                return dormand_prince::advance(
                    &dormand_prince::DOPRI5,
                    &mut self.h,
                    &mut self.stats,
                    plant,
                    [t0, t1],
                    x,
                    u,
                    [rtol, atol],
                )
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod exponential_tests;
#[cfg(test)]
mod tests;
