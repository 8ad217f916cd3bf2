//! Integration of a plant over one zero-order-hold interval.
//!
//! Written here rather than taken from an ODE crate because each call integrates a small
//! fixed-size state over exactly one sample interval with the input held, must not allocate, and
//! must stop exactly at the sample instant; the ODE crates on crates.io allocate per solve and
//! would restart their step-size control at every sample.

use crate::plant::{Plant, MAX_ORDER};
use serde::Serialize;

/// Integration method between samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Classic fixed-step Runge-Kutta 4 with `substeps` equal steps per sample.
    Rk4 {
        /// Steps per sample interval (>= 1).
        substeps: usize,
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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Stats {
    /// Right-hand-side evaluations.
    pub rhs_evals: u64,
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps (adaptive only).
    pub rejected: u64,
}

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

/// An integrator with its work counters and, for Dopri5, the step size carried between intervals.
#[derive(Clone, Debug)]
pub struct Integrator {
    method: Method,
    h: f64,
    /// Work done so far.
    pub stats: Stats,
}

impl Integrator {
    /// A fresh integrator.
    pub fn new(method: Method) -> Self {
        Integrator {
            method,
            h: 0.0,
            stats: Stats::default(),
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
        let u = plant.actuator(u);
        match self.method {
            Method::Rk4 { substeps } => {
                macro_rules! fixed {
                    ($($n:literal)*) => {
                        match x.len() {
                            $($n => rk4_fixed::<P, $n>(plant, t0, t1, substeps, x, u),)*
                            // Every caller integrates a state held in a MAX_ORDER buffer.
                            n => unreachable!("plant state of length {n}: 1 ..= MAX_ORDER"),
                        }
                    };
                }
                fixed!(1 2 3 4 5 6 7 8);
                self.stats.rhs_evals += 4 * substeps as u64;
                self.stats.steps += substeps as u64;
                Ok(())
            }
            Method::Dopri5 { rtol, atol } => self.dopri5(plant, t0, t1, x, u, rtol, atol),
        }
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

/// `substeps` RK4 steps over `[t0, t1]` for a state of compile-time length `N`: the lane kernel
/// below with one lane (state in registers, loops unrolled).
#[inline]
fn rk4_fixed<P: Plant + ?Sized, const N: usize>(
    plant: &P,
    t0: f64,
    t1: f64,
    substeps: usize,
    x: &mut [f64],
    u: f64,
) {
    let mut s = [[0.0; N]; 1];
    s[0].copy_from_slice(&x[..N]);
    rk4_lanes::<P, N, 1>([plant], t0, t1, substeps, &mut s, [u]);
    x[..N].copy_from_slice(&s[0]);
}

/// RK4 over `[t0, t1]` for `L` independent plants of state length `N` at once, each with its own
/// held input. The lanes share no data: interleaving them lets the processor overlap their
/// dependency chains (the valve-flow square root), which one plant alone cannot.
#[inline]
pub fn rk4_lanes<P: Plant + ?Sized, const N: usize, const L: usize>(
    plants: [&P; L],
    t0: f64,
    t1: f64,
    substeps: usize,
    x: &mut [[f64; N]; L],
    v: [f64; L],
) {
    let h = (t1 - t0) / substeps as f64;
    let mut k1 = [[0.0; N]; L];
    let mut k2 = [[0.0; N]; L];
    let mut k3 = [[0.0; N]; L];
    let mut k4 = [[0.0; N]; L];
    let mut xs = [[0.0; N]; L];
    for step in 0..substeps {
        let t = t0 + step as f64 * h;
        for l in 0..L {
            plants[l].deriv(t, &x[l], v[l], &mut k1[l]);
        }
        for l in 0..L {
            for i in 0..N {
                xs[l][i] = x[l][i] + 0.5 * h * k1[l][i];
            }
        }
        for l in 0..L {
            plants[l].deriv(t + 0.5 * h, &xs[l], v[l], &mut k2[l]);
        }
        for l in 0..L {
            for i in 0..N {
                xs[l][i] = x[l][i] + 0.5 * h * k2[l][i];
            }
        }
        for l in 0..L {
            plants[l].deriv(t + 0.5 * h, &xs[l], v[l], &mut k3[l]);
        }
        for l in 0..L {
            for i in 0..N {
                xs[l][i] = x[l][i] + h * k3[l][i];
            }
        }
        for l in 0..L {
            plants[l].deriv(t + h, &xs[l], v[l], &mut k4[l]);
        }
        for l in 0..L {
            for i in 0..N {
                x[l][i] += h / 6.0 * (k1[l][i] + 2.0 * k2[l][i] + 2.0 * k3[l][i] + k4[l][i]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{GainLaw, NthOrderPlant};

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
}
