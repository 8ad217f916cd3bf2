#!/usr/bin/env python3
"""Extended-precision spectra of madrc's closed loops, for the analysis tests.

Builds, in mpmath at 60 significant digits and independently of madrc, the continuous and the
sampled-data closed loop of `madrc::control::linear` (state [Y, sigma_u, zeta_hat, u]; plant companion form
of eq. 1, filter Q0 of eq. 9-10, ESO of eq. 17-18, law eq. 21; sampled loop: exact ZOH of plant,
filter and ESO, u(k) = u(k-1) + Ts u_dot(k)) and writes their eigenvalues to
crates/madrc/tests/data/eig_reference.json. The Rust test `spectra_match_extended_precision`
compares madrc's balanced eigenvalue solver with these numbers; it never runs Python.

Observer gains placed by the rule are computed here too, from (s + w0)^(n+1) for A_m of eq. (17),
in extended precision, then rounded to f64 exactly as madrc rounds its own (the test checks that
madrc's gains equal them to 1e-12 relative), so that both sides analyse the same f64 matrix.

Installs pinned mpmath into its own virtual environment (tools/.venv-ref).
Usage: python3 tools/eig_reference.py
"""
import json
import os
import sys

from venvs import reexec_in_venv

HERE = os.path.dirname(os.path.abspath(__file__))
PINS = ["mpmath==1.3.0"]
OUT = os.path.join(HERE, "..", "crates", "madrc", "tests", "data", "eig_reference.json")

# The paper plant at rest (eq. 1 from scenarios/paper.toml's physical parameters, as madrc's
# `analyze --json` reports them: plant_a, plant_b).
PAPER_A = [28.0, 16837.994515199996, 93.73]
PAPER_B = 99.91339053466561
CASES = [
    # name, a, b, gamma, k0, observer (("gains", L) or ("w0", w0)), ts
    ("paper gains", PAPER_A, PAPER_B, 15.0, 2.7, ("gains", [400.0, 60000.0, 4e6, 1e8]), 1e-3),
    ("algorithm 1 gains", PAPER_A, PAPER_B, 15.0, 37400.0, ("w0", 750.0), 1e-3),
    ("algorithm 1 gains, b = -b", PAPER_A, -PAPER_B, 15.0, 37400.0, ("w0", 750.0), 1e-3),
    ("high w0", PAPER_A, PAPER_B, 15.0, 2.7, ("w0", 3000.0), 1e-4),
    ("order 2", [4.0, 3.0], 2.0, 5.0, 1.5, ("w0", 40.0), 1e-2),
]



