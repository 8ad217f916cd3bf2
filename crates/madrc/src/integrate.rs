//! Integration of a plant over one zero-order-hold interval.
//!
//! Written here rather than taken from an ODE crate because each call integrates a small
//! fixed-size state over exactly one sample interval with the input held, must not allocate, and
//! must stop exactly at the sample instant; the ODE crates on crates.io allocate per solve and
//! would restart their step-size control at every sample.

use crate::plant::{Plant, ValveFlowRhs, MAX_ORDER};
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
/// dependency chains (the valve-flow square root), which one plant alone cannot. Plants that are
/// the valve-flow EHA ([`Plant::valve_flow_rhs`]) go through a kernel written for that form
/// (`rk4_valve_flow` in the source).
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
    if N == 3 {
        let mut rhs = [None; L];
        for l in 0..L {
            rhs[l] = plants[l].valve_flow_rhs();
        }
        if rhs.iter().all(Option::is_some) {
            let rhs = rhs.map(|r| r.expect("checked just above"));
            let mut y = [[0.0; 3]; L];
            for l in 0..L {
                y[l].copy_from_slice(&x[l][..3]);
            }
            rk4_valve_flow(&rhs, h, substeps, &mut y, v);
            for l in 0..L {
                x[l][..3].copy_from_slice(&y[l]);
            }
            return;
        }
    }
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

/// `sqrt(max(q, 0))`, with the comparison beside the root rather than in front of it.
#[inline(always)]
fn root(q: f64) -> f64 {
    let r = q.sqrt();
    if q > 0.0 {
        r
    } else {
        0.0
    }
}

