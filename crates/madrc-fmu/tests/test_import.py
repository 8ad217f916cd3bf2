"""Plants given as FMUs ([plant.fmu]): madrc's own exported plant round-trips exactly; a plant
written in Python and packaged with pythonfmu (an FMU madrc did not write) gives the built-in
plant's loop; simulate, compare, sweep and montecarlo run on it; every failure class has its
message."""
import csv
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile

import numpy as np
import pytest

from test_fmu import madrc_bin, run

HERE = os.path.dirname(os.path.abspath(__file__))
pytest.importorskip("pythonfmu")


def libpython():
    """pythonfmu's binary calls into libpython without linking it: a host that is not Python
    preloads it (as an FMI tool does for pythonfmu FMUs)."""
    return os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME"))


def madrc(*args, preload=False, check=True):
    env = dict(os.environ)
    if preload:
        env["LD_PRELOAD"] = libpython()
    p = subprocess.run([madrc_bin(), *map(str, args)], capture_output=True, text=True, env=env)
    if check:
        assert p.returncode == 0, p.stderr
    return p


def traj(d):
    return np.loadtxt(os.path.join(d, "trajectory.csv"), delimiter=",", skiprows=1)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("import")
    # RK4 x 10, the scheme the Python plant (eha_plant.py) integrates with.
    shown = "".join(
        line
        for line in run("scenario", "show", "paper")
        .stdout.replace("duration = 60.0", "duration = 2.0")
        .splitlines(keepends=True)
        if not line.startswith("tolerance = ")
    )
    assert "tolerance" not in shown
    (d / "builtin.toml").write_text(shown)
    run("fmu", d / "builtin.toml", "--plant", "--out", d / "madrc-plant.fmu")
    subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", os.path.join(HERE, "eha_plant.py"),
         "-d", str(d)], check=True, capture_output=True,
    )
    assert (d / "EhaPlant.fmu").exists()

    def with_fmu(name, path, extra="", state='["x0", "x1", "x2"]'):
        text = shown.replace(
            "[plant.dead_zone]",
            f'[plant.fmu]\npath = "{path}"\nstate = {state}\n{extra}\n[plant.dead_zone]',
        )
        (d / name).write_text(text)
        return d / name

    with_fmu("own.toml", "madrc-plant.fmu")
    with_fmu("python.toml", "EhaPlant.fmu", state='["y", "v", "a"]')
    madrc("simulate", d / "builtin.toml", "--out", d / "builtin")
    return d, with_fmu


def test_madrcs_own_plant_fmu_round_trips(work):
    d, _ = work
    madrc("simulate", d / "own.toml", "--out", d / "own")
    a, b = traj(d / "builtin"), traj(d / "own")
    assert np.max(np.abs(a[:, 1] - b[:, 1])) <= 1e-9  # [m]; measured: 0 (the same code)
    assert np.array_equal(a, b)


def test_a_pythonfmu_plant_gives_the_built_in_loop(work):
    """The same equations and RK4 (10 substeps per 1 ms) written in Python: the difference is
    floating-point order only, measured 5e-17 m, far inside the 1e-9 m asked for."""
    d, _ = work
    madrc("simulate", d / "python.toml", "--out", d / "python", preload=True)
    a, b = traj(d / "builtin"), traj(d / "python")
    assert np.max(np.abs(a[:, 1] - b[:, 1])) < 1e-9
    assert np.max(np.abs(a[:, 4] - b[:, 4])) < 1e-9
    assert np.max(np.abs(b[:, 1])) > 1e-3


def test_compare_sweep_and_montecarlo_run_on_the_fmu(work):
    d, with_fmu = work
    want = json.loads(madrc("compare", d / "builtin.toml", "--json", "--out", d / "c0").stdout)
    got = json.loads(madrc("compare", d / "own.toml", "--json", "--out", d / "c1").stdout)
    assert [r["metrics"] for r in got["rows"]] == [r["metrics"] for r in want["rows"]]
    # A sweep over a parameter of the FMU, and one over the controller.
    madrc("sweep", d / "python.toml", "--param", "fmu.mass=200:300:3", "--out", d / "s",
          preload=True)
    rows = list(csv.reader(open(d / "s" / "sweep.csv")))
    assert len(rows) == 4 and len({r[1] for r in rows[1:]}) == 3
    # Monte Carlo over the FMU's mass: the draws are in runs.csv and move the error.
    mc = with_fmu("python-mc.toml", "EhaPlant.fmu", state='["y", "v", "a"]')
    mc.write_text(mc.read_text() + "\n[uncertainty.fmu]\nmass = { lo = 150.0, hi = 400.0 }\n")
    madrc("montecarlo", mc, "--runs", 3, "--seed", 2, "--out", d / "mc", preload=True)
    rows = list(csv.reader(open(d / "mc" / "runs.csv")))
    col = rows[0].index("fmu.mass [FMU units]")
    masses = [float(r[col]) for r in rows[1:]]
    assert len(masses) == 3 and all(150 <= m <= 400 for m in masses)
    rms = [float(r[rows[0].index("rms_error [m]")]) for r in rows[1:]]
    assert len(set(rms)) == 3


def _rezip(src, dst, drop=(), replace=None):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if any(item.filename.startswith(p) for p in drop):
                continue
            data = zin.read(item.filename)
            if replace and item.filename == "modelDescription.xml":
                data = replace(data.decode()).encode()
            zout.writestr(item, data)


