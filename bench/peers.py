#!/usr/bin/env python3
"""Side-by-side: the paper scenario (60 s at 1 ms) as a user of each peer would write it,
next to madrc, with a check that every peer's trajectory agrees with madrc's.

Installs pinned peers into bench/.venv-peers, builds madrc (cargo build --release), then runs:
  1. madrc simulate (the simulation's own wall time from summary.json, best of 3)
  2. a pure-Python loop (ZOH controller, RK4 with 10 substeps: madrc's exact algorithm)
  3. a NumPy loop (the same algorithm with numpy arrays and scipy's expm for the ZOH matrices)
  4. python-control 0.10.2: the loop as one continuous nlsys + input_output_response (a
     continuous plant with a discrete controller is rejected as "incompatible timebases", so the
     user writes the controller in continuous time)
  5. pyadrc 0.6.1: the cost of one call of its order-2 StateSpace controller
and prints one table of times, ratios and agreement. Usage: python3 bench/peers.py [--quick]
(--quick skips python-control, the slowest peer); python3 bench/peers.py --accuracy compares at
one accuracy (1e-9 m): madrc at its tolerance (the exponential integrator), the NumPy loop of that
algorithm, python-control with its tolerances tightened until converged.
"""
import json
import math
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, ".."))
VENV = os.path.join(HERE, ".venv-peers")
PINS = ["control==0.10.2", "scipy==1.17.1", "numpy==2.4.6", "pyadrc==0.6.1"]

EXE = os.path.join(ROOT, "target", "release", "madrc")


def plant_constants():
    """The paper plant's eq. (1) with b(Y, v), as madrc states it (`madrc scenario show --rhs`):
    a [1/s^3, 1/s^2, 1/s], pl [Pa/m, Pa s/m, Pa s^2/m] with P_L = pl . Y, Ps [Pa] and
    k [m/(s^3 V sqrt(Pa))]; read from the built binary rather than copied."""
    subprocess.check_call(["cargo", "build", "--release", "-q"], cwd=ROOT)
    rhs = json.loads(subprocess.check_output([EXE, "scenario", "show", "paper", "--rhs"], text=True))
    return (*rhs["a"], rhs["k"], tuple(rhs["pl"]), rhs["ps"])


# The project's EHA model and paper scenario.
A0, A1, A2, KVALVE, PL, PS = plant_constants()
DL, DR = -0.05, 0.05
GAMMA, K0 = 15.0, 2.7
ALPHA = (GAMMA ** 3, 3 * GAMMA ** 2, 3 * GAMMA)
L = (400.0, 6.0e4, 4.0e6, 1.0e8)
TS, SUB, DURATION = 1e-3, 10, 60.0
UMAX = 10.0
STEPS = int(round(DURATION / TS))


def ensure_venv():
    py = os.path.join(VENV, "bin", "python")
    if not os.path.exists(py):
        subprocess.check_call([sys.executable, "-m", "venv", VENV])
        subprocess.check_call([py, "-m", "pip", "install", "--quiet", *PINS])
    return py


def yref(t):
    return 0.005 * math.sin(0.2 * t) * math.cos(0.5 * t)


def dz(u):
    if u >= DR:
        return u - DR
    if u <= DL:
        return u - DL
    return 0.0


def plant_rhs(x, v):
    """EHA of eq. (1) with the valve-flow gain; v is the dead-zone output."""
    if v == 0.0:
        bv = 0.0
    else:
        pl = PL[0] * x[0] + (PL[1] * x[1] + PL[2] * x[2])
        dp = PS - pl if v > 0.0 else PS + pl
        bv = (KVALVE * v) * math.sqrt(max(dp, 0.0))
    lin = A0 * x[0] + A1 * x[1] + A2 * x[2]
    return (x[1], x[2], bv - lin)


