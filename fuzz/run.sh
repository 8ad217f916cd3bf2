#!/usr/bin/env bash
# Fuzz TARGET (second argument: scenario, the default, sweep_args, http_request or fmu_description) for SECONDS (default 600) with cargo-fuzz (nightly), seeded from fuzz/seeds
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
  case "$target" in
    sweep_args) printf 'k0=1:4:3\nw0=50:400:2:log\nrms_error\n' > "corpus/$target/seed" ;;
    http_request) printf '\x08POST /api/simulate HTTP/1.1\r\nHost: 127.0.0.1:1\r\nContent-Length: 4\r\n\r\n{}{}' > "corpus/$target/seed" ;;
    fmu_description) printf '<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" guid="{g}"><CoSimulation modelIdentifier="p"/><ModelVariables><ScalarVariable name="u" valueReference="0" causality="input"><Real start="0"/></ScalarVariable></ModelVariables></fmiModelDescription>' > "corpus/$target/seed" ;;
  esac
  cargo +nightly fuzz run "$target" "corpus/$target" -- -max_total_time="$secs" -print_final_stats=1
fi
