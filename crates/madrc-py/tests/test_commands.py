"""analyze, design, compare, sweep, montecarlo: the command line's --json and CSV files, value
for value; Ctrl-C; no panic across the boundary."""
import csv
import doctest
import json
import math
import os
import signal
import threading

import numpy as np
import pytest

import madrc
from madrc import _madrc

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))


def _plain(x):
    """A Record with numpy arrays back as JSON values (NaN as None)."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, list):
        return [_plain(v) for v in x]
    if isinstance(x, float) and math.isnan(x):
        return None
    return x


def test_analyze_equals_the_command_lines_json(cli, tmp_path):
    want = json.loads(cli("analyze", "--json", "--out", tmp_path).stdout)
    got = madrc.analyze()
    assert _plain(got) == want
    assert isinstance(got.closed_loop_poles_sampled, np.ndarray)
    assert got.closed_loop_poles_sampled.shape == (11, 2)
    assert got.stable_sampled is True


def test_compare_equals_the_command_lines_json(cli, tmp_path):
    want = json.loads(cli("compare", "--json", "--out", tmp_path).stdout)
    assert _plain(madrc.compare()) == want


def test_compare_tune_equals_the_command_lines_json(cli, tmp_path):
    path = os.path.join(ROOT, "scenarios", "paper-fair.toml")
    s = madrc.Scenario.load(path)
    s.simulation.duration = 2.0
    p = tmp_path / "fair.toml"
    p.write_text(s.to_toml())
    flags = dict(horizon=0.5, iterations=3, restarts=0, pareto=1, runs=3, seed=4)
    args = [a for k, v in flags.items() for a in (f"--{k}", v)]
    want = json.loads(cli("compare", "--tune", p, "--json", "--out", tmp_path / "o", *args).stdout)
    got = madrc.compare(s, tune=True, **flags)
    assert _plain(got) == want
    assert len(got.tuned) == 3 and got.horizon == 0.5
    with pytest.raises(madrc.ScenarioError, match=r"ms_max = 0.5: allowed a finite number > 1"):
        madrc.compare(s, tune=True, ms_max=0.5)


def test_design_equals_the_command_lines_json(cli):
    bounds = os.path.join(ROOT, "scenarios", "bounds", "paper-eha.toml")
    want = json.loads(cli("design", "--bounds", bounds, "--json").stdout)
    with open(bounds) as f:
        text = f.read()
    assert _plain(madrc.design(text)) == want
    assert madrc.design(text).algorithm1.w0 == 750.0
    with pytest.raises(madrc.ScenarioError, match="bounds"):
        madrc.design({"order": 3})


def test_sweep_equals_the_command_lines_csv(cli, tmp_path):
    s = madrc.Scenario.paper()
    s.simulation.duration = 2.0
    p = tmp_path / "s.toml"
    p.write_text(s.to_toml())
    cli("sweep", p, "--param", "k0=1:4:4", "--param", "w0=100:400:3:log", "--out", tmp_path / "o")
    with open(tmp_path / "o" / "sweep.csv") as f:
        rows = list(csv.reader(f))
    metric_col = [i for i, c in enumerate(rows[0]) if c.startswith("rms_error")][0]
    want = np.array([float(r[metric_col]) for r in rows[1:]]).reshape(4, 3)
    got = madrc.sweep(s, ["k0=1:4:4", "w0=100:400:3:log"])
    assert got.grid.shape == (4, 3)
    assert np.array_equal(got.grid, want)
    # (NAME, values) pairs give the same grid.
    pairs = madrc.sweep(s, [("k0", [1.0, 2.0, 3.0, 4.0]), ("w0", got.params[1]["values"])])
    assert np.array_equal(pairs.grid, want)
    with pytest.raises(madrc.ScenarioError, match="metric"):
        madrc.sweep(s, ["k0=1:4:4"], metric="speed")


def _short_uncertain(duration=2.0):
    s = madrc.Scenario.paper_uncertain()
    s.simulation.duration = duration
    return s


def _read_runs_csv(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def _assert_equals_csv(res, header, rows):
    assert res.columns == [c for c in header if c not in ("status", "reason")]
    assert len(res) == len(rows)
    for j, col in enumerate(header):
        name = col.split(" [")[0]
        cells = [r[j] for r in rows]
        if name == "status":
            assert res.status == cells
        elif name == "reason":
            assert res.reason == cells
        else:
            want = np.array([float(c) if c else np.nan for c in cells])
            np.testing.assert_array_equal(res.runs[name], want, err_msg=name)


def test_montecarlo_equals_runs_csv_and_slices_equal_rows(cli, tmp_path):
    s = _short_uncertain()
    p = tmp_path / "u.toml"
    p.write_text(s.to_toml())
    cli("montecarlo", p, "--runs", 40, "--seed", 5, "--out", tmp_path / "o")
    header, rows = _read_runs_csv(tmp_path / "o" / "runs.csv")
    full = madrc.montecarlo(s, runs=40, seed=5)
    _assert_equals_csv(full, header, rows)
    want = json.load(open(tmp_path / "o" / "summary.json"))
    for k in ["runs", "diverged", "seed", "rms_error", "max_abs_error", "max_abs_u",
              "error_estimate_max", "over_tolerance"]:
        assert _plain(full.summary[k]) == want[k], k
    # Any slice gives the same rows, on any number of threads.
    part = madrc.montecarlo(s, runs=range(13, 29), seed=5, jobs=1)
    assert list(part.runs["run"]) == list(range(13, 29))
    for k in part.runs:
        np.testing.assert_array_equal(part.runs[k], full.runs[k][13:29], err_msg=k)
    with pytest.raises(madrc.ScenarioError, match="runs"):
        madrc.montecarlo(s, runs=range(5, 5))


def _python_handles_sigint():
    """Python's own Ctrl-C handler, whatever this process inherited: a test run started in the
    background by a non-interactive shell starts with SIGINT ignored, and Python then installs
    none (so no KeyboardInterrupt would ever be raised)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)


