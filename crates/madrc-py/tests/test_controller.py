"""Controller: a loop written in Python reproduces `madrc simulate`; the discrete matrices give
python-control the poles `madrc.analyze` reports; state access and validation."""
import numpy as np
import pytest

import madrc


def _rk4_loop(ctrl, a, b, ts, substeps, y_ref):
    """The plant y''' = -a0 y - a1 y' - a2 y'' + b u by RK4 in plain Python, u held over each
    sample, the controller stepped at each sample: `madrc simulate`'s algorithm."""
    a0, a1, a2 = a
    x = [0.0, 0.0, 0.0]
    h = ts / substeps
    ys, us = [], []

    def f(x, u):
        return (x[1], x[2], -a0 * x[0] - a1 * x[1] - a2 * x[2] + b * u)

    for r in y_ref:
        y = x[0]
        u = ctrl.step(y, r)
        ys.append(y)
        us.append(u)
        for _ in range(substeps):
            k1 = f(x, u)
            k2 = f([x[i] + 0.5 * h * k1[i] for i in range(3)], u)
            k3 = f([x[i] + 0.5 * h * k2[i] for i in range(3)], u)
            k4 = f([x[i] + h * k3[i] for i in range(3)], u)
            x = [x[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(3)]
    return np.array(ys), np.array(us)


def test_python_loop_reproduces_madrc_simulate(cli, constant_b, tmp_path):
    s, path = constant_b
    cli("simulate", path, "--out", tmp_path)
    want = np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)
    rep = madrc.analyze(s)
    ctrl = madrc.Controller.from_scenario(s)
    y, u = _rk4_loop(ctrl, [float(v) for v in rep.plant_a], float(rep.plant_b), 1e-3, 10, want[:, 2])
    assert len(y) == 5000
    assert np.max(np.abs(y - want[:, 1])) < 1e-9  # [m]
    assert np.max(np.abs(y)) > 1e-3  # the loop really tracks a 5 mm reference
    assert np.max(np.abs(u - want[:, 4])) < 1e-6  # [V]


def _match_poles(got, want):
    """Pairs each wanted pole with a distinct nearest got pole; the worst relative distance."""
    got = list(got)
    worst = 0.0
    for w in want:
        j = int(np.argmin([abs(g - w) for g in got]))
        worst = max(worst, abs(got[j] - w) / abs(w))
        got.pop(j)
    return worst


def test_python_control_closed_loop_has_analyzes_poles(constant_b):
    control = pytest.importorskip("control")
    s, _ = constant_b
    rep = madrc.analyze(s)
    a0, a1, a2 = (float(v) for v in rep.plant_a)
    b = float(rep.plant_b)
    plant = control.ss(
        [[0, 1, 0], [0, 0, 1], [-a0, -a1, -a2]], [[0], [0], [b]], [[1, 0, 0]], [[0]]
    )
    ts = s.simulation.ts
    pd = control.c2d(plant, ts, "zoh")
    A, B, C, D = madrc.Controller.from_scenario(s).state_space()
    assert A.shape == (8, 8) and B.shape == (8, 2) and C.shape == (1, 8) and D.shape == (1, 2)
    kd = control.ss(A, B[:, :1], C, D[:, :1], ts)
    # u = K(y) drives the plant directly: positive feedback in python-control's convention.
    loop = control.feedback(pd, kd, sign=1)
    got = control.poles(loop)
    want = [complex(re, im) for re, im in rep.closed_loop_poles_sampled]
    assert len(got) == len(want) == 11
    assert _match_poles(got, want) < 1e-8
    assert max(abs(p) for p in got) < 1.0


def test_run_is_step_by_step_and_reset_restarts():
    c = madrc.Controller(3, 15.0, 2.7, 1.0, w0=200.0, ts=1e-3, u_max=10.0)
    rng = np.random.default_rng(3)
    y = 1e-3 * np.cumsum(rng.standard_normal(500))
    r = 5e-3 * np.sin(np.arange(500) * 1e-3)
    u_run = c.run(y, r)
    c.reset()
    u_step = np.array([c.step(a, b) for a, b in zip(y, r)])
    assert np.array_equal(u_run, u_step)
    c.reset()
    full = c.run(y, r, full=True)
    assert np.array_equal(full["u"], u_run)
    assert set(full) == {"u", "u_dot", "u_dot_law", "e", "z", "z_hat", "omega_hat", "limited"}
    assert np.allclose(full["e"], y - r, rtol=0, atol=1e-18)
    one = madrc.Controller(3, 15.0, 2.7, 1.0, w0=200.0, ts=1e-3, u_max=10.0).step_full(y[0], r[0])
    assert one["u"] == u_run[0] and one["measurement_ok"] is True


def test_state_round_trip_is_a_bumpless_transfer():
    a = madrc.Controller(3, 15.0, 2.7, 1.0, w0=200.0, ts=1e-3)
    y = 1e-3 * np.sin(np.arange(300) * 0.01)
    r = np.zeros(300)
    a.run(y[:150], r[:150])
    b = madrc.Controller(3, 15.0, 2.7, 1.0, w0=200.0, ts=1e-3)
    b.state = a.state
    assert np.array_equal(b.state, a.state) and len(a.state) == 8
    assert np.array_equal(a.run(y[150:], r[150:]), b.run(y[150:], r[150:]))
    assert a.state[-1] != 0.0  # the held command is part of the state
    with pytest.raises(ValueError, match=r"2 n \+ 2 = 8"):
        b.state = np.zeros(5)


