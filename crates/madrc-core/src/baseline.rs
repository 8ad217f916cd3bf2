//! Baselines beside the modified ADRC, with the same design/state split and limits:
//!
//! - [`Ladrc`]: standard linear ADRC of any order (Gao's bandwidth parameterisation, observer at
//!   `w_o`, controller at `w_c`, nominal gain `b0`), discretised by exact ZOH in the current-observer
//!   form of Herbst / Miklosovic, optional feed-forward of `y*^(n)`;
//! - [`Pid`]: PID with derivative on the measurement through a first-order filter, back-calculation
//!   anti-windup and output limits.

use crate::error::{positive, DesignError};
use crate::linalg::{binomial_poly, solve, Mat, DMAX};
use crate::madrc::Limits;
use num_traits::Float;

fn cast<T: Float>(x: f64) -> T {
    T::from(x).unwrap_or_else(T::nan)
}

/// Linear ADRC design parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LadrcConfig {
    /// Nominal control gain b0 (non-zero) [units of y^(n) per V].
    pub b0: f64,
    /// Closed-loop (controller) bandwidth w_c [rad/s]: gains from `(s + w_c)^n`.
    pub w_c: f64,
    /// Observer bandwidth w_o [rad/s]: discrete observer poles at `exp(-w_o Ts)`.
    pub w_o: f64,
    /// Use the reference derivatives `y*'.. y*^(n)` (feed-forward); without it only y* enters.
    pub feedforward: bool,
    /// Magnitude and rate limits; the rate limit bounds `|u(k) - u(k-1)| <= rate_max Ts`.
    pub limits: Limits,
}

/// A discretised linear ADRC of order `N` with `M = N + 1` observer states.
#[derive(Clone, Copy, Debug)]
pub struct Ladrc<T, const N: usize, const M: usize> {
    oa: [[T; M]; M],
    ob: [T; M],
    l: [T; M],
    k: [T; N],
    inv_b0: T,
    du_max: T,
    u_min: T,
    u_max: T,
    feedforward: bool,
    /// Observer gains L (current form), f64.
    pub gains: [f64; M],
}

/// State of a [`Ladrc`]: the observer estimate and the previous command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LadrcState<T, const M: usize> {
    /// `[y, y', .., y^(n-1), f]` estimates.
    pub xhat: [T; M],
    /// u(k-1) [V].
    pub u: T,
}

impl<T: Float, const M: usize> Default for LadrcState<T, M> {
    fn default() -> Self {
        LadrcState {
            xhat: [T::zero(); M],
            u: T::zero(),
        }
    }
}

/// What a baseline step computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaselineOutput<T> {
    /// Command held until the next sample [V].
    pub u: T,
    /// Estimate of y (LADRC) or the filtered derivative term (PID).
    pub y_hat: T,
    /// Estimated total disturbance f (LADRC), the integral term (PID).
    pub f_hat: T,
    /// A limit changed the command.
    pub limited: bool,
}

