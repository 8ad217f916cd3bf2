#!/usr/bin/env bash
# A hand-made mutation sample of the signed quantities (issue: tests that notice a sign): each
# mutant flips one direction in the physics or the faults, the madrc library's unit and
# integration tests run against it, and the mutant counts as caught when they fail. The source
# is restored after each mutant (and on exit). About 1.5 min a mutant on 2 cores.
#
# Usage: bash tools/sign_mutants.sh        prints one line per mutant and the score
set -euo pipefail
cd "$(dirname "$0")/.."
src=crates/madrc/src
# file | text | mutated text | what it flips
mutants=(
  "$src/solve/sim.rs|y_meas += f.sensor_bias;|y_meas -= f.sensor_bias;|the sensor bias"
  "$src/solve/sim.rs|u_valve = v;|u_valve = -v;|the forced valve command"
  "$src/model/plant.rs|top += signal::sum(&self.disturbance, t);|top -= signal::sum(&self.disturbance, t);|the disturbance g(t) of eq. (3)"
  "$src/model/plant.rs|self.slope_left * (u - self.left)|self.slope_left * (self.left - u)|the dead-zone's left side"
  "$src/model/plant.rs|self.ps - self.load_pressure(y)|self.ps + self.load_pressure(y)|the valve flow's pressure drop for v > 0"
  "$src/model/valve_cylinder/mod.rs|- self.load(t)|+ self.load(t)|the cylinder's load force"
  "$src/model/valve_cylinder/mod.rs|- self.friction(v)|+ self.friction(v)|the cylinder's friction"
  "crates/madrc-core/src/madrc.rs|self.k0 * self.b_sign|self.k0 * -self.b_sign|beta = K0 sign(b) (eq. 31)"
)
restore() { git checkout -q -- crates/madrc/src crates/madrc-core/src; }
trap restore EXIT
caught=0
for m in "${mutants[@]}"; do
  IFS='|' read -r file from to what <<<"$m"
  grep -qF -- "$from" "$file" || { echo "not found in $file: $from" >&2; exit 2; }
  FROM="$from" TO="$to" perl -0pi -e 's/\Q$ENV{FROM}\E/$ENV{TO}/' "$file"
  if ! cargo test -q -p madrc --lib --tests --no-run >/dev/null 2>&1; then
    echo "UNVIABLE $what ($file): does not compile"
  elif cargo test -q -p madrc --lib --tests >/dev/null 2>&1; then
    echo "MISSED  $what ($file)"
  else
    echo "caught  $what ($file)"
    caught=$((caught + 1))
  fi
  restore
done
echo "score: $caught of ${#mutants[@]} caught"