def test_f32_agrees_with_f64_to_single_precision():
    y = 1e-3 * np.sin(np.arange(1000) * 0.01)
    r = np.zeros(1000)
    u64 = madrc.Controller(2, 10.0, 1.0, w0=100.0, ts=1e-3).run(y, r)
    c32 = madrc.Controller(2, 10.0, 1.0, w0=100.0, ts=1e-3, precision="f32")
    u32 = c32.run(y, r)
    assert c32.precision == "f32"
    assert not np.array_equal(u32, u64)
    assert np.max(np.abs(u32 - u64)) < 1e-4 * np.max(np.abs(u64))


def test_observer_gains_place_the_poles_at_w0():
    s = madrc.Scenario.paper()
    s.update({"controller.observer_gains": None, "controller.w0": 100.0})
    c = madrc.Controller(3, 15.0, 2.7, w0=100.0, ts=1e-3)
    assert np.array_equal(c.observer_gains, madrc.Controller.from_scenario(s).observer_gains)
    poles = madrc.analyze(s).observer_poles
    assert np.allclose(poles[:, 0], -100.0, rtol=1e-4) and np.allclose(poles[:, 1], 0, atol=1e-2)
    assert np.allclose(c.alpha, [15.0**3, 3 * 15.0**2, 45.0], rtol=1e-12)  # (s + gamma)^3


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(order=9, gamma=1.0, k0=1.0, w0=1.0, ts=1e-3), "order"),
        (dict(order=3, gamma=-1.0, k0=1.0, w0=1.0, ts=1e-3), "controller.gamma"),
        (dict(order=3, gamma=1.0, k0=0.0, w0=1.0, ts=1e-3), "controller.k0"),
        (dict(order=3, gamma=1.0, k0=1.0, b_sign=0.5, w0=1.0, ts=1e-3), "controller.b_sign"),
        (dict(order=3, gamma=1.0, k0=1.0, ts=1e-3), "controller.w0"),
        (dict(order=3, gamma=1.0, k0=1.0, observer_gains=[1.0], ts=1e-3), "controller.observer_gains"),
        (dict(order=3, gamma=1.0, k0=1.0, w0=1.0, ts=0.0), "ts"),
        (dict(order=3, gamma=1.0, k0=1.0, w0=1.0, ts=1e-3, u_max=-1.0), "controller.u_max"),
        (dict(order=3, gamma=1.0, k0=1.0, w0=1.0, ts=1e-3, discretization="tustin"), "discretization"),
        (dict(order=3, gamma=1.0, k0=1.0, w0=1.0, ts=1e-3, precision="f16"), "precision"),
    ],
)
def test_bad_arguments_name_the_field(kwargs, field):
    with pytest.raises(madrc.ScenarioError, match=f"`{field}`"):
        madrc.Controller(**kwargs)


def test_help_explains_every_argument_with_its_unit():
    doc = madrc.Controller.__doc__
    for arg, unit in [
        ("gamma", "[rad/s]"), ("w0", "[rad/s]"), ("ts", "[s]"), ("u_min", "[V]"),
        ("rate_max", "[V/s]"), ("k0", ""), ("b_sign", ""), ("observer_gains", ""),
        ("discretization", ""), ("precision", ""), ("order", ""),
    ]:
        line = next(l for l in doc.splitlines() if l.strip().startswith(arg))
        assert unit in line, (arg, line)


def test_nan_measurement_holds_the_command():
    c = madrc.Controller(3, 15.0, 2.7, w0=100.0, ts=1e-3)
    for k in range(50):
        c.step(1e-4 * k, 0.0)
    o = c.step_full(float("nan"), 0.0)
    assert o["measurement_ok"] is False and np.isfinite(o["u"])
    assert np.all(np.isfinite(c.state))


def test_python_control_closed_loop_of_a_pi_has_analyzes_poles(tmp_path):
    """`analyze` of a PID scenario against python-control: the paper's plant (b constant) under
    a PI, u(k) = kp e(k) + i(k), i(k+1) = i(k) + ki Ts e(k), closed in python-control, has the
    poles madrc reports (madrc's also hold the unused derivative filter and the stored y)."""
    control = pytest.importorskip("control")
    from conftest import constant_b_toml

    text = constant_b_toml()
    head, rest = text.split("[controller]\n", 1)
    kp, ki = 40.0, 200.0
    text = head + f'[controller]\nfamily = "pid"\nkp = {kp!r}\nki = {ki!r}\nkd = 0.0\n' + \
        rest[rest.index("\n["):]
    p = tmp_path / "pi.toml"
    p.write_text(text)
    s = madrc.Scenario.load(p)
    rep = madrc.analyze(s)
    assert rep.family == "pid"
    a0, a1, a2 = (float(v) for v in rep.plant_a)
    plant = control.ss(
        [[0, 1, 0], [0, 0, 1], [-a0, -a1, -a2]], [[0], [0], [float(rep.plant_b)]],
        [[1, 0, 0]], [[0]])
    ts = s.simulation.ts
    pd = control.c2d(plant, ts, "zoh")
    pi = control.tf([kp, ki * ts - kp], [1, -1], ts)
    loop = control.feedback(pd, pi)
    got = np.array([complex(re, im) for re, im in rep.closed_loop_poles_sampled])
    for z in loop.poles():
        assert np.min(np.abs(got - z)) < 1e-6 * max(1.0, abs(z)), (z, got)
    assert rep.stable_sampled == bool(np.all(np.abs(loop.poles()) < 1))