impl LadrcConfig {
    /// Discretises at `ts` [s].
    pub fn try_build<T: Float, const N: usize, const M: usize>(
        &self,
        ts: f64,
    ) -> Result<Ladrc<T, N, M>, DesignError> {
        #[allow(clippy::let_unit_value)]
        let () = Ladrc::<T, N, M>::DIMS_OK;
        positive("ts", ts)?;
        positive("w_c", self.w_c)?;
        positive("w_o", self.w_o)?;
        if !(self.b0.is_finite() && self.b0 != 0.0) {
            return Err(DesignError::OutOfRange {
                param: "b0",
                value: self.b0,
                allowed: "finite and non-zero",
            });
        }
        self.limits.validate()?;
        // Exact ZOH of the integrator chain x' = [x2, .., x_M, 0] + b0 u e_N:
        // Ad[i][j] = ts^(j-i)/(j-i)!, Bd[i] = b0 ts^(N-i)/(N-i)!.
        let mut ad = Mat::zeros(M);
        let mut bd = [0.0; DMAX];
        let fact = |k: usize| (1..=k).fold(1.0, |a, i| a * i as f64);
        for i in 0..M {
            for j in i..M {
                ad.a[i][j] = libm_powi(ts, j - i) / fact(j - i);
            }
            if i < N {
                bd[i] = self.b0 * libm_powi(ts, N - i) / fact(N - i);
            }
        }
        // Current observer: error dynamics (I - L C) Ad with all poles at z0 = exp(-w_o ts).
        // Ackermann on the pair (Ad, C Ad): L = phi(Ad) O^-1 e_M, O rows C Ad^(i+1).
        let z0 = exp(-self.w_o * ts);
        let mut c = [0.0; DMAX];
        binomial_poly(-z0, M, &mut c);
        let mut o = Mat::zeros(M);
        let mut p = ad;
        for i in 0..M {
            o.a[i][..M].copy_from_slice(&p.a[0][..M]);
            p = p.mul(&ad);
        }
        let mut e = [0.0; DMAX];
        e[M - 1] = 1.0;
        let v = solve(&o, &e).ok_or(DesignError::OutOfRange {
            param: "ts",
            value: ts,
            allowed: "a sample time with an observable discrete model",
        })?;
        // phi(Ad) v by Horner.
        let mut w = [0.0; DMAX];
        w[..M].copy_from_slice(&v[..M]);
        for k in (0..M).rev() {
            let mut nw = [0.0; DMAX];
            for i in 0..M {
                let mut s = 0.0;
                for j in 0..M {
                    s += ad.a[i][j] * w[j];
                }
                nw[i] = s + c[k] * v[i];
            }
            w = nw;
        }
        let mut gains = [0.0; M];
        gains.copy_from_slice(&w[..M]);
        let mut kc = [0.0; DMAX];
        binomial_poly(self.w_c, N, &mut kc);
        let mut d = Ladrc {
            oa: [[T::zero(); M]; M],
            ob: [T::zero(); M],
            l: [T::zero(); M],
            k: [T::zero(); N],
            inv_b0: cast(1.0 / self.b0),
            du_max: cast(self.limits.rate_max * ts),
            u_min: cast(self.limits.u_min),
            u_max: cast(self.limits.u_max),
            feedforward: self.feedforward,
            gains,
        };
        // oA = Ad - L C Ad, oB = Bd - L C Bd (C selects the first state).
        for i in 0..M {
            for j in 0..M {
                d.oa[i][j] = cast(ad.a[i][j] - gains[i] * ad.a[0][j]);
            }
            d.ob[i] = cast(bd[i] - gains[i] * bd[0]);
            d.l[i] = cast(gains[i]);
        }
        for i in 0..N {
            d.k[i] = cast(kc[i]);
        }
        Ok(d)
    }
}

fn libm_powi(x: f64, k: usize) -> f64 {
    (0..k).fold(1.0, |a, _| a * x)
}

fn exp(x: f64) -> f64 {
    num_traits::Float::exp(x)
}

impl<T: Float, const N: usize, const M: usize> Ladrc<T, N, M> {
    /// Compile-time check of the dimensions.
    const DIMS_OK: () = assert!(
        N >= 1 && M == N + 1 && M <= DMAX,
        "Ladrc<T, N, M> needs M = N + 1"
    );

    /// The observer of the current form, `xhat(k) = oA xhat(k-1) + oB u(k-1) + L y(k)`:
    /// `(oA, oB, L)` as stepped.
    pub fn observer(&self) -> (&[[T; M]; M], &[T; M], &[T; M]) {
        (&self.oa, &self.ob, &self.l)
    }

    /// The law's gains `[k0, .., k(n-1)]` (from `(s + w_c)^n`) and `1 / b0`, as stepped.
    pub fn law(&self) -> (&[T; N], T) {
        (&self.k, self.inv_b0)
    }

    /// `(u_min [V], u_max [V], du_max [V per sample])` as stepped (`du_max = rate_max Ts`).
    pub fn limits(&self) -> (T, T, T) {
        (self.u_min, self.u_max, self.du_max)
    }

    /// True when the reference derivatives feed forward.
    pub fn feedforward(&self) -> bool {
        self.feedforward
    }

