#!/usr/bin/env bash
# The Python wheel for the manylinux2014 baseline (glibc 2.17, x86-64 Linux): maturin links the
# extension with zig (both from PyPI, pinned, in target/zig-venv) and checks the result against
# manylinux2014's symbol policy before tagging it. The wheel lands in target/wheels/.
set -euo pipefail
cd "$(dirname "$0")/.."

venv=target/zig-venv
want="ziglang==0.17.0 cargo-zigbuild==0.24.0 maturin==1.16.0"
if [ ! -x "$venv/bin/maturin" ] || [ "$(cat "$venv/pins" 2>/dev/null)" != "$want" ]; then
    rm -rf "$venv"
    python3 -m venv "$venv"
    # shellcheck disable=SC2086
    "$venv/bin/python" -m pip install --quiet $want
    echo "$want" > "$venv/pins"
fi
cd crates/madrc-py
PATH="$PWD/../../$venv/bin:$PATH" maturin build --release --zig --compatibility manylinux2014 \
    --target x86_64-unknown-linux-gnu --out ../../target/wheels
