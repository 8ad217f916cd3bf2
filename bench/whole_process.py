#!/usr/bin/env python3
"""`madrc simulate` of the paper scenario as a whole process (start, simulate, write
trajectory.csv, summary.json, tracking.svg and tracking.png, exit), timed from outside.

    python3 bench/whole_process.py [BINARY ...]

Without arguments it builds and times target/release/madrc. Given several binaries (say this
round's and a previous release built beside it) it alternates them, so that the figures are
side by side in one sitting. Two cases each:
- fresh: into an output directory that does not exist yet;
- replacing: into the directory of the previous run, whose files the new ones replace (each
  is renamed over its predecessor, so the file system frees the old 12 MB trajectory.csv).
Prints the median and the minimum wall time of each [ms], and the simulation's own
wall_time_s from summary.json [ms].
"""
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RUNS = 15
ROUNDS = 2


def run(binary, out):
    t = time.perf_counter()
    subprocess.run([binary, "simulate", "--out", str(out)], check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    return wall, json.loads((out / "summary.json").read_text())["wall_time_s"]


def main():
    binaries = sys.argv[1:]
    if not binaries:
        subprocess.run(["cargo", "build", "--release", "-q", "-p", "madrc-cli"], cwd=ROOT,
                       check=True)
        binaries = [str(ROOT / "target/release/madrc")]
    work = Path(tempfile.mkdtemp(prefix="madrc-whole-"))
    times = {(b, case): [] for b in binaries for case in ("fresh", "replacing")}
    sims = {b: [] for b in binaries}
    try:
        for _ in range(ROUNDS):
            for b in binaries:
                for _ in range(RUNS):
                    out = work / "fresh"
                    shutil.rmtree(out, ignore_errors=True)
                    wall, sim = run(b, out)
                    times[(b, "fresh")].append(wall)
                    sims[b].append(sim)
                    # The same directory again: every file is replaced.
                    wall, sim = run(b, out)
                    times[(b, "replacing")].append(wall)
                    sims[b].append(sim)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"madrc simulate (paper scenario), whole process, {ROUNDS} x {RUNS} runs per case "
          "alternating the binaries")
    for b in binaries:
        f, r = times[(b, "fresh")], times[(b, "replacing")]
        print(f"{b}\n  fresh directory:     median {statistics.median(f) * 1e3:6.1f} ms, "
              f"min {min(f) * 1e3:6.1f} ms\n  replacing its files: median "
              f"{statistics.median(r) * 1e3:6.1f} ms, min {min(r) * 1e3:6.1f} ms\n"
              f"  simulation (wall_time_s): median {statistics.median(sims[b]) * 1e3:6.1f} ms")


if __name__ == "__main__":
    main()
