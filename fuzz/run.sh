#!/usr/bin/env bash
# Fuzz scenario parsing for SECONDS (default 600) with cargo-fuzz (nightly), seeded from fuzz/seeds
# (copies of the repo's scenarios); prints libFuzzer's final statistics. Findings land in fuzz/artifacts/scenario/.
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-600}
mkdir -p corpus/scenario
cp seeds/*.toml corpus/scenario/
cargo +nightly fuzz run scenario corpus/scenario -- -max_total_time="$secs" -print_final_stats=1
