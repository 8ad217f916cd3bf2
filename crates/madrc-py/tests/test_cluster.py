"""madrc.cluster on a dask.distributed LocalCluster of two worker processes: the merged study
equals the command line's runs.csv for the same scenario and seed, value for value."""
import json

import numpy as np
import pytest

import madrc
import madrc.cluster
from test_commands import _assert_equals_csv, _plain, _read_runs_csv

distributed = pytest.importorskip("distributed")


def test_local_cluster_merge_equals_runs_csv(cli, tmp_path):
    s = madrc.Scenario.paper_uncertain()
    s.simulation.duration = 2.0
    p = tmp_path / "u.toml"
    p.write_text(s.to_toml())
    cli("montecarlo", p, "--runs", 45, "--seed", 9, "--out", tmp_path / "o")
    header, rows = _read_runs_csv(tmp_path / "o" / "runs.csv")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as lc, distributed.Client(lc) as client:
        merged = madrc.cluster.montecarlo(client, s, runs=45, seed=9, slice_size=7)
        workers = {w for w in client.scheduler_info()["workers"]}
    assert len(workers) == 2
    _assert_equals_csv(merged, header, rows)
    want = json.load(open(tmp_path / "o" / "summary.json"))
    for k in ["runs", "diverged", "seed", "rms_error", "max_abs_error", "rms_error_second_half", "max_abs_u",
              "error_estimate_max", "over_tolerance"]:
        assert _plain(merged.summary[k]) == want[k], k


def test_merge_refuses_overlapping_slices():
    s = madrc.Scenario.paper_uncertain()
    s.simulation.duration = 0.5
    a = madrc.montecarlo(s, runs=range(0, 5), seed=1)
    b = madrc.montecarlo(s, runs=range(3, 8), seed=1)
    with pytest.raises(ValueError, match="overlap"):
        madrc.cluster.merge([a, b], seed=1)
    c = madrc.montecarlo(s, runs=range(5, 8), seed=1)
    m = madrc.cluster.merge([c, a], seed=1)  # any order
    full = madrc.montecarlo(s, runs=8, seed=1)
    for k in full.runs:
        np.testing.assert_array_equal(m.runs[k], full.runs[k], err_msg=k)


def test_merge_counts_the_runs_over_the_tolerance():
    # 1e-14 m is below ETD2RK's rounding over 2 s: some runs miss it, and the merged slices
    # count as many as the study run in one piece, with the same largest estimate.
    s = madrc.Scenario.paper_uncertain()
    s.simulation.duration = 2.0
    # ETD2RK: the scenario's ETD3RK meets 1e-14 m on these 2 s.
    s.simulation.integrator = "exponential"
    s.simulation.tolerance = 1e-14
    s.simulation.relative_tolerance = 0.0  # the position accuracy alone
    full = madrc.montecarlo(s, runs=8, seed=1)
    assert full.summary["over_tolerance"] > 0
    parts = [madrc.montecarlo(s, runs=range(4, 8), seed=1), madrc.montecarlo(s, runs=range(0, 4), seed=1)]
    m = madrc.cluster.merge(parts, seed=1, tolerance=s.simulation.tolerance)
    assert m.summary["over_tolerance"] == full.summary["over_tolerance"]
    assert m.summary["error_estimate_max"] == full.summary["error_estimate_max"]
    assert m.summary["over_tolerance"] == int((full.runs["error_estimate"] > 1e-14).sum())
