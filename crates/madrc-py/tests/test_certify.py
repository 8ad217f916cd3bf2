"""`madrc certify` checked from outside: tools/check_certificate.py (fractions and mpmath intervals,
written from the mathematics) accepts the command's certificates and refuses tampered ones; a
counterexample is confirmed by numpy/scipy's eigenvalues and by the interval argument principle."""
import json
import os
import subprocess
import sys

import numpy as np
from scipy.linalg import expm

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", "..", ".."))
CHECKER = os.path.join(ROOT, "tools", "check_certificate.py")

PRACTICAL = 'gamma = 84.1\nk0 = 0.412\nb_sign = 1.0\nw0 = 600.0\nu_max = 10.0\nu_min = -10.0'
TUNED = 'gamma = 83.5\nk0 = 0.523\nb_sign = 1.0\nw0 = 639.0\nu_max = 10.0\nu_min = -10.0'
SMALL_BOX = """
[[uncertainty.a]]
lo = 26.0
hi = 30.0

[[uncertainty.a]]
lo = 16000.0
hi = 17500.0

[[uncertainty.a]]
lo = 90.0
hi = 97.0

[uncertainty.b]
lo = 90.0
hi = 110.0
"""


def scenario(tmp_path, controller, box=None):
    text = open(os.path.join(ROOT, "scenarios", "paper-uncertain.toml")).read()
    a = text.index("[controller]")
    b = text.index("\n\n", a)
    text = text[:a] + "[controller]\n" + controller + "\n" + text[b:]
    if box is not None:
        text = text[: text.index("[[uncertainty.a]]")] + box
    f = tmp_path / "s.toml"
    f.write_text(text)
    return f


def checker(path):
    return subprocess.run([sys.executable, CHECKER, str(path)], capture_output=True, text=True)


def test_a_certified_box_passes_the_outside_checker_and_a_tampered_one_fails(cli, tmp_path):
    s = scenario(tmp_path, PRACTICAL, SMALL_BOX)
    out = tmp_path / "out"
    p = cli("certify", s, "--out", out, "--json", "--margin-steps", "0")
    r = json.loads(p.stdout)
    assert r["verdict"] == "certified"
    assert r["worst_radius_bound"] < 1.0
    assert r["worst_found"]["spectral_radius"] < r["worst_radius_bound"]
    cert = out / "certificate.json"
    ok = checker(cert)
    assert ok.returncode == 0, ok.stderr
    assert "certified certificate valid" in ok.stdout
    c = json.loads(cert.read_text())
    for what, change in [
        ("a wider b", lambda c: c["bounds"][3].__setitem__(1, 400.0)),
        ("a gain", lambda c: c["controller"]["a"][7].__setitem__(7, c["controller"]["a"][7][7] * 1.001)),
        ("rho", lambda c: c.__setitem__("rho", c["worst_found"]["spectral_radius"] * 0.999)),
    ]:
        bad = json.loads(json.dumps(c))
        change(bad)
        f = tmp_path / "bad.json"
        f.write_text(json.dumps(bad))
        assert checker(f).returncode == 1, what
        assert cli("certify", "--check", f, check=False).returncode == 1, what


def test_the_comparison_design_has_a_counterexample_numpy_confirms(cli, tmp_path):
    s = scenario(tmp_path, TUNED)
    out = tmp_path / "out"
    p = cli("certify", s, "--out", out, "--json", "--margin-steps", "0", check=False)
    assert p.returncode == 1
    r = json.loads(p.stdout)
    assert r["verdict"] == "counterexample"
    ce = r["counterexample"]
    # Outside: the sampled loop at that plant from the certificate's controller map, the plant's
    # hold by scipy's expm, the radius by numpy.
    c = json.loads((out / "certificate.json").read_text())
    ts, ctl = c["ts"], c["controller"]
    a, b = ce["a"], ce["b"]
    n, m = len(a), len(ctl["b"])
    aug = np.zeros((n + 1, n + 1))
    aug[0, 1] = aug[1, 2] = 1.0
    aug[2, :3] = -np.array(a)
    aug[2, 3] = 1.0
    e = expm(aug * ts)
    M = np.zeros((n + m, n + m))
    M[:n, :n] = e[:n, :n]
    M[:n, 0] += e[:n, n] * b * ctl["d"]
    M[:n, n:] = np.outer(e[:n, n] * b, ctl["c"])
    M[n:, 0] = ctl["b"]
    M[n:, n:] = ctl["a"]
    radius = max(abs(np.linalg.eigvals(M)))
    assert radius > 1.0002
    assert abs(radius - ce["spectral_radius"]) < 1e-9
    ok = checker(out / "certificate.json")
    assert ok.returncode == 0, ok.stderr
    assert "counterexample confirmed" in ok.stdout
