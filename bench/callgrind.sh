#!/usr/bin/env bash
# Instructions counted by callgrind: deterministic, unlike timings.
# - per modified-ADRC step (order 3, f64): the step_count example with N1 and N2 steps, the
#   difference of the totals divided by N2 - N1;
# - per sample of the paper scenario at its default tolerance, no recording: the paper_count
#   example with 1 and 2 runs of 60 000 samples, the difference divided by 60 000.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p madrc-core --example step_count >/dev/null
cargo build --release -p madrc --example paper_count >/dev/null
count() {
    valgrind --tool=callgrind --callgrind-out-file=/dev/null "$@" 2>&1 | sed -n 's/.*Collected : \([0-9]*\).*/\1/p'
}
bin=target/release/examples/step_count
n1=1000
n2=101000
c1=$(count "$bin" $n1)
c2=$(count "$bin" $n2)
echo "controller step: N=$n1: $c1, N=$n2: $c2 instructions"
echo "per step: $(( (c2 - c1) / (n2 - n1) )) instructions"
bin=target/release/examples/paper_count
p1=$(count "$bin" 1)
p2=$(count "$bin" 2)
echo "paper scenario: 1 run: $p1, 2 runs: $p2 instructions"
echo "per sample: $(( (p2 - p1) / 60000 )) instructions"
