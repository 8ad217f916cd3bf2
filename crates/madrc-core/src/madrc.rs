//! The modified ADRC of section 4: filter Q0 (eq. 9), new output z (eq. 7), extended state
//! observer (eq. 18) and the law `u_dot = -zeta_hat(n+1)` (eq. 21), discretised at sample time Ts.
//!
//! # Architecture
//! The design ([`Madrc`]) is immutable and holds only discrete coefficients; the state
//! ([`MadrcState`]) is a plain value. One design serves any number of states (Monte Carlo),
//! and a reset is `MadrcState::default()`.
//!
//! # One sample
//! At sample k, with measurement y(k) and reference y*(k):
//! 1. `e = y - y*` (eq. 8) and `z = beta e + u_f` (eq. 7), `beta = K0 sign(b)`;
//! 2. `u_dot = -zeta_hat(n+1)` from the current estimate (eq. 21), then limited in rate and, through
//!    `u = u(k-1) + Ts u_dot`, in magnitude;
//! 3. the filter (eq. 9) and the ESO (eq. 18) advance one sample driven by the *applied* rate, so
//!    that neither winds up while the valve is saturated ("feed the applied command back");
//! 4. `u` is returned, to be held over the next sample interval.
//!
//! The ESO is predictive: the estimate used at sample k was formed from z up to k-1, which is
//! what the exact zero-order-hold discretisation of eq. (18) with z held over the interval gives.

use crate::design::{
    discretize, filter_alpha, filter_matrices, observer_matrices, place_observer, Discretization,
};
use crate::error::{finite, positive, DesignError};
use crate::linalg::DMAX;
use num_traits::Float;

/// Actuator limits. Infinite values mean "no limit".
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Lowest valve command [V].
    pub u_min: f64,
    /// Highest valve command [V].
    pub u_max: f64,
    /// Largest |u_dot| [V/s].
    pub rate_max: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            u_min: f64::NEG_INFINITY,
            u_max: f64::INFINITY,
            rate_max: f64::INFINITY,
        }
    }
}

impl Limits {
    /// Symmetric magnitude limit `|u| <= u_max` [V], no rate limit.
    pub fn symmetric(u_max: f64) -> Self {
        Limits {
            u_min: -u_max,
            u_max,
            ..Self::default()
        }
    }

    /// Checks `u_min < u_max` (neither NaN) and `rate_max > 0`.
    pub fn validate(&self) -> Result<(), DesignError> {
        if self.u_min.is_nan() || self.u_min == f64::INFINITY {
            return Err(DesignError::OutOfRange {
                param: "u_min",
                value: self.u_min,
                allowed: "a number below u_max (-inf allowed)",
            });
        }
        if self.u_max.is_nan() || self.u_max <= self.u_min {
            return Err(DesignError::OutOfRange {
                param: "u_max",
                value: self.u_max,
                allowed: "a number above u_min (+inf allowed)",
            });
        }
        if self.rate_max.is_nan() || self.rate_max <= 0.0 {
            return Err(DesignError::OutOfRange {
                param: "rate_max",
                value: self.rate_max,
                allowed: "> 0 (+inf allowed)",
            });
        }
        Ok(())
    }
}

/// How the ESO gains L are chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ObserverGains<const M: usize> {
    /// Place every pole of `A_m - L C` at `-w0` [rad/s] for `A_m` as written in eq. (17).
    Bandwidth {
        /// Observer bandwidth [rad/s].
        w0: f64,
    },
    /// Use these gains verbatim, `L = [L1, .., L(n+1)]` (units 1/s^i).
    Explicit([f64; M]),
}

/// The controller in design units (`f64`), before discretisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MadrcConfig<const N: usize, const M: usize> {
    /// Filter pole gamma [rad/s], `(s + gamma)^n` (Algorithm 1: gamma > n).
    pub gamma: f64,
    /// Output gain magnitude K0 > 0 (eq. 31); `beta = K0 sign(b)` [V/m for the EHA].
    pub k0: f64,
    /// Known sign of the control gain b: `+1.0` or `-1.0` (Assumption 3).
    pub b_sign: f64,
    /// ESO gains (eq. 18).
    pub observer: ObserverGains<M>,
    /// Magnitude and rate limits on u.
    pub limits: Limits,
    /// Discretisation of filter and ESO.
    pub discretization: Discretization,
}

