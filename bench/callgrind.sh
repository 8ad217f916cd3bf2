#!/usr/bin/env bash
# Instructions per modified-ADRC step (order 3, f64), counted by callgrind: deterministic, unlike
# timings. Runs the example with N1 and N2 steps and divides the difference of the totals.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p madrc-core --example step_count >/dev/null
bin=target/release/examples/step_count
count() {
    valgrind --tool=callgrind --callgrind-out-file=/dev/null "$bin" "$1" 2>&1 | sed -n 's/.*Collected : \([0-9]*\).*/\1/p'
}
n1=1000
n2=101000
c1=$(count $n1)
c2=$(count $n2)
echo "instructions: N=$n1: $c1, N=$n2: $c2"
echo "per step: $(( (c2 - c1) / (n2 - n1) )) instructions"
