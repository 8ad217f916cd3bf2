"""The FMUs under FMPy (an importer no one here wrote): both validate, the controller simulates,
and the closed loop of the two FMUs stepped at Ts through FMPy's API reproduces
`madrc simulate`."""
import os
import shutil
import subprocess
import sys
import zipfile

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
from fmpy.fmi3 import FMU3Slave  # noqa: E402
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


def _with_controller(shown, section):
    """The scenario text `shown` with its [controller] table replaced by `section`."""
    head, rest = shown.split("[controller]\n", 1)
    tail = rest[rest.index("\n["):] if "\n[" in rest else ""
    return head + "[controller]\n" + section + tail


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmu")
    shown = run("scenario", "show", "paper").stdout
    scenario = d / "paper-10s.toml"
    # The plant FMU does not see the reference, so it holds the absolute tolerance alone
    # (docs/FMI.md); simulate is asked the same, for a loop its own to the bit.
    shown = shown.replace("duration = 60.0", "duration = 10.0")
    scenario.write_text(shown.replace("\n[measurement]", "relative_tolerance = 0.0\n\n[measurement]", 1))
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
    # No path in the model's name.
    assert md.modelName == "madrc_controller_paper_10s"


def test_every_variable_has_a_unit_and_the_dependencies_are_declared(fmus):
    d, _ = fmus
    for f in ("controller.fmu", "plant.fmu"):
        md = fmpy.read_model_description(str(d / f))
        defined = {u.name for u in md.unitDefinitions}
        for v in md.modelVariables:
            assert v.unit is not None and v.unit in defined, (f, v.name)
    ctrl = fmpy.read_model_description(str(d / "controller.fmu"))
    units = {v.name: v.unit for v in ctrl.modelVariables}
    assert units["omega_hat"] == "V/s3" and units["L2"] == "1/s2" and units["k0"] == "1"
    deps = {o.variable.name: sorted(v.name for v in o.dependencies) for o in ctrl.outputs}
    assert deps == {n: ["y", "y_ref"] for n in ("u", "z", "z_hat", "omega_hat")}
    plant = fmpy.read_model_description(str(d / "plant.fmu"))
    assert {o.variable.name: o.dependencies for o in plant.outputs} == {
        n: [] for n in ("y", "x0", "x1", "x2")
    }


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
    """An FMPy slave of the FMU at `path` (FMI 2.0 or 3.0), instantiated (not initialised);
    with `messages`, the FMU's log goes there as (status, text). An FMI 3.0 slave gets
    `getReal` / `setReal` as names of its `getFloat64` / `setFloat64`."""
    md = fmpy.read_model_description(path)
    unzipped = fmpy.extract(path)
    if md.fmiVersion == "3.0":
        fmu = FMU3Slave(guid=guid or md.guid, unzipDirectory=unzipped,
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        log = None
        if messages is not None:
            def log(env, status, category, message):
                messages.append((status, message.decode()))
        try:
            fmu.instantiate(loggingOn=messages is not None, logMessage=log)
        except Exception:
            shutil.rmtree(unzipped, ignore_errors=True)
            raise
        fmu.getReal, fmu.setReal = fmu.getFloat64, fmu.setFloat64
        fmu.setupExperiment = lambda startTime: setattr(fmu, "_madrc_start", startTime)
        enter = fmu.enterInitializationMode
        fmu.enterInitializationMode = lambda: enter(startTime=getattr(fmu, "_madrc_start", 0.0))
        return fmu, {v.name: v.valueReference for v in md.modelVariables}, unzipped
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


def _free(*slaves):
    for f, u in slaves:
        try:
            f.terminate()
        finally:
            f.freeInstance()
            shutil.rmtree(u, ignore_errors=True)


def jacobi(fmus, connections, table, stop, h, record=()):
    """A Jacobi master as fixed-step masters (OMSimulator's) run a loop: at each communication
    point the outputs are exchanged in the order their declared dependencies allow (an output
    is read only once the inputs it depends on are set), then every FMU steps from the same t;
    the clock accumulates h and the last step is cut to the stop time.

    fmus: name -> path; connections: (from, output, to, input); table: (to, input) -> function
    of t giving the value the master sets (the reference); record: (fmu, output) read too.
    Returns the times and, per communication point, every connected or recorded output's
    value."""
    slaves, deps = {}, {}
    for name, path in fmus.items():
        md = fmpy.read_model_description(path)
        slave, vr, unzipped = _instantiate(path, name)
        slaves[name] = (slave, vr, unzipped)
        deps[name] = {o.variable.name: {v.name for v in o.dependencies} for o in md.outputs}
    times, rows = [], []
    t = 0.0
    try:
        while True:
            done = set()
            for (to, inp), f in table.items():
                slaves[to][0].setReal([slaves[to][1][inp]], [f(t)])
                done.add((to, inp))
            row, pending = {}, list(connections)
            while pending:
                ready = [c for c in pending
                         if all((c[0], i) in done for i in deps[c[0]][c[1]])]
                assert ready, f"an algebraic loop among {pending}"
                for src, out, to, inp in ready:
                    s, v, _ = slaves[src]
                    value = s.getReal([v[out]])[0]
                    slaves[to][0].setReal([slaves[to][1][inp]], [value])
                    row[(src, out)] = value
                    done.add((to, inp))
                    pending.remove((src, out, to, inp))
            for src, out in record:
                row[(src, out)] = slaves[src][0].getReal([slaves[src][1][out]])[0]
            times.append(t)
            rows.append(row)
            if t >= stop:
                break
            step = min(h, stop - t)
            for s, _, _ in slaves.values():
                s.doStep(t, step)
            t += step
    finally:
        _free(*[(s, u) for s, _, u in slaves.values()])
    return np.array(times), rows


LOOP = [("plant", "y", "controller", "y"), ("controller", "u", "plant", "u")]


def _reference(want, ts):
    return lambda t: want[min(int(round(t / ts)), len(want) - 1), 2]


def _compare_loop(want, times, rows, ts):
    k = np.rint(times / ts).astype(int)
    keep = k < len(want)
    ys = np.array([r[("plant", "y")] for r in rows])[keep]
    us = np.array([r[("controller", "u")] for r in rows])[keep]
    return np.max(np.abs(ys - want[k[keep], 1])), np.max(np.abs(us - want[k[keep], 4]))


def test_a_jacobi_master_with_an_accumulated_clock_reproduces_madrc_simulate(fmus):
    d, _ = fmus
    want = np.loadtxt(d / "sim" / "trajectory.csv", delimiter=",", skiprows=1)
    ts = 1e-3
    times, rows = jacobi(
        {"controller": str(d / "controller.fmu"), "plant": str(d / "plant.fmu")},
        LOOP, {("controller", "y_ref"): _reference(want, ts)}, stop=10.0, h=ts)
    # The accumulated clock misses 10 s and its last step is a sliver, as in OMSimulator.
    assert times[-2] != 10.0 and 0 < times[-1] - times[-2] < 1e-9 and times[-1] == 10.0
    dy, du = _compare_loop(want, times, rows, ts)
    assert dy < 1e-9 and du < 1e-9  # [m], [V]
    assert np.max(np.abs(want[:, 1])) > 4e-3


def test_with_the_relative_tolerance_the_plant_fmu_keeps_to_the_absolute_one(fmus, tmp_path):
    # The shipped paper scenario (relative_tolerance = 1e-6 of the RMS error): simulate may
    # loosen its tolerance where that share is larger, the plant FMU keeps 3e-11 m; both loops
    # stay within that tolerance of each other (measured 6.2e-13 m on these 10 s).
    d, scenario = fmus
    shown = scenario.read_text().replace("relative_tolerance = 0.0\n", "")
    assert "relative_tolerance" not in shown and "tolerance = 0.00000000003" in shown
    s = tmp_path / "paper-relative.toml"
    s.write_text(shown)
    run("fmu", s, "--plant", "--out", tmp_path / "plant.fmu")
    run("simulate", s, "--out", tmp_path / "sim")
    want = np.loadtxt(tmp_path / "sim" / "trajectory.csv", delimiter=",", skiprows=1)
    times, rows = jacobi(
        {"controller": str(d / "controller.fmu"), "plant": str(tmp_path / "plant.fmu")},
        LOOP, {("controller", "y_ref"): _reference(want, 1e-3)}, stop=10.0, h=1e-3)
    dy, du = _compare_loop(want, times, rows, 1e-3)
    assert dy < 3e-11 and du < 1e-7  # [m], [V]


@pytest.mark.parametrize("stop", [1.0, 2.0, 3.7, 0.0125])
def test_any_stop_time_ends_without_error(fmus, stop):
    d, _ = fmus
    want = np.loadtxt(d / "sim" / "trajectory.csv", delimiter=",", skiprows=1)
    times, rows = jacobi(
        {"controller": str(d / "controller.fmu"), "plant": str(d / "plant.fmu")},
        LOOP, {("controller", "y_ref"): _reference(want, 1e-3)}, stop=stop, h=1e-3)
    assert times[-1] == stop
    dy, _ = _compare_loop(want, times, rows, 1e-3)
    assert dy < 1e-9


def test_finer_and_coarser_communication_steps_run_the_sampled_loop(fmus):
    """Steps of Ts/4 hold u between samples (the loop is madrc's, the plant integrated in
    quarters); steps of 2.5 Ts run the samples they cross on held inputs (a slower loop)."""
    d, _ = fmus
    want = np.loadtxt(d / "sim" / "trajectory.csv", delimiter=",", skiprows=1)
    fm = {"controller": str(d / "controller.fmu"), "plant": str(d / "plant.fmu")}
    ref = {("controller", "y_ref"): _reference(want, 1e-3)}
    times, rows = jacobi(fm, LOOP, ref, stop=2.0, h=2.5e-4)
    us = np.array([r[("controller", "u")] for r in rows])
    on = np.abs(times / 1e-3 - np.rint(times / 1e-3)) < 1e-6
    # u changes only at sample instants.
    changed = np.nonzero(np.diff(us))[0] + 1
    assert on[changed].all()
    dy, du = _compare_loop(want, times[on], [r for r, o in zip(rows, on) if o], 1e-3)
    assert dy < 1e-7 and du < 1e-4
    times, rows = jacobi(fm, LOOP, ref, stop=2.0, h=2.5e-3)
    ys = np.array([r[("plant", "y")] for r in rows])
    assert np.all(np.isfinite(ys)) and np.max(np.abs(ys)) > 1e-3


def test_the_controller_reads_its_inputs_when_u_is_read(fmus):
    """Direct feedthrough: at a sample instant the outputs follow y as soon as y is set (here z;
    the modified ADRC's u(k) integrates u_dot of the samples before k, so it does not move)."""
    d, _ = fmus
    ctrl, cv, u1 = _instantiate(str(d / "controller.fmu"), "c")
    try:
        for k in range(3):
            ctrl.setReal([cv["y"]], [1e-3])
            ctrl.doStep(k * 1e-3, 1e-3)
        ctrl.setReal([cv["y"]], [0.0])
        u0, z0 = ctrl.getReal([cv["u"], cv["z"]])
        ctrl.setReal([cv["y"]], [1e-3])
        u_moved, z_moved = ctrl.getReal([cv["u"], cv["z"]])
        assert z_moved != z0
        ctrl.doStep(3e-3, 5e-4)  # half a sample: outputs held, no new sample reached
        ctrl.setReal([cv["y"]], [2e-3])
        assert ctrl.getReal([cv["u"], cv["z"]]) == [u_moved, z_moved]
    finally:
        _free((ctrl, u1))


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


def _paper_derivative(t, k, amplitude=0.005, w1=0.2, w2=0.5):
    """The k-th derivative of the paper's reference y* = A sin(w1 t) cos(w2 t) (Leibniz)."""
    from math import comb, cos, pi, sin
    t = round(t / 1e-3) * 1e-3  # the sample instant, as the FMU takes it
    return amplitude * sum(comb(k, j) * w1**j * sin(w1 * t + j * pi / 2)
                           * w2**(k - j) * cos(w2 * t + (k - j) * pi / 2) for j in range(k + 1))


FAMILIES = {
    "ladrc": 'family = "ladrc"\nwc = 12.0\nwo = 60.0\nb0 = 100.0\nu_max = 10.0\nu_min = -10.0\n',
    "pid": 'family = "pid"\nkp = 400.0\nki = 2000.0\nkd = 2.0\nn = 10.0\nu_max = 10.0\nu_min = -10.0\n',
}


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_the_controller_fmu_of_every_family_reproduces_madrc_simulate(tmp_path, family):
    shown = run("scenario", "show", "paper").stdout.replace("duration = 60.0", "duration = 3.0")
    scenario = tmp_path / f"paper-{family}.toml"
    scenario.write_text(_with_controller(shown, FAMILIES[family]))
    run("fmu", scenario, "--out", tmp_path / "controller.fmu")
    run("fmu", scenario, "--plant", "--out", tmp_path / "plant.fmu")
    run("simulate", scenario, "--out", tmp_path / "sim")
    assert validate_fmu(str(tmp_path / "controller.fmu")) == []
    md = fmpy.read_model_description(str(tmp_path / "controller.fmu"))
    names = {v.name for v in md.modelVariables}
    gains = {"ladrc": {"wc", "wo", "b0"}, "pid": {"kp", "ki", "kd", "n"}}[family]
    assert gains <= names and "gamma" not in names
    want = np.loadtxt(tmp_path / "sim" / "trajectory.csv", delimiter=",", skiprows=1)
    table = {("controller", "y_ref"): _reference(want, 1e-3)}
    derivs = sorted(v.name for v in md.modelVariables if v.name.startswith("y_ref_d"))
    assert len(derivs) == (3 if family == "ladrc" else 0)  # LADRC's feed-forward reads them
    for i, name in enumerate(derivs, start=1):
        table[("controller", name)] = lambda t, i=i: _paper_derivative(t, i)
    times, rows = jacobi(
        {"controller": str(tmp_path / "controller.fmu"), "plant": str(tmp_path / "plant.fmu")},
        LOOP, table, stop=3.0, h=1e-3)
    dy, du = _compare_loop(want, times, rows, 1e-3)
    assert dy < 1e-9 and du < 1e-9
    assert np.max(np.abs(want[:, 1])) > 1e-3  # the loop tracks


def _valve_loop(tmp_path, name, duration):
    with open(os.path.join(ROOT, "scenarios", name)) as f:
        shown = f.read()
    scenario = tmp_path / name
    text = shown.split("duration = ", 1)
    scenario.write_text(text[0] + f"duration = {duration}" + text[1][text[1].index("\n"):])
    run("fmu", scenario, "--out", tmp_path / "controller.fmu")
    run("fmu", scenario, "--plant", "--out", tmp_path / "plant.fmu")
    run("simulate", scenario, "--out", tmp_path / "sim")
    assert validate_fmu(str(tmp_path / "plant.fmu")) == []
    with open(tmp_path / "sim" / "trajectory.csv") as f:
        header = f.readline().strip().split(",")
    want = np.loadtxt(tmp_path / "sim" / "trajectory.csv", delimiter=",", skiprows=1)
    return scenario, header, want


@pytest.mark.parametrize("name,duration,ts,tol", [
    ("valve-cylinder.toml", 0.5, 1e-3, 1e-8),
    ("hopsan-position-servo.toml", 0.4, 1e-4, 1e-6),
])
def test_the_valve_cylinder_plant_fmu_runs_the_loop_of_madrc_simulate(
        tmp_path, name, duration, ts, tol):
    """The valve-cylinder as a plant FMU: its stiff solver restarts at every communication point,
    so the loop agrees with simulate's one solver run to the scenario's position tolerance
    (`simulation.tolerance`), not to the bit (measured 4.7e-9 m of 1e-8 m; 5.0e-8 m of 1e-6 m for
    the Hopsan servo, a PI controller FMU with a pump and relief-valve supply and a chamber that
    cavitates and refills)."""
    scenario, header, want = _valve_loop(tmp_path, name, duration)
    md = fmpy.read_model_description(str(tmp_path / "plant.fmu"))
    outs = [o.variable.name for o in md.outputs]
    assert outs[:5] == ["y", "v", "p1", "p2", "x_v"]
    fm = {"controller": str(tmp_path / "controller.fmu"), "plant": str(tmp_path / "plant.fmu")}
    times, rows = jacobi(fm, LOOP, {("controller", "y_ref"): _reference(want, ts)},
                         stop=duration, h=ts, record=[("plant", "p1"), ("plant", "p2")])
    dy, du = _compare_loop(want, times, rows, ts)
    assert dy < tol, dy
    k = np.rint(times / ts).astype(int)
    keep = k < len(want)
    for p in ("p1", "p2"):
        col = header.index(f"{p} [Pa]")
        got = np.array([r[("plant", p)] for r in rows])[keep]
        # The chamber pressures agree to a part in 1e3 of the supply pressure.
        assert np.max(np.abs(got - want[k[keep], col])) < 2e4, p
    assert np.max(np.abs(want[:, 1] - want[0, 1])) > 4e-4  # the piston moves


@pytest.fixture(scope="module")
def fmus3(fmus):
    d, scenario = fmus
    run("fmu", scenario, "--fmi", "3", "--out", d / "controller3.fmu")
    run("fmu", scenario, "--fmi", "3", "--plant", "--out", d / "plant3.fmu")
    return d


def test_the_fmi3_fmus_validate_and_declare_what_the_fmi2_ones_do(fmus3):
    d = fmus3
    for kind in ("controller", "plant"):
        path = str(d / f"{kind}3.fmu")
        assert validate_fmu(path) == [], kind
        md = fmpy.read_model_description(path)
        assert md.fmiVersion == "3.0" and md.coSimulation is not None
        assert md.coSimulation.canHandleVariableCommunicationStepSize
        v2 = fmpy.read_model_description(str(d / f"{kind}.fmu"))
        names3 = {v.name: v for v in md.modelVariables}
        assert names3["time"].causality == "independent"
        for v in v2.modelVariables:
            w = names3[v.name]
            assert (w.causality, w.unit, w.type) == (v.causality, v.unit, "Float64"), v.name
        deps = {o.variable.name: sorted(x.name for x in o.dependencies) for o in md.outputs}
        want = {o.variable.name: sorted(x.name for x in o.dependencies) for o in v2.outputs}
        assert deps == want
    with zipfile.ZipFile(d / "plant3.fmu") as z:
        assert "binaries/x86_64-linux/madrc_plant.so" in z.namelist()


def test_the_fmi3_loop_reproduces_madrc_simulate(fmus3):
    d = fmus3
    want = np.loadtxt(d / "sim" / "trajectory.csv", delimiter=",", skiprows=1)
    times, rows = jacobi(
        {"controller": str(d / "controller3.fmu"), "plant": str(d / "plant3.fmu")},
        LOOP, {("controller", "y_ref"): _reference(want, 1e-3)}, stop=10.0, h=1e-3)
    assert times[-1] == 10.0
    dy, du = _compare_loop(want, times, rows, 1e-3)
    assert dy < 1e-9 and du < 1e-9


def test_fmpy_simulates_the_fmi3_controller(fmus3):
    d = fmus3
    r = fmpy.simulate_fmu(
        str(d / "controller3.fmu"), stop_time=0.5, output_interval=1e-3,
        start_values={"y": 1e-3, "k0": 3.0},
    )
    assert len(r) == 501
    assert r["u"][-1] < 0 and np.all(np.isfinite(r["u"]))


def test_the_fmi3_fmu_refuses_what_it_does_not_provide(fmus3):
    d = fmus3
    messages = []
    fmu, vr, unzipped = _slave(str(d / "controller3.fmu"), "c3", messages=messages)
    try:
        with pytest.raises(Exception):
            fmu.setReal([vr["time"]], [1.0])
        assert any("independent variable" in m for _, m in messages), messages
        with pytest.raises(Exception):
            fmu.getInt32([vr["y"]])
        assert any("Float64 variables only" in m for _, m in messages), messages
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    with pytest.raises(Exception):
        _slave(str(d / "controller3.fmu"), "g3", guid="{00000000-0000-0000-0000-000000000000}")


def test_a_second_checker_finds_the_fmus_compliant(fmus3):
    """fmu-manipulation-toolbox's `fmutool -check` (its schema and semantic checks of FMI 2.0 and
    3.0), beside FMPy's validation."""
    d = fmus3
    tool = os.path.join(os.path.dirname(sys.executable), "fmutool")
    if not os.path.exists(tool):
        pytest.fail(f"fmutool is needed at {tool} (crates/madrc-py/requirements-test.txt)")
    for f, version in [("controller.fmu", "2"), ("plant.fmu", "2"),
                       ("controller3.fmu", "3"), ("plant3.fmu", "3")]:
        p = subprocess.run([tool, "-input", str(d / f), "-check"], capture_output=True, text=True)
        out = p.stdout + p.stderr
        assert p.returncode == 0, out
        assert f"seems to be compliant with FMI-{version}.0" in out, out
        assert f"No semantic error against the FMI-{version} standard" in out, out


def _elf_sections(elf):
    """The section names of a 64-bit little-endian ELF file's bytes (its section header table
    and the string table it names)."""
    import struct
    assert elf[:4] == b"\x7fELF" and elf[4] == 2 and elf[5] == 1
    shoff, = struct.unpack_from("<Q", elf, 0x28)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", elf, 0x3A)

    def header(i):
        name, _, _, _, offset, size = struct.unpack_from("<IIQQQQ", elf, shoff + i * shentsize)
        return name, offset, size
    _, stroff, strsize = header(shstrndx)
    strings = elf[stroff:stroff + strsize]
    return [strings[n:strings.index(b"\0", n)].decode() for n, _, _ in map(header, range(shnum))]


def test_the_shipped_library_is_stripped_small_and_needs_glibc_2_17_at_most(fmus3):
    """The FMUs' shared library (tools/build-portable-fmu.sh: cargo-zigbuild against glibc 2.17):
    its highest GLIBC symbol version, no symbol table or debug info, a few MB."""
    if not os.environ.get("MADRC_FMU_BINARY"):
        pytest.fail("run with MADRC_FMU_BINARY=$(bash tools/build-portable-fmu.sh), as "
                    "tools/test-py-web.sh does")
    import re
    d = fmus3
    for f, inner in [("controller.fmu", "binaries/linux64/madrc_controller.so"),
                     ("plant3.fmu", "binaries/x86_64-linux/madrc_plant.so")]:
        with zipfile.ZipFile(d / f) as z:
            so = z.read(inner)
        versions = {tuple(map(int, m)) for m in re.findall(rb"GLIBC_(\d+)\.(\d+)", so)}
        assert versions and max(versions) <= (2, 17), sorted(versions)
        sections = _elf_sections(so)
        assert ".dynsym" in sections and ".symtab" not in sections, sections
        assert not any(n.startswith(".debug") for n in sections), sections
        assert len(so) < 5e6, len(so)
        assert so.count(b"fmi3DoStep") >= 1 and so.count(b"fmi2DoStep") >= 1


def _ssp_y(path, stop, ts):
    """plant.y of FMPy's SSP simulation (its own fixed-step Jacobi master: outputs read after
    each step, so row k holds y(t_(k+1)))."""
    from fmpy.ssp.ssd import read_ssd
    from fmpy.ssp.simulation import simulate_ssp
    ssd = read_ssd(str(path))  # validated against the SSP 1.0 schema
    assert {c.name for c in ssd.system.elements} == {"reference", "controller", "plant"}
    r = simulate_ssp(str(path), stop_time=stop, step_size=ts)
    return r["plant.y"]


def test_the_loop_as_an_ssp_runs_in_fmpy_as_madrc_simulate(fmus):
    """`madrc fmu --ssp`: reference, controller and plant FMUs connected in an SSP 1.0 file. FMPy
    reads outputs only after a step, which for the modified ADRC is exact (its u(k) does not
    depend on y(t_k))."""
    d, scenario = fmus
    run("fmu", scenario, "--ssp", d / "loop.ssp")
    with zipfile.ZipFile(d / "loop.ssp") as z:
        names = set(z.namelist())
        table = z.read("resources/reference.csv").decode().splitlines()
        ssd = z.read("SystemStructure.ssd").decode()
    # OMSimulator reads the system's kind and step from its vendor annotation (ignored by others).
    assert '<oms:FixedStepMaster description="oms-ma" stepSize="1e-3"' in ssd
    assert 'name="paper_10s"' in ssd
    assert {"SystemStructure.ssd", "resources/reference.fmu", "resources/controller.fmu",
            "resources/plant.fmu", "resources/reference.csv"} <= names
    want = np.loadtxt(d / "sim" / "trajectory.csv", delimiter=",", skiprows=1)
    # Every sample to the stop time (one row more than trajectory.csv, which ends before it).
    assert table[0] == "time,y_ref" and len(table) == len(want) + 2
    got = [float(r.split(",")[1]) for r in table[1:len(want) + 1]]
    assert np.allclose(got, want[:, 2], atol=1e-15)
    y = _ssp_y(d / "loop.ssp", 10.0, 1e-3)
    n = min(len(y), len(want) - 1)
    assert n >= 9999 and np.max(np.abs(y[:n] - want[1:n + 1, 1])) < 1e-9


def test_a_record_of_the_plant_fmu_under_fmpy_identifies_its_plant(tmp_path):
    """`madrc experiment`'s PRBS played on a plant FMU of known eq. (1) (a = 400, 20; b = 900)
    by FMPy, 1e-6 m of seeded noise on y: `madrc identify` holds the truth in its intervals."""
    a, b, ts = (400.0, 20.0), 900.0, 1e-3
    scenario = tmp_path / "second-order.toml"
    scenario.write_text(
        f"[plant]\norder = 2\na = [{a[0]}, {a[1]}]\nb = {b}\nb_law = \"constant\"\n\n"
        "[controller]\ngamma = 15.0\nk0 = 2.7\nw0 = 100.0\nb_sign = 1.0\nu_max = 10.0\nu_min = -10.0\n\n"
        "[reference]\nkind = \"paper\"\namplitude = 0.005\nw1 = 0.2\nw2 = 0.5\n\n"
        f"[simulation]\nts = {ts}\nduration = 8.0\n")
    run("fmu", scenario, "--plant", "--out", tmp_path / "plant.fmu")
    # +-0.1 V: y stays within 0.23 m, inside the plant's 1 m divergence bound.
    run("experiment", scenario, "--kind", "prbs", "--amplitude", "0.1", "--band", "1,60",
        "--duration", "8", "--out", tmp_path / "plan.csv")
    t, u = np.loadtxt(tmp_path / "plan.csv", delimiter=",", skiprows=1, unpack=True)
    times, rows = jacobi({"plant": str(tmp_path / "plant.fmu")}, [],
                         {("plant", "u"): lambda s: u[min(int(round(s / ts)), len(u) - 1)]},
                         stop=t[-1], h=ts, record=[("plant", "y")])
    y = np.array([r[("plant", "y")] for r in rows])[: len(u)]
    y = y + 1e-6 * np.random.default_rng(3).standard_normal(len(y))
    np.savetxt(tmp_path / "log.csv", np.column_stack([t, u, y]), delimiter=",",
               header="t [s],u [V],y [m]", comments="")
    import json
    fit = json.loads(run("identify", tmp_path / "log.csv", "--order", "2", "--json").stdout)
    for est, true in zip(fit["a"] + [fit["b"]], list(a) + [b]):
        lo, hi = est["interval"]
        assert lo <= true <= hi, (est, true)
        assert abs(est["value"] / true - 1) < 1e-3, (est, true)