    /// One sample with measurement `y` and reference derivatives `r = [y*, y*', .., y*^(n)]`
    /// (only `r[0]` is used without feed-forward).
    ///
    /// Order as in the current-observer form: the observer first takes y(k) and u(k-1), then
    /// `u = (k0 (y* - x1) + .. + k(n-1) (y*^(n-1) - xn) [+ y*^(n)] - f) / b0`, then the rate and
    /// magnitude limits, and the applied u is kept for the next observer update.
    #[inline]
    pub fn step(&self, s: &mut LadrcState<T, M>, y: T, r: &[T]) -> BaselineOutput<T> {
        let old = s.xhat;
        for i in 0..M {
            let mut acc = self.ob[i] * s.u + self.l[i] * y;
            for j in 0..M {
                acc = acc + self.oa[i][j] * old[j];
            }
            s.xhat[i] = acc;
        }
        let mut v = self.k[0] * (r[0] - s.xhat[0]);
        for i in 1..N {
            let ri = if self.feedforward {
                r.get(i).copied().unwrap_or(T::zero())
            } else {
                T::zero()
            };
            v = v + self.k[i] * (ri - s.xhat[i]);
        }
        if self.feedforward {
            v = v + r.get(N).copied().unwrap_or(T::zero());
        }
        let u_law = (v - s.xhat[N]) * self.inv_b0;
        let du = (u_law - s.u).max(-self.du_max).min(self.du_max);
        let u = (s.u + du).max(self.u_min).min(self.u_max);
        let limited = u != u_law;
        s.u = u;
        BaselineOutput {
            u,
            y_hat: s.xhat[0],
            f_hat: s.xhat[N],
            limited,
        }
    }
}

/// PID design parameters (parallel form).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PidConfig {
    /// Proportional gain [V/m].
    pub kp: f64,
    /// Integral gain [V/(m s)].
    pub ki: f64,
    /// Derivative gain [V s/m].
    pub kd: f64,
    /// Derivative filter time constant [s] (> 0).
    pub tf: f64,
    /// Back-calculation gain [1/s] (anti-windup tracking, 0 disables).
    pub kb: f64,
    /// Output limits [V].
    pub limits: Limits,
}

/// A discretised PID.
#[derive(Clone, Copy, Debug)]
pub struct Pid<T> {
    kp: T,
    ki_ts: T,
    kb_ts: T,
    d_a: T,
    d_b: T,
    u_min: T,
    u_max: T,
}

/// PID state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PidState<T> {
    /// Integral term [V].
    pub i: T,
    /// Filtered derivative term [V].
    pub d: T,
    /// Previous measurement [m] (NaN before the first sample: no derivative kick).
    pub y_prev: T,
}

impl<T: Float> Default for PidState<T> {
    fn default() -> Self {
        PidState {
            i: T::zero(),
            d: T::zero(),
            y_prev: T::nan(),
        }
    }
}

impl PidConfig {
    /// Discretises at `ts` [s]: integral by forward Euler, derivative filter by backward Euler
    /// (`D(k) = tf/(tf + ts) D(k-1) - kd/(tf + ts) (y(k) - y(k-1))`, on the measurement so a
    /// reference step gives no derivative kick).
    pub fn try_build<T: Float>(&self, ts: f64) -> Result<Pid<T>, DesignError> {
        positive("ts", ts)?;
        positive("tf", self.tf)?;
        for (p, v) in [
            ("kp", self.kp),
            ("ki", self.ki),
            ("kd", self.kd),
            ("kb", self.kb),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(DesignError::OutOfRange {
                    param: p,
                    value: v,
                    allowed: "finite and >= 0",
                });
            }
        }
        self.limits.validate()?;
        Ok(Pid {
            kp: cast(self.kp),
            ki_ts: cast(self.ki * ts),
            kb_ts: cast(self.kb * ts),
            d_a: cast(self.tf / (self.tf + ts)),
            d_b: cast(self.kd / (self.tf + ts)),
            u_min: cast(self.limits.u_min),
            u_max: cast(self.limits.u_max),
        })
    }
}

/// A discretised [`Pid`]'s coefficients as stepped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PidCoefficients<T> {
    /// Kp [V/m].
    pub kp: T,
    /// Ki Ts [V/m].
    pub ki_ts: T,
    /// Kb Ts [1] (back-calculation).
    pub kb_ts: T,
    /// Derivative filter pole `tf / (tf + ts)` [1].
    pub d_a: T,
    /// Derivative gain `kd / (tf + ts)` [V/m].
    pub d_b: T,
    /// Lower output limit [V].
    pub u_min: T,
    /// Upper output limit [V].
    pub u_max: T,
}

