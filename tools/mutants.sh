#!/usr/bin/env bash
# Mutation testing with cargo-mutants over the modules whose tests must notice a bug: madrc-core,
# and madrc's simulation, plant, integration, linear loops, spectra, uncertainty, analysis,
# Monte Carlo and scenario modules (plotting and file output are left out: their tests check
# files, not numbers). Far too slow for every CI run (hours on 2 cores with the whole workspace's
# tests per mutant), hence this script. Results land in target/mutants/mutants.out/
# (caught.txt, missed.txt, timeout.txt, unviable.txt).
#
# Usage: bash tools/mutants.sh [--core-tests] [FILE ..]
#   FILE ..       only these files (default: the whole scope above)
#   --core-tests  run only the mutated package's tests (faster, weaker: madrc's integration tests
#                 also guard madrc-core)
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo-mutants >/dev/null || cargo install cargo-mutants --locked
workspace=true
if [ "${1:-}" = "--core-tests" ]; then
  workspace=false
  shift
fi
files=("$@")
if [ ${#files[@]} -eq 0 ]; then
  files=(crates/madrc-core/src/*.rs
         crates/madrc/src/{sim,plant,integrate,linear,spectrum,uncertainty,montecarlo,numeric}.rs
         crates/madrc/src/analysis/*.rs crates/madrc/src/scenario/*.rs)
fi
args=()
for f in "${files[@]}"; do args+=(--file "$f"); done
cargo mutants --no-shuffle --jobs 1 --timeout-multiplier 3 --test-workspace="$workspace" \
  --output target/mutants "${args[@]}"
