//! The modified ADRC with its order chosen at run time (from a scenario file), dispatching to the
//! const-generic designs of `madrc-core` for orders 1 to [`MAX_ORDER`].

use crate::model::plant::MAX_ORDER;
use madrc_core::any::ConfigSource;
pub use madrc_core::any::{AnyMadrc, AnyMadrcLanes, AnyMadrcState, StepReport};
use madrc_core::baseline::{
    BaselineOutput, Ladrc, LadrcConfig, LadrcState, Pid, PidConfig, PidState,
};
use madrc_core::{
    DesignError, Discretization, Limits, MadrcConfig, MadrcLanesOutput, ObserverGains,
};
use num_traits::Float;

/// A discrete controller the simulator can run: immutable design, separate state.
pub trait Controller: Sync {
    /// Mutable state, one per run.
    type State: Clone + Send;
    /// A zero state.
    fn new_state(&self) -> Self::State;
    /// Highest reference derivative `step` reads (`r[0..=reference_order]`).
    fn reference_order(&self) -> usize {
        0
    }
    /// One sample: measured y [m] and reference derivatives `r[k] = d^k y*/dt^k`.
    fn step(&self, state: &mut Self::State, y: f64, r: &[f64]) -> StepReport<f64>;
    /// The state as a flat vector (for [`crate::control::linear::identify`]).
    fn state_vector(&self, state: &Self::State) -> Vec<f64>;
    /// Sets the state from a vector of [`Controller::state_vector`]'s layout.
    fn set_state_vector(&self, state: &mut Self::State, v: &[f64]);
}

/// A [`Controller`] that also runs `L` copies of its design in lock-step, one operation for
/// every lane (a Monte Carlo group: one design, `L` plants), each lane giving the bits of its own
/// [`Controller::step`].
pub trait LaneController: Controller {
    /// The states of `L` runs.
    type Lanes<const L: usize>: Clone + Send;
    /// Zero states in every lane.
    fn new_lanes<const L: usize>(&self) -> Self::Lanes<L>;
    /// One sample of every lane: measured outputs `y` [m] and the reference derivatives `r`
    /// (shared, as in [`Controller::step`]).
    fn step_lanes<const L: usize>(
        &self,
        s: &mut Self::Lanes<L>,
        y: &[f64; L],
        r: &[f64],
    ) -> LanesReport<L>;
}

/// [`StepReport`]s of `L` lanes, by field (units as there; `z_hat` is the ESO's estimate of z).
pub type LanesReport<const L: usize> = MadrcLanesOutput<f64, L>;

fn cast<T: Float>(x: f64) -> T {
    T::from(x).unwrap_or_else(T::nan)
}

fn back<T: Float>(x: T) -> f64 {
    x.to_f64().unwrap_or(f64::NAN)
}

impl<T: Float + Send + Sync> Controller for AnyMadrc<T> {
    type State = AnyMadrcState<T>;
    fn new_state(&self) -> Self::State {
        AnyMadrc::new_state(self)
    }
    #[inline(always)]
    fn step(&self, state: &mut Self::State, y: f64, r: &[f64]) -> StepReport<f64> {
        let o = AnyMadrc::step(self, state, cast(y), cast(r[0]));
        StepReport {
            u: back(o.u),
            u_dot: back(o.u_dot),
            u_dot_law: back(o.u_dot_law),
            e: back(o.e),
            z: back(o.z),
            z_hat: back(o.z_hat),
            omega_hat: back(o.omega_hat),
            limited: o.limited,
            measurement_ok: o.measurement_ok,
        }
    }
    fn state_vector(&self, state: &Self::State) -> Vec<f64> {
        let mut v = vec![0.0; state.len()];
        state.write(&mut v, back);
        v
    }
    fn set_state_vector(&self, state: &mut Self::State, v: &[f64]) {
        state.read(v, cast);
    }
}

impl<T: Float + Send + Sync> LaneController for AnyMadrc<T> {
    type Lanes<const L: usize> = AnyMadrcLanes<T, L>;
    fn new_lanes<const L: usize>(&self) -> Self::Lanes<L> {
        AnyMadrc::new_lanes(self)
    }
    #[inline(always)]
    fn step_lanes<const L: usize>(
        &self,
        s: &mut Self::Lanes<L>,
        y: &[f64; L],
        r: &[f64],
    ) -> LanesReport<L> {
        let o = AnyMadrc::step_lanes(self, s, &y.map(cast), cast(r[0]));
        LanesReport {
            u: o.u.map(back),
            u_dot: o.u_dot.map(back),
            u_dot_law: o.u_dot_law.map(back),
            e: o.e.map(back),
            z: o.z.map(back),
            z_hat: o.z_hat.map(back),
            omega_hat: o.omega_hat.map(back),
            limited: o.limited,
            measurement_ok: o.measurement_ok,
        }
    }
}