impl<const N: usize, const M: usize> MadrcConfig<N, M> {
    /// Filter coefficients alpha of eq. (10).
    pub fn alpha(&self) -> [f64; N] {
        filter_alpha::<N>(self.gamma)
    }

    /// `beta = K0 sign(b)` (eq. 31).
    pub fn beta(&self) -> f64 {
        self.k0 * self.b_sign
    }

    /// The ESO gains L, placed or explicit.
    pub fn observer_gains(&self) -> Result<[f64; M], DesignError> {
        match self.observer {
            ObserverGains::Bandwidth { w0 } => {
                positive("w0", w0)?;
                Ok(place_observer::<N, M>(&self.alpha(), w0))
            }
            ObserverGains::Explicit(l) => {
                for &li in &l {
                    finite("observer_gains", li)?;
                }
                Ok(l)
            }
        }
    }

    /// Checks every parameter and discretises at sample time `ts` [s].
    pub fn try_build<T: Float>(&self, ts: f64) -> Result<Madrc<T, N, M>, DesignError> {
        #[allow(clippy::let_unit_value)]
        let () = Madrc::<T, N, M>::DIMS_OK;
        positive("ts", ts)?;
        positive("gamma", self.gamma)?;
        positive("k0", self.k0)?;
        if self.k0 > COEFFICIENT_MAX {
            return Err(DesignError::OutOfRange {
                param: "k0",
                value: self.k0,
                allowed: "at most 1e100 (K0 times the observer gains must stay finite)",
            });
        }
        if self.b_sign != 1.0 && self.b_sign != -1.0 {
            return Err(DesignError::OutOfRange {
                param: "b_sign",
                value: self.b_sign,
                allowed: "+1 or -1",
            });
        }
        self.limits.validate()?;
        let alpha = self.alpha();
        let l = self.observer_gains()?;
        // Design coefficients past 1e100 overflow the products the discretisation and the loop
        // analysis form (alpha_i L_j, K0 L_j, their squares): refuse them here.
        if !alpha
            .iter()
            .all(|a| a.is_finite() && a.abs() <= COEFFICIENT_MAX)
        {
            return Err(DesignError::OutOfRange {
                param: "gamma",
                value: self.gamma,
                allowed: "small enough that the filter coefficients (gamma^n and the binomial terms) stay below 1e100",
            });
        }
        if !l
            .iter()
            .all(|x| x.is_finite() && x.abs() <= COEFFICIENT_MAX)
        {
            let (param, value) = match self.observer {
                ObserverGains::Bandwidth { w0 } => ("w0", w0),
                ObserverGains::Explicit(g) => (
                    "observer_gains",
                    g.iter().fold(0.0f64, |m, x| m.max(x.abs())),
                ),
            };
            return Err(DesignError::OutOfRange {
                param,
                value,
                allowed: "small enough that every observer gain (w0^(n+1) and the placed terms) stays below 1e100",
            });
        }

        let filter = FilterQ0::new(&alpha, ts, self.discretization);
        let eso = Eso::new(&alpha, &l, ts, self.discretization);
        // Discrete matrices past 1e100 (or not finite) overflow a step's products.
        if !(filter.is_finite() && eso.is_finite()) {
            return Err(DesignError::NonFinite {
                param: "ts",
                value: ts,
            });
        }
        Ok(Madrc {
            config: *self,
            beta: cast(self.beta()),
            ts: cast(ts),
            filter,
            eso,
            u_min: cast(self.limits.u_min),
            u_max: cast(self.limits.u_max),
            rate_max: cast(self.limits.rate_max),
            alpha,
            l,
        })
    }
}

/// Largest magnitude of a design coefficient (alpha_i, L_i) that [`MadrcConfig::try_build`] accepts.
pub const COEFFICIENT_MAX: f64 = 1e100;

/// Mitigate the subnormal slowdown: a state decaying towards zero (a filter at rest, an observer
/// while the valve is saturated) would otherwise reach subnormal numbers, which many processors
/// handle tens of times slower. Values below the smallest normal number are set to zero.
#[inline(always)]
pub(crate) fn flush_subnormal<T: Float>(x: T) -> T {
    if x.abs() < T::min_positive_value() {
        T::zero()
    } else {
        x
    }
}

