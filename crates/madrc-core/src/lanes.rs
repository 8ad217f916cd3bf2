//! One design run for `L` plants in lock-step (a Monte Carlo group): the lanes' states held by
//! component, `sigma[i][lane]`, so that one operation serves every lane. Each lane's arithmetic
//! is [`Madrc::step`]'s in the same order, so a lane gives the bits of its own call (tested).
//!
//! The one-run step is not written as the one-lane case of this one: the compiler pairs the
//! one-run step's rows in vector registers but not the one-lane form's (the instruction counts
//! are in docs/BENCHMARKS.md, "Why the kernels are written as they are").

use crate::madrc::{flush_subnormal, Madrc, MadrcState};
use num_traits::Float;

/// The states of `L` runs of one design, by component. `Default` is the paper's initial
/// condition (all zero) in every lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MadrcLanes<T, const N: usize, const M: usize, const L: usize> {
    /// Filter states `sigma_u` (eq. 11), `sigma[i][lane]` = `u_f^(i)` [V/s^i].
    pub sigma: [[T; L]; N],
    /// ESO estimates `zeta_hat` (eq. 16), `zeta_hat[i][lane]`.
    pub zeta_hat: [[T; L]; M],
    /// Valve commands held since the last sample [V].
    pub u: [T; L],
}

impl<T: Float, const N: usize, const M: usize, const L: usize> Default for MadrcLanes<T, N, M, L> {
    fn default() -> Self {
        MadrcLanes {
            sigma: [[T::zero(); L]; N],
            zeta_hat: [[T::zero(); L]; M],
            u: [T::zero(); L],
        }
    }
}

impl<T: Float, const N: usize, const M: usize, const L: usize> MadrcLanes<T, N, M, L> {
    /// Lane `lane`'s state (`lane < L`).
    pub fn lane(&self, lane: usize) -> MadrcState<T, N, M> {
        MadrcState {
            sigma: core::array::from_fn(|i| self.sigma[i][lane]),
            zeta_hat: core::array::from_fn(|i| self.zeta_hat[i][lane]),
            u: self.u[lane],
        }
    }

    /// Sets lane `lane`'s state (`lane < L`).
    pub fn set_lane(&mut self, lane: usize, s: &MadrcState<T, N, M>) {
        for i in 0..N {
            self.sigma[i][lane] = s.sigma[i];
        }
        for i in 0..M {
            self.zeta_hat[i][lane] = s.zeta_hat[i];
        }
        self.u[lane] = s.u;
    }
}

/// What one sample computed in each lane, by field (see [`crate::MadrcOutput`]); SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MadrcLanesOutput<T, const L: usize> {
    /// Valve commands to hold until the next sample [V].
    pub u: [T; L],
    /// Applied rates (after limits) [V/s].
    pub u_dot: [T; L],
    /// Rates asked for by eq. (21), before limits [V/s].
    pub u_dot_law: [T; L],
    /// Tracking errors `e = y - y*` (eq. 8) [m].
    pub e: [T; L],
    /// New outputs `z = beta e + u_f` (eq. 7) [V].
    pub z: [T; L],
    /// ESO estimates of z at this sample, before their update [V].
    pub z_hat: [T; L],
    /// Estimated total disturbances `Omega_hat` (eq. 14) [V/s^n].
    pub omega_hat: [T; L],
    /// True where a magnitude or rate limit changed the command.
    pub limited: [bool; L],
    /// False where the measurement was not finite and was ignored.
    pub measurement_ok: [bool; L],
}