def test_every_failure_has_its_message(work):
    d, with_fmu = work
    cases = []
    cases.append((with_fmu("missing.toml", "nowhere.fmu"), "nowhere.fmu", "no such file"))
    _rezip(d / "madrc-plant.fmu", d / "me.fmu", replace=lambda x: x.replace(
        "<CoSimulation modelIdentifier", "<ModelExchange modelIdentifier"))
    cases.append((with_fmu("me.toml", "me.fmu"), "me.fmu", "model-exchange FMU"))
    _rezip(d / "madrc-plant.fmu", d / "nobin.fmu", drop=("binaries/linux64/",))
    cases.append((with_fmu("nobin.toml", "nobin.fmu"), "nobin.fmu",
                  "binaries/linux64/madrc_plant.so is not in the FMU"))
    cases.append((with_fmu("badvar.toml", "madrc-plant.fmu", state='["x0", "speed"]'),
                  "madrc-plant.fmu", 'plant.fmu.state = "speed": no such Real variable'))
    bad_input = with_fmu("badin.toml", "madrc-plant.fmu", extra='input = "valve"')
    cases.append((bad_input, "madrc-plant.fmu", 'plant.fmu.input = "valve"'))
    for path, name, msg in cases:
        p = madrc("simulate", path, "--out", d / "x", check=False)
        assert p.returncode == 2, (path, p.stderr)
        assert name in p.stderr and msg in p.stderr, p.stderr
        assert "field `plant.fmu`" in p.stderr
        assert "panicked" not in p.stderr


def test_an_fmu_that_fails_during_a_step_keeps_what_was_simulated(work):
    d, with_fmu = work
    path = with_fmu("fails.toml", "EhaPlant.fmu", extra="start = { fail_at = 0.5 }",
                    state='["y", "v", "a"]')
    p = madrc("simulate", path, "--out", d / "fails", preload=True, check=False)
    assert p.returncode == 1, p.stderr
    assert "the plant failed at t = 0.5 s" in p.stderr and "fmi2DoStep" in p.stderr, p.stderr
    assert "diverged" not in p.stderr, p.stderr
    assert "deliberate failure" in p.stderr, p.stderr
    kept = traj(d / "fails")
    assert len(kept) == 501 and kept[-1, 0] == pytest.approx(0.5)
    assert json.load(open(d / "fails" / "failure.json"))["samples"] == 501


def test_uncertainty_that_would_not_reach_the_fmu_is_refused(work):
    """An interval of b cannot reach an FMU: the Monte Carlo refuses it, from the command line
    and from Python alike (one check in the library)."""
    d, with_fmu = work
    path = with_fmu("mc-b.toml", "madrc-plant.fmu")
    path.write_text(path.read_text() + "\n[uncertainty]\nb = { lo = 50.0, hi = 150.0 }\n")
    p = madrc("montecarlo", path, "--runs", 2, "--out", d / "mcb", check=False)
    assert p.returncode == 2 and "uncertainty.b: not with [plant.fmu]" in p.stderr, p.stderr
    madrc_py = pytest.importorskip("madrc")
    with pytest.raises(madrc_py.ScenarioError, match=r"uncertainty\.b: not with \[plant\.fmu\]"):
        madrc_py.montecarlo(madrc_py.Scenario.load(path), runs=2)


def test_extracted_fmus_are_removed_at_exit(work, tmp_path):
    """The folders an FMU is extracted to go when the process does: the command line's and a
    Python interpreter's."""
    d, _ = work
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp))
    p = subprocess.run([madrc_bin(), "simulate", d / "own.toml", "--out", d / "own-tmp"],
                       capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    code = ("import madrc, os, glob; s = madrc.Scenario.load(%r); madrc.simulate(s, record=False);"
            "print(len(glob.glob(os.path.join(%r, 'madrc-fmu-*'))))" % (str(d / "own.toml"), str(tmp)))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "1"  # extracted while it runs
    assert list(tmp.iterdir()) == []


@pytest.mark.parametrize("scenario", ["own.toml", "python.toml"])
def test_the_ssp_of_a_scenario_with_its_own_plant_fmu_carries_that_fmu(work, scenario):
    """`madrc fmu S --ssp` of a `[plant.fmu]` scenario: the SSP holds the user's FMU (madrc's own
    exported plant, or the pythonfmu plant) as its plant, and FMPy's SSP simulation of it
    reproduces the built-in loop."""
    from test_fmu import _ssp_y
    d, _ = work
    out = d / f"{scenario}.ssp"
    madrc("fmu", d / scenario, "--ssp", out, preload=True)
    with zipfile.ZipFile(out) as z:
        fmu = z.read("resources/plant.fmu")
        ssd = z.read("SystemStructure.ssd").decode()
    source = "madrc-plant.fmu" if scenario == "own.toml" else "EhaPlant.fmu"
    assert fmu == (d / source).read_bytes()
    assert 'startElement="plant" startConnector="y"' in ssd
    want = traj(d / "builtin")
    y = _ssp_y(out, 2.0, 1e-3)
    n = min(len(y), len(want) - 1)
    assert n >= 1999 and np.max(np.abs(y[:n] - want[1:n + 1, 1])) < 1e-9
