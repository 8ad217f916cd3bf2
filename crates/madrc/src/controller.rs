//! The modified ADRC with its order chosen at run time (from a scenario file), dispatching to the
//! const-generic designs of `madrc-core` for orders 1 to [`MAX_ORDER`].

use crate::plant::MAX_ORDER;
use madrc_core::{
    DesignError, Discretization, Limits, Madrc, MadrcConfig, MadrcState, ObserverGains,
};
use num_traits::Float;

/// ESO gains, with the length known only at run time.
#[derive(Clone, Debug, PartialEq)]
pub enum Observer {
    /// Place all poles of `A_m - L C` at `-w0` [rad/s] (eq. 18, `A_m` as in eq. 17).
    Bandwidth(f64),
    /// Gains `[L1, .., L(n+1)]` used verbatim.
    Explicit(Vec<f64>),
}

/// A modified-ADRC configuration of run-time order `n`.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerSpec {
    /// Plant order n (1 ..= MAX_ORDER).
    pub order: usize,
    /// Filter pole gamma [rad/s].
    pub gamma: f64,
    /// Output gain magnitude K0 (eq. 31).
    pub k0: f64,
    /// sign(b), +1 or -1.
    pub b_sign: f64,
    /// ESO gains.
    pub observer: Observer,
    /// Magnitude and rate limits.
    pub limits: Limits,
    /// Discretisation.
    pub discretization: Discretization,
}

/// Why a run-time controller could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SpecError {
    /// A parameter out of range.
    #[error("{0}")]
    Design(#[from] DesignError),
    /// The order is unsupported.
    #[error("`order` = {0}: allowed 1 ..= {MAX_ORDER}")]
    Order(usize),
    /// The explicit gain vector has the wrong length.
    #[error("`observer_gains` has {got} entries: order {order} needs {want} (n + 1)")]
    GainCount {
        /// Plant order.
        order: usize,
        /// Entries given.
        got: usize,
        /// Entries needed.
        want: usize,
    },
}

/// What one sample of any order computed (see `madrc_core::MadrcOutput`); SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport<T> {
    /// Valve command to hold [V].
    pub u: T,
    /// Applied rate [V/s].
    pub u_dot: T,
    /// Rate of law (21) before limits [V/s].
    pub u_dot_law: T,
    /// Tracking error [m].
    pub e: T,
    /// New output z (eq. 7) [V].
    pub z: T,
    /// ESO estimate of z [V].
    pub z_hat: T,
    /// Estimated total disturbance (eq. 14) [V/s^n].
    pub omega_hat: T,
    /// A limit was active.
    pub limited: bool,
    /// The measurement was finite.
    pub measurement_ok: bool,
}

macro_rules! any_order {
    ($($v:ident $n:literal $m:literal),* $(,)?) => {
        /// A discretised modified-ADRC design of one of the supported orders.
        #[derive(Clone, Debug)]
        pub enum AnyMadrc<T> {
            $(
                #[doc = concat!("Order ", $n, ".")]
                $v(Madrc<T, $n, $m>)
            ),*
        }

        /// The state matching an [`AnyMadrc`] of the same order (from [`AnyMadrc::new_state`]).
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub enum AnyMadrcState<T> {
            $(
                #[doc = concat!("Order ", $n, ".")]
                $v(MadrcState<T, $n, $m>)
            ),*
        }

        impl<T: Float> AnyMadrc<T> {
            /// Checks `spec` and discretises it at sample time `ts` [s].
            pub fn build(spec: &ControllerSpec, ts: f64) -> Result<Self, SpecError> {
                match spec.order {
                    $($n => Ok(AnyMadrc::$v(config::<$n, $m>(spec)?.try_build::<T>(ts)?)),)*
                    n => Err(SpecError::Order(n)),
                }
            }

            /// A zero state of the matching order (the paper's initial condition).
            pub fn new_state(&self) -> AnyMadrcState<T> {
                match self {
                    $(AnyMadrc::$v(_) => AnyMadrcState::$v(MadrcState::default()),)*
                }
            }

            /// Filter coefficients alpha (eq. 10).
            pub fn alpha(&self) -> Vec<f64> {
                match self {
                    $(AnyMadrc::$v(d) => d.alpha().to_vec(),)*
                }
            }

            /// ESO gains in use (eq. 18).
            pub fn observer_gains(&self) -> Vec<f64> {
                match self {
                    $(AnyMadrc::$v(d) => d.observer_gains().to_vec(),)*
                }
            }

            /// One sample; see `madrc_core::Madrc::step`.
            ///
            /// # Panics
            /// If `state` is of another order than `self` (a state must come from `new_state`).
            #[inline]
            pub fn step(&self, state: &mut AnyMadrcState<T>, y: T, y_ref: T) -> StepReport<T> {
                match (self, state) {
                    $((AnyMadrc::$v(d), AnyMadrcState::$v(s)) => {
                        let o = d.step(s, y, y_ref);
                        StepReport {
                            u: o.u,
                            u_dot: o.u_dot,
                            u_dot_law: o.u_dot_law,
                            e: o.e,
                            z: o.z,
                            z_hat: o.zeta_hat[0],
                            omega_hat: o.omega_hat,
                            limited: o.limited,
                            measurement_ok: o.measurement_ok,
                        }
                    })*
                    _ => panic!("controller state of another order than its design"),
                }
            }
        }
    };
}

any_order!(O1 1 2, O2 2 3, O3 3 4, O4 4 5, O5 5 6, O6 6 7, O7 7 8, O8 8 9);

fn config<const N: usize, const M: usize>(
    spec: &ControllerSpec,
) -> Result<MadrcConfig<N, M>, SpecError> {
    let observer = match &spec.observer {
        Observer::Bandwidth(w0) => ObserverGains::Bandwidth { w0: *w0 },
        Observer::Explicit(l) => {
            let arr: [f64; M] = l.as_slice().try_into().map_err(|_| SpecError::GainCount {
                order: N,
                got: l.len(),
                want: M,
            })?;
            ObserverGains::Explicit(arr)
        }
    };
    Ok(MadrcConfig {
        gamma: spec.gamma,
        k0: spec.k0,
        b_sign: spec.b_sign,
        observer,
        limits: spec.limits,
        discretization: spec.discretization,
    })
}
