#!/usr/bin/env bash
# `madrc codegen` on a microcontroller: the paper scenario's controller generated in single
# precision, cross-compiled for a Cortex-M4F (hard float, FPv4-SP) by Debian's gcc-arm-none-eabi,
# run in qemu-system-arm's mps2-an386 over the paper's 60 000-sample measurement sequence, and its
# u compared bit for bit with madrc-core's f32 step on the host. Prints the controller's code size,
# its stack use (-fstack-usage) and the instructions per step. The same files are also compiled
# by the host's clang and checked bit for bit (the host gcc is checked by cargo test).
#
# Usage: tools/test-codegen-qemu.sh   (MADRC_BIN: the madrc binary, default target/release/madrc)
set -euo pipefail
cd "$(dirname "$0")/.."

# gcc-arm-none-eabi, qemu-system-arm and clang from Debian's packages.
bash tools/provision.sh

madrc="${MADRC_BIN:-$PWD/target/release/madrc}"
# The reference (madrc's example, built with the workspace as cargo test builds it).
cargo build --release --workspace --examples --quiet
reference="$PWD/target/release/examples/codegen_reference"
work="$PWD/target/codegen-qemu"
rm -rf "$work"
mkdir -p "$work"
"$reference" "$work"
"$madrc" codegen --out "$work/gen" --precision f32 --prefix ctl >/dev/null

# The controller alone: strict C99, warning-free, size and stack use.
cflags=(-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -O2)
arm-none-eabi-gcc "${cflags[@]}" -std=c99 -Wall -Wextra -Werror -pedantic -fstack-usage \
    -c "$work/gen/ctl.c" -o "$work/ctl.o"
# The test firmware around it.
for f in startup main; do
    arm-none-eabi-gcc "${cflags[@]}" -std=c99 -Wall -Wextra -Werror -I "$work/gen" -I tools/cortex-m \
        -c "tools/cortex-m/$f.c" -o "$work/$f.o"
done
arm-none-eabi-gcc "${cflags[@]}" -std=c99 -c "$work/input.c" -o "$work/input.o"
arm-none-eabi-gcc "${cflags[@]}" -nostartfiles -specs=nosys.specs -T tools/cortex-m/link.ld \
    "$work"/{startup,main,ctl,input}.o -lm -o "$work/firmware.elf"

(cd "$work" && timeout 300 qemu-system-arm -M mps2-an386 -nographic -monitor none -serial none \
    -semihosting-config enable=on,target=native -icount shift=0 -kernel firmware.elf) | tee "$work/qemu.txt"

# Bit for bit against madrc-core's f32 step; the f32 controller's distance from the f64 run.
python3 - "$work" <<'PY'
import struct, sys
w = sys.argv[1]
got = open(f"{w}/u_f32.bin", "rb").read()
want = open(f"{w}/expected_f32.bin", "rb").read()
f64 = struct.unpack(f"<{len(want) // 4}d", open(f"{w}/simulated_f64.bin", "rb").read())
if len(got) != len(want):
    sys.exit(f"Cortex-M4F: {len(got) // 4} commands, madrc-core {len(want) // 4}")
g = struct.unpack(f"<{len(got) // 4}f", got)
e = struct.unpack(f"<{len(want) // 4}f", want)
bad = [i for i in range(len(g)) if got[4 * i:4 * i + 4] != want[4 * i:4 * i + 4]]
if bad:
    i = bad[0]
    sys.exit(f"Cortex-M4F differs from madrc-core's f32 step at {len(bad)} samples, first {i}: "
             f"{g[i]!r} V against {e[i]!r} V (largest difference "
             f"{max(abs(g[j] - e[j]) for j in bad):.3e} V)")
dev = max(abs(a - b) for a, b in zip(g, f64))
print(f"Cortex-M4F (qemu mps2-an386): u bit for bit with madrc-core's f32 step over {len(g)} samples; "
      f"largest |u_f32 - u_f64| = {dev:.3e} V")
PY

text=$(arm-none-eabi-size -A "$work/ctl.o" | awk '$1 == ".text" {print $2}')
rodata=$(arm-none-eabi-size -A "$work/ctl.o" | awk '$1 == ".rodata" {s += $2} END {print s + 0}')
stack=$(awk '/ctl_step/ {print $2}' "$work/ctl.su")
echo "controller code: .text ${text} B, .rodata ${rodata} B; ctl_step stack ${stack} B (-fstack-usage)"

# A second compiler on the host: clang, the same files, f64 against the simulation's u and f32
# against madrc-core's f32 step, with and without -ffp-contract=off.
"$madrc" codegen --out "$work/gen64" --prefix ctl >/dev/null
for real in double float; do
    gen="$work/gen"; want="$work/expected_f32.bin"
    if [ "$real" = double ]; then gen="$work/gen64"; want="$work/simulated_f64.bin"; fi
    for extra in "" -ffp-contract=off; do
        clang -std=c99 -O2 -Wall -Wextra -Werror -pedantic $extra -DREAL="$real" -I "$gen" \
            "$gen/ctl.c" tools/cortex-m/host_main.c -lm -o "$work/host_$real"
        "$work/host_$real" "$work/input_f64.bin" "$work/u_host.bin"
        if ! cmp -s "$work/u_host.bin" "$want"; then
            echo "clang ($real${extra:+, $extra}): u differs from madrc's" >&2
            exit 1
        fi
    done
done
echo "clang $(clang -dumpversion) on the host: f64 bit for bit with madrc simulate, f32 with madrc-core's f32 step"