fn cast<T: Float>(x: f64) -> T {
    // Infallible for f32 and f64 (overflow gives +-inf); NaN for exotic types that refuse.
    T::from(x).unwrap_or_else(T::nan)
}

/// The filter Q0 of eq. (9), discretised: `sigma(k+1) = Phi sigma(k) + Gamma u_dot(k)`, where
/// `sigma = [u_f, .., u_f^(n-1)]` (eq. 11) and `u_f / u = s / (s + gamma)^n`.
#[derive(Clone, Copy, Debug)]
pub struct FilterQ0<T, const N: usize> {
    pub(crate) phi: [[T; N]; N],
    pub(crate) gam: [T; N],
}

impl<T: Float, const N: usize> FilterQ0<T, N> {
    /// Discretises the filter with coefficients `alpha` (eq. 10) at `ts` [s].
    pub fn new(alpha: &[f64; N], ts: f64, how: Discretization) -> Self {
        let (a, b) = filter_matrices(alpha);
        let d = discretize(&a, &b, 1, ts, how);
        let mut f = FilterQ0 {
            phi: [[T::zero(); N]; N],
            gam: [T::zero(); N],
        };
        for i in 0..N {
            for j in 0..N {
                f.phi[i][j] = cast(d.phi.a[i][j]);
            }
            f.gam[i] = cast(d.gam[i][0]);
        }
        f
    }

    fn is_finite(&self) -> bool {
        self.phi
            .iter()
            .flatten()
            .chain(&self.gam)
            .all(|x| x.is_finite() && x.to_f64().is_some_and(|v| v.abs() <= COEFFICIENT_MAX))
    }

    /// The discrete state matrix Phi (row i, column j).
    pub fn phi(&self) -> &[[T; N]; N] {
        &self.phi
    }

    /// The discrete input vector Gamma of u_dot.
    pub fn gamma(&self) -> &[T; N] {
        &self.gam
    }

    /// One sample with the rate `u_dot` [V/s] held over it.
    #[inline]
    pub fn step(&self, sigma: &mut [T; N], u_dot: T) {
        let old = *sigma;
        for i in 0..N {
            // The state part first: only the last add waits for u_dot (shorter dependency chain).
            let mut acc = self.phi[i][0] * old[0];
            for j in 1..N {
                acc = acc + self.phi[i][j] * old[j];
            }
            sigma[i] = flush_subnormal(acc + self.gam[i] * u_dot);
        }
    }
}

/// The extended state observer of eq. (18), discretised:
/// `zeta_hat(k+1) = Phi zeta_hat(k) + Gamma_u u_dot(k) + Gamma_z z(k)` with `Phi` from `A_m - L C`.
/// `M = n + 1` states `[z, z', .., z^(n-1), Omega]` (eq. 16).
#[derive(Clone, Copy, Debug)]
pub struct Eso<T, const M: usize> {
    pub(crate) phi: [[T; M]; M],
    pub(crate) gam_u: [T; M],
    pub(crate) gam_z: [T; M],
}

impl<T: Float, const M: usize> Eso<T, M> {
    /// Discretises the ESO for filter coefficients `alpha` (length n = M - 1) and gains `l`.
    pub fn new(alpha: &[f64], l: &[f64; M], ts: f64, how: Discretization) -> Self {
        let (a, b) = observer_matrices(alpha, l);
        let d = discretize(&a, &b, 2, ts, how);
        let mut o = Eso {
            phi: [[T::zero(); M]; M],
            gam_u: [T::zero(); M],
            gam_z: [T::zero(); M],
        };
        for i in 0..M {
            for j in 0..M {
                o.phi[i][j] = cast(d.phi.a[i][j]);
            }
            o.gam_u[i] = cast(d.gam[i][0]);
            o.gam_z[i] = cast(d.gam[i][1]);
        }
        o
    }

    fn is_finite(&self) -> bool {
        self.phi
            .iter()
            .flatten()
            .chain(&self.gam_u)
            .chain(&self.gam_z)
            .all(|x| x.is_finite() && x.to_f64().is_some_and(|v| v.abs() <= COEFFICIENT_MAX))
    }

    /// The discrete state matrix Phi of `A_m - L C` (row i, column j).
    pub fn phi(&self) -> &[[T; M]; M] {
        &self.phi
    }

    /// The discrete input vector of u_dot.
    pub fn gamma_u(&self) -> &[T; M] {
        &self.gam_u
    }

