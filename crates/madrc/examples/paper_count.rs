//! Runs the paper scenario (at its default tolerance) N times without recording, N from the
//! first argument, for counting its instructions per sample with callgrind: see
//! bench/callgrind.sh.

use madrc::scenario::Scenario;
use std::hint::black_box;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1);
    let model = Scenario::paper()
        .build()
        .expect("the built-in scenario builds");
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
