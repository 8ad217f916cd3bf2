"""Monte Carlo studies that outgrow one machine, on Dask (``pip install "dask[distributed]"``).

A study of N runs is cut into slices ``range(i, j)``; each slice runs anywhere (a worker
process, another machine) with :func:`madrc.montecarlo`, and :func:`merge` puts the slices
back in run order. Run i draws from its own seeded stream, so the merged study equals, value
for value, the one-machine study and the command line's ``runs.csv`` for the same scenario and
seed.

Example (a local cluster of two worker processes; pass any ``dask.distributed.Client``)::

    from dask.distributed import Client, LocalCluster
    import madrc, madrc.cluster

    with LocalCluster(n_workers=2, threads_per_worker=1) as lc, Client(lc) as client:
        study = madrc.cluster.montecarlo(client, madrc.Scenario.paper_uncertain(),
                                         runs=10_000, seed=1, slice_size=500)
    print(study.summary["rms_error"]["p95"])    # [m]
"""

import numpy as np

from . import MonteCarloResult, Record, Scenario, _madrc
from . import montecarlo as _montecarlo


def run_slice(toml_text, name, start, stop, seed, jobs=None):
    """Runs rows ``start .. stop-1`` of the study (on a worker): the scenario travels as TOML."""
    s = Scenario.from_toml(toml_text, name)
    return _montecarlo(s, runs=range(start, stop), seed=seed, jobs=jobs, progress=False)


def slices(runs, slice_size):
    """The ranges ``[0, k), [k, 2k), ..`` covering ``range(runs)``."""
    if slice_size < 1:
        raise ValueError(f"slice_size = {slice_size}: allowed 1 or more")
    return [range(i, min(i + slice_size, runs)) for i in range(0, runs, slice_size)]


def _summary(runs, status, requested, seed, tolerance):
    ok = np.array([s == "ok" for s in status], dtype=bool)
    est = runs["error_estimate"][ok]

    def pct(name):
        p5, p50, p95, mx = _madrc.percentiles(runs[name][ok].tolist())
        return Record(p5=p5, p50=p50, p95=p95, max=mx)

    return Record(
        runs=len(status),
        runs_requested=requested,
        diverged=int((~ok).sum()),
        interrupted=False,
        seed=seed,
        rms_error=pct("rms_error"),
        max_abs_error=pct("max_abs_error"),
        rms_error_second_half=pct("rms_error_second_half"),
        max_abs_u=pct("max_abs_u"),
        error_estimate_max=float(est.max(initial=0.0)),
        over_tolerance=int((est > tolerance).sum()) if tolerance else 0,
    )


def merge(parts, seed, tolerance=None):
    """Slices (in any order) as one study in run order, with the summary recomputed over all
    runs (the same percentiles as ``summary.json``; ``over_tolerance`` counts the runs whose
    ``error_estimate`` exceeds ``tolerance`` [m], the scenario's ``simulation.tolerance``).
    Slices must not overlap."""
    parts = sorted(parts, key=lambda p: int(p.runs["run"][0]) if len(p) else 0)
    parts = [p for p in parts if len(p)]
    if not parts:
        raise ValueError("no runs to merge")
    names = list(parts[0].units)
    runs = {k: np.concatenate([p.runs[k] for p in parts]) for k in names}
    idx = runs["run"]
    if np.any(np.diff(idx) <= 0):
        raise ValueError("the slices overlap: each run must come from one slice")
    status = [s for p in parts for s in p.status]
    reason = [s for p in parts for s in p.reason]
    cols = [f"{k} [{parts[0].units[k]}]" if parts[0].units[k] else k for k in names]
    values = np.column_stack([runs[k].astype(float) for k in names])
    merged = MonteCarloResult(cols, values, status, reason, None, False)
    merged.summary = _summary(merged.runs, status, len(status), seed, tolerance)
    return merged


def montecarlo(client, scenario, runs, seed=1, slice_size=1000, jobs_per_slice=1):
    """Maps the study's slices over a ``dask.distributed.Client`` and merges them.

    ``jobs_per_slice`` threads run each slice inside its worker (1 suits one-thread workers).
    """
    s = scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)
    toml_text, name = s.to_toml(), s.name
    ranges = slices(int(runs), int(slice_size))
    futures = client.map(
        run_slice,
        [toml_text] * len(ranges),
        [name] * len(ranges),
        [r.start for r in ranges],
        [r.stop for r in ranges],
        [seed] * len(ranges),
        [jobs_per_slice] * len(ranges),
        pure=False,
    )
    return merge(client.gather(futures), seed, s.simulation.tolerance)
