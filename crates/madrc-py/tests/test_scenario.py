"""Scenario: built-ins, TOML round trips, field access, validation with the command line's
messages."""
import pickle

import pytest

import madrc


def test_paper_is_the_command_lines_paper(cli):
    shown = cli("scenario", "show", "paper").stdout
    assert madrc.Scenario.from_toml(shown) == madrc.Scenario.paper()
    assert madrc.Scenario.paper().to_toml() == shown


def test_paper_uncertain_has_its_box():
    s = madrc.Scenario.paper_uncertain()
    assert s.uncertainty is not None
    assert madrc.Scenario.paper().uncertainty is None


def test_fields_read_and_write():
    s = madrc.Scenario.paper()
    assert s.controller.k0 == 2.7
    assert s.plant.eha.mass == 250.0
    assert s.controller.observer_gains == (400.0, 6.0e4, 4.0e6, 1.0e8)
    s.controller.k0 = 3.0
    s.plant.eha.mass = 300.0
    s.set("simulation.duration", 2.0)
    text = s.to_toml()
    assert "k0 = 3.0" in text and "mass = 300.0" in text and "duration = 2.0" in text
    again = madrc.Scenario.from_toml(text)
    assert again == s and again.controller.k0 == 3.0
    # A whole list at once; an optional field removed and given back.
    s.controller.observer_gains = [500.0, 7e4, 5e6, 1.2e8]
    assert s.controller.observer_gains == (500.0, 7e4, 5e6, 1.2e8)
    del s.controller.u_min
    assert s.controller.u_min is None
    s.controller.u_min = -5
    assert s.controller.u_min == -5


def test_bad_value_names_the_field_and_keeps_the_scenario():
    s = madrc.Scenario.paper()
    with pytest.raises(madrc.ScenarioError, match=r"field `controller.k0` = -1: finite and > 0"):
        s.controller.k0 = -1
    assert s.controller.k0 == 2.7
    with pytest.raises(ValueError, match=r"`controller.k00`.*unknown field"):
        s.controller.k00 = 1.0
    with pytest.raises(madrc.ScenarioError, match=r"`controller.gamma` = \"fast\""):
        s.controller.gamma = "fast"
    with pytest.raises(madrc.ScenarioError, match=r"controller.observer_gains.*n \+ 1 = 4"):
        s.controller.observer_gains = [1.0, 2.0]
    assert s == madrc.Scenario.paper()


def test_the_same_message_as_the_command_line(cli, tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(madrc.Scenario.paper().to_toml().replace("gamma = 15.0", "gamma = -2.0"))
    r = cli("simulate", p, "--out", tmp_path / "out", check=False)
    assert r.returncode != 0
    with pytest.raises(madrc.ScenarioError) as e:
        madrc.Scenario.load(p)
    assert "field `controller.gamma` = -2: finite and > 0" in str(e.value)
    assert "field `controller.gamma` = -2: finite and > 0" in r.stderr


def test_files_and_parse_errors(tmp_path):
    with pytest.raises(madrc.ScenarioError, match="cannot read"):
        madrc.Scenario.load(tmp_path / "missing.toml")
    with pytest.raises(madrc.ScenarioError, match=r"line 1"):
        madrc.Scenario.from_toml("[plant\norder = 3", "x.toml")


def test_lists_are_read_only_copies():
    s = madrc.Scenario.paper()
    with pytest.raises(TypeError):
        s.controller.observer_gains[0] = 1.0


def test_pickle_and_dict_round_trip():
    s = madrc.Scenario.paper_uncertain()
    s.controller.k0 = 3.5
    assert pickle.loads(pickle.dumps(s)) == s
    assert madrc.Scenario.from_dict(s.to_dict()) == s
    assert "controller" in dir(s) and "k0" in dir(s.controller)


def test_update_applies_changes_that_are_only_valid_together():
    s = madrc.Scenario.paper()
    with pytest.raises(madrc.ScenarioError, match="controller.w0"):
        s.controller.w0 = 100.0  # beside observer_gains: refused
    s.update({"controller.observer_gains": None, "controller.w0": 100.0})
    assert s.controller.w0 == 100.0 and s.controller.observer_gains is None
    with pytest.raises(madrc.ScenarioError, match=r"`simulation.ts` = 0"):
        s.update({"simulation.ts": 0.0, "controller.k0": 1.0})
    assert s.controller.k0 == 2.7
