"""The FMUs under FMPy (an importer no one here wrote): both validate, the controller simulates,
and the closed loop of the two FMUs stepped at Ts through FMPy's API reproduces
`madrc simulate`."""
import os
import shutil
import subprocess

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    defaultCallbacks,
)
from fmpy.validation import validate_fmu  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", "..", ".."))


def madrc_bin():
    b = os.environ.get("MADRC_BIN") or os.path.join(ROOT, "target", "release", "madrc")
    if not os.path.exists(b):
        pytest.fail(f"the madrc command line is needed at {b} (cargo build --release)")
    return b


def run(*args):
    p = subprocess.run([madrc_bin(), *map(str, args)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return p


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmu")
    shown = run("scenario", "show", "paper").stdout
    scenario = d / "paper-10s.toml"
    scenario.write_text(shown.replace("duration = 60.0", "duration = 10.0"))
    run("fmu", scenario, "--out", d / "controller.fmu")
    run("fmu", scenario, "--plant", "--out", d / "plant.fmu")
    run("simulate", scenario, "--out", d / "sim")
    return d, scenario


def test_both_fmus_validate(fmus):
    d, _ = fmus
    assert validate_fmu(str(d / "controller.fmu")) == []
    assert validate_fmu(str(d / "plant.fmu")) == []
    md = fmpy.read_model_description(str(d / "controller.fmu"))
    names = {v.name: v for v in md.modelVariables}
    assert {"y", "y_ref", "u", "z", "z_hat", "omega_hat", "gamma", "k0", "L1", "L4"} <= set(names)
    assert names["u"].causality == "output" and names["y"].causality == "input"
    assert names["gamma"].causality == "parameter" and names["gamma"].unit == "rad/s"
    assert md.coSimulation.modelIdentifier == "madrc_controller"


def test_simulate_fmu_runs_the_controller(fmus):
    d, _ = fmus
    # A constant measurement 1 mm above a zero reference: the controller drives u negative.
    r = fmpy.simulate_fmu(
        str(d / "controller.fmu"), stop_time=0.5, output_interval=1e-3,
        start_values={"y": 1e-3, "k0": 3.0},
    )
    assert len(r) == 501
    assert r["u"][-1] < 0 and np.all(np.isfinite(r["u"]))


def _slave(path, name, guid=None, messages=None):
    """An FMPy slave of the FMU at `path`, instantiated (not initialised); with `messages`, the
    FMU's log goes there as (status, text)."""
    md = fmpy.read_model_description(path)
    unzipped = fmpy.extract(path)
    fmu = FMU2Slave(guid=guid or md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    callbacks = None
    if messages is not None:
        def logger(env, name, status, category, message):
            messages.append((status, message.decode()))

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        fmu._madrc_callbacks = callbacks  # kept alive as long as the slave
    try:
        fmu.instantiate(loggingOn=messages is not None, callbacks=callbacks)
    except Exception:
        shutil.rmtree(unzipped, ignore_errors=True)
        raise
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr, unzipped


def _instantiate(path, name, messages=None):
    fmu, vr, unzipped = _slave(path, name, messages=messages)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, vr, unzipped


def test_closed_loop_of_the_two_fmus_reproduces_madrc_simulate(fmus):
    d, _ = fmus
    want = np.loadtxt(d / "sim" / "trajectory.csv", delimiter=",", skiprows=1)
    ctrl, cv, u1 = _instantiate(str(d / "controller.fmu"), "controller")
    plant, pv, u2 = _instantiate(str(d / "plant.fmu"), "plant")
    ts = 1e-3
    ys, us = [], []
    try:
        for k in range(len(want)):
            t = k * ts
            y = plant.getReal([pv["y"]])[0]
            ctrl.setReal([cv["y"], cv["y_ref"]], [y, want[k, 2]])
            ctrl.doStep(t, ts)
            u = ctrl.getReal([cv["u"]])[0]
            plant.setReal([pv["u"]], [u])
            plant.doStep(t, ts)
            ys.append(y)
            us.append(u)
    finally:
        for f, u in ((ctrl, u1), (plant, u2)):
            f.terminate()
            f.freeInstance()
            shutil.rmtree(u, ignore_errors=True)
    ys, us = np.array(ys), np.array(us)
    assert np.max(np.abs(ys - want[:, 1])) < 1e-9  # [m]
    assert np.max(np.abs(us - want[:, 4])) < 1e-9  # [V]
    assert np.max(np.abs(ys)) > 4e-3


def test_a_step_that_is_not_a_multiple_of_ts_is_an_error(fmus):
    d, _ = fmus
    messages = []
    ctrl, cv, u = _instantiate(str(d / "controller.fmu"), "c", messages=messages)
    try:
        with pytest.raises(FMICallException):
            ctrl.doStep(0.0, 1.5e-3)
        assert any(st == 3 and "multiple of Ts" in m for st, m in messages), messages
    finally:
        ctrl.freeInstance()
        shutil.rmtree(u, ignore_errors=True)
    # Two samples at once are fine.
    ctrl, cv, u = _instantiate(str(d / "controller.fmu"), "c2")
    try:
        ctrl.doStep(0.0, 2e-3)
    finally:
        ctrl.terminate()
        ctrl.freeInstance()
        shutil.rmtree(u, ignore_errors=True)


def test_an_invalid_parameter_is_refused_at_initialisation(fmus):
    d, _ = fmus
    messages = []
    fmu, vr, unzipped = _slave(str(d / "controller.fmu"), "bad", messages=messages)
    fmu.setReal([vr["gamma"]], [-1.0])
    fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    assert any(st == 3 and "gamma" in m for st, m in messages), messages
    fmu.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)


def test_wrong_guid_is_refused(fmus):
    d, _ = fmus
    messages = []
    with pytest.raises(Exception, match="(?i)instantiate"):
        _slave(str(d / "controller.fmu"), "g", guid="{00000000-0000-0000-0000-000000000000}",
               messages=messages)
    assert any("fmuGUID" in m for _, m in messages), messages
