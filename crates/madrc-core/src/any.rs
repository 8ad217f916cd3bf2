//! The modified ADRC at an order chosen at run time (1 to [`MAX_ORDER`]): one enum over the
//! const-generic designs, the one per-order dispatch that the std library, the C ABI, the FMU and
//! Python share. No heap: every variant holds its design inline.
//!
//! ```
//! use madrc_core::any::{AnyMadrc, ConfigSource};
//! use madrc_core::{Discretization, DesignError, Limits, MadrcConfig, ObserverGains};
//!
//! /// The paper's design (gamma = 15, K0 = 2.7, w0 = 500 rad/s) at the order a file names.
//! struct Paper(usize);
//! impl ConfigSource for Paper {
//!     type Error = DesignError;
//!     fn order(&self) -> usize {
//!         self.0
//!     }
//!     fn config<const N: usize, const M: usize>(&self) -> Result<MadrcConfig<N, M>, DesignError> {
//!         Ok(MadrcConfig {
//!             gamma: 15.0,
//!             k0: 2.7,
//!             b_sign: 1.0,
//!             observer: ObserverGains::Bandwidth { w0: 500.0 },
//!             limits: Limits::default(),
//!             discretization: Discretization::ZeroOrderHold,
//!         })
//!     }
//!     fn unsupported_order(&self, order: usize) -> DesignError {
//!         DesignError::OutOfRange { param: "order", value: order as f64, allowed: "1 ..= 8" }
//!     }
//! }
//!
//! let ctrl = AnyMadrc::<f64>::build(&Paper(3), 1e-3)?;
//! let mut state = ctrl.new_state();
//! let out = ctrl.step(&mut state, 0.0, 1e-3);
//! assert_eq!(ctrl.order(), 3);
//! assert!(out.u.is_finite());
//! # Ok::<(), DesignError>(())
//! ```

use crate::lanes::{MadrcLanes, MadrcLanesOutput};
use crate::madrc::{Madrc, MadrcConfig, MadrcState};
use crate::DesignError;
use num_traits::Float;

/// Highest plant order a run-time order may name.
pub const MAX_ORDER: usize = 8;

/// Where a design of a run-time order comes from (a scenario's controller section, a C struct):
/// its order, and its configuration at that order once the order is a constant.
pub trait ConfigSource {
    /// What a refused configuration reports; a design error converts into it.
    type Error: From<DesignError>;
    /// The plant order n.
    fn order(&self) -> usize;
    /// The configuration at order `N` (with `M = N + 1` observer states).
    fn config<const N: usize, const M: usize>(&self) -> Result<MadrcConfig<N, M>, Self::Error>;
    /// The error for an order outside 1 ..= [`MAX_ORDER`].
    fn unsupported_order(&self, order: usize) -> Self::Error;
}

/// What runs on a design of any order: [`AnyMadrc::visit`] calls it with the design at its
/// order as a constant (a code generator, an exporter).
pub trait DesignVisitor<T> {
    /// What the visit returns.
    type Output;
    /// The visit of `design`, of order `N` with `M = N + 1` observer states.
    fn visit<const N: usize, const M: usize>(self, design: &Madrc<T, N, M>) -> Self::Output;
}

/// One sample's output at any order: [`crate::MadrcOutput`] without the full estimate vector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport<T> {
    /// Valve command to hold until the next sample [V].
    pub u: T,
    /// Applied rate (after limits) [V/s].
    pub u_dot: T,
    /// The rate the law asked for, before limits [V/s].
    pub u_dot_law: T,
    /// Tracking error y - y* [m].
    pub e: T,
    /// New output z = beta e + u_f (eq. 7) [V].
    pub z: T,
    /// Estimate of z [V].
    pub z_hat: T,
    /// Estimated total disturbance (eq. 14) [V/s^n].
    pub omega_hat: T,
    /// A limit was active.
    pub limited: bool,
    /// The measurement was finite.
    pub measurement_ok: bool,
}

impl<T: Copy, const L: usize> MadrcLanesOutput<T, L> {
    /// Lane `lane` (`< L`) as one sample's report.
    #[inline(always)]
    pub fn lane(&self, lane: usize) -> StepReport<T> {
        StepReport {
            u: self.u[lane],
            u_dot: self.u_dot[lane],
            u_dot_law: self.u_dot_law[lane],
            e: self.e[lane],
            z: self.z[lane],
            z_hat: self.z_hat[lane],
            omega_hat: self.omega_hat[lane],
            limited: self.limited[lane],
            measurement_ok: self.measurement_ok[lane],
        }
    }
}