def zoh_matrices():
    """Filter Q0 and ESO (eq. 9, 18) discretised by exact ZOH with scipy's expm."""
    import numpy as np
    from scipy.linalg import expm

    def zoh(a, b):
        n, m = a.shape[0], b.shape[1]
        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = a * TS
        aug[:n, n:] = b * TS
        e = expm(aug)
        return e[:n, :n], e[:n, n:]

    af = np.array([[0, 1, 0], [0, 0, 1], [-ALPHA[0], -ALPHA[1], -ALPHA[2]]], float)
    bf = np.array([[0.0], [0.0], [1.0]])
    ao = np.zeros((4, 4))
    ao[0, 1] = ao[1, 2] = ao[2, 3] = 1.0
    ao[2, :3] -= ALPHA
    for i in range(4):
        ao[i, 0] -= L[i]
    bo = np.zeros((4, 2))
    bo[2, 0] = 1.0
    bo[:, 1] = L
    return zoh(af, bf), zoh(ao, bo)


def pure_python(filt, eso):
    (pf, gf), (po, go) = filt, eso
    pf, gf = pf.tolist(), [r[0] for r in gf.tolist()]
    po, gu, gz = po.tolist(), [r[0] for r in go.tolist()], [r[1] for r in go.tolist()]
    x = [0.0, 0.0, 0.0]
    sig = [0.0, 0.0, 0.0]
    zet = [0.0, 0.0, 0.0, 0.0]
    u = 0.0
    ys = []
    h = TS / SUB
    for k in range(STEPS):
        t = k * TS
        y = x[0]
        ys.append(y)
        z = K0 * (y - yref(t)) + sig[0]
        udot = -zet[3]
        un = min(max(u + TS * udot, -UMAX), UMAX)
        if un != u + TS * udot:
            udot = (un - u) / TS
        sig = [gf[i] * udot + sum(pf[i][j] * sig[j] for j in range(3)) for i in range(3)]
        zet = [gu[i] * udot + gz[i] * z + sum(po[i][j] * zet[j] for j in range(4)) for i in range(4)]
        u = un
        v = dz(u)
        for _ in range(SUB):
            k1 = plant_rhs(x, v)
            k2 = plant_rhs([x[i] + 0.5 * h * k1[i] for i in range(3)], v)
            k3 = plant_rhs([x[i] + 0.5 * h * k2[i] for i in range(3)], v)
            k4 = plant_rhs([x[i] + h * k3[i] for i in range(3)], v)
            x = [x[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(3)]
    return ys


def numpy_closed_loop(filt, eso, advance):
    """The sampled loop with numpy arrays: the controller of eq. (7)-(21) at each sample, then
    `advance(x, v)`, the plant over one sample with the dead-zone output v held."""
    import numpy as np

    (pf, gf), (po, go) = filt, eso
    gf = gf[:, 0]
    gu, gz = go[:, 0], go[:, 1]
    x = np.zeros(3)
    sig = np.zeros(3)
    zet = np.zeros(4)
    u = 0.0
    ys = np.empty(STEPS)
    for k in range(STEPS):
        t = k * TS
        ys[k] = x[0]
        z = K0 * (x[0] - yref(t)) + sig[0]
        udot = -zet[3]
        un = min(max(u + TS * udot, -UMAX), UMAX)
        if un != u + TS * udot:
            udot = (un - u) / TS
        sig = pf @ sig + gf * udot
        zet = po @ zet + gu * udot + gz * z
        u = un
        x = advance(x, dz(u))
    return ys.tolist()


def numpy_gain(x, v):
    """The valve-flow term k v sqrt(max(Ps - sgn(v) P_L, 0)) of eq. (1) with numpy."""
    import numpy as np

    if v == 0.0:
        return 0.0
    pl = np.dot(PL, x)
    dp = PS - pl if v > 0 else PS + pl
    return KVALVE * v * np.sqrt(max(dp, 0.0))


def numpy_loop(filt, eso, sub=SUB):
    """The NumPy loop with RK4, `sub` steps a sample."""
    import numpy as np

    ab = np.array([A0, A1, A2])
    h = TS / sub

    def rhs(x, v):
        return np.array([x[1], x[2], numpy_gain(x, v) - ab @ x])

    def advance(x, v):
        for _ in range(sub):
            k1 = rhs(x, v)
            k2 = rhs(x + 0.5 * h * k1, v)
            k3 = rhs(x + 0.5 * h * k2, v)
            k4 = rhs(x + h * k3, v)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    return numpy_closed_loop(filt, eso, advance)


def numpy_etd_loop(filt, eso):
    """The NumPy loop with madrc's default plant integrator, one ETD2RK step a sample
    (integrate/exponential.rs): E = e^(A Ts), p1 and p2 from scipy's expm of the block matrix."""
    import numpy as np
    from scipy.linalg import expm

    blk = np.zeros((5, 5))
    blk[0, 1] = blk[1, 2] = blk[2, 3] = blk[3, 4] = 1.0
    blk[2, :3] = [-A0, -A1, -A2]
    ex = expm(blk * TS)
    e, p1, p2 = ex[:3, :3], ex[:3, 3], ex[:3, 4] / TS

    def advance(x, v):
        g0 = numpy_gain(x, v)
        ex_ = e @ x
        return ex_ + (p1 - p2) * g0 + p2 * numpy_gain(ex_ + p1 * g0, v)

    return numpy_closed_loop(filt, eso, advance)


def python_control(rtol=None, atol=None):
    """The loop in continuous time as one nlsys: plant, filter, ESO and u' = -zeta4; with rtol
    and atol, solve_ivp (RK45) to those tolerances instead of its defaults."""
    import control as ct
    import numpy as np

    def upd(t, s, _u, _p):
        x, sig, zet, u = s[0:3], s[3:6], s[6:10], s[10]
        u = min(max(u, -UMAX), UMAX)
        v = dz(u)
        dx = plant_rhs(x, v)
        udot = -zet[3]
        z = K0 * (x[0] - yref(t)) + sig[0]
        dsig = [sig[1], sig[2], -ALPHA[0] * sig[0] - ALPHA[1] * sig[1] - ALPHA[2] * sig[2] + udot]
        ez = z - zet[0]
        dzet = [
            zet[1] + L[0] * ez,
            zet[2] + L[1] * ez,
            -ALPHA[0] * zet[0] - ALPHA[1] * zet[1] - ALPHA[2] * zet[2] + zet[3] + udot + L[2] * ez,
            L[3] * ez,
        ]
        return np.array([*dx, *dsig, *dzet, udot])

    sys_ = ct.nlsys(upd, lambda t, s, u, p: s[0:1], states=11, inputs=1, outputs=1)
    T = np.arange(STEPS) * TS
    kw = {} if rtol is None else {"solve_ivp_kwargs": {"rtol": rtol, "atol": atol}}
    r = ct.input_output_response(sys_, T, np.zeros_like(T), np.zeros(11), **kw)
    return np.asarray(r.outputs).reshape(-1).tolist()


def pyadrc_per_step(n=20000):
    import pyadrc

    c = pyadrc.StateSpace(2, TS, 10.0, 20.0, 5.0)
    u = 0.0
    t0 = time.perf_counter()
    for k in range(n):
        u = c(1e-3 * (k & 7), u, 1.0)
    return (time.perf_counter() - t0) / n


def madrc_run(rk4x10=False):
    """madrc simulate of the paper scenario (its default, the exponential integrator to 3e-11 m;
    or with rk4x10 the
    fixed RK4 x 10 of the same algorithm as the loops below): best simulation time of 3, and y."""
    exe = EXE
    args = []
    if rk4x10:
        text = subprocess.check_output([exe, "scenario", "show", "paper"], text=True)
        fixed = "".join(
            'integrator = "rk4"\n' if l.startswith("integrator = ") else l
            for l in text.splitlines(True)
            if not l.startswith("tolerance = ")
        )
        f = tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False)
        f.write(fixed)
        f.close()
        args = [f.name]
    best = None
    ys = None
    for _ in range(3):
        with tempfile.TemporaryDirectory() as d:
            subprocess.check_call([exe, "simulate", *args, "--out", d], stdout=subprocess.DEVNULL)
            with open(os.path.join(d, "summary.json")) as f:
                w = json.load(f)["wall_time_s"]
            if ys is None:
                with open(os.path.join(d, "trajectory.csv")) as f:
                    next(f)
                    ys = [float(line.split(",")[1]) for line in f]
        best = w if best is None else min(best, w)
    return best, ys


