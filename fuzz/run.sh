#!/usr/bin/env bash
# Fuzz TARGET (second argument: scenario, the default, or sweep_args) for SECONDS (default 600) with cargo-fuzz (nightly), seeded from fuzz/seeds
# (copies of the repo's scenarios); prints libFuzzer's final statistics. Findings land in fuzz/artifacts/scenario/.
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-600}
mkdir -p corpus/scenario
cp seeds/*.toml corpus/scenario/
target=${2:-scenario}
if [ "$target" = scenario ]; then
  cargo +nightly fuzz run scenario corpus/scenario -- -max_total_time="$secs" -print_final_stats=1
else
  mkdir -p "corpus/$target"
  printf 'k0=1:4:3\nw0=50:400:2:log\nrms_error\n' > "corpus/$target/seed"
  cargo +nightly fuzz run "$target" "corpus/$target" -- -max_total_time="$secs" -print_final_stats=1
fi