macro_rules! any_order {
    ($($v:ident $n:literal $m:literal),* $(,)?) => {
        /// A discretised modified-ADRC design of one of the supported orders.
        #[derive(Clone, Debug)]
        // Inline by design: no heap, so the whole design sits in one fixed block.
        #[allow(clippy::large_enum_variant)]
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

        /// The lock-step states of `L` runs matching an [`AnyMadrc`] of the same order (from
        /// [`AnyMadrc::new_lanes`]).
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub enum AnyMadrcLanes<T, const L: usize> {
            $(
                #[doc = concat!("Order ", $n, ".")]
                $v(MadrcLanes<T, $n, $m, L>)
            ),*
        }

        impl<T: Float> AnyMadrcState<T> {
            /// Length of the state vector: n + (n + 1) + 1.
            pub fn len(&self) -> usize {
                match self {
                    $(AnyMadrcState::$v(_) => 2 * $n + 2,)*
                }
            }

            /// Never empty (for clippy's `len` without `is_empty`).
            pub fn is_empty(&self) -> bool {
                false
            }

            /// `[sigma (n), zeta_hat (n + 1), u]` into `out`, converted by `to` (`out` holds at
            /// least [`AnyMadrcState::len`] values).
            pub fn write<U>(&self, out: &mut [U], to: impl Fn(T) -> U) {
                match self {
                    $(AnyMadrcState::$v(s) => {
                        for (o, x) in out.iter_mut().zip(s.sigma.iter().chain(&s.zeta_hat).chain(core::iter::once(&s.u))) {
                            *o = to(*x);
                        }
                    })*
                }
            }

            /// Sets the state from [`AnyMadrcState::write`]'s layout, converted by `from`.
            pub fn read<U: Copy>(&mut self, v: &[U], from: impl Fn(U) -> T) {
                match self {
                    $(AnyMadrcState::$v(s) => {
                        for i in 0..$n {
                            s.sigma[i] = from(v[i]);
                        }
                        for i in 0..$m {
                            s.zeta_hat[i] = from(v[$n + i]);
                        }
                        s.u = from(v[$n + $m]);
                    })*
                }
            }
        }

        impl<T: Float> AnyMadrc<T> {
            /// The design `src` names, discretised at sample time `ts` [s].
            pub fn build<S: ConfigSource>(src: &S, ts: f64) -> Result<Self, S::Error> {
                match src.order() {
                    $($n => Ok(AnyMadrc::$v(src.config::<$n, $m>()?.try_build::<T>(ts)?)),)*
                    n => Err(src.unsupported_order(n)),
                }
            }

            /// The plant order n.
            pub fn order(&self) -> usize {
                match self {
                    $(AnyMadrc::$v(_) => $n,)*
                }
            }

            /// `visitor` run on the design at its order.
            pub fn visit<V: DesignVisitor<T>>(&self, visitor: V) -> V::Output {
                match self {
                    $(AnyMadrc::$v(d) => visitor.visit(d),)*
                }
            }

            /// A zero state of the matching order (the paper's initial condition).
            pub fn new_state(&self) -> AnyMadrcState<T> {
                match self {
                    $(AnyMadrc::$v(_) => AnyMadrcState::$v(MadrcState::default()),)*
                }
            }

            /// Filter coefficients alpha (eq. 10).
            pub fn alpha(&self) -> &[f64] {
                match self {
                    $(AnyMadrc::$v(d) => d.alpha(),)*
                }
            }

            /// ESO gains in use (eq. 18).
            pub fn observer_gains(&self) -> &[f64] {
                match self {
                    $(AnyMadrc::$v(d) => d.observer_gains(),)*
                }
            }

            /// One sample; see [`Madrc::step`].
            ///
            /// # Panics
            /// If `state` is of another order than `self` (a state must come from `new_state`).
            #[inline(always)]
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

            /// Zero states of the matching order in `L` lanes.
            pub fn new_lanes<const L: usize>(&self) -> AnyMadrcLanes<T, L> {
                match self {
                    $(AnyMadrc::$v(_) => AnyMadrcLanes::$v(MadrcLanes::default()),)*
                }
            }

            /// One sample of `L` lanes; see [`Madrc::step_lanes`].
            ///
            /// # Panics
            /// If `lanes` are of another order than `self` (they must come from `new_lanes`).
            #[inline(always)]
            pub fn step_lanes<const L: usize>(
                &self,
                lanes: &mut AnyMadrcLanes<T, L>,
                y: &[T; L],
                y_ref: T,
            ) -> MadrcLanesOutput<T, L> {
                match (self, lanes) {
                    $((AnyMadrc::$v(d), AnyMadrcLanes::$v(s)) => d.step_lanes(s, y, y_ref),)*
                    _ => panic!("controller lanes of another order than their design"),
                }
            }
        }
    };
}