def accuracy():
    """Side by side at one accuracy: madrc at its default (the exponential integrator ETD2RK to
    3e-11 m, about 1 step per sample), the NumPy loop of the same algorithm with one ETD2RK step
    per sample (within 1e-10 m of madrc's), and python-control with solve_ivp's tolerances
    tightened until halving them moves its y by less than 1e-9 m."""
    t_m, y_m = madrc_run()
    filt, eso = zoh_matrices()
    t0 = time.perf_counter()
    y_np = numpy_etd_loop(filt, eso)
    t_np = time.perf_counter() - t0
    d_np = max(abs(a - b) for a, b in zip(y_np, y_m))
    print(f"madrc (exponential integrator to 3e-11 m), simulation time: {t_m:.4f} s")
    print(f"NumPy loop, ETD2RK x 1 (madrc's algorithm): {t_np:.3f} s, ratio {t_np / t_m:.0f}, max |y - y_madrc| = {d_np:.2e} m")
    prev = None
    for rtol in (1e-8, 1e-9, 1e-10, 1e-11):
        t0 = time.perf_counter()
        y = python_control(rtol, rtol * 1e-4)
        t = time.perf_counter() - t0
        step = None if prev is None else max(abs(a - b) for a, b in zip(y, prev[1]))
        shown = "-" if step is None else f"{step:.2e}"
        print(f"python-control, solve_ivp rtol {rtol:g}, atol {rtol * 1e-4:g}: {t:.2f} s, ratio {t / t_m:.0f}, max |y - y(previous rtol)| = {shown} m")
        if step is not None and step <= 1e-9:
            print(f"  converged to 1e-9 m at rtol {prev[0]:g}: {prev[2]:.2f} s, {prev[2] / t_m:.0f} times madrc")
            break
        prev = (rtol, y, t)