impl<T: Float> Pid<T> {
    /// The coefficients as stepped.
    pub fn coefficients(&self) -> PidCoefficients<T> {
        PidCoefficients {
            kp: self.kp,
            ki_ts: self.ki_ts,
            kb_ts: self.kb_ts,
            d_a: self.d_a,
            d_b: self.d_b,
            u_min: self.u_min,
            u_max: self.u_max,
        }
    }

    /// One sample with measurement `y` and reference `y_ref`.
    #[inline]
    pub fn step(&self, s: &mut PidState<T>, y: T, y_ref: T) -> BaselineOutput<T> {
        let e = y_ref - y;
        let dy = if s.y_prev.is_nan() {
            T::zero()
        } else {
            y - s.y_prev
        };
        s.y_prev = y;
        s.d = self.d_a * s.d - self.d_b * dy;
        let v = self.kp * e + s.i + s.d;
        let u = v.max(self.u_min).min(self.u_max);
        // Integrate the error, and bleed the integrator by the saturation excess
        // (back-calculation: mitigates integral windup).
        s.i = s.i + self.ki_ts * e + self.kb_ts * (u - v);
        BaselineOutput {
            u,
            y_hat: s.d,
            f_hat: s.i,
            limited: u != v,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// For n = 1 and n = 2 the current-observer gains equal Herbst's closed forms
    /// (L = [1 - z^2, (1 - z)^2 / ts] and [1 - z^3, 3/(2 ts) (1 - z)^2 (1 + z), (1 - z)^3 / ts^2]).
    #[test]
    fn gains_match_closed_forms() {
        let ts = 1e-3;
        let cfg = LadrcConfig {
            b0: 2.0,
            w_c: 10.0,
            w_o: 50.0,
            feedforward: false,
            limits: Limits::default(),
        };
        let z = (-50.0f64 * ts).exp();
        let d1 = cfg.try_build::<f64, 1, 2>(ts).unwrap();
        let want1 = [1.0 - z * z, (1.0 - z) * (1.0 - z) / ts];
        for (g, w) in d1.gains.iter().zip(want1) {
            assert!((g - w).abs() <= 1e-9 * w.abs(), "{g} vs {w}");
        }
        let d2 = cfg.try_build::<f64, 2, 3>(ts).unwrap();
        let want2 = [
            1.0 - z * z * z,
            1.5 / ts * (1.0 - z) * (1.0 - z) * (1.0 + z),
            (1.0 - z).powi(3) / (ts * ts),
        ];
        for (g, w) in d2.gains.iter().zip(want2) {
            assert!((g - w).abs() <= 1e-8 * w.abs(), "{g} vs {w}");
        }
    }

    /// PID derivative on the measurement, by hand: y rising by 0.1 per sample from 0 (reference
    /// 0) gives D(k) = a D(k-1) - (kd / (tf + ts)) 0.1 from the second sample on, a = tf/(tf + ts);
    /// the derivative opposes the rise (u falls below the proportional part).
    #[test]
    fn pid_derivative_by_hand() {
        let (kp, kd, tf, ts) = (2.0, 0.5, 0.05, 0.01);
        let cfg = PidConfig {
            kp,
            ki: 0.0,
            kd,
            tf,
            kb: 0.0,
            limits: Limits::default(),
        };
        let p = cfg.try_build::<f64>(ts).unwrap();
        let mut s = PidState::default();
        let (a, c) = (tf / (tf + ts), kd / (tf + ts));
        let mut d = 0.0;
        for k in 0..20 {
            let y = 0.1 * k as f64;
            let o = p.step(&mut s, y, 0.0);
            if k > 0 {
                d = a * d - c * 0.1;
            }
            assert!(
                (o.u - (-kp * y + d)).abs() < 1e-12,
                "k = {k}: {} vs {}",
                o.u,
                -kp * y + d
            );
            if k > 0 {
                assert!(o.u < -kp * y, "the derivative opposes the rise");
            }
        }
    }

    /// PID: a constant error integrates linearly; saturation bleeds the integrator.
    #[test]
    fn pid_integrates_and_unwinds() {
        let cfg = PidConfig {
            kp: 1.0,
            ki: 2.0,
            kd: 0.0,
            tf: 0.01,
            kb: 0.0,
            limits: Limits::default(),
        };
        let p = cfg.try_build::<f64>(0.1).unwrap();
        let mut s = PidState::default();
        for _ in 0..10 {
            p.step(&mut s, 0.0, 1.0);
        }
        assert!((s.i - 2.0).abs() < 1e-12);
        let mut cfg2 = cfg;
        cfg2.kb = 5.0;
        cfg2.limits = Limits::symmetric(1.5);
        let p2 = cfg2.try_build::<f64>(0.1).unwrap();
        let mut s2 = PidState::default();
        for _ in 0..200 {
            let o = p2.step(&mut s2, 0.0, 1.0);
            assert!(o.u <= 1.5);
        }
        // Equilibrium of back-calculation: ki e = kb (v - u_max), v = kp e + i: i = 0.5 + 0.4.
        assert!((s2.i - 0.9).abs() < 1e-6, "{}", s2.i);
    }

    fn ladrc_cfg(feedforward: bool, limits: Limits) -> LadrcConfig {
        LadrcConfig {
            b0: 4.0,
            w_c: 30.0,
            w_o: 120.0,
            feedforward,
            limits,
        }
    }

    /// The discrete model by hand for n = 2 (Ad = [[1, ts, ts^2/2], [0, 1, ts], [0, 0, 1]],
    /// Bd = b0 [ts^2/2, ts, 0]), the observer matrices oA = Ad - L C Ad, oB = Bd - L C Bd, and the
    /// controller gains (s + w_c)^2 = s^2 + 2 w_c s + w_c^2.
    #[test]
    fn ladrc_matrices_by_hand() {
        let ts = 2e-3;
        let d = ladrc_cfg(false, Limits::default())
            .try_build::<f64, 2, 3>(ts)
            .unwrap();
        let ad = [[1.0, ts, ts * ts / 2.0], [0.0, 1.0, ts], [0.0, 0.0, 1.0]];
        let bd = [4.0 * ts * ts / 2.0, 4.0 * ts, 0.0];
        let l = d.gains;
        for i in 0..3 {
            for j in 0..3 {
                let want = ad[i][j] - l[i] * ad[0][j];
                assert!(
                    (d.oa[i][j] - want).abs() <= 1e-12 * (1.0 + want.abs()),
                    "oa[{i}][{j}]"
                );
            }
            let want = bd[i] - l[i] * bd[0];
            assert!(
                (d.ob[i] - want).abs() <= 1e-15,
                "ob[{i}]: {} vs {want}",
                d.ob[i]
            );
            assert_eq!(d.l[i], l[i]);
        }
        assert_eq!(d.k, [900.0, 60.0]);
        assert_eq!(d.inv_b0, 0.25);
    }

    /// Independent of Ackermann's formula: the observer error matrix oA has every pole at
    /// z0 = exp(-w_o ts), so (oA - z0 I)^M = 0 (Cayley-Hamilton), and no lower power vanishes.
    #[test]
    fn ladrc_observer_poles_are_placed() {
        let ts = 1e-3;
        let d = ladrc_cfg(false, Limits::default())
            .try_build::<f64, 2, 3>(ts)
            .unwrap();
        let z0 = (-120.0f64 * ts).exp();
        let mut e = Mat::zeros(3);
        for i in 0..3 {
            for j in 0..3 {
                e.a[i][j] = d.oa[i][j] - if i == j { z0 } else { 0.0 };
            }
        }
        let p2 = e.mul(&e);
        let p3 = p2.mul(&e);
        assert!(p3.norm1() < 1e-12, "(oA - z0)^3 = {}", p3.norm1());
        assert!(p2.norm1() > 1e-6, "(oA - z0)^2 = {}", p2.norm1());
    }

    /// Two steps by hand, with and without feed-forward: the current observer takes y(k) and
    /// u(k-1), then u = (k0 (r0 - x1) + k1 (r1 - x2) [+ r2] - x3) / b0.
    #[test]
    fn ladrc_step_by_hand() {
        let ts = 1e-3;
        for ff in [false, true] {
            let d = ladrc_cfg(ff, Limits::default())
                .try_build::<f64, 2, 3>(ts)
                .unwrap();
            let mut s = LadrcState::<f64, 3>::default();
            let mut x = [0.0; 3];
            let mut u = 0.0;
            let r = [0.3, -2.0, 5.0];
            for (k, y) in [0.01, 0.02].into_iter().enumerate() {
                let old = x;
                for i in 0..3 {
                    x[i] = d.ob[i] * u + d.l[i] * y;
                    for j in 0..3 {
                        x[i] += d.oa[i][j] * old[j];
                    }
                }
                let f = if ff { 1.0 } else { 0.0 };
                u = (900.0 * (r[0] - x[0]) + 60.0 * (f * r[1] - x[1]) + f * r[2] - x[2]) / 4.0;
                let o = d.step(&mut s, y, &r);
                assert!(
                    (o.u - u).abs() <= 1e-12 * u.abs(),
                    "ff {ff}, k {k}: {} vs {u}",
                    o.u
                );
                assert!(!o.limited);
                assert_eq!(o.y_hat, s.xhat[0]);
                assert_eq!(o.f_hat, s.xhat[2]);
                for i in 0..3 {
                    assert!((s.xhat[i] - x[i]).abs() <= 1e-12 * (1.0 + x[i].abs()));
                }
            }
        }
    }

    /// The rate and magnitude limits clamp exactly and say so; a command inside both is not
    /// flagged.
    #[test]
    fn ladrc_limits_clamp_and_flag() {
        let ts = 1e-3;
        let limits = Limits {
            u_min: -1.0,
            u_max: 2.0,
            rate_max: 100.0,
        };
        let d = ladrc_cfg(false, limits).try_build::<f64, 2, 3>(ts).unwrap();
        let mut s = LadrcState::<f64, 3>::default();
        // a large positive error: the rate limit allows 0.1 V per sample
        let o = d.step(&mut s, 0.0, &[1.0]);
        assert!(o.limited);
        assert!((o.u - 0.1).abs() < 1e-15, "{}", o.u);
        s.u = 1.95;
        let o = d.step(&mut s, 0.0, &[1.0]);
        assert_eq!(o.u, 2.0);
        assert!(o.limited);
        let mut s = LadrcState::<f64, 3>::default();
        let o = d.step(&mut s, 0.0, &[1e-6]);
        assert!(!o.limited, "{}", o.u);
        assert!(o.u > 0.0);
    }

    /// b0 must be finite and non-zero (its sign is free); a PID gain must be finite and >= 0.
    #[test]
    fn refusals() {
        for b0 in [0.0, f64::INFINITY, f64::NAN] {
            let mut c = ladrc_cfg(false, Limits::default());
            c.b0 = b0;
            assert!(c.try_build::<f64, 1, 2>(1e-3).is_err(), "b0 = {b0}");
        }
        let mut c = ladrc_cfg(false, Limits::default());
        c.b0 = -4.0;
        assert!(c.try_build::<f64, 1, 2>(1e-3).is_ok());
        for v in [-1.0, f64::INFINITY, f64::NAN] {
            let c = PidConfig {
                kp: 1.0,
                ki: v,
                kd: 0.0,
                tf: 0.01,
                kb: 0.0,
                limits: Limits::default(),
            };
            assert!(c.try_build::<f64>(1e-3).is_err(), "ki = {v}");
        }
    }

    /// The PID's saturation flag: set when the magnitude limit cuts, clear otherwise.
    #[test]
    fn pid_flags_saturation() {
        let c = PidConfig {
            kp: 10.0,
            ki: 0.0,
            kd: 0.0,
            tf: 0.01,
            kb: 0.0,
            limits: Limits::symmetric(1.0),
        };
        let p = c.try_build::<f64>(1e-3).unwrap();
        let mut s = PidState::default();
        assert!(!p.step(&mut s, 0.0, 0.05).limited);
        let o = p.step(&mut s, 0.0, 0.5);
        assert!(o.limited);
        assert_eq!(o.u, 1.0);
    }
}
