//! Runs N steps of the paper's order-3 f64 design (N from the first argument), for counting
//! instructions per step with callgrind: see bench/callgrind.sh.

use madrc_core::{Discretization, Limits, MadrcConfig, MadrcState, ObserverGains};
use std::hint::black_box;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1000);
    let d = MadrcConfig::<3, 4> {
        gamma: 15.0,
        k0: 2.7,
        b_sign: 1.0,
        observer: ObserverGains::Explicit([400.0, 6.0e4, 4.0e6, 1.0e8]),
        limits: Limits::symmetric(10.0),
        discretization: Discretization::ZeroOrderHold,
    }
    .try_build::<f64>(1e-3)
    .expect("valid design");
    let mut s = MadrcState::default();
    let mut acc = 0.0;
    for k in 0..n {
        let y = 1e-4 * (k & 7) as f64;
        acc += d.step(black_box(&mut s), black_box(y), 0.0).u;
    }
    println!("{acc}");
}