/// `substeps` classic RK4 steps of length `h` [s] for the valve-flow EHA of eq. (1),
/// `Y' = (y', y'', kv r(Y) - a . Y)` with `r = sqrt(max(Ps - pp . Y, 0))`, `kv = k v` and
/// `pp = sgn(v) pl`, for `L` plants side by side (each variable below holds one value per lane, so
/// that the lanes' arithmetic can share vector instructions).
///
/// The same method as the generic kernel, arranged for a short critical path. Written naively,
/// each stage waits for the previous stage's root, forms `Y2 + c h (kv r - lin)`, then `a . Y` and
/// `pp . Y` and only then the next root: eight dependent operations besides the root. Here the
/// two quantities that carry the dependency, the root `r` and `lin = a . Y`, are updated from the
/// previous stage's by one multiply-add each, every other term being ready earlier:
///
/// ```text
/// lin_j = (a0 y0_j + a1 y1_j + a2 Y2) - a2 c lin_(j-1) + a2 c kv r_(j-1)
/// q_j   = (Ps - pp0 y0_j - pp1 y1_j - pp2 Y2) + pp2 c lin_(j-1) - pp2 c kv r_(j-1)
/// ```
///
/// (`y0_j`, `y1_j` depend on the stage before last only). The results agree with the generic
/// kernel to rounding (tested).
#[inline]
fn rk4_valve_flow<const L: usize>(
    rhs: &[ValveFlowRhs; L],
    h: f64,
    substeps: usize,
    x: &mut [[f64; 3]; L],
    v: [f64; L],
) {
    // One value per lane.
    macro_rules! each {
        (|$l:ident| $e:expr) => {
            std::array::from_fn::<f64, L, _>(|$l| $e)
        };
    }
    let (h2, h6) = (0.5 * h, h / 6.0);
    // For v = 0, kv = 0 and the sign is moot.
    let sign: [f64; L] = each!(|l| if v[l] > 0.0 { 1.0 } else { -1.0 });
    let kv = each!(|l| rhs[l].k * v[l]);
    let [p0, p1, p2] = [0, 1, 2].map(|i| each!(|l| sign[l] * rhs[l].pl[i]));
    let [a0, a1, a2] = [0, 1, 2].map(|i| each!(|l| rhs[l].a[i]));
    let ps = each!(|l| rhs[l].ps);
    // How `lin` and the root of one stage enter the next stage's `lin` and pressure drop, for the
    // step fractions c = 1/2, 1 and (into the next step's first stage) 1/6.
    let scaled = |c: f64| {
        (
            each!(|l| a2[l] * c),
            each!(|l| p2[l] * c),
            each!(|l| a2[l] * c * kv[l]),
            each!(|l| p2[l] * c * kv[l]),
        )
    };
    let (ac2, pc2, ack2, pck2) = scaled(h2);
    let (ac1, pc1, ack1, pck1) = scaled(h);
    let (_, _, ack6, pck6) = scaled(h6);
    let hk = each!(|l| h6 * kv[l]);
    // In the dead-zone (kv = 0) the root is multiplied by zero wherever it enters, so any finite
    // value gives the same result; for a lone plant 0 spares the square root and its latency
    // (side by side, the lanes' roots share vector instructions and are always taken).
    let skip = L == 1 && kv[0] == 0.0;
    let root = |q: f64| if skip { 0.0 } else { root(q) };
    let mut y0 = each!(|l| x[l][0]);
    let mut y1 = each!(|l| x[l][1]);
    let mut y2 = each!(|l| x[l][2]);
    let mut q = each!(|l| ps[l] - (p0[l] * y0[l] + (p1[l] * y1[l] + p2[l] * y2[l])));
    let mut lin = each!(|l| a0[l] * y0[l] + (a1[l] * y1[l] + a2[l] * y2[l]));
    for _ in 0..substeps {
        let r1 = each!(|l| root(q[l]));
        let l1 = lin;
        // Stage 2 at Y + h/2 k1, k1 = (y1, y2, kv r1 - l1).
        let z0 = each!(|l| y0[l] + h2 * y1[l]);
        let z1 = each!(|l| y1[l] + h2 * y2[l]);
        let q2 = each!(
            |l| ((ps[l] - (p0[l] * z0[l] + (p1[l] * z1[l] + p2[l] * y2[l]))) + pc2[l] * l1[l])
                - pck2[l] * r1[l]
        );
        let l2 = each!(
            |l| ((a0[l] * z0[l] + (a1[l] * z1[l] + a2[l] * y2[l])) - ac2[l] * l1[l])
                + ack2[l] * r1[l]
        );
        let z2 = each!(|l| y2[l] + h2 * (kv[l] * r1[l] - l1[l]));
        let r2 = each!(|l| root(q2[l]));
        // Stage 3 at Y + h/2 k2.
        let w0 = each!(|l| y0[l] + h2 * z1[l]);
        let w1 = each!(|l| y1[l] + h2 * z2[l]);
        let q3 = each!(
            |l| ((ps[l] - (p0[l] * w0[l] + (p1[l] * w1[l] + p2[l] * y2[l]))) + pc2[l] * l2[l])
                - pck2[l] * r2[l]
        );
        let l3 = each!(
            |l| ((a0[l] * w0[l] + (a1[l] * w1[l] + a2[l] * y2[l])) - ac2[l] * l2[l])
                + ack2[l] * r2[l]
        );
        let w2 = each!(|l| y2[l] + h2 * (kv[l] * r2[l] - l2[l]));
        let r3 = each!(|l| root(q3[l]));
        // Stage 4 at Y + h k3.
        let s0 = each!(|l| y0[l] + h * w1[l]);
        let s1 = each!(|l| y1[l] + h * w2[l]);
        let q4 = each!(
            |l| ((ps[l] - (p0[l] * s0[l] + (p1[l] * s1[l] + p2[l] * y2[l]))) + pc1[l] * l3[l])
                - pck1[l] * r3[l]
        );
        let l4 = each!(
            |l| ((a0[l] * s0[l] + (a1[l] * s1[l] + a2[l] * y2[l])) - ac1[l] * l3[l])
                + ack1[l] * r3[l]
        );
        let s2 = each!(|l| y2[l] + h * (kv[l] * r3[l] - l3[l]));
        let r4 = each!(|l| root(q4[l]));
        // Y + h/6 (k1 + 2 k2 + 2 k3 + k4); the last root enters Y2, lin and q last.
        let n0 = each!(|l| y0[l] + h6 * (y1[l] + 2.0 * z1[l] + 2.0 * w1[l] + s1[l]));
        let n1 = each!(|l| y1[l] + h6 * (y2[l] + 2.0 * z2[l] + 2.0 * w2[l] + s2[l]));
        let e2 = each!(|l| y2[l]
            + h6 * ((kv[l] * r1[l] - l1[l])
                + 2.0 * (kv[l] * r2[l] - l2[l])
                + 2.0 * (kv[l] * r3[l] - l3[l])
                - l4[l]));
        q = each!(
            |l| (ps[l] - (p0[l] * n0[l] + (p1[l] * n1[l] + p2[l] * e2[l]))) - pck6[l] * r4[l]
        );
        lin = each!(|l| (a0[l] * n0[l] + (a1[l] * n1[l] + a2[l] * e2[l])) + ack6[l] * r4[l]);
        (y0, y1) = (n0, n1);
        y2 = each!(|l| e2[l] + hk[l] * r4[l]);
    }
    for l in 0..L {
        x[l] = [y0[l], y1[l], y2[l]];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{EhaPhysical, GainLaw, NthOrderPlant};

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
