"""The valve-cylinder plant from Python: the command line's trajectory to the last digit, its
fields validated as the CLI validates them, a change that reaches the plant, and the reduction."""
import os

import numpy as np
import pytest

import madrc

HERE = os.path.dirname(os.path.abspath(__file__))
SHIPPED = os.path.join(HERE, "..", "..", "..", "scenarios", "valve-cylinder.toml")


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    text = open(SHIPPED).read().replace("duration = 60.0", "duration = 3.0")
    p = tmp_path_factory.mktemp("valve") / "valve.toml"
    p.write_text(text)
    return p


def test_trajectory_equals_the_command_lines(cli, short, tmp_path):
    cli("simulate", short, "--out", tmp_path)
    want = np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)
    r = madrc.simulate(madrc.Scenario.load(short))
    for j, name in enumerate(madrc.SimulationResult.units):
        assert np.array_equal(getattr(r, name), want[:, j]), name
    assert len(r.t) == 3000


def test_fields_are_validated_and_reach_the_plant(short):
    s = madrc.Scenario.load(short)
    assert s.plant.valve_cylinder.mass == 100.0
    with pytest.raises(madrc.ScenarioError, match="plant.valve_cylinder.mass"):
        s.plant.valve_cylinder.mass = -1.0
    assert s.plant.valve_cylinder.mass == 100.0
    base = madrc.simulate(s).summary["rms_error"]
    s.plant.valve_cylinder.spool_frequency = 250.0
    slow = madrc.simulate(s).summary["rms_error"]
    # A slower valve tracks worse.
    assert slow > 2 * base, (slow, base)


def test_esdirk34_only_with_the_valve_cylinder():
    s = madrc.Scenario.paper()
    with pytest.raises(madrc.ScenarioError, match="simulation.integrator"):
        s.simulation.integrator = "esdirk34"
