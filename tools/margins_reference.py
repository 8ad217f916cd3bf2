#!/usr/bin/env python3
"""The sampled-data loop gain of madrc's loop, built in python-control, for the margin tests.

Builds, with python-control 0.10.2 and scipy and independently of madrc, the plant of eq. (1) as a
continuous state space discretised by zero-order hold (control.c2d), and the modified ADRC as a
discrete state space from y to u: filter Q0 (eq. 9-10) and ESO (eq. 17-18) by exact ZOH, the law
u_dot = -zeta_hat(n+1) (eq. 21) with u(k) = u(k-1) + Ts u_dot(k). The loop broken at the plant input
is L(z) = -C(z) P(z) (control.series). Its frequency response at 24 frequencies up to the Nyquist
frequency is written to crates/madrc/tests/data/margins_reference.json with python-control's own
margin() for comparison (which is unreliable here: it goes through polynomial coefficients).
The Rust test `loop_gain_matches_python_control` compares madrc's loop gain to 1e-9 relative.

Installs pinned packages into its own virtual environment (tools/.venv-control).
Usage: python3 tools/margins_reference.py
"""
import json
import os
import sys

from venvs import reexec_in_venv

HERE = os.path.dirname(os.path.abspath(__file__))
PINS = ["control==0.10.2", "numpy==2.4.6", "scipy==1.17.1"]
OUT = os.path.join(HERE, "..", "crates", "madrc", "tests", "data", "margins_reference.json")

PAPER_A = [28.0, 16837.994515199996, 93.73]
PAPER_B = 99.91339053466561
CASES = [
    # name, a, b, gamma, k0, observer gains, ts
    ("paper gains", PAPER_A, PAPER_B, 15.0, 2.7, [400.0, 60000.0, 4e6, 1e8], 1e-3),
    ("paper plant, order-2 style gains", PAPER_A, 150.0, 10.0, 1.2, [800.0, 2.4e5, 3.2e7, 1.6e9], 5e-4),
]



def run():
    import control
    import numpy as np
    from math import comb
    from scipy.linalg import expm

    def companion(coef):
        k = len(coef)
        m = np.zeros((k, k))
        for i in range(k - 1):
            m[i, i + 1] = 1.0
        m[k - 1, :] = -np.asarray(coef)
        return m

    def zoh(a, b, ts):
        n, m = a.shape[0], b.shape[1]
        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = a * ts
        aug[:n, n:] = b * ts
        e = expm(aug)
        return e[:n, :n], e[:n, n:]

    out = []
    for name, a, b, gamma, k0, l, ts in CASES:
        n = len(a)
        # plant: y^(n) = -sum a_i y^(i) + b u, y = x_0
        ap = companion(a)
        bp = np.zeros((n, 1))
        bp[-1, 0] = b
        cp = np.zeros((1, n))
        cp[0, 0] = 1.0
        plant = control.c2d(control.ss(ap, bp, cp, 0.0), ts, method="zoh")
        # controller
        alpha = [comb(n, k) * gamma ** (n - k) for k in range(n)]
        af = companion(alpha)
        bf = np.zeros((n, 1))
        bf[-1, 0] = 1.0
        ao = np.zeros((n + 1, n + 1))
        for i in range(n):
            ao[i, i + 1] = 1.0
        ao[n - 1, :n] -= alpha
        ao[:, 0] -= l
        bo = np.zeros((n + 1, 2))
        bo[n - 1, 0] = 1.0
        bo[:, 1] = l
        phf, gaf = zoh(af, bf, ts)
        pho, gao = zoh(ao, bo, ts)
        beta = k0 * (1.0 if b > 0 else -1.0)
        dim = n + (n + 1) + 1
        A = np.zeros((dim, dim))
        B = np.zeros((dim, 1))
        C = np.zeros((1, dim))
        isg, izt, iu = 0, n, 2 * n + 1
        udot = np.zeros(dim)
        udot[izt + n] = -1.0
        A[isg:isg + n, isg:isg + n] = phf
        A[isg:isg + n, :] += np.outer(gaf[:, 0], udot)
        A[izt:izt + n + 1, izt:izt + n + 1] = pho
        A[izt:izt + n + 1, :] += np.outer(gao[:, 0], udot)
        A[izt:izt + n + 1, isg] += gao[:, 1]  # z = beta y + sigma_0
        B[izt:izt + n + 1, 0] = gao[:, 1] * beta
        A[iu, :] = udot * ts
        A[iu, iu] += 1.0
        C[0, :] = udot * ts
        C[0, iu] += 1.0
        ctrl = control.ss(A, B, C, 0.0, ts)
        loop = -control.series(plant, ctrl)  # u_in -> y -> u, negative feedback
        nyq = np.pi / ts
        ws = np.geomspace(0.1, 0.99 * nyq, 24)
        resp = loop(np.exp(1j * ws * ts))
        resp = np.asarray(resp).reshape(-1)
        gm, pm, wcg, wcp = control.margin(loop)
        out.append({
            "name": name, "a": a, "b": b, "gamma": gamma, "k0": k0, "observer_gains": l, "ts": ts,
            "frequencies": ws.tolist(),
            "loop_gain": [[float(z.real), float(z.imag)] for z in resp],
            "python_control_margin": {"gain_margin": float(gm), "phase_margin_deg": float(pm),
                                       "phase_crossover": float(wcg), "gain_crossover": float(wcp)},
        })
    with open(OUT, "w") as fh:
        json.dump({"generator": "tools/margins_reference.py, python-control 0.10.2", "cases": out},
                  fh, indent=1)
        fh.write("\n")
    print(f"wrote {len(out)} cases to {os.path.relpath(OUT)}")
    for c in out:
        print(c["name"], c["python_control_margin"])


if __name__ == "__main__":
    reexec_in_venv(__file__, ".venv-control", PINS)
    run()
