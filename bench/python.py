#!/usr/bin/env python3
"""The Python package's speed, side by side in one run: madrc.Controller.step and .run from
Python, madrc.simulate from Python against the command line's own simulation time, pyadrc 0.6.1's
controller call (bench/.venv-peers, as bench/peers.py installs it) and python-control's
simulation of the same discrete controller (forced_response), with a check that python-control's
u equals madrc's.

Run with the test venv after tools/test-py-web.sh (it builds and installs madrc there):
    target/py-venv/bin/python bench/python.py
"""
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import madrc

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, ".."))
PEERS = os.path.join(HERE, ".venv-peers", "bin", "python")


def best(f, repeat=5):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return min(out)


def step_per_call(order, n=1_000_000):
    """A user's loop: one Python call per sample, loop overhead included."""
    c = madrc.Controller(order, 15.0, 2.7, w0=200.0, ts=1e-3, u_max=10.0)
    step = c.step

    def loop():
        for k in range(n):
            step(1e-3 * (k & 7), 0.0)

    return best(loop, 3) / n


def empty_loop(n=1_000_000):
    def f(y, r):
        return y

    def loop():
        for k in range(n):
            f(1e-3 * (k & 7), 0.0)

    return best(loop, 3) / n


def run_per_sample(n=2_000_000):
    c = madrc.Controller(3, 15.0, 2.7, w0=200.0, ts=1e-3, u_max=10.0)
    y = 1e-3 * np.sin(np.arange(n) * 1e-3)
    r = np.zeros(n)

    def f():
        c.reset()
        c.run(y, r)

    return best(f) / n


def pyadrc_per_call():
    if not os.path.exists(PEERS):
        return None
    code = (
        "import time, pyadrc\n"
        "c = pyadrc.StateSpace(2, 1e-3, 10.0, 20.0, 5.0)\n"
        "u = 0.0\n"
        "best = 1e9\n"
        "for _ in range(3):\n"
        "    t0 = time.perf_counter()\n"
        "    for k in range(200000):\n"
        "        u = c(1e-3 * (k & 7), u, 1.0)\n"
        "    best = min(best, (time.perf_counter() - t0) / 200000)\n"
        "print(best)\n"
    )
    return float(subprocess.check_output([PEERS, "-c", code]).decode())


def python_control(n=20_000):
    """python-control's forced_response of the controller's discrete state space over the same
    arrays as Controller.run (no limits: the map is linear), per sample, and the largest
    difference of u."""
    import control

    c = madrc.Controller(3, 15.0, 2.7, w0=200.0, ts=1e-3)
    A, B, C, D = c.state_space()
    sys_d = control.ss(A, B, C, D, 1e-3)
    rng = np.random.default_rng(1)
    y = 1e-4 * np.cumsum(rng.standard_normal(n))
    r = 1e-3 * np.sin(np.arange(n) * 1e-3)
    t = np.arange(n) * 1e-3
    res = [None]

    def f():
        res[0] = control.forced_response(sys_d, T=t, U=np.vstack([y, r]))

    per = best(f, 3) / n
    u_ctl = np.asarray(res[0].outputs).ravel()
    c.reset()
    u = c.run(y, r)
    return per, float(np.max(np.abs(u_ctl - u)) / np.max(np.abs(u)))


def simulate_vs_cli():
    exe = os.path.join(ROOT, "target", "release", "madrc")
    cli = []
    with tempfile.TemporaryDirectory() as d:
        for _ in range(5):
            subprocess.check_call([exe, "simulate", "--out", d], stdout=subprocess.DEVNULL)
            cli.append(json.load(open(os.path.join(d, "summary.json")))["wall_time_s"])
    s = madrc.Scenario.paper()
    total = best(lambda: madrc.simulate(s), 5)
    inner = min(madrc.simulate(s).summary["wall_time_s"] for _ in range(5))
    return min(cli), inner, total


def main():
    print(f"madrc {madrc.__version__}, Python {sys.version.split()[0]}, {os.cpu_count()} cores")
    s3 = step_per_call(3)
    s2 = step_per_call(2)
    base = empty_loop()
    print(f"Controller.step from a Python loop, n = 3: {s3 * 1e9:.0f} ns per call "
          f"(n = 2: {s2 * 1e9:.0f} ns; the same loop calling an empty Python function: {base * 1e9:.0f} ns)")
    print(f"Controller.run over 2e6 samples, n = 3: {run_per_sample() * 1e9:.1f} ns per sample")
    p = pyadrc_per_call()
    if p is None:
        print("pyadrc: bench/.venv-peers missing (python3 bench/peers.py --quick creates it)")
    else:
        print(f"pyadrc 0.6.1 StateSpace order 2, same loop: {p * 1e9:.0f} ns per call "
              f"({p / s2:.1f} times madrc's order-2 step)")
    per, diff = python_control()
    print(f"python-control 0.10.2 forced_response of the same discrete controller: {per * 1e9:.0f} ns "
          f"per sample; max |u - u_madrc| / max |u| = {diff:.1e}")
    cli, inner, total = simulate_vs_cli()
    print(f"paper scenario: CLI simulation {cli * 1e3:.1f} ms; from Python {inner * 1e3:.1f} ms inside, "
          f"{total * 1e3:.1f} ms for the whole call with the numpy arrays "
          f"({(total / cli - 1) * 100:+.0f} % against the CLI; best of 5 each)")


if __name__ == "__main__":
    main()