def main():
    if "--accuracy" in sys.argv:
        accuracy()
        return
    quick = "--quick" in sys.argv
    t_m, y_m = madrc_run(rk4x10=True)
    filt, eso = zoh_matrices()
    rows = [("madrc (Rust, sampled-data, RK4 x10)", t_m, 0.0, "reference")]

    def timed(f, *a):
        t0 = time.perf_counter()
        y = f(*a)
        return time.perf_counter() - t0, y

    def agree(y):
        return max(abs(a - b) for a, b in zip(y, y_m))

    t, y = timed(pure_python, filt, eso)
    rows.append(("pure-Python loop (same algorithm)", t, agree(y), "<= 1e-9 m"))
    t, y = timed(numpy_loop, filt, eso)
    rows.append(("NumPy/SciPy loop (same algorithm)", t, agree(y), "<= 1e-9 m"))
    if not quick:
        t, y = timed(python_control)
        rows.append(("python-control nlsys (continuous)", t, agree(y), "<= 1e-4 m (continuous vs 1 ms)"))
    per = pyadrc_per_step()

    print(f"paper scenario: {STEPS} samples at Ts = {TS} s, {SUB} RK4 substeps; machine: {os.cpu_count()} cores")
    print(f"{'implementation':<40}{'time [s]':>12}{'ratio':>10}{'max |y - y_madrc| [m]':>24}  tolerance")
    ok = True
    for name, t, d, tol in rows:
        ratio = t / t_m
        print(f"{name:<40}{t:>12.4f}{ratio:>10.0f}{d:>24.3e}  {tol}")
        if tol.startswith("<= 1e-9"):
            ok &= d <= 1e-9
        elif tol.startswith("<= 1e-4"):
            ok &= d <= 1e-4
    print(f"pyadrc 0.6.1 StateSpace order 2: {per * 1e6:.2f} us per controller call")
    print("all peers agree within tolerance" if ok else "DISAGREEMENT beyond tolerance")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    if os.environ.get("MADRC_IN_VENV") != "1":
        py = ensure_venv()
        env = dict(os.environ, MADRC_IN_VENV="1")
        sys.exit(subprocess.call([py, os.path.abspath(__file__), *sys.argv[1:]], env=env))
    main()
