"""How the commands users wait on grow: `compare` with the horizon, `compare --tune` with the
horizon and the number of box parameters, `montecarlo` with the runs and the jobs, and the same
Monte Carlo on a Dask LocalCluster of 1 and 2 workers beside the command line's 1 and 2 jobs.
Wall clock of each whole command, one sitting; prints one row per measurement.

    target/py-venv/bin/python bench/scaling.py [--quick]

Needs the release command line (cargo build --release) and, for the Dask rows, madrc's Python
package with dask[distributed] (the test venv: tools/test-py-web.sh builds it). --quick runs
the smaller sizes only.
"""
import os
import re
import subprocess
import sys
import tempfile
import time

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
BIN = os.environ.get("MADRC_BIN") or os.path.join(ROOT, "target", "release", "madrc")
QUICK = "--quick" in sys.argv


def timed(*args):
    """Wall time [s] of `madrc args...` (output discarded; a failure stops the bench)."""
    t0 = time.perf_counter()
    p = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"failed: madrc {' '.join(map(str, args))}\n{p.stderr}")
    return time.perf_counter() - t0


def row(what, size, seconds, note=""):
    print(f"{what:<44} {size:>16} {seconds:9.2f} s  {note}", flush=True)


def scenario(path, duration=None, box_params=None):
    """The scenario text of `path`, its duration replaced, and with `box_params` of its four
    uncertain parameters kept (b first, then a0, a1, a2; the others fixed at their midpoint)."""
    text = open(os.path.join(ROOT, path)).read()
    if duration is not None:
        text = re.sub(r"^duration = .*$", f"duration = {duration}", text, flags=re.M)
    if box_params is not None:
        blocks = text.split("[[uncertainty.a]]")
        head, items = blocks[0], blocks[1:]
        kept = []
        for i, item in enumerate(items):
            lo = float(re.search(r"lo = (\S+)", item).group(1))
            hi = float(re.search(r"hi = (\S+)", item).group(1))
            if i + 2 > box_params:  # a_i is parameter i + 2 (b is the first)
                mid = 0.5 * (lo + hi)
                item = re.sub(r"lo = \S+", f"lo = {mid!r}", item, count=1)
                item = re.sub(r"hi = \S+", f"hi = {mid!r}", item, count=1)
            kept.append(item)
        text = "[[uncertainty.a]]".join([head] + kept)
    return text


def main():
    if not os.path.exists(BIN):
        sys.exit(f"the madrc command line is needed at {BIN} (cargo build --release)")
    with tempfile.TemporaryDirectory() as d:
        def write(name, text):
            p = os.path.join(d, name)
            with open(p, "w") as f:
                f.write(text)
            return p

        out = os.path.join(d, "out")
        print(f"{'command':<44} {'size':>16} {'wall':>11}")
        for h in (6, 30, 60):
            p = write(f"paper-{h}.toml", scenario("scenarios/paper.toml", duration=float(h)))
            row("compare (147 runs)", f"horizon {h} s", timed("compare", p, "--out", out))

        # The tuner alone: 10 iterations from one start, no Pareto front, no Monte Carlo.
        budget = ["--iterations", "10", "--restarts", "0", "--pareto", "0", "--runs", "0"]
        for h in (5, 10) if QUICK else (5, 10, 30):
            row("compare --tune, 4 box parameters", f"horizon {h} s",
                timed("compare", "--tune", "scenarios/paper-fair.toml", "--horizon", h,
                      "--out", out, *budget))
        for k in (1, 2, 4):
            p = write(f"fair-{k}.toml", scenario("scenarios/paper-fair.toml", box_params=k))
            row("compare --tune, horizon 10 s", f"{k} box parameters",
                timed("compare", "--tune", p, "--horizon", 10, "--out", out, *budget))
        if not QUICK:
            row("compare --tune, horizon 30 s, every default", "4 box parameters",
                timed("compare", "--tune", "scenarios/paper-fair.toml", "--horizon", 30,
                      "--out", out))

        for runs in (1000, 3000) if QUICK else (1000, 3000, 10000):
            for jobs in (2, 1):
                t = timed("montecarlo", "scenarios/paper-uncertain.toml", "--runs", runs,
                          "--jobs", jobs, "--out", out)
                row(f"montecarlo paper-uncertain, {jobs} jobs", f"{runs} runs", t,
                    f"{runs / t:.0f} runs/s")

        try:
            from dask.distributed import Client, LocalCluster

            import madrc
            import madrc.cluster
        except ImportError as e:
            print(f"(no Dask rows: {e})")
            return
        runs = 3000 if QUICK else 10000
        s = madrc.Scenario.load(os.path.join(ROOT, "scenarios", "paper-uncertain.toml"))
        for workers in (1, 2):
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None) as lc, Client(lc) as client:
                # The workers' start is not counted: a warm-up slice loads madrc on each.
                madrc.cluster.montecarlo(client, s, runs=2 * workers, seed=1, slice_size=1)
                t0 = time.perf_counter()
                madrc.cluster.montecarlo(client, s, runs=runs, seed=1, slice_size=500)
                t = time.perf_counter() - t0
            row(f"Dask LocalCluster, {workers} workers x 1 thread", f"{runs} runs", t,
                f"{runs / t:.0f} runs/s")


if __name__ == "__main__":
    main()
