//! Runs the paper scenario N times without recording (N from the first argument; `rk4x1` as the
//! second argument drops the tolerance for RK4 with 1 substep), for counting its instructions
//! per sample with callgrind: see bench/callgrind.sh.

use madrc::scenario::Scenario;
use std::hint::black_box;

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(1);
    let mut s = Scenario::paper();
    if args.next().as_deref() == Some("rk4x1") {
        s.simulation.tolerance = None;
        s.simulation.substeps = 1;
    }
    let model = s.build().expect("the built-in scenario builds");
    let mut acc = 0.0;
    for _ in 0..n {
        acc += model
            .run(|_| {})
            .expect("the paper scenario runs")
            .metrics
            .rms_error;
    }
    println!("{}", black_box(acc));
}
