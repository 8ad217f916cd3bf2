#!/usr/bin/env python3
"""Independent checker of a `madrc certify` certificate (certificate.json).

Written from the mathematics of docs/CERTIFY.md, not from the Rust code: exact rationals
(fractions) for the controller's polynomials, mpmath's interval arithmetic (directed rounding) at
PREC bits for everything else. What it verifies, without any search:

* certified / undecided: the tree of bisections tiles the box; on every leaf, for every plant of the
  leaf and every point of the circle |z| = rho, chi(z) = D_p D_k - N_p N_k != 0 (the interval
  enclosure of chi over each stored arc excludes 0); at the box's centre all n + m zeros lie inside
  |z| < rho (argument principle on the stored partition). Continuity does the rest.
* counterexample: at the stored plant, chi has fewer than n + m zeros inside the unit circle
  (argument principle with a partition found here), and, as an outside computation, numpy/scipy's
  eigenvalues of the closed-loop matrix (scipy's expm for the hold) give a radius above 1.

Usage: check_certificate.py CERT.json [--jobs N]. Exit 0 valid, 1 invalid, 2 unreadable.
Needs mpmath (pinned in crates/madrc-py/requirements-test.txt); numpy and scipy for the outside
check of a counterexample.
"""
import json
import math
import sys
from fractions import Fraction

from mpmath import iv, mp

PREC = 96
iv.prec = PREC
mp.prec = PREC
FORMAT = "madrc-certificate/1"
EHA_FIELDS = ["bulk_modulus", "volume", "leakage", "mass", "spring", "damper", "area",
              "supply_pressure", "valve_gain"]


class Invalid(Exception):
    pass


def I(x):
    """An exact point interval of a float, int or Fraction (outward rounded if not exact)."""
    if isinstance(x, Fraction):
        return iv.mpf(x.numerator) / iv.mpf(x.denominator)
    return iv.mpf(x)


def hull(lo, hi):
    return iv.mpf([lo, hi])


