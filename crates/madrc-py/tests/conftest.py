"""Shared fixtures: the release command line (MADRC_BIN, set by tools/test-py-web.sh) and the
scenarios the tests run on."""
import json
import os
import shutil
import subprocess

import pytest

import madrc


def _bin():
    b = os.environ.get("MADRC_BIN") or shutil.which("madrc")
    if not b:
        here = os.path.dirname(os.path.abspath(__file__))
        b = os.path.normpath(os.path.join(here, "..", "..", "..", "target", "release", "madrc"))
    if not os.path.exists(b):
        pytest.fail(f"the madrc command line is needed at {b} (cargo build --release -p madrc-cli)")
    return b


@pytest.fixture(scope="session")
def cli():
    """Runs `madrc ARGS..`; returns its stdout (fails the test on a non-zero exit)."""
    b = _bin()

    def run(*args, check=True):
        p = subprocess.run([b, *map(str, args)], capture_output=True, text=True)
        if check and p.returncode != 0:
            pytest.fail(f"madrc {' '.join(map(str, args))} exited {p.returncode}: {p.stderr}")
        return p

    return run


def constant_b_toml(duration=5.0):
    """The paper's plant with b constant at its nominal value (no dead-zone, no valve-flow law):
    an exactly linear loop, for the linear cross-checks."""
    a = madrc.analyze(madrc.Scenario.paper())
    a0, a1, a2 = (float(x) for x in a.plant_a)
    b = float(a.plant_b)
    return f"""
[plant]
order = 3
a = [{a0!r}, {a1!r}, {a2!r}]
b = {b!r}
b_law = "constant"

[controller]
gamma = 15.0
k0 = 2.7
b_sign = 1.0
observer_gains = [400.0, 60000.0, 4000000.0, 100000000.0]
u_max = 10.0

[reference]
kind = "paper"
amplitude = 0.005
w1 = 0.2
w2 = 0.5

[simulation]
ts = 0.001
duration = {duration!r}
substeps = 10
"""


@pytest.fixture(scope="session")
def constant_b(tmp_path_factory):
    """(Scenario, path of its TOML file)."""
    text = constant_b_toml()
    p = tmp_path_factory.mktemp("constant_b") / "constant-b.toml"
    p.write_text(text)
    return madrc.Scenario.load(p), p


def read_json(path):
    with open(path) as f:
        return json.load(f)