impl<T: Float, const N: usize, const M: usize> Madrc<T, N, M> {
    /// [`Madrc::step`] for `L` lanes at once: measured outputs `y` [m], one reference `y_ref`
    /// [m]. Lane `l` computes what `step` computes from `s.lane(l)`, in the same order, so its
    /// results and new state are the same bits; the limits' branches become per-lane choices.
    ///
    /// ```
    /// use madrc_core::{Discretization, Limits, MadrcConfig, MadrcLanes, MadrcState, ObserverGains};
    /// let design = MadrcConfig::<3, 4> {
    ///     gamma: 15.0,
    ///     k0: 2.7,
    ///     b_sign: 1.0,
    ///     observer: ObserverGains::Bandwidth { w0: 100.0 },
    ///     limits: Limits::symmetric(10.0),
    ///     discretization: Discretization::ZeroOrderHold,
    /// }
    /// .try_build::<f64>(1e-3)
    /// .unwrap();
    /// let mut lanes = MadrcLanes::<f64, 3, 4, 4>::default();
    /// let mut one = [MadrcState::default(); 4];
    /// for k in 0..100 {
    ///     let y = [1e-3, -2e-3, 5e-4, f64::NAN].map(|a| a * (k as f64 * 0.1).sin()); // [m]
    ///     let out = design.step_lanes(&mut lanes, &y, 0.0);
    ///     for l in 0..4 {
    ///         assert_eq!(out.u[l].to_bits(), design.step(&mut one[l], y[l], 0.0).u.to_bits());
    ///         assert_eq!(lanes.lane(l), one[l]);
    ///     }
    /// }
    /// ```
    #[inline(always)]
    pub fn step_lanes<const L: usize>(
        &self,
        s: &mut MadrcLanes<T, N, M, L>,
        y: &[T; L],
        y_ref: T,
    ) -> MadrcLanesOutput<T, L> {
        let e: [T; L] = core::array::from_fn(|l| y[l] - y_ref);
        let measurement_ok: [bool; L] = core::array::from_fn(|l| e[l].is_finite());
        let z: [T; L] = core::array::from_fn(|l| {
            if measurement_ok[l] {
                self.beta * e[l] + s.sigma[0][l]
            } else {
                s.zeta_hat[0][l]
            }
        });
        let z_hat = s.zeta_hat[0];
        let omega_hat = s.zeta_hat[M - 1];

        // Law (21), then the rate and magnitude limits.
        let u_dot_law: [T; L] = core::array::from_fn(|l| -omega_hat[l]);
        let u_dot_rated = if self.rate_max.is_finite() {
            core::array::from_fn(|l| u_dot_law[l].max(-self.rate_max).min(self.rate_max))
        } else {
            u_dot_law
        };
        let u_free: [T; L] = core::array::from_fn(|l| s.u[l] + self.ts * u_dot_rated[l]);
        let u: [T; L] = core::array::from_fn(|l| u_free[l].max(self.u_min).min(self.u_max));
        let u_dot: [T; L] = core::array::from_fn(|l| {
            // Both sides formed in every lane, then chosen: the quotient is the step's own.
            let clamped = (u[l] - s.u[l]) / self.ts;
            if u[l] == u_free[l] {
                u_dot_rated[l]
            } else {
                clamped
            }
        });
        let limited: [bool; L] = core::array::from_fn(|l| u_dot[l] != u_dot_law[l]);

        // Filter Q0 (eq. 9) and ESO (eq. 18), both fed the applied rate, each sum in the order
        // of `FilterQ0::step` and `Eso::step`, lane by lane.
        let old = s.sigma;
        for i in 0..N {
            let (row, g) = (&self.filter.phi[i], self.filter.gam[i]);
            let mut acc: [T; L] = core::array::from_fn(|l| row[0] * old[0][l]);
            for j in 1..N {
                for l in 0..L {
                    acc[l] = acc[l] + row[j] * old[j][l];
                }
            }
            s.sigma[i] = core::array::from_fn(|l| flush_subnormal(acc[l] + g * u_dot[l]));
        }
        let old = s.zeta_hat;
        for i in 0..M {
            let (row, gz, gu) = (&self.eso.phi[i], self.eso.gam_z[i], self.eso.gam_u[i]);
            let mut acc: [T; L] = core::array::from_fn(|l| gz * z[l]);
            for j in 0..M {
                for l in 0..L {
                    acc[l] = acc[l] + row[j] * old[j][l];
                }
            }
            s.zeta_hat[i] = core::array::from_fn(|l| flush_subnormal(acc[l] + gu * u_dot[l]));
        }
        s.u = u;

        MadrcLanesOutput {
            u,
            u_dot,
            u_dot_law,
            e,
            z,
            z_hat,
            omega_hat,
            limited,
            measurement_ok,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::{Discretization, Limits, MadrcConfig, MadrcLanes, MadrcState, ObserverGains};
    use num_traits::Float;

    /// A small deterministic generator (no dependency in the no_std core): values in [-1, 1).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    /// Lanes against one-by-one steps, bit for bit, for designs with and without a rate limit,
    /// through the magnitude clamp (a tight `u_max`), from random states, with non-finite
    /// measurements in some lanes: every output and every state component.
    fn lanes_match_steps<T: Float + core::fmt::Debug, const N: usize, const M: usize>() {
        let mut rng = Lcg(7 + N as u64);
        for (rate, umax) in [(f64::INFINITY, 10.0), (50.0, 0.02), (f64::INFINITY, 0.005)] {
            let d = MadrcConfig::<N, M> {
                gamma: 15.0,
                k0: 2.7,
                b_sign: -1.0,
                observer: ObserverGains::Bandwidth { w0: 100.0 },
                limits: Limits {
                    u_min: -umax,
                    u_max: umax,
                    rate_max: rate,
                },
                discretization: Discretization::ZeroOrderHold,
            }
            .try_build::<T>(1e-3)
            .unwrap();
            const L: usize = 5;
            let mut lanes = MadrcLanes::<T, N, M, L>::default();
            let mut one = [MadrcState::<T, N, M>::default(); L];
            for (l, s) in one.iter_mut().enumerate() {
                for v in s.sigma.iter_mut().chain(s.zeta_hat.iter_mut()) {
                    *v = T::from(rng.next() * 0.1).unwrap();
                }
                s.u = T::from(rng.next() * umax).unwrap();
                lanes.set_lane(l, s);
            }
            let t = |x: f64| T::from(x).unwrap();
            let mut clamped = 0;
            for k in 0..400 {
                let y: [T; L] = core::array::from_fn(|l| {
                    if k % 97 == 13 && l == 2 {
                        T::nan()
                    } else {
                        t(rng.next() * 1e-2)
                    }
                });
                let r = t(rng.next() * 1e-2);
                let o = d.step_lanes(&mut lanes, &y, r);
                for l in 0..L {
                    let w = d.step(&mut one[l], y[l], r);
                    let same = |a: T, b: T| a == b || (a.is_nan() && b.is_nan());
                    assert!(same(o.u[l], w.u) && same(o.u_dot[l], w.u_dot), "u lane {l}");
                    assert!(same(o.u_dot_law[l], w.u_dot_law) && same(o.e[l], w.e));
                    assert!(same(o.z[l], w.z) && same(o.z_hat[l], w.zeta_hat[0]));
                    assert!(same(o.omega_hat[l], w.omega_hat));
                    assert_eq!(o.limited[l], w.limited);
                    assert_eq!(o.measurement_ok[l], w.measurement_ok);
                    assert_eq!(lanes.lane(l), one[l], "state lane {l} step {k}");
                    clamped += usize::from(w.limited);
                }
            }
            // The limits were exercised where they are tight.
            assert!(
                umax > 1.0 || clamped > 100,
                "rate {rate}, u_max {umax}: {clamped}"
            );
        }
    }

    #[test]
    fn lanes_match_steps_bit_for_bit() {
        lanes_match_steps::<f64, 1, 2>();
        lanes_match_steps::<f64, 3, 4>();
        lanes_match_steps::<f32, 2, 3>();
        lanes_match_steps::<f32, 3, 4>();
    }

    /// A lane's state goes in and comes out unchanged.
    #[test]
    fn lane_round_trip() {
        let mut lanes = MadrcLanes::<f64, 2, 3, 3>::default();
        let s = MadrcState {
            sigma: [1.0, 2.0],
            zeta_hat: [3.0, 4.0, 5.0],
            u: 6.0,
        };
        lanes.set_lane(1, &s);
        assert_eq!(lanes.lane(1), s);
        assert_eq!(lanes.lane(0), MadrcState::default());
        assert_eq!(lanes.zeta_hat[2], [0.0, 5.0, 0.0]);
    }
}