fn baseline_report(
    o: BaselineOutput<f64>,
    u_prev: f64,
    ts: f64,
    y: f64,
    r0: f64,
) -> StepReport<f64> {
    StepReport {
        u: o.u,
        u_dot: (o.u - u_prev) / ts,
        u_dot_law: f64::NAN,
        e: y - r0,
        z: y,
        z_hat: o.y_hat,
        omega_hat: o.f_hat,
        limited: o.limited,
        measurement_ok: y.is_finite(),
    }
}

/// A PID ready to run, with its sample time.
#[derive(Clone, Copy, Debug)]
pub struct PidController {
    pid: Pid<f64>,
    ts: f64,
}

impl PidController {
    /// Discretises `cfg` at `ts` [s].
    pub fn build(cfg: &PidConfig, ts: f64) -> Result<Self, DesignError> {
        Ok(PidController {
            pid: cfg.try_build(ts)?,
            ts,
        })
    }
}

impl Controller for PidController {
    type State = (PidState<f64>, f64);
    fn new_state(&self) -> Self::State {
        (PidState::default(), 0.0)
    }
    #[inline]
    fn step(&self, s: &mut Self::State, y: f64, r: &[f64]) -> StepReport<f64> {
        let o = self.pid.step(&mut s.0, y, r[0]);
        let rep = baseline_report(o, s.1, self.ts, y, r[0]);
        s.1 = o.u;
        rep
    }
    /// `[i, d, y_prev, u_prev]`.
    fn state_vector(&self, s: &Self::State) -> Vec<f64> {
        vec![s.0.i, s.0.d, s.0.y_prev, s.1]
    }
    fn set_state_vector(&self, s: &mut Self::State, v: &[f64]) {
        (s.0.i, s.0.d, s.0.y_prev, s.1) = (v[0], v[1], v[2], v[3]);
    }
}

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

macro_rules! any_ladrc {
    ($($v:ident $n:literal $m:literal),* $(,)?) => {
        /// A discretised linear ADRC of one of the supported orders (f64).
        #[derive(Clone, Debug)]
        pub enum AnyLadrc {
            $(
                #[doc = concat!("Order ", $n, ".")]
                $v(Ladrc<f64, $n, $m>, f64)
            ),*
        }

        /// State matching an [`AnyLadrc`].
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub enum AnyLadrcState {
            $(
                #[doc = concat!("Order ", $n, ".")]
                $v(LadrcState<f64, $m>)
            ),*
        }

        impl AnyLadrc {
            /// Discretises `cfg` for plant order `order` at `ts` [s].
            pub fn build(order: usize, cfg: &LadrcConfig, ts: f64) -> Result<Self, SpecError> {
                match order {
                    $($n => Ok(AnyLadrc::$v(cfg.try_build::<f64, $n, $m>(ts)?, ts)),)*
                    n => Err(SpecError::Order(n)),
                }
            }

            /// Observer gains (current form).
            pub fn observer_gains(&self) -> Vec<f64> {
                match self {
                    $(AnyLadrc::$v(d, _) => d.gains.to_vec(),)*
                }
            }

            fn order(&self) -> usize {
                match self {
                    $(AnyLadrc::$v(..) => $n,)*
                }
            }
        }

        impl Controller for AnyLadrc {
            type State = AnyLadrcState;
            fn new_state(&self) -> Self::State {
                match self {
                    $(AnyLadrc::$v(..) => AnyLadrcState::$v(LadrcState::default()),)*
                }
            }
            fn reference_order(&self) -> usize {
                self.order()
            }
            #[inline]
            fn step(&self, state: &mut Self::State, y: f64, r: &[f64]) -> StepReport<f64> {
                match (self, state) {
                    $((AnyLadrc::$v(d, ts), AnyLadrcState::$v(s)) => {
                        let u_prev = s.u;
                        let o = d.step(s, y, r);
                        baseline_report(o, u_prev, *ts, y, r[0])
                    })*
                    _ => panic!("controller state of another order than its design"),
                }
            }
            /// `[xhat.., u_prev]`.
            fn state_vector(&self, state: &Self::State) -> Vec<f64> {
                match state {
                    $(AnyLadrcState::$v(s) => {
                        let mut v = s.xhat.to_vec();
                        v.push(s.u);
                        v
                    })*
                }
            }
            fn set_state_vector(&self, state: &mut Self::State, v: &[f64]) {
                match state {
                    $(AnyLadrcState::$v(s) => {
                        let m = s.xhat.len();
                        s.xhat.copy_from_slice(&v[..m]);
                        s.u = v[m];
                    })*
                }
            }
        }
    };
}

any_ladrc!(O1 1 2, O2 2 3, O3 3 4, O4 4 5, O5 5 6, O6 6 7, O7 7 8, O8 8 9);

/// A scenario's controller spec names its design at run-time order: the one dispatch of
/// `madrc_core::any` builds it.
impl ConfigSource for ControllerSpec {
    type Error = SpecError;
    fn order(&self) -> usize {
        self.order
    }
    fn config<const N: usize, const M: usize>(&self) -> Result<MadrcConfig<N, M>, SpecError> {
        let spec = self;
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
    fn unsupported_order(&self, order: usize) -> SpecError {
        SpecError::Order(order)
    }
}
