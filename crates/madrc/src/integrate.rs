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
    /// RK4 with the substeps chosen to meet a position accuracy: every [`CHECK_EVERY`]-th interval
    /// is also integrated with twice the substeps from the same start, and the Richardson
    /// estimate `16/15 |y_n - y_2n|` of the interval's position error is held below
    /// `tolerance / intervals` (so that the errors of all intervals, added up, stay below
    /// `tolerance`); the substeps double when it is exceeded (that interval then keeps the finer
    /// result) and halve when it is 64 times smaller. With the substeps unchanged the result is
    /// bit-identical to `Rk4` with the same substeps.
    Rk4Tolerance {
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
    /// intervals' estimates, each counted for the [`CHECK_EVERY`] intervals it stands for [m].
    /// Zero for fixed schemes.
    pub error_estimate: f64,
    /// With a tolerance: the substeps per interval in use at the end.
    pub substeps: usize,
}

/// `Method::Rk4Tolerance` checks one interval in this many.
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

/// An integrator with its work counters and, for Dopri5, the step size carried between intervals.
#[derive(Clone, Debug)]
pub struct Integrator {
    method: Method,
    h: f64,
    /// Substeps in use (`Rk4Tolerance`).
    n: usize,
    /// Intervals advanced so far.
    k: u64,
    /// Work done so far.
    pub stats: Stats,
}