any_order!(O1 1 2, O2 2 3, O3 3 4, O4 4 5, O5 5 6, O6 6 7, O7 7 8, O8 8 9);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Discretization, Limits, ObserverGains};

    struct Paper(usize);
    impl ConfigSource for Paper {
        type Error = DesignError;
        fn order(&self) -> usize {
            self.0
        }
        fn config<const N: usize, const M: usize>(&self) -> Result<MadrcConfig<N, M>, DesignError> {
            Ok(MadrcConfig {
                gamma: 15.0,
                k0: 2.7,
                b_sign: -1.0,
                observer: ObserverGains::Bandwidth { w0: 400.0 },
                limits: Limits {
                    u_min: -10.0,
                    u_max: 10.0,
                    rate_max: 50.0,
                },
                discretization: Discretization::ZeroOrderHold,
            })
        }
        fn unsupported_order(&self, order: usize) -> DesignError {
            DesignError::OutOfRange {
                param: "order",
                value: order as f64,
                allowed: "1 ..= 8",
            }
        }
    }

    /// The dispatch is the const-generic design: the same bits at order 3 over 500 samples,
    /// lanes included, and the state vector round-trips in its layout.
    #[test]
    fn dispatch_is_the_design_itself() {
        let any = AnyMadrc::<f64>::build(&Paper(3), 1e-3).unwrap();
        let direct = Paper(3)
            .config::<3, 4>()
            .unwrap()
            .try_build::<f64>(1e-3)
            .unwrap();
        let (mut s_any, mut s_direct) = (any.new_state(), MadrcState::<f64, 3, 4>::default());
        let mut lanes = any.new_lanes::<2>();
        for k in 0..500 {
            let y = 1e-3 * (k as f64 * 0.01).sin();
            let r = 1e-3 * (k as f64 * 0.013).cos();
            let a = any.step(&mut s_any, y, r);
            let d = direct.step(&mut s_direct, y, r);
            let l = any.step_lanes(&mut lanes, &[y, y], r).lane(1);
            assert_eq!(
                (a.u.to_bits(), a.z_hat.to_bits()),
                (d.u.to_bits(), d.zeta_hat[0].to_bits())
            );
            assert_eq!(a, l, "sample {k}");
            assert_eq!(a.limited, d.limited);
        }
        let mut v = [0.0; 8];
        assert_eq!(s_any.len(), 8);
        s_any.write(&mut v, |x| x);
        assert_eq!(&v[..3], &s_direct.sigma[..]);
        assert_eq!(&v[3..7], &s_direct.zeta_hat[..]);
        assert_eq!(v[7], s_direct.u);
        let mut back = any.new_state();
        back.read(&v, |x| x);
        assert_eq!(back, s_any);
        assert_eq!(any.order(), 3);
        assert_eq!(any.observer_gains(), direct.observer_gains());
    }

    /// Orders outside 1 ..= 8 are the source's own error; every order inside builds.
    #[test]
    fn every_supported_order_builds_and_no_other() {
        for n in 1..=MAX_ORDER {
            let c = AnyMadrc::<f32>::build(&Paper(n), 1e-3).unwrap();
            assert_eq!(
                (c.order(), c.alpha().len(), c.new_state().len()),
                (n, n, 2 * n + 2)
            );
        }
        for n in [0, MAX_ORDER + 1] {
            assert!(matches!(
                AnyMadrc::<f64>::build(&Paper(n), 1e-3),
                Err(DesignError::OutOfRange { param: "order", .. })
            ));
        }
    }
}