    /// The discrete input vector of z.
    pub fn gamma_z(&self) -> &[T; M] {
        &self.gam_z
    }

    /// One sample with the measured `z` [V] and the applied `u_dot` [V/s] held over it.
    #[inline]
    pub fn step(&self, zeta_hat: &mut [T; M], z: T, u_dot: T) {
        let old = *zeta_hat;
        for i in 0..M {
            // The state and z parts first: only the last add waits for u_dot.
            let mut acc = self.gam_z[i] * z;
            for j in 0..M {
                acc = acc + self.phi[i][j] * old[j];
            }
            zeta_hat[i] = flush_subnormal(acc + self.gam_u[i] * u_dot);
        }
    }
}

/// A discretised modified-ADRC design, order `N` (plant order n), `M = N + 1` ESO states.
/// Built by [`MadrcConfig::try_build`]; immutable while running.
#[derive(Clone, Copy, Debug)]
pub struct Madrc<T, const N: usize, const M: usize> {
    config: MadrcConfig<N, M>,
    pub(crate) beta: T,
    pub(crate) ts: T,
    pub(crate) filter: FilterQ0<T, N>,
    pub(crate) eso: Eso<T, M>,
    pub(crate) u_min: T,
    pub(crate) u_max: T,
    pub(crate) rate_max: T,
    alpha: [f64; N],
    l: [f64; M],
}

/// Mutable controller state. `Default` is the paper's initial condition (all zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MadrcState<T, const N: usize, const M: usize> {
    /// Filter state `sigma_u = [u_f, u_f', .., u_f^(n-1)]` (eq. 11), u_f in V.
    pub sigma: [T; N],
    /// ESO estimate `zeta_hat = [z, z', .., z^(n-1), Omega]` (eq. 16).
    pub zeta_hat: [T; M],
    /// Valve command held since the last sample [V].
    pub u: T,
}

impl<T: Float, const N: usize, const M: usize> Default for MadrcState<T, N, M> {
    fn default() -> Self {
        MadrcState {
            sigma: [T::zero(); N],
            zeta_hat: [T::zero(); M],
            u: T::zero(),
        }
    }
}

/// What one sample computed; every field in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MadrcOutput<T, const M: usize> {
    /// Valve command to hold until the next sample [V].
    pub u: T,
    /// Applied rate (after limits) [V/s].
    pub u_dot: T,
    /// Rate asked for by eq. (21), `-zeta_hat(n+1)`, before limits [V/s].
    pub u_dot_law: T,
    /// Tracking error `e = y - y*` (eq. 8) [m].
    pub e: T,
    /// New output `z = beta e + u_f` (eq. 7) [V].
    pub z: T,
    /// ESO estimate at this sample, before its update (eq. 16).
    pub zeta_hat: [T; M],
    /// Estimated total disturbance `Omega_hat = zeta_hat(n+1)` (eq. 14) [V/s^n].
    pub omega_hat: T,
    /// True when a magnitude or rate limit changed the command.
    pub limited: bool,
    /// False when the measurement was not finite and was ignored (see [`Madrc::step`]).
    pub measurement_ok: bool,
}

impl<T: Float, const N: usize, const M: usize> Madrc<T, N, M> {
    /// Compile-time check of the dimensions.
    const DIMS_OK: () = assert!(
        N >= 1 && M == N + 1 && M + 2 <= DMAX,
        "Madrc<T, N, M> needs 1 <= N, M = N + 1 and N <= 13"
    );

    /// The configuration this design was built from.
    pub fn config(&self) -> &MadrcConfig<N, M> {
        &self.config
    }

    /// Filter coefficients alpha (eq. 10).
    pub fn alpha(&self) -> &[f64; N] {
        &self.alpha
    }

    /// ESO gains L in use (eq. 18).
    pub fn observer_gains(&self) -> &[f64; M] {
        &self.l
    }

    /// The discretised filter Q0.
    pub fn filter(&self) -> &FilterQ0<T, N> {
        &self.filter
    }

    /// The discretised ESO.
    pub fn eso(&self) -> &Eso<T, M> {
        &self.eso
    }

    /// Sample time [s].
    pub fn ts(&self) -> T {
        self.ts
    }