impl Integrator {
    /// A fresh integrator.
    pub fn new(method: Method) -> Self {
        Integrator {
            method,
            h: 0.0,
            n: 1,
            k: 0,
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
                rk4(plant, t0, t1, substeps, x, u);
                self.stats.rhs_evals += 4 * substeps as u64;
                self.stats.steps += substeps as u64;
                Ok(())
            }
            Method::Rk4Tolerance {
                tolerance,
                intervals,
            } => {
                let n = self.n;
                let check = self.k % CHECK_EVERY == 0;
                self.k += 1;
                let mut fine = [0.0; MAX_ORDER];
                fine[..x.len()].copy_from_slice(x);
                rk4(plant, t0, t1, n, x, u);
                self.stats.rhs_evals += 4 * n as u64;
                self.stats.steps += n as u64;
                if check {
                    let len = x.len();
                    rk4(plant, t0, t1, 2 * n, &mut fine[..len], u);
                    let (coarse, fine_y) = (plant.output(x), plant.output(&fine[..len]));
                    if tolerance_check(
                        &mut self.stats,
                        &mut self.n,
                        coarse,
                        fine_y,
                        tolerance,
                        intervals,
                    ) {
                        x.copy_from_slice(&fine[..len]);
                    }
                }
                self.stats.substeps = self.n;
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

/// The decision of `Method::Rk4Tolerance` on a checked interval integrated with `n` substeps
/// (output `coarse` [m]) and with `2n` (output `fine` [m]): counts the `2n` run's work, adds the
/// interval's error estimate (for the [`CHECK_EVERY`] intervals it stands for) and updates `n`.
/// True when the interval keeps the finer result. Shared by the scalar integrator and the Monte
/// Carlo lanes, so both decide alike.
pub(crate) fn tolerance_check(
    stats: &mut Stats,
    n: &mut usize,
    coarse: f64,
    fine: f64,
    tolerance: f64,
    intervals: u64,
) -> bool {
    let m = *n;
    stats.rhs_evals += 8 * m as u64;
    let est = (coarse - fine).abs() * 16.0 / 15.0;
    let local = tolerance / intervals.max(1) as f64;
    let span = CHECK_EVERY.min(intervals.max(1)) as f64;
    // Below a few ulps of the position the estimate is rounding, not error.
    let roundoff = 64.0 * f64::EPSILON * fine.abs();
    if est > local && est > roundoff && 2 * m <= MAX_SUBSTEPS {
        // This interval keeps the finer result (its error about est / 16).
        stats.error_estimate += est / 16.0 * span;
        stats.rejected += 1;
        *n = 2 * m;
        true
    } else {
        stats.error_estimate += est * span;
        if est < local / 64.0 && m > 1 {
            *n = m / 2;
        }
        false
    }
}

/// [`rk4_fixed`] for a state of run-time length (1 ..= MAX_ORDER).
#[inline]
fn rk4<P: Plant + ?Sized>(plant: &P, t0: f64, t1: f64, substeps: usize, x: &mut [f64], u: f64) {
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
/// `Y' = (y', y'', g(Y))`, `g = kv r - a . Y`, `r = sqrt(max(Ps - pp . Y, 0))`, `kv = k v` and
/// `pp = sgn(v) pl`, for `L` plants side by side (each variable below holds one value per lane, so
/// that the lanes' arithmetic can share vector instructions).
///
/// The same method as the generic kernel, arranged for a short critical path. For this chain of
/// integrators the RK4 stage states are linear in the step's start `Y` and the earlier stages'
/// `g_i` (`h2 = h/2`):
///
/// ```text
/// stage 2: (Y0 + h2 Y1,            Y1 + h2 Y2,          Y2 + h2 g1)
/// stage 3: (Y0 + h2 Y1 + h2^2 Y2,  Y1 + h2 Y2 + h2^2 g1, Y2 + h2 g2)
/// stage 4: (Y0 + h Y1 + h h2 Y2 + h h2^2 g1,  Y1 + h Y2 + h h2 g2,  Y2 + h g3)
/// Y' = (Y0 + h Y1 + h^2/2 Y2 + h^3/12 (g1 + g2),  Y1 + h Y2 + h^2/6 (g1 + g2 + g3),
///       Y2 + h/6 (g1 + 2 g2 + 2 g3 + g4))
/// ```
///
/// so each stage's pressure drop `q_j` and `lin_j = a . Y_j` are dot products with `Y`, formed at
/// once, plus earlier stages' terms; only the previous stage's root enters last, through one
/// multiply and one add (written naively, eight dependent operations lie between two roots). The
/// time per step is then that of four roots in a chain (`latency_floor` in the benches). The
/// results agree with the generic kernel to rounding (tested).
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
    let (hh2, hh22) = (h * h2, h * h2 * h2);
    // For v = 0, kv = 0 and the sign is moot.
    let sign: [f64; L] = each!(|l| if v[l] > 0.0 { 1.0 } else { -1.0 });
    let kv = each!(|l| rhs[l].k * v[l]);
    let ps = each!(|l| rhs[l].ps);
    let [p0, p1, p2] = [0, 1, 2].map(|i| each!(|l| sign[l] * rhs[l].pl[i]));
    let [a0, a1, a2] = [0, 1, 2].map(|i| each!(|l| rhs[l].a[i]));
    // Weights of Y in the stage states' dot products with c = pp and c = a: stage 2
    // (c0, c0 h2 + c1, c1 h2 + c2), stage 3 (c0, c0 h2 + c1, c0 h2^2 + c1 h2 + c2), stage 4
    // (c0, c0 h + c1, c0 h h2 + c1 h + c2); each as [component][lane].
    let weights = |c: [[f64; L]; 3]| -> [[[f64; L]; 3]; 4] {
        let w1 = each!(|l| c[0][l] * h2 + c[1][l]);
        [
            c,
            [c[0], w1, each!(|l| c[1][l] * h2 + c[2][l])],
            [c[0], w1, each!(|l| w1[l] * h2 + c[2][l])],
            [
                c[0],
                each!(|l| c[0][l] * h + c[1][l]),
                each!(|l| c[0][l] * hh2 + c[1][l] * h + c[2][l]),
            ],
        ]
    };
    let [wp1, wp2, wp3, wp4] = weights([p0, p1, p2]);
    let [wa1, wa2, wa3, wa4] = weights([a0, a1, a2]);
    // How the previous stage's lin (c2 s) and root (c2 s kv) enter, for the step fractions
    // s = h/2, h and h/6; and earlier stages' g (c1 h2^2 g1 into stage 3, c0 h h2^2 g1 and
    // c1 h h2 g2 into stage 4).
    let (pl2, pl1) = (each!(|l| p2[l] * h2), each!(|l| p2[l] * h));
    let (al2, al1) = (each!(|l| a2[l] * h2), each!(|l| a2[l] * h));
    let [pk2, pk1, pk6] = [h2, h, h6].map(|s| each!(|l| p2[l] * s * kv[l]));
    let [ak2, ak1, ak6] = [h2, h, h6].map(|s| each!(|l| a2[l] * s * kv[l]));
    let (pg13, pg14, pg24) = (
        each!(|l| p1[l] * h2 * h2),
        each!(|l| p0[l] * hh22),
        each!(|l| p1[l] * hh2),
    );
    let (ag13, ag14, ag24) = (
        each!(|l| a1[l] * h2 * h2),
        each!(|l| a0[l] * hh22),
        each!(|l| a1[l] * hh2),
    );
    let hk = each!(|l| h6 * kv[l]);
    let (m0g, m1g) = (h * hh2 / 6.0, h * h / 6.0);
    // In the dead-zone (kv = 0) the root is multiplied by zero wherever it enters, so any finite
    // value gives the same result; for a lone plant 0 spares the square root and its latency
    // (side by side, the lanes' roots share vector instructions and are always taken).
    let skip = L == 1 && kv[0] == 0.0;
    let root = |q: f64| if skip { 0.0 } else { root(q) };
    let mut y0 = each!(|l| x[l][0]);
    let mut y1 = each!(|l| x[l][1]);
    let mut y2 = each!(|l| x[l][2]);
    // w . Y in lane l.
    macro_rules! dot {
        ($w:expr, $l:ident) => {
            $w[0][$l] * y0[$l] + ($w[1][$l] * y1[$l] + $w[2][$l] * y2[$l])
        };
    }
    let mut q = each!(|l| ps[l] - dot!(wp1, l));
    let mut lin = each!(|l| dot!(wa1, l));
    for _ in 0..substeps {
        let r1 = each!(|l| root(q[l]));
        let g1 = each!(|l| kv[l] * r1[l] - lin[l]);
        // Stage 2.
        let q2 = each!(|l| ((ps[l] - dot!(wp2, l)) + pl2[l] * lin[l]) - pk2[l] * r1[l]);
        let l2 = each!(|l| (dot!(wa2, l) - al2[l] * lin[l]) + ak2[l] * r1[l]);
        let r2 = each!(|l| root(q2[l]));
        let g2 = each!(|l| kv[l] * r2[l] - l2[l]);
        // Stage 3.
        let q3 =
            each!(|l| ((ps[l] - dot!(wp3, l) - pg13[l] * g1[l]) + pl2[l] * l2[l]) - pk2[l] * r2[l]);
        let l3 = each!(|l| ((dot!(wa3, l) + ag13[l] * g1[l]) - al2[l] * l2[l]) + ak2[l] * r2[l]);
        let r3 = each!(|l| root(q3[l]));
        let g3 = each!(|l| kv[l] * r3[l] - l3[l]);
        // Stage 4.
        let q4 = each!(
            |l| ((ps[l] - dot!(wp4, l) - (pg14[l] * g1[l] + pg24[l] * g2[l])) + pl1[l] * l3[l])
                - pk1[l] * r3[l]
        );
        let l4 = each!(
            |l| ((dot!(wa4, l) + (ag14[l] * g1[l] + ag24[l] * g2[l])) - al1[l] * l3[l])
                + ak1[l] * r3[l]
        );
        let r4 = each!(|l| root(q4[l]));
        // Y'; the last root enters Y2', and the next step's q and lin, last.
        let n0 = each!(|l| y0[l] + h * y1[l] + hh2 * y2[l] + m0g * (g1[l] + g2[l]));
        let n1 = each!(|l| y1[l] + h * y2[l] + m1g * (g1[l] + g2[l] + g3[l]));
        let e2 = each!(|l| y2[l] + h6 * (g1[l] + 2.0 * g2[l] + 2.0 * g3[l] - l4[l]));
        (y0, y1, y2) = (n0, n1, e2);
        q = each!(|l| (ps[l] - dot!(wp1, l)) - pk6[l] * r4[l]);
        lin = each!(|l| dot!(wa1, l) + ak6[l] * r4[l]);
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
            crate::signal::Signal::Sine {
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
