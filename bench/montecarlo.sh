#!/usr/bin/env bash
# Monte Carlo throughput of the paper scenario with uncertainty (a_i +-20 %, b log-uniform in
# [50, 200]): RUNS runs (default 10 000) on 2 jobs, and the same runs on 1 job, one after the
# other on the same machine; prints runs per second and the scaling.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${RUNS:-10000}
cargo build --release -q -p madrc-cli
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
rate() {
    # The first line of the report: "...: N runs (D diverged) in T s on J threads: R runs/s".
    target/release/madrc montecarlo scenarios/paper-uncertain.toml --runs "$runs" --jobs "$1" \
        --out "$out/$1" | head -n 1
}
two=$(rate 2)
one=$(rate 1)
echo "2 jobs: $two"
echo "1 job:  $one"
r2=$(sed -n 's/.*: \([0-9.]*\) runs\/s$/\1/p' <<<"$two")
r1=$(sed -n 's/.*: \([0-9.]*\) runs\/s$/\1/p' <<<"$one")
echo "scaling 1 -> 2 jobs: $(awk -v a="$r1" -v b="$r2" 'BEGIN { printf "%.2f", b / a }')x"
if ! cmp -s "$out/1/runs.csv" "$out/2/runs.csv"; then
    echo "runs.csv differs between 1 and 2 jobs" >&2
    exit 1
fi
echo "runs.csv identical for 1 and 2 jobs"