    /// beta = K0 sign(b) (eq. 31) [V/m].
    pub fn beta(&self) -> T {
        self.beta
    }

    /// The limits as the step applies them: `(u_min, u_max, rate_max)` [V, V, V/s].
    pub fn limits(&self) -> (T, T, T) {
        (self.u_min, self.u_max, self.rate_max)
    }

    /// Advance one sample with measured output `y` [m] and reference `y_ref` [m].
    ///
    /// A non-finite `y` is ignored: the ESO runs open loop on its own prediction (`z = z_hat`) for
    /// that sample, so no NaN or infinity enters the state; `measurement_ok` is false.
    #[inline(always)]
    pub fn step(&self, s: &mut MadrcState<T, N, M>, y: T, y_ref: T) -> MadrcOutput<T, M> {
        let e = y - y_ref;
        let measurement_ok = e.is_finite();
        let z = if measurement_ok {
            self.beta * e + s.sigma[0]
        } else {
            s.zeta_hat[0]
        };
        let zeta_hat = s.zeta_hat;
        let omega_hat = zeta_hat[M - 1];

        // Law (21), then the rate and magnitude limits.
        let u_dot_law = -omega_hat;
        let u_dot_rated = if self.rate_max.is_finite() {
            u_dot_law.max(-self.rate_max).min(self.rate_max)
        } else {
            u_dot_law
        };
        let u_free = s.u + self.ts * u_dot_rated;
        let u = u_free.max(self.u_min).min(self.u_max);
        // The rate actually applied: exact when unclamped, else what the clamp let through.
        let u_dot = if u == u_free {
            u_dot_rated
        } else {
            (u - s.u) / self.ts
        };
        let limited = u_dot != u_dot_law;

        // Filter Q0 (eq. 9) and ESO (eq. 18), both fed the applied rate (anti-windup).
        self.filter.step(&mut s.sigma, u_dot);
        self.eso.step(&mut s.zeta_hat, z, u_dot);
        s.u = u;

        MadrcOutput {
            u,
            u_dot,
            u_dot_law,
            e,
            z,
            zeta_hat,
            omega_hat,
            limited,
            measurement_ok,
        }
    }
}