# Complex rectangles as pairs of real intervals.
def cmul(a, b):
    return (a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


def cadd(a, b):
    return (a[0] + b[0], a[1] + b[1])


def horner(coef, x):
    acc = (I(0), I(0))
    for c in reversed(coef):
        acc = cadd(cmul(acc, x), (c, I(0)))
    return acc


def up(x):
    """The upper end of an interval as a plain number."""
    return mp.mpf(x.b)


def low(x):
    return mp.mpf(x.a)


def has_zero(x):
    return low(x) <= 0 <= up(x)


def excludes_zero(c):
    return not (has_zero(c[0]) and has_zero(c[1]))


def faddeev_exact(a, b, c, d):
    """det(sI - A) and c adj(sI - A) b + d det(sI - A), exactly (Fractions)."""
    m = len(a)
    den = [Fraction(0)] * (m + 1)
    den[m] = Fraction(1)
    num = [Fraction(0)] * (m + 1)
    mk = [[Fraction(int(i == j)) for j in range(m)] for i in range(m)]
    for k in range(1, m + 1):
        num[m - k] += sum(c[i] * mk[i][j] * b[j] for i in range(m) if c[i] for j in range(m) if b[j])
        am = [[sum(a[i][l] * mk[l][j] for l in range(m) if a[i][l]) for j in range(m)] for i in range(m)]
        ck = -sum(am[i][i] for i in range(m)) / k
        den[m - k] = ck
        mk = am
        for i in range(m):
            mk[i][i] += ck
    return den, [num[i] + d * den[i] for i in range(m + 1)]


def controller_polys(cert):
    ctl = cert["controller"]
    ts = Fraction(cert["ts"])
    m = len(ctl["b"])
    a = [[(Fraction(ctl["a"][i][j]) - (1 if i == j else 0)) / ts for j in range(m)] for i in range(m)]
    b = [Fraction(x) / ts for x in ctl["b"]]
    c = [Fraction(x) for x in ctl["c"]]
    den, num = faddeev_exact(a, b, c, Fraction(ctl["d"]))
    return [I(x) for x in den], [I(x) for x in num]


def plant_of(cert, box):
    """(a intervals, b interval) over a box of the certificate's coordinates."""
    p = cert["params"]
    if p["kind"] == "plant":
        n = p["order"]
        return box[:n], box[n]
    v = {f: I(x) for f, x in zip(EHA_FIELDS, p["nominal"])}
    for f, x in zip(p["fields"], box):
        v[f] = x
    g = 4 * v["bulk_modulus"] / v["volume"]
    m = v["mass"]
    a0 = g * v["leakage"] * v["spring"] / m
    a1 = v["spring"] / m + g * (v["area"] ** 2 + v["leakage"] * v["damper"]) / m
    a2 = v["damper"] / m + g * v["leakage"]
    b = g * v["area"] * v["valve_gain"] / m * iv.sqrt(v["supply_pressure"])
    return [a0, a1, a2], b


def matmul(x, y):
    n = len(x)
    return [[sum((x[i][k] * y[k][j] for k in range(n)), I(0)) for j in range(n)] for i in range(n)]


def plant_polys(a, ts):
    """Delta-form D (monic) and Q with G = b Q / D for the ZOH of b / (s^n + a(n-1) s^(n-1) + .. + a0).

    Phi = exp(A Ts) = I + Ts A Psi, Psi = sum_k (A Ts)^k / (k+1)!, so A_d = A Psi, B_d = Psi e_n.
    A is taken in the scaled coordinates x_i w^-i (a similarity, w a power of two), Psi by its
    Taylor polynomial with the remainder bound ||X||^K/(K+1)! / (1 - ||X||/(K+2)) on every entry.
    """
    n = len(a)
    scale = max(max(float(up(abs(a[j]))), 1e-300) ** (1.0 / (n - j)) for j in range(n))
    w = 2.0 ** round(math.log2(max(scale, 1.0)))
    W = I(w)
    A = [[I(0)] * n for _ in range(n)]
    for i in range(n - 1):
        A[i][i + 1] = W
    for j in range(n):
        A[n - 1][j] = -a[j] * W ** (j - (n - 1))
    X = [[A[i][j] * I(ts) for j in range(n)] for i in range(n)]
    def norm_of(X):
        return max(up(sum((abs(x) for x in row), I(0))) for row in X)

    norm = norm_of(X)
    halvings = 0
    while norm > 0.5:
        X = [[x / 2 for x in row] for row in X]
        norm = norm_of(X)
        halvings += 1
    K = 24
    eye = [[I(int(i == j)) for j in range(n)] for i in range(n)]
    H = eye
    for j in range(K - 1, 0, -1):
        XH = matmul(X, H)
        H = [[eye[i][k] + XH[i][k] / (j + 1) for k in range(n)] for i in range(n)]
    nv = I(norm)
    fact = I(1)
    for k in range(2, K + 2):
        fact = fact * k
    rem = up(nv ** K / fact / (1 - nv / (K + 2)))
    R = iv.mpf([-rem, rem])
    H = [[h + R for h in row] for row in H]
    for _ in range(halvings):
        XP = matmul(X, H)
        HXP = matmul(H, XP)
        H = [[H[i][k] + HXP[i][k] / 2 for k in range(n)] for i in range(n)]
        X = [[x * 2 for x in row] for row in X]
    Ad = matmul(A, H)
    # Faddeev-LeVerrier in intervals: D and adj(gI - A_d) = sum_k M_k g^(n-k).
    D = [I(0)] * (n + 1)
    D[n] = I(1)
    Q = [I(0)] * n
    M = eye
    wn = W ** (-(n - 1))
    for k in range(1, n + 1):
        Q[n - k] = sum((M[0][j] * H[j][n - 1] for j in range(n)), I(0)) * wn
        AM = matmul(Ad, M)
        ck = -sum((AM[i][i] for i in range(n)), I(0)) / k
        D[n - k] = ck
        M = [[AM[i][j] + (ck if i == j else 0) for j in range(n)] for i in range(n)]
    return D, Q


def arc(chart, t0, t1, rho, ts):
    """gamma = (z - 1)/Ts over the arc t in [t0, t1] of the circle |z| = rho.

    z = rho (2/(1+t^2) - 1) + i 2 rho t/(1+t^2) on chart 0 (angles 0 .. pi/2), and -conj(z) on
    chart 1 (pi .. pi/2): the real part falls and the imaginary part rises with t on [0, 1].
    """
    r = I(rho)

    def re(t):
        t = I(t)
        return r * (2 / (1 + t * t) - 1)

    def im(t):
        t = I(t)
        return 2 * r * t / (1 + t * t)

    x = hull(re(t1).a, re(t0).b)
    if chart == 1:
        x = -x
    y = hull(im(t0).a, im(t1).b)
    inv = 1 / I(ts)
    return ((x - 1) * inv, y * inv)


def chi(ctrl, plant, g):
    dk, nk = ctrl
    d, q, b = plant
    x = cmul(horner(d, g), horner(dk, g))
    y = cmul(horner(q, g), horner(nk, g))
    return (x[0] - b * y[0], x[1] - b * y[1])


def check_partition(ctrl, plant, rho, ts, part, where):
    for chart, t in enumerate(part):
        if len(t) < 2 or t[0] != 0.0 or t[-1] != 1.0:
            raise Invalid(f"{where}: chart {chart} does not run from 0 to 1")
        for k in range(len(t) - 1):
            if not t[k] < t[k + 1]:
                raise Invalid(f"{where}: chart {chart} piece {k} not increasing")
            if not excludes_zero(chi(ctrl, plant, arc(chart, t[k], t[k + 1], rho, ts))):
                raise Invalid(f"{where}: chart {chart} piece {k} [{t[k]}, {t[k + 1]}]: chi may vanish")


def winding(ctrl, plant, rho, ts, part):
    """Zeros inside |z| < rho, by the argument principle over the half circle."""
    check_partition(ctrl, plant, rho, ts, part, "winding")
    pieces = [(0, a, b) for a, b in zip(part[0], part[0][1:])]
    pieces += [(1, b, a) for a, b in reversed(list(zip(part[1], part[1][1:])))]
    total = mp.mpf(0)
    slack = mp.mpf(0)
    for chart, ta, tb in pieces:
        lo, hi = min(ta, tb), max(ta, tb)
        rect = chi(ctrl, plant, arc(chart, lo, hi, rho, ts))
        # The rectangle lies in a half-plane through 0; measure angles from its centre direction.
        if low(rect[0]) > 0:
            c = mp.mpf(0)
        elif low(rect[1]) > 0:
            c = mp.pi / 2
        elif up(rect[0]) < 0:
            c = mp.pi
        else:
            c = -mp.pi / 2
        ang = []
        for t in (ta, tb):
            e = chi(ctrl, plant, arc(chart, t, t, rho, ts))
            x, y = mp.mpf(e[0].mid), mp.mpf(e[1].mid)
            # Half the diagonal (rounded up), and |w| from below over the rectangle.
            rad = up(iv.sqrt((e[0].b - e[0].a) ** 2 + (e[1].b - e[1].a) ** 2)) / 2
            mre = 0 if has_zero(e[0]) else min(abs(low(e[0])), abs(up(e[0])))
            mim = 0 if has_zero(e[1]) else min(abs(low(e[1])), abs(up(e[1])))
            mig = low(iv.sqrt(I(mre) ** 2 + I(mim) ** 2))
            if mig <= 0:
                raise Invalid("winding: an end value encloses 0")
            a = mp.atan2(y, x) - c
            while a > mp.pi:
                a -= 2 * mp.pi
            while a <= -mp.pi:
                a += 2 * mp.pi
            ang.append(a)
            slack += 2 * rad / mig + mp.mpf(2) ** (-60)
        total += ang[1] - ang[0]
    k = total / mp.pi
    count = int(mp.nint(k))
    if slack / mp.pi > 0.25 or abs(k - count) + slack / mp.pi >= 0.5:
        raise Invalid(f"winding: not determined (sum {k} pi)")
    return count


def adaptive_partition(ctrl, plant, rho, ts):
    out = []
    for chart in (0, 1):
        t = [0.0]
        stack = [(k / 16, (k + 1) / 16) for k in reversed(range(16))]
        while stack:
            a, b = stack.pop()
            if excludes_zero(chi(ctrl, plant, arc(chart, a, b, rho, ts))):
                t.append(b)
                continue
            m = a + (b - a) / 2
            if not (a < m < b) or len(t) > 20000:
                return None
            stack += [(m, b), (a, m)]
        out.append(t)
    return out


def outside_radius(cert, a, b):
    """numpy/scipy: the spectral radius of the closed loop at the plant (a, b)."""
    import numpy as np
    from scipy.linalg import expm
    ctl = cert["controller"]
    ts = cert["ts"]
    n, m = len(a), len(ctl["b"])
    aug = np.zeros((n + 1, n + 1))
    for i in range(n - 1):
        aug[i, i + 1] = 1.0
    aug[n - 1, :n] = -np.array(a)
    aug[n - 1, n] = 1.0
    e = expm(aug * ts)
    phi, gam = e[:n, :n], e[:n, n] * b
    M = np.zeros((n + m, n + m))
    M[:n, :n] = phi
    M[:n, 0] += gam * ctl["d"]
    M[:n, n:] = np.outer(gam, ctl["c"])
    M[n:, 0] = ctl["b"]
    M[n:, n:] = np.array(ctl["a"])
    return max(abs(np.linalg.eigvals(M)))


_CERT = None
_CTRL = None


def _leaf(job):
    k, box, part = job
    a, b = plant_of(_CERT, box)
    d, q = plant_polys(a, _CERT["ts"])
    try:
        check_partition(_CTRL, (d, q, b), _CERT["rho"], _CERT["ts"], part, f"tree[{k}]")
    except Invalid as e:
        return str(e)
    return None


def check(cert, jobs=1):
    global _CERT, _CTRL
    if cert.get("format") != FORMAT:
        raise Invalid(f"format {cert.get('format')!r}: allowed {FORMAT!r}")
    ts, rho = cert["ts"], cert["rho"]
    if not (ts > 0 and 0 < rho <= 1):
        raise Invalid("ts > 0 and 0 < rho <= 1 required")
    p = cert["params"]
    n = p["order"] if p["kind"] == "plant" else 3
    ctrl = controller_polys(cert)
    degree = n + len(cert["controller"]["b"])
    bounds = cert["bounds"]
    if cert["verdict"] == "counterexample":
        ce = cert["counterexample"]
        if not all(lo <= x <= hi for x, (lo, hi) in zip(ce["point"], bounds)):
            raise Invalid("counterexample outside the box")
        a, b = plant_of(cert, [I(x) for x in ce["point"]])
        d, q = plant_polys(a, ts)
        part = adaptive_partition(ctrl, (d, q, b), 1.0, ts)
        if part is None:
            raise Invalid("counterexample: a zero on the unit circle within the enclosures")
        inside = winding(ctrl, (d, q, b), 1.0, ts, part)
        if inside >= degree:
            raise Invalid(f"counterexample: all {degree} zeros inside the unit circle")
        r = outside_radius(cert, [float(x.mid) for x in a], float(b.mid))
        if not r > 1:
            raise Invalid(f"counterexample: numpy's spectral radius {r} is not above 1")
        return f"counterexample confirmed: {degree - inside} of {degree} poles outside |z| = 1 (interval argument principle); numpy/scipy radius {r:.10f}"
    if cert["verdict"] not in ("certified", "undecided"):
        raise Invalid(f"verdict {cert['verdict']!r}")
    root = [hull(lo, hi) for lo, hi in bounds]
    centre = []
    for lo, hi in bounds:
        m = lo + 0.5 * (hi - lo)
        centre.append(I(min(max(m, lo), hi)))
    a, b = plant_of(cert, centre)
    d, q = plant_polys(a, ts)
    count = winding(ctrl, (d, q, b), rho, ts, cert["winding"])
    if count != degree:
        raise Invalid(f"winding: {count} of {degree} zeros inside at the centre")
    stack = [[(lo, hi) for lo, hi in bounds]]
    leaves = []
    opened = 0
    for k, node in enumerate(cert["tree"]):
        if not stack:
            raise Invalid(f"tree[{k}]: more nodes than sub-boxes")
        bx = stack.pop()
        if node == "open":
            opened += 1
        elif "split" in node:
            dim, at = node["split"]["dim"], node["split"]["at"]
            if not (0 <= dim < len(bx) and bx[dim][0] < at < bx[dim][1]):
                raise Invalid(f"tree[{k}]: split outside its box")
            lo, hi = list(bx), list(bx)
            lo[dim] = (bx[dim][0], at)
            hi[dim] = (at, bx[dim][1])
            stack += [hi, lo]
        elif "leaf" in node:
            leaves.append((k, [hull(x, y) for x, y in bx], node["leaf"]))
        else:
            raise Invalid(f"tree[{k}]: unknown node")
    if stack:
        raise Invalid("tree: sub-boxes without a node")
    if cert["verdict"] == "certified" and opened:
        raise Invalid("tree: undecided sub-boxes in a certified tree")
    _CERT, _CTRL = cert, ctrl
    if jobs > 1:
        import multiprocessing
        with multiprocessing.get_context("fork").Pool(jobs) as pool:
            errors = [e for e in pool.imap(_leaf, leaves, chunksize=16) if e]
    else:
        errors = [e for e in map(_leaf, leaves) if e]
    if errors:
        raise Invalid(errors[0])
    return f"{cert['verdict']} certificate valid: {len(leaves)} leaves, every pole |z| < {rho} on them"


def main(argv):
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    jobs = 1
    if "--jobs" in argv:
        jobs = int(argv[argv.index("--jobs") + 1])
    try:
        with open(argv[1]) as f:
            cert = json.load(f)
    except (OSError, ValueError) as e:
        print(f"{argv[1]}: unreadable: {e}", file=sys.stderr)
        return 2
    try:
        print(f"{argv[1]}: {check(cert, jobs)}")
        return 0
    except (Invalid, KeyError, TypeError, IndexError, ValueError, ZeroDivisionError) as e:
        print(f"{argv[1]}: INVALID: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