def run():
    import mpmath as mp

    mp.mp.dps = 60

    def binomial(p, n):
        # ascending coefficients of (s + p)^n
        c = [mp.mpf(0)] * (n + 1)
        for k in range(n + 1):
            c[k] = mp.binomial(n, k) * mp.mpf(p) ** (n - k)
        return c

    def companion(coef):
        k = len(coef)
        m = mp.zeros(k, k)
        for i in range(k - 1):
            m[i, i + 1] = 1
        for j, c in enumerate(coef):
            m[k - 1, j] = -mp.mpf(c)
        return m

    def observer_matrix(alpha):
        n = len(alpha)
        m = mp.zeros(n + 1, n + 1)
        for i in range(n):
            m[i, i + 1] = 1
        for j, a in enumerate(alpha):
            m[n - 1, j] -= a
        return m

    def place(alpha, w0):
        # Ackermann: L = phi(A_m) e_(n+1) (O^-1 e_(n+1) = e_(n+1) for eq. 17's A_m).
        n = len(alpha)
        am = observer_matrix(alpha)
        c = binomial(w0, n + 1)
        phi = mp.zeros(n + 1, n + 1)
        p = mp.eye(n + 1)
        for k in range(n + 2):
            phi += c[k] * p
            p = p * am
        return [float(phi[i, n]) for i in range(n + 1)]

    def zoh(a, b, ts):
        n, m = a.rows, b.cols
        aug = mp.zeros(n + m, n + m)
        for i in range(n):
            for j in range(n):
                aug[i, j] = a[i, j] * ts
            for j in range(m):
                aug[i, n + j] = b[i, j] * ts
        e = mp.expm(aug)
        return e[0:n, 0:n], e[0:n, n:n + m]

    def loops(a, b, alpha, l, beta, ts):
        n = len(a)
        dim = 3 * n + 2
        ip, is_, io, iu = 0, n, 2 * n, 3 * n + 1
        ap = companion(a)
        bp = mp.zeros(n, 1)
        bp[n - 1] = b
        af = companion(alpha)
        bf = mp.zeros(n, 1)
        bf[n - 1] = 1
        ao = observer_matrix(alpha)
        for i in range(n + 1):
            ao[i, 0] -= l[i]
        bou = mp.zeros(n + 1, 1)
        bou[n - 1] = 1
        boz = mp.matrix([mp.mpf(x) for x in l])
        udot = [mp.mpf(0)] * dim
        udot[io + n] = mp.mpf(-1)
        # continuous
        m = mp.zeros(dim, dim)
        for i in range(n):
            for j in range(n):
                m[ip + i, ip + j] = ap[i, j]
                m[is_ + i, is_ + j] = af[i, j]
            m[ip + i, iu] += bp[i]
        for i in range(n + 1):
            for j in range(n + 1):
                m[io + i, io + j] = ao[i, j]
        for j in range(dim):
            for i in range(n):
                m[is_ + i, j] += bf[i] * udot[j]
            for i in range(n + 1):
                m[io + i, j] += bou[i] * udot[j]
            m[iu, j] += udot[j]
        for i in range(n + 1):
            m[io + i, ip] += boz[i] * beta
            m[io + i, is_] += boz[i]
        # sampled
        phi_p, gam_p = zoh(ap, bp, ts)
        phi_f, gam_f = zoh(af, bf, ts)
        bo = mp.zeros(n + 1, 2)
        for i in range(n + 1):
            bo[i, 0] = bou[i]
            bo[i, 1] = boz[i]
        phi_o, gam_o = zoh(ao, bo, ts)
        z = [mp.mpf(0)] * dim
        z[ip] = beta
        z[is_] = mp.mpf(1)
        unew = [x * ts for x in udot]
        unew[iu] += 1
        f = mp.zeros(dim, dim)
        for i in range(n):
            for j in range(n):
                f[ip + i, ip + j] = phi_p[i, j]
                f[is_ + i, is_ + j] = phi_f[i, j]
        for i in range(n + 1):
            for j in range(n + 1):
                f[io + i, io + j] = phi_o[i, j]
        for j in range(dim):
            for i in range(n):
                f[ip + i, j] += gam_p[i, 0] * unew[j]
                f[is_ + i, j] += gam_f[i, 0] * udot[j]
            for i in range(n + 1):
                f[io + i, j] += gam_o[i, 0] * udot[j] + gam_o[i, 1] * z[j]
            f[iu, j] = unew[j]
        return m, f, ao

    def eigs(m):
        e = mp.eig(m, left=False, right=False)
        return sorted(([float(x.real), float(x.imag)] for x in e), key=lambda p: (p[0], p[1]))

    out = []
    for name, a, b, gamma, k0, (kind, obs), ts in CASES:
        n = len(a)
        alpha_mp = binomial(gamma, n)[:n]
        alpha = [float(x) for x in alpha_mp]
        l = list(obs) if kind == "gains" else place(alpha_mp, obs)
        beta = k0 * (1.0 if b > 0 else -1.0)
        m, f, ao = loops(a, b, alpha, l, beta, ts)
        sampled = eigs(f)
        out.append({
            "name": name,
            "a": a,
            "b": b,
            "gamma": gamma,
            "k0": k0,
            "b_sign": 1.0 if b > 0 else -1.0,
            "w0": obs if kind == "w0" else None,
            "observer_gains": l,
            "ts": ts,
            "observer_poles": eigs(ao),
            "continuous": eigs(m),
            "sampled": sampled,
            "spectral_radius": max(float(mp.sqrt(re * re + im * im)) for re, im in sampled),
        })
    with open(OUT, "w") as fh:
        json.dump({"generator": "tools/eig_reference.py, mpmath 1.3.0, 60 digits", "cases": out},
                  fh, indent=1)
        fh.write("\n")
    print(f"wrote {len(out)} cases to {os.path.relpath(OUT)}")


if __name__ == "__main__":
    reexec_in_venv(__file__, ".venv-ref", PINS)
    run()
