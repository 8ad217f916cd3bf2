#!/usr/bin/env python3
"""Reference trajectories of pyadrc 0.6.1's discrete LADRC (orders 1 and 2) on a few plants.

Installs pinned pyadrc, numpy and scipy into its own virtual environment (tools/.venv-pyadrc),
runs each case, and writes crates/madrc/tests/data/pyadrc_reference.json. The Rust test
`pyadrc_cross_check` reproduces every trajectory with madrc-core's `Ladrc`; it never runs Python.

Each plant is given to the test as its exact zero-order-hold map (phi, gamma, c), so that only
the controllers are compared. Usage: python3 tools/pyadrc_reference.py
"""
import json
import os
import sys

from venvs import reexec_in_venv

HERE = os.path.dirname(os.path.abspath(__file__))
PINS = ["pyadrc==0.6.1", "numpy==2.4.6", "scipy==1.17.1"]
OUT = os.path.join(HERE, "..", "crates", "madrc", "tests", "data", "pyadrc_reference.json")



def run_cases():
    import numpy as np
    import pyadrc
    from scipy.linalg import expm

    def zoh(a, b, ts):
        n = a.shape[0]
        m = np.zeros((n + 1, n + 1))
        m[:n, :n] = a * ts
        m[:n, n] = b * ts
        e = expm(m)
        return e[:n, :n], e[:n, n]

    cases = []
    specs = [
        # order, plant (A, B), ts, b0, w_cl, k_eso, m_lim, r_lim, steps
        (1, np.array([[-2.0]]), np.array([3.0]), 0.01, 3.0, 4.0, 5.0, None, None, 400),
        (1, np.array([[0.5]]), np.array([1.0]), 0.005, 0.8, 10.0, 8.0, (-2.0, 2.0), (-0.05, 0.05), 600),
        (2, np.array([[0.0, 1.0], [-4.0, -0.8]]), np.array([0.0, 2.0]), 0.01, 2.5, 5.0, 6.0, None, None, 500),
        (2, np.array([[0.0, 1.0], [-1.0, -0.2]]), np.array([0.0, 1.0]), 0.002, 1.0, 8.0, 5.0, (-3.0, 3.0), (-0.02, 0.02), 1500),
    ]
    for order, a, b, ts, b0, w_cl, k_eso, m_lim, r_lim, steps in specs:
        phi, gam = zoh(a, b, ts)
        c = np.zeros(a.shape[0])
        c[0] = 1.0
        kw = {}
        if m_lim is not None:
            kw["m_lim"] = m_lim
        if r_lim is not None:
            kw["r_lim"] = r_lim
        ctrl = pyadrc.StateSpace(order, ts, b0, w_cl, k_eso, **kw)
        x = np.zeros(a.shape[0])
        u = 0.0
        rs, ys, us = [], [], []
        for k in range(steps):
            r = 1.0 if k >= 10 else 0.0
            y = float(c @ x)
            u = ctrl(y, u, r)
            rs.append(r)
            ys.append(y)
            us.append(u)
            x = phi @ x + gam * u
        cases.append({
            "order": order, "ts": ts, "b0": b0, "w_cl": w_cl, "k_eso": k_eso,
            "m_lim": m_lim, "r_lim": r_lim,
            "phi": phi.tolist(), "gamma": gam.tolist(), "c": c.tolist(),
            "r": rs, "y": ys, "u": us,
        })
    return {"generator": "tools/pyadrc_reference.py", "pins": PINS, "cases": cases}


if __name__ == "__main__":
    reexec_in_venv(__file__, ".venv-pyadrc", PINS)
    data = run_cases()
    with open(OUT, "w") as f:
        json.dump(data, f, indent=1)
    print(f"wrote {len(data['cases'])} cases to {os.path.normpath(OUT)}")
