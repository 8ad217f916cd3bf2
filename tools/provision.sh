#!/usr/bin/env bash
# Everything the tests need from outside the Rust toolchain, installed once and reused:
# Debian's packages (gcc-arm-none-eabi, newlib, qemu-system-arm and clang for the generated C;
# Chromium for the tuning page), the pinned Python packages in target/py-venv, zig and
# cargo-zigbuild in target/zig-venv (tools/build-portable-fmu.sh) and the page's npm packages
# (web/package-lock.json). Each step is skipped when already done, so the test scripts call it
# first; `.ci/run` starts it in the background at once, so that the downloads overlap the build.
set -euo pipefail
cd "$(dirname "$0")/.."

sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
need=()
command -v arm-none-eabi-gcc >/dev/null 2>&1 || need+=(gcc-arm-none-eabi libnewlib-arm-none-eabi)
command -v qemu-system-arm >/dev/null 2>&1 || need+=(qemu-system-arm)
command -v clang >/dev/null 2>&1 || need+=(clang)
if [ ${#need[@]} -gt 0 ] || ! command -v chromium >/dev/null 2>&1; then
    $sudo apt-get update -qq
fi
if [ ${#need[@]} -gt 0 ]; then
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi
# Chromium with its recommended packages (fonts among them), as a user installs it.
if ! command -v chromium >/dev/null 2>&1; then
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium >/dev/null
fi

venv=target/py-venv
req=crates/madrc-py/requirements-test.txt
if [ ! -x "$venv/bin/python" ] || ! cmp -s "$req" "$venv/requirements-test.txt"; then
    rm -rf "$venv"
    python3 -m venv "$venv"
    "$venv/bin/python" -m pip install --quiet --upgrade pip
    "$venv/bin/python" -m pip install --quiet -r "$req"
    cp "$req" "$venv/requirements-test.txt"
fi

bash tools/build-portable-fmu.sh --venv-only

if ! cmp -s web/package-lock.json web/node_modules/.madrc-lock.json 2>/dev/null; then
    (cd web && npm ci --no-audit --no-fund --silent && cp package-lock.json node_modules/.madrc-lock.json)
fi
