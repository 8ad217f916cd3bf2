#!/usr/bin/env bash
# The tests beside `cargo test --workspace --release` (README: `cargo test --workspace --release && bash
# tools/test-py-web.sh` runs them all): the Python package (crates/madrc-py) built with maturin into
# a venv of pinned packages under target/py-venv and tested with pytest against the release
# command line; the FMUs under FMPy and pythonfmu (crates/madrc-fmu/tests); the tuning page in
# Debian's Chromium through Playwright (web/); the generated C on an emulated Cortex-M4F and
# under clang (tools/test-codegen-qemu.sh). tools/provision.sh installs what they need.
set -euo pipefail
cd "$(dirname "$0")/.."

venv=target/py-venv
bash tools/provision.sh
# The command line and the FMU's library as `cargo test --workspace --release` builds them (a no-op
# after it). Every build resolves the same features (crates/madrc/Cargo.toml), so the main job's
# `cargo run --release` reuses them; the Python extension is left to maturin below.
cargo test --release --workspace --no-run --quiet
VIRTUAL_ENV="$PWD/$venv" PATH="$PWD/$venv/bin:$PATH" \
    "$venv/bin/maturin" develop --release --quiet --manifest-path crates/madrc-py/Cargo.toml
# The FMUs under test carry the shared library users ship: stripped, for glibc 2.17.
MADRC_FMU_BINARY="$(bash tools/build-portable-fmu.sh)"
export MADRC_FMU_BINARY
# Two workers (pytest-xdist), a test file each at a time, so that a file's fixtures are built once.
MADRC_BIN="$PWD/target/release/madrc" "$venv/bin/python" -m pytest -q -n 2 --dist loadfile \
    crates/madrc-py/tests crates/madrc-fmu/tests

# The guide as a user runs it: every command of docs/GUIDE.md, its shown output checked.
PATH="$PWD/$venv/bin:$PATH" MADRC_BIN="$PWD/target/release/madrc" bash tools/run-guide.sh

# The generated C on an emulated Cortex-M4F (gcc-arm-none-eabi, qemu-system-arm) and under clang.
MADRC_BIN="$PWD/target/release/madrc" bash tools/test-codegen-qemu.sh

# The tuning page in a real browser: Debian's Chromium driven by Playwright (npm, pinned in
# web/package-lock.json; no browser download), both installed by tools/provision.sh.
MADRC_BIN="$PWD/target/release/madrc" node web/tune.test.mjs
