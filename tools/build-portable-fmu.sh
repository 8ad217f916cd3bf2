#!/usr/bin/env bash
# The FMU's shared library for the manylinux2014 baseline (glibc 2.17, x86-64 Linux): cargo-zigbuild
# links it against glibc 2.17's symbol versions with zig (both from PyPI, pinned, in
# target/zig-venv, created once). Prints the library's path; `madrc fmu` packages it when
# MADRC_FMU_BINARY names it:
#   MADRC_FMU_BINARY=$(bash tools/build-portable-fmu.sh) target/release/madrc fmu S.toml --out c.fmu
set -euo pipefail
cd "$(dirname "$0")/.."

venv=target/zig-venv
want="ziglang==0.17.0 cargo-zigbuild==0.24.0 maturin==1.16.0"
if [ ! -x "$venv/bin/cargo-zigbuild" ] || [ ! -x "$venv/bin/maturin" ] || [ "$(cat "$venv/pins" 2>/dev/null)" != "$want" ]; then
    rm -rf "$venv"
    python3 -m venv "$venv"
    # shellcheck disable=SC2086
    "$venv/bin/python" -m pip install --quiet $want
    echo "$want" > "$venv/pins"
fi
# tools/provision.sh: the tools alone.
if [ "${1:-}" = "--venv-only" ]; then exit 0; fi
PATH="$PWD/$venv/bin:$PATH" cargo zigbuild --quiet --release -p madrc-fmu \
    --target x86_64-unknown-linux-gnu.2.17 >&2
echo "$PWD/target/x86_64-unknown-linux-gnu/release/libmadrc_fmu.so"
