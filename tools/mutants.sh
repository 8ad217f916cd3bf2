#!/usr/bin/env bash
# Mutation testing with cargo-mutants over the modules whose tests must notice a bug: madrc-core,
# and madrc's simulation, plant, integration, linear loops, spectra, uncertainty, analysis,
# Monte Carlo and scenario modules (plotting and file output are left out: their tests check
# files, not numbers). Far too slow for every CI run (a mutant costs 30-60 s on 2 cores, the
# scope has about 2 400 mutants), hence this script. Results land in target/mutants/mutants.out/
# (caught.txt, missed.txt, timeout.txt, unviable.txt).
#
# Usage: bash tools/mutants.sh [--core-tests] [--shard K/N] [--iterate] [FILE ..]
#   FILE ..       only these files (default: the whole scope above)
#   --core-tests  run only the mutated package's tests (faster, weaker: madrc's integration tests
#                 also guard madrc-core)
#   --shard K/N   every N-th mutant, starting at the K-th (round-robin: a systematic sample)
#   --iterate     retry only the mutants missed last time (after adding tests)
#
# Without --core-tests the tests run are madrc-core's and madrc's (unit, integration; no doc
# tests, no CLI tests: the CLI translates and its tests check files and exit codes).
# Return-value replacements of functions returning tuples of matrices are excluded: cargo-mutants
# spells out every combination of empty matrices and constants (6 000 for one function), each a
# whole-body replacement of the kind the remaining mutants already cover once per function.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo-mutants >/dev/null || cargo install cargo-mutants --locked
tests=(--test-package madrc-core --test-package madrc --cargo-test-arg=--lib --cargo-test-arg=--tests)
extra=()
files=()
while [ $# -gt 0 ]; do
  case "$1" in
    --core-tests) tests=(--test-workspace=false) ;;
    --shard) extra+=(--shard "$2" --sharding round-robin); shift ;;
    --iterate) extra+=(--iterate) ;;
    *) files+=("$1") ;;
  esac
  shift
done
if [ ${#files[@]} -eq 0 ]; then
  files=(crates/madrc-core/src/*.rs
         crates/madrc/src/solve/{sim,metrics}.rs crates/madrc/src/solve/integrate/*.rs
         crates/madrc/src/model/{plant,uncertainty,signal,reference}.rs
         crates/madrc/src/control/linear.rs crates/madrc/src/base/{spectrum,grid}.rs
         crates/madrc/src/study/montecarlo/*.rs
         crates/madrc/src/analysis/*.rs crates/madrc/src/scenario/*.rs)
fi
args=()
for f in "${files[@]}"; do args+=(--file "$f"); done
cargo mutants --no-shuffle --jobs 1 --timeout-multiplier 3 "${tests[@]}" \
  --exclude-re='-> \(DMatrix' --exclude-re='-> \(Vec<f64>, Vec<f64>' \
  --output target/mutants "${extra[@]}" "${args[@]}"
