#!/usr/bin/env bash
# Runs docs/GUIDE.md as a test: every `sh` block in order, in one fresh folder holding a link to
# the repository's scenarios/, with `madrc` the release command line (MADRC_BIN, default
# target/release/madrc) and `python3` the one on PATH (tools/test-py-web.sh puts the test venv
# with the madrc package first). After each `sh` block, every non-empty line of the `text` block
# that follows must occur in what the block printed (stdout and stderr); a missing line fails the
# run, naming the step and the line.
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"
bin="${MADRC_BIN:-$root/target/release/madrc}"
[ -x "$bin" ] || { echo "run-guide: no madrc at $bin (cargo build --release)" >&2; exit 2; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
ln -s "$root/scenarios" "$work/scenarios"
MADRC_BIN="$bin" GUIDE_DIR="$work" python3 - "$root/docs/GUIDE.md" <<'PY'
import os, re, subprocess, sys

text = open(sys.argv[1]).read()
blocks = re.findall(r"^```(sh|text)\n(.*?)^```$", text, flags=re.S | re.M)
bin_, work = os.environ["MADRC_BIN"], os.environ["GUIDE_DIR"]
prelude = f'madrc() {{ "{bin_}" "$@"; }}\n'
out, step, failed, ran = None, 0, 0, 0
for kind, body in blocks:
    if kind == "sh":
        step += 1
        p = subprocess.run(["bash", "-c", prelude + body], cwd=work, capture_output=True, text=True)
        out = p.stdout + p.stderr
        ran += 1
    else:
        if out is None:
            sys.exit("run-guide: a text block before any sh block")
        for line in body.splitlines():
            if line.strip() and line not in out:
                failed += 1
                print(f"run-guide: step {step}: missing line: {line}\n--- it printed:\n{out}---", file=sys.stderr)
        out = None
if failed:
    sys.exit(f"run-guide: {failed} expected lines missing")
print(f"run-guide: {ran} blocks of docs/GUIDE.md ran, every shown line found")
PY
