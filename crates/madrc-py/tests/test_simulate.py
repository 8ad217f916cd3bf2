"""simulate: the command line's numbers, to the last digit."""
import pathlib
import threading
import time

import numpy as np
import pytest

import madrc
from conftest import read_json

SCENARIOS = pathlib.Path(__file__).resolve().parents[3] / "scenarios"

METRICS = [
    "rms_error", "max_abs_error", "rms_error_second_half", "max_abs_error_second_half", "iae",
    "itae", "max_abs_u", "total_variation_u", "steps", "ts", "duration", "integrator",
    "observer_gains", "units",
]


@pytest.fixture(scope="module")
def paper_cli(cli, tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    cli("simulate", "--out", out)
    return out


def test_summary_equals_the_command_lines(paper_cli):
    want = read_json(paper_cli / "summary.json")
    got = madrc.simulate(madrc.Scenario.paper()).summary
    for k in METRICS:
        assert got[k] == want[k], k
    assert got["scenario"] == want["scenario"] == "built-in paper scenario"


def test_trajectory_equals_the_command_lines_csv(paper_cli):
    want = np.loadtxt(paper_cli / "trajectory.csv", delimiter=",", skiprows=1)
    r = madrc.simulate(madrc.Scenario.paper())
    for j, name in enumerate(madrc.SimulationResult.units):
        assert np.array_equal(getattr(r, name), want[:, j]), name
    assert len(r.t) == 60000


def test_record_false_gives_the_same_summary():
    s = madrc.Scenario.paper()
    s.simulation.duration = 3.0
    a, b = madrc.simulate(s), madrc.simulate(s, record=False)
    assert len(b.t) == 0 and len(a.t) == 3000
    assert a.summary["rms_error"] == b.summary["rms_error"]


def test_divergence_raises_with_time_state_and_partial():
    s = madrc.Scenario.paper()
    s.controller.b_sign = -1.0  # the wrong sign of b: the loop runs away
    with pytest.raises(madrc.SimulationError, match="diverged at t =") as e:
        madrc.simulate(s)
    err = e.value
    assert 0 < err.time < 60
    assert len(err.state) == 3
    assert len(err.partial.t) > 0
    assert err.partial.t[-1] <= err.time
    assert isinstance(err, RuntimeError)


def test_to_pandas():
    pd = pytest.importorskip("pandas")
    s = madrc.Scenario.paper()
    s.simulation.duration = 0.5
    df = madrc.simulate(s).to_pandas()
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns) == ["y", "y_ref", "e", "u", "u_dot", "z", "z_hat", "omega_hat", "y_meas"]
    assert len(df) == 500


def _count_for(seconds):
    n, end = 0, time.perf_counter() + seconds
    while time.perf_counter() < end:
        n += 1
    return n


def test_simulate_releases_the_gil():
    """A Python thread keeps its pace while simulations run in another: with the GIL held
    through each 20 ms run it would get only the 5 ms switch intervals between runs."""
    baseline = _count_for(0.3) / 0.3
    done = threading.Event()

    def work():
        while not done.is_set():
            madrc.simulate(madrc.Scenario.paper(), record=False)

    t = threading.Thread(target=work)
    t.start()
    try:
        time.sleep(0.05)
        during = _count_for(0.3) / 0.3
    finally:
        done.set()
        t.join()
    assert during > 0.5 * baseline, (during, baseline)


def test_valve_cylinder_states_equal_the_command_lines_csv(cli, tmp_path):
    """Hopsan's position servo (a PID scenario on the valve-cylinder with a supply circuit):
    `plant` holds the chamber and supply pressures, the spool and the velocity, the same numbers
    as trajectory.csv's plant columns; the chamber that empties while braking reads 0 Pa."""
    path = SCENARIOS / "hopsan-position-servo.toml"
    text = path.read_text().replace("duration = 3.0", "duration = 0.3")
    f = tmp_path / "servo.toml"
    f.write_text(text)
    cli("simulate", f, "--out", tmp_path / "out")
    csv = tmp_path / "out" / "trajectory.csv"
    header = csv.read_text().splitlines()[0].split(",")
    want = np.loadtxt(csv, delimiter=",", skiprows=1)
    r = madrc.simulate(madrc.Scenario.load(str(f)))
    assert sorted(r.plant) == ["p1", "p2", "p_s", "v", "x_v"]
    for name, values in r.plant.items():
        j = [h.split(" ")[0] for h in header].index(name)
        assert np.array_equal(values, want[:, j]), name
    empty = int(np.argmax(r.plant["p1"] == 0.0))
    assert r.plant["p1"][empty] == 0.0 and r.plant["p1"][empty:].max() > 5e6
    assert madrc.simulate(madrc.Scenario.paper()).plant == {}