def test_montecarlo_ctrl_c_keeps_the_runs_that_finished():
    # 60 s runs, about 2.4 ms each on 2 cores at the default tolerance: 20000 take far longer
    # than the interrupt.
    s = madrc.Scenario.paper_uncertain()
    _python_handles_sigint()
    timer = threading.Timer(0.8, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(madrc.Interrupted) as e:
            madrc.montecarlo(s, runs=20000, seed=2)
    finally:
        timer.cancel()
    part = e.value.result
    assert isinstance(e.value, KeyboardInterrupt)
    assert part.interrupted and 0 < len(part) < 20000
    assert list(part.runs["run"]) == list(range(len(part)))
    again = madrc.montecarlo(s, runs=3, seed=2)
    for k in again.runs:
        np.testing.assert_array_equal(again.runs[k], part.runs[k][:3], err_msg=k)


def test_progress_callback_counts_to_the_end():
    seen = []
    madrc.montecarlo(_short_uncertain(1.0), runs=50, seed=1, progress=seen.append)
    assert seen and seen[-1] == 50 and seen == sorted(seen)


def test_an_exception_in_the_progress_callback_stops_the_study():
    def boom(done):
        raise ValueError("stop here")

    with pytest.raises(ValueError, match="stop here") as e:
        madrc.montecarlo(_short_uncertain(60.0), runs=2000, seed=1, progress=boom)
    assert len(e.value.result) < 2000


def test_no_panic_crosses_the_boundary():
    with pytest.raises(madrc.InternalError, match="deliberate panic"):
        _madrc._panic_for_test()
    assert issubclass(madrc.InternalError, RuntimeError)
    assert issubclass(madrc.ScenarioError, ValueError)


def test_module_examples_run():
    failed, tried = doctest.testmod(madrc)
    assert tried >= 3 and failed == 0


def test_sweep_ctrl_c_keeps_the_points_that_finished():
    # 60 s runs, about 5 ms each at the default tolerance: 1600 points take about 4 s on 2 cores.
    s = madrc.Scenario.paper()
    _python_handles_sigint()
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(madrc.Interrupted) as e:
            madrc.sweep(s, ["k0=1:4:40", "w0=100:400:40"])
    finally:
        timer.cancel()
    r = e.value.result
    done = np.isfinite(r.grid)
    assert 0 < done.sum() < 1600
    skipped = [p for p in r.points if p["failure"] is not None]
    assert skipped and all(p["failure"] == "not run: the sweep was interrupted" for p in skipped)
    # A point that finished is the point as a sweep of it alone gives it.
    k = next(i for i, p in enumerate(r.points) if p["failure"] is None)
    at = r.points[k]["values"]
    one = madrc.sweep(s, [("k0", [at[0]]), ("w0", [at[1]])])
    assert one.grid[0, 0] == r.grid.flat[k]


def test_progress_true_shows_a_tqdm_bar(capsys):
    pytest.importorskip("tqdm")
    s = _short_uncertain(0.5)
    r = madrc.montecarlo(s, runs=20, seed=3, progress=True)
    err = capsys.readouterr().err
    assert "20/20" in err and "runs" in err, err
    assert len(r) == 20
    # Off by default when stderr is not a terminal (as under pytest).
    madrc.montecarlo(s, runs=5, seed=3)
    assert "runs" not in capsys.readouterr().err
