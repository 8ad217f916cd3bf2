//! Classic RK4 over one interval for any plant: a state of run-time or compile-time length, and
//! `L` plants side by side (the valve-flow EHA through its prepared kernel).

use super::{valve_flow_lanes, valve_flow_rhs, ValveFlowRk4};
use crate::model::plant::Plant;

/// [`rk4_fixed`] for a state of run-time length (1 ..= MAX_ORDER).
#[inline]
pub(super) fn rk4<P: Plant + ?Sized>(
    plant: &P,
    t0: f64,
    t1: f64,
    substeps: usize,
    x: &mut [f64],
    u: f64,
) {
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
/// (`integrate/valve_flow.rs` in the source), its constants prepared for this call.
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
    if let Some(rhs) = valve_flow_rhs::<P, N, L>(plants) {
        valve_flow_lanes(&ValveFlowRk4::<L>::new(rhs, h, substeps), x, v);
        return;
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