/// Shorthand for common orders: `Madrc3<f64>` is the paper's third-order design.
pub type Madrc1<T> = Madrc<T, 1, 2>;
/// Second order.
pub type Madrc2<T> = Madrc<T, 2, 3>;
/// Third order (the EHA of the paper).
pub type Madrc3<T> = Madrc<T, 3, 4>;

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> MadrcConfig<3, 4> {
        MadrcConfig {
            gamma: 15.0,
            k0: 2.7,
            b_sign: 1.0,
            observer: ObserverGains::Explicit([400.0, 6.0e4, 4.0e6, 1.0e8]),
            limits: Limits::default(),
            discretization: Discretization::ZeroOrderHold,
        }
    }

    /// One step by hand from a non-zero state, Euler discretisation (Phi = I + T A, Gamma = T B):
    /// e = y - y*, z = beta e + u_f (eq. 7), u_dot = -zeta_hat(n+1) (eq. 21), u = u(k-1) + T u_dot,
    /// the filter and ESO advanced with u_dot (eq. 9, 18), for b_sign = -1 (beta = -K0).
    #[test]
    fn one_step_by_hand() {
        let mut c = paper();
        c.b_sign = -1.0;
        c.discretization = Discretization::ForwardEuler;
        let t = 1e-3;
        let d = c.try_build::<f64>(t).unwrap();
        assert_eq!(c.alpha(), [3375.0, 675.0, 45.0]);
        assert_eq!(c.beta(), -2.7);
        let mut s = MadrcState {
            sigma: [0.1, -0.2, 0.3],
            zeta_hat: [0.01, 0.02, -0.03, 0.5],
            u: 0.25,
        };
        let s0 = s;
        let (y, r) = (0.004, 0.001);
        let o = d.step(&mut s, y, r);
        let e = y - r;
        let z = -2.7 * e + s0.sigma[0];
        let u_dot = -s0.zeta_hat[3];
        assert_eq!(o.e, e);
        assert!((o.z - z).abs() < 1e-15);
        assert_eq!(o.u_dot, u_dot);
        assert!((o.u - (0.25 + t * u_dot)).abs() < 1e-15);
        assert_eq!(s.u, o.u);
        // Filter: sigma' = sigma + T (A_f sigma + e_n u_dot).
        let a = [3375.0, 675.0, 45.0];
        let sg = s0.sigma;
        let want_sigma = [
            sg[0] + t * sg[1],
            sg[1] + t * sg[2],
            sg[2] + t * (-a[0] * sg[0] - a[1] * sg[1] - a[2] * sg[2] + u_dot),
        ];
        for i in 0..3 {
            assert!((s.sigma[i] - want_sigma[i]).abs() < 1e-12, "sigma {i}");
        }
        // ESO: zeta' = zeta + T ((A_m - L C) zeta + e_n u_dot + L z).
        let l = [400.0, 6.0e4, 4.0e6, 1.0e8];
        let zh = s0.zeta_hat;
        let innov = z - zh[0];
        let want = [
            zh[0] + t * (zh[1] + l[0] * innov),
            zh[1] + t * (zh[2] + l[1] * innov),
            zh[2]
                + t * (-a[0] * zh[0] - a[1] * zh[1] - a[2] * zh[2] + zh[3] + u_dot + l[2] * innov),
            zh[3] + t * (l[3] * innov),
        ];
        for i in 0..4 {
            assert!(
                (s.zeta_hat[i] - want[i]).abs() < 1e-9 * want[i].abs().max(1.0),
                "zeta {i}: {} vs {}",
                s.zeta_hat[i],
                want[i]
            );
        }
        assert!(!o.limited && o.measurement_ok);
    }

    /// The clamp at u_max: the applied rate is what the clamp let through, (u_max - u) / T.
    #[test]
    fn clamped_rate_is_what_got_through() {
        let mut c = paper();
        c.limits = Limits::symmetric(0.3);
        let d = c.try_build::<f64>(1e-3).unwrap();
        let mut s = MadrcState {
            zeta_hat: [0.0, 0.0, 0.0, -500.0],
            u: 0.1,
            ..MadrcState::default()
        };
        let o = d.step(&mut s, 0.0, 0.0);
        assert_eq!(o.u, 0.3);
        assert!((o.u_dot - 0.2 / 1e-3).abs() < 1e-9, "{}", o.u_dot);
        assert_eq!(o.u_dot_law, 500.0);
        assert!(o.limited);
    }

    /// Limits::validate refuses each bad field on its own.
    #[test]
    fn limits_are_validated_field_by_field() {
        let ok = Limits::symmetric(1.0);
        assert!(ok.validate().is_ok());
        let param = |l: Limits| l.validate().unwrap_err().param();
        assert_eq!(
            param(Limits {
                u_min: f64::NAN,
                ..ok
            }),
            "u_min"
        );
        assert_eq!(
            param(Limits {
                u_min: f64::INFINITY,
                ..ok
            }),
            "u_min"
        );
        assert_eq!(
            param(Limits {
                u_max: f64::NAN,
                ..ok
            }),
            "u_max"
        );
        assert_eq!(param(Limits { u_max: -2.0, ..ok }), "u_max");
        assert_eq!(
            param(Limits {
                rate_max: 0.0,
                ..ok
            }),
            "rate_max"
        );
        assert_eq!(
            param(Limits {
                rate_max: f64::NAN,
                ..ok
            }),
            "rate_max"
        );
    }

    /// Design checks name their parameter: a non-finite discretisation, an overflowing gain, a bad
    /// sign.
    #[test]
    fn design_refusals_name_their_parameter() {
        let mut c = paper();
        c.b_sign = 0.5;
        assert_eq!(c.try_build::<f64>(1e-3).unwrap_err().param(), "b_sign");
        let mut c = paper();
        c.observer = ObserverGains::Explicit([400.0, 6.0e4, 4.0e6, 1e120]);
        assert_eq!(
            c.try_build::<f64>(1e-3).unwrap_err().param(),
            "observer_gains"
        );
        let mut c = paper();
        c.gamma = 1e40;
        assert_eq!(c.try_build::<f64>(1e-3).unwrap_err().param(), "gamma");
        let mut c = paper();
        c.observer = ObserverGains::Bandwidth { w0: 1e30 };
        assert_eq!(c.try_build::<f64>(1e-3).unwrap_err().param(), "w0");
        assert!(paper().try_build::<f64>(1e-3).is_ok());
    }

    /// Subnormal values are flushed to zero; the smallest normal number is kept.
    #[test]
    fn subnormals_flush_to_zero() {
        assert_eq!(flush_subnormal(f64::MIN_POSITIVE / 4.0), 0.0);
        assert_eq!(flush_subnormal(f64::MIN_POSITIVE), f64::MIN_POSITIVE);
        assert_eq!(flush_subnormal(-1.5), -1.5);
    }

    /// A NaN measurement leaves every state finite.
    #[test]
    fn nan_measurement_never_enters_state() {
        let d = paper().try_build::<f64>(1e-3).unwrap();
        let mut s = MadrcState::default();
        d.step(&mut s, 0.001, 0.0);
        let out = d.step(&mut s, f64::NAN, 0.0);
        assert!(!out.measurement_ok);
        assert!(s.zeta_hat.iter().chain(&s.sigma).all(|x| x.is_finite()));
        assert!(s.u.is_finite());
    }

    /// Each invalid parameter is refused, naming itself.
    #[test]
    fn invalid_parameters_are_named() {
        let mut c = paper();
        c.gamma = -1.0;
        assert!(matches!(
            c.try_build::<f64>(1e-3),
            Err(DesignError::NonPositive { param: "gamma", .. })
        ));
        let c = paper();
        assert!(matches!(
            c.try_build::<f64>(0.0),
            Err(DesignError::NonPositive { param: "ts", .. })
        ));
        let mut c = paper();
        c.b_sign = 0.5;
        assert!(matches!(
            c.try_build::<f64>(1e-3),
            Err(DesignError::OutOfRange {
                param: "b_sign",
                ..
            })
        ));
        let mut c = paper();
        c.observer = ObserverGains::Bandwidth { w0: f64::NAN };
        assert!(matches!(
            c.try_build::<f64>(1e-3),
            Err(DesignError::NonPositive { param: "w0", .. })
        ));
        let mut c = paper();
        c.limits = Limits {
            u_min: 1.0,
            u_max: -1.0,
            rate_max: 1.0,
        };
        assert!(matches!(
            c.try_build::<f64>(1e-3),
            Err(DesignError::OutOfRange { param: "u_max", .. })
        ));
    }

    /// The rate limit holds sample to sample, and filter and ESO see the applied rate: the filter
    /// state equals that of a filter driven by the reported u_dot.
    #[test]
    fn rate_limit_holds_and_is_fed_back() {
        let mut c = paper();
        c.limits = Limits {
            rate_max: 2.0,
            ..Limits::default()
        };
        let d = c.try_build::<f64>(1e-3).unwrap();
        let mut s = MadrcState::default();
        let mut shadow = [0.0; 3];
        let mut shadow_eso = [0.0; 4];
        let mut limited = 0;
        for k in 0..3000 {
            let y = if k < 100 { 0.0 } else { -0.002 };
            let u_before = s.u;
            let o = d.step(&mut s, y, 0.0);
            assert!((o.u - u_before).abs() <= 2.0 * 1e-3 * (1.0 + 1e-12));
            assert!(o.u_dot.abs() <= 2.0);
            // Exactly the law clamped to +-rate_max (no magnitude limit here).
            assert_eq!(o.u_dot, o.u_dot_law.clamp(-2.0, 2.0));
            limited += o.limited as usize;
            // Filter and ESO both advance with the applied rate (anti-windup), not the law's.
            d.filter().step(&mut shadow, o.u_dot);
            assert_eq!(shadow, s.sigma);
            d.eso().step(&mut shadow_eso, o.z, o.u_dot);
            assert_eq!(shadow_eso, s.zeta_hat);
        }
        assert!(limited > 10, "the scenario must hit the rate limit");
    }

    /// The magnitude limit holds and the applied rate is reported, not the law's.
    #[test]
    fn magnitude_limit_holds() {
        let mut c = paper();
        c.limits = Limits::symmetric(0.1);
        let d = c.try_build::<f64>(1e-3).unwrap();
        let mut s = MadrcState::default();
        for _ in 0..2000 {
            let o = d.step(&mut s, -0.01, 0.0);
            assert!(o.u.abs() <= 0.1 + 1e-15);
            if o.limited {
                assert!(o.u_dot.abs() <= o.u_dot_law.abs());
            }
        }
        assert!((s.u - 0.1).abs() < 1e-12);
    }
}
