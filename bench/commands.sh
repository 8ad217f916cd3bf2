#!/usr/bin/env bash
# The commands users wait on, timed whole (wall clock, best of REPEAT, default 1), for one or more
# madrc binaries side by side in one sitting: `compare` of the paper scenario at 6 s, 30 s and
# 60 s horizons, `montecarlo scenarios/paper-uncertain.toml` at 1 000 and 10 000 runs on 2 jobs and on 1, and
# `compare --tune` with TUNE=1 (slow on older binaries). Prints one line per command and binary.
#   bash bench/commands.sh [BIN ...]     (default: target/release/madrc, built here)
# PAPER=FILE runs `compare` on another paper scenario (an older release's own, say).
set -euo pipefail
cd "$(dirname "$0")/.."
repeat=${REPEAT:-1}
if [ $# -eq 0 ]; then
    cargo build --release -q --workspace
    set -- target/release/madrc
fi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
# The paper scenario at another horizon [s].
horizon() {
    sed "s/^duration = 60.0/duration = $1/" "${PAPER:-scenarios/paper.toml}" > "$out/paper-$1.toml"
    echo "$out/paper-$1.toml"
}
# Best wall time [s] of `$@` over $repeat runs (output discarded; a failure stops the bench).
best() {
    local b=""
    for _ in $(seq "$repeat"); do
        local t0 t1
        t0=$(date +%s.%N)
        if ! "$@" > /dev/null; then
            echo "failed: $*" >&2
            exit 1
        fi
        t1=$(date +%s.%N)
        b=$(awk -v a="$t0" -v c="$t1" -v b="$b" 'BEGIN { t = c - a; if (b == "" || t < b) b = t; printf "%.2f", b }')
    done
    echo "$b"
}
row() {
    local what=$1
    shift
    for bin in "${BINS[@]}"; do
        local t
        t=$(best "$bin" "$@" --out "$out/o")
        printf '%-52s %-40s %8s s\n' "$what" "$bin" "$t"
    done
}
BINS=("$@")
for h in 6 30 60; do
    row "compare, paper scenario, ${h} s" compare "$(horizon "$h")"
done
for runs in 1000 10000; do
    for jobs in 2 1; do
        row "montecarlo paper-uncertain, $runs runs, $jobs jobs" montecarlo scenarios/paper-uncertain.toml --runs "$runs" --jobs "$jobs"
    done
done
if [ "${TUNE:-0}" = 1 ]; then
    row "compare --tune paper-fair --horizon 30" compare --tune scenarios/paper-fair.toml --horizon 30
fi
