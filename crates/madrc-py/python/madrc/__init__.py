"""madrc: the modified ADRC of electro-hydraulic actuators from Python.

Built from the same Rust library as the ``madrc`` command line; every function gives the same
numbers as the command of the same name. Units are SI throughout: positions [m], commands [V],
times [s], frequencies [rad/s].

>>> import madrc
>>> s = madrc.Scenario.paper()
>>> s.controller.k0
2.7
>>> r = madrc.simulate(s)
>>> round(r.summary["rms_error"], 10)      # [m]
2.24738e-05
>>> c = madrc.Controller(3, gamma=15.0, k0=2.7, w0=200.0, ts=1e-3, u_max=10.0)
>>> u = c.step(0.0, 1e-3)                  # y [m], y* [m] in; u [V] out

Names follow Python habit where the command line's differ: ``Scenario.load`` reads a file,
``montecarlo(runs=range(i, j))`` takes any slice of runs, and every report is a :class:`Record`
(a dict that also allows attribute access) whose numeric lists are numpy arrays.

Errors: a bad field raises :class:`ScenarioError` (a ``ValueError``) naming the field, its
value and what is allowed; a run that stops early raises :class:`SimulationError` with the time,
the plant state and what was simulated until then; Ctrl-C during a long call raises
:class:`Interrupted` (a ``KeyboardInterrupt``) carrying the runs that finished; a bug in madrc is
an :class:`InternalError`, never a crash of the interpreter.
"""

import atexit
import json
import sys

import numpy as np

from . import _madrc
from ._madrc import Controller, InternalError, ScenarioError, SimulationError

__version__ = _madrc.__version__

# Plant FMUs ([plant.fmu]) are extracted to temporary folders; they go when the interpreter does.
atexit.register(_madrc._remove_extracted_fmus)

__all__ = [
    "Controller",
    "InternalError",
    "Interrupted",
    "MonteCarloResult",
    "Record",
    "Scenario",
    "ScenarioError",
    "SimulationError",
    "SimulationResult",
    "analyze",
    "compare",
    "design",
    "montecarlo",
    "simulate",
    "sweep",
]


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a long call. ``result`` holds what finished (for ``montecarlo``, the runs
    done; for ``sweep``, the grid with the points not run marked), or None."""

    def __init__(self, message, result=None):
        super().__init__(message)
        self.result = result


class Record(dict):
    """A report: a dict whose keys are also attributes (``r.stable_sampled`` or
    ``r["stable_sampled"]``). Lists of numbers are numpy arrays; units are in the key's
    documentation (the command line's ``--json`` has the same keys)."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None

    def __dir__(self):
        return list(self.keys()) + list(super().__dir__())


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _convert(obj):
    """JSON values as Python objects: dicts as Records, lists of numbers (None for NaN) as
    float arrays, rectangular lists of such lists as 2-D arrays."""
    if isinstance(obj, dict):
        return Record((k, _convert(v)) for k, v in obj.items())
    if isinstance(obj, list):
        if obj and all(_is_number(x) or x is None for x in obj) and any(_is_number(x) for x in obj):
            return np.array([np.nan if x is None else x for x in obj], dtype=float)
        items = [_convert(x) for x in obj]
        if (
            items
            and all(isinstance(x, np.ndarray) and x.ndim == 1 for x in items)
            and len({len(x) for x in items}) == 1
        ):
            return np.vstack(items)
        return items
    return obj


def _from_json(text):
    return _convert(json.loads(text))


class _Section:
    """A section of a :class:`Scenario` (``s.controller``, ``s.plant.eha``): reading a field
    gives its value (a nested section for a table, a tuple for a list, None when an optional
    field is absent); assigning validates the whole scenario at once and raises
    :class:`ScenarioError` naming the field, leaving the scenario unchanged. Lists are replaced
    whole: ``s.plant.a = (0.0, 1e4, 60.0)``."""

    __slots__ = ("_scenario", "_path")

    def __init__(self, scenario, path):
        object.__setattr__(self, "_scenario", scenario)
        object.__setattr__(self, "_path", path)

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return self._scenario._get(self._path + [name])

    def __setattr__(self, name, value):
        self._scenario._set(self._path + [name], value)

    def __delattr__(self, name):
        self._scenario._set(self._path + [name], None)

    def __getitem__(self, name):
        return self.__getattr__(name)

    def __setitem__(self, name, value):
        self.__setattr__(name, value)

    def to_dict(self):
        """The section as a dict (a copy)."""
        return self._scenario._raw.get(self._path)

    def __dir__(self):
        return sorted(self.to_dict().keys())

    def __repr__(self):
        return f"<madrc scenario section [{'.'.join(self._path)}] {self.to_dict()!r}>"


def _frozen(v):
    if isinstance(v, list):
        return tuple(_frozen(x) for x in v)
    return v


class Scenario:
    """A scenario: plant, controller, reference, simulation, measurement, uncertainty and faults,
    as in a scenario TOML file (docs/SCENARIOS.md lists every field with its unit).

    Build one with :meth:`paper`, :meth:`paper_uncertain`, :meth:`from_toml`, :meth:`load` or
    :meth:`from_dict`. Sections and fields read and write as attributes
    (``s.controller.k0 = 3.0``); every assignment is validated with the command line's
    messages. A Scenario is always valid, pickles as its TOML, and compares by value.
    """

    __slots__ = ("_raw",)

    def __init__(self, raw):
        if not isinstance(raw, _madrc.RawScenario):
            raise TypeError("use Scenario.paper(), .from_toml(text), .load(path) or .from_dict(d)")
        object.__setattr__(self, "_raw", raw)

    @classmethod
    def paper(cls):
        """The paper's scenario (section 5): eq. (1) EHA with valve-flow b and +-0.05 V dead-zone,
        tracking eq. (57) for 60 s at Ts = 1 ms."""
        return cls(_madrc.RawScenario.paper())

    @classmethod
    def paper_uncertain(cls):
        """The paper's scenario with its parameter box and distributions (``[uncertainty]``)."""
        return cls(_madrc.RawScenario.paper_uncertain())

    @classmethod
    def from_toml(cls, text, path="<string>"):
        """Parses and validates scenario TOML; ``path`` names the source in messages."""
        return cls(_madrc.RawScenario.from_toml(text, path))

    @classmethod
    def load(cls, path):
        """Reads, parses and validates a scenario file."""
        return cls(_madrc.RawScenario.load(str(path)))

    @classmethod
    def from_dict(cls, d, name="<dict>"):
        """A scenario from nested dicts, as :meth:`to_dict` gives them."""
        return cls(_madrc.RawScenario.from_dict(d, name))

    def to_toml(self):
        """The scenario as TOML that :meth:`from_toml` (and ``madrc simulate``) accepts."""
        return self._raw.to_toml()

    def to_dict(self):
        """The whole scenario as nested dicts (a copy)."""
        return self._raw.to_dict()

    def copy(self):
        """An independent copy."""
        return Scenario(self._raw)

    def set(self, path, value):
        """Sets the field at a dotted ``path`` (``"plant.eha.mass"``), validated."""
        self._set(path.split("."), value)

    def update(self, changes):
        """Sets several fields at once, validated together: ``changes`` maps dotted paths to
        values (None removes an optional field), for changes that are only valid together:
        ``s.update({"controller.observer_gains": None, "controller.w0": 200.0})``."""
        items = [(k.split("."), v.to_dict() if isinstance(v, _Section) else v) for k, v in changes.items()]
        object.__setattr__(self, "_raw", self._raw.with_values(items))

    @property
    def name(self):
        """What messages and summaries call the scenario (its file, or "built-in paper
        scenario")."""
        return self._raw.name

    def _get(self, path):
        v = self._raw.get(path)
        if isinstance(v, dict):
            return _Section(self, path)
        return _frozen(v)

    def _set(self, path, value):
        if isinstance(value, _Section):
            value = value.to_dict()
        object.__setattr__(self, "_raw", self._raw.with_value(path, value))

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return self._get([name])

    def __setattr__(self, name, value):
        self._set([name], value)

    def __dir__(self):
        return sorted(set(self.to_dict().keys()) | {"uncertainty", "faults"}) + [
            "copy", "from_dict", "from_toml", "load", "name", "paper", "paper_uncertain", "set",
            "to_dict", "to_toml", "update",
        ]

    def __eq__(self, other):
        return isinstance(other, Scenario) and self._raw == other._raw

    def __reduce__(self):
        return (Scenario.from_toml, (self.to_toml(), self.name))

    def __repr__(self):
        return f"<madrc.Scenario {self.name}>"


def _scenario(s):
    if s is None:
        return Scenario.paper()
    if isinstance(s, Scenario):
        return s
    if isinstance(s, str) and "\n" in s:
        return Scenario.from_toml(s)
    return Scenario.load(s)


COLUMNS = {
    "t": "s", "y": "m", "y_ref": "m", "e": "m", "u": "V", "u_dot": "V/s", "z": "V",
    "z_hat": "V", "omega_hat": "V/s^n", "y_meas": "m",
}


class SimulationResult:
    """One run of :func:`simulate`: numpy arrays ``t`` [s], ``y`` [m], ``y_ref`` [m], ``e`` [m],
    ``u`` [V], ``u_dot`` [V/s], ``z`` [V], ``z_hat`` [V], ``omega_hat`` [V/s^n], ``y_meas`` [m]
    (one entry per sample, the columns of ``trajectory.csv``), ``plant``, a dict of the plant's
    own states where it has them (the valve-cylinder's ``v`` [m/s], ``p1``, ``p2`` [Pa], ``x_v``
    [m], and ``p_s`` [Pa] with a supply circuit; empty for eq. (1)), and ``summary``, the dict of
    ``summary.json`` (metrics with their units under ``summary["units"]``)."""

    units = COLUMNS

    def __init__(self, arrays, summary):
        for k in COLUMNS:
            setattr(self, k, arrays[k])
        self.plant = dict(arrays.get("plant", {}))
        self.summary = summary

    def to_pandas(self):
        """The trajectory as a pandas DataFrame indexed by t (needs pandas, not a dependency)."""
        import pandas as pd

        return pd.DataFrame({k: getattr(self, k) for k in COLUMNS}).set_index("t")

    def __repr__(self):
        rms = self.summary.get("rms_error") if self.summary else None
        return f"<madrc.SimulationResult {len(self.t)} samples, rms_error {rms} m>"


def simulate(scenario=None, record=True):
    """Runs the scenario's closed loop as ``madrc simulate`` does (default: the paper scenario).

    Returns a :class:`SimulationResult`; with ``record=False`` the arrays are empty and only the
    summary is computed. A run that diverges raises :class:`SimulationError` with ``time`` [s],
    ``state`` and ``partial`` (a SimulationResult of the samples up to then, summary None).
    """
    s = _scenario(scenario)
    try:
        out = _madrc.simulate(s._raw, record)
    except SimulationError as e:
        if isinstance(getattr(e, "partial", None), dict):
            e.partial = SimulationResult(e.partial, None)
        raise
    return SimulationResult(out, json.loads(out["summary"]))


def analyze(scenario=None):
    """``madrc analyze --json`` as a :class:`Record`: observer and closed-loop poles (each pole
    ``[re, im]``, continuous [rad/s] and sampled [-]), the stable range of b, the paper's P(s),
    Lemma 1, Theorem 1, eq. (56), robust stability and the margins. A LADRC or PID scenario
    (``[controller] family``) gets its own loop's analysis: ``family``, ``gains``, the sampled
    closed-loop poles, the stable range of b, the margins and the box. An unstable loop is
    reported (``stable_sampled`` False), not raised."""
    s = _scenario(scenario)
    text, _stable = _madrc.analyze(s._raw)
    return _from_json(text)


def design(bounds, scenario=None, practical=False):
    """``madrc design --json``: Algorithm 1 on ``bounds`` (a dict or TOML text of the bounds
    file's fields); with ``practical=True`` also the best robust design realisable at the
    scenario's Ts (default scenario: the paper's)."""
    raw = _scenario(scenario)._raw if (practical or scenario is not None) else None
    return _from_json(_madrc.design(bounds, raw))


def compare(scenario=None, tune=False, *, seed=1, iterations=60, restarts=1, horizon=None,
            effort_limit=None, sensor_u_limit=None, ms_max=None, pareto=5, runs=100,
            progress=None):
    """``madrc compare --json``: the modified ADRC beside LADRC and Ziegler-Nichols PID
    (``rows``) and the rms error against the true b from 10 to 1000 (``b_sweep``).

    With ``tune=True``, ``madrc compare --tune --json``: every family (modified ADRC, LADRC,
    PID) tuned alike on the worst rms error over the ``[uncertainty]`` box's vertices, subject to
    sampled-data stability over the box, then compared (docs/COMPARISON.md). The keywords are
    the command line's flags: ``horizon`` [s], ``effort_limit`` [V/s], ``sensor_u_limit`` [V],
    ``ms_max`` [-], ``pareto`` limits, ``runs`` Monte Carlo runs. Ctrl-C stops at the next
    design evaluated and raises :class:`Interrupted` (nothing partial to keep)."""
    s = _scenario(scenario)
    if not tune:
        return _from_json(_madrc.compare(s._raw))
    cb, bar = _progress_callback(progress, None, "designs")
    try:
        text, err = _madrc.compare_tuned(
            s._raw, seed, iterations, restarts, horizon, effort_limit, sensor_u_limit, ms_max,
            pareto, runs, cb,
        )
    finally:
        if bar is not None:
            bar.close()
    result = None if text is None else _from_json(text)
    _raise_if_stopped(err, result, "compare --tune", "no design kept")
    return result


def _progress_callback(progress, total, what):
    """A callable(done) for the native call, or None. ``progress=None`` shows a tqdm bar when
    tqdm is installed and stderr is a terminal; True asks for one; False never."""
    if progress is False:
        return None, None
    if progress is None and not (hasattr(sys.stderr, "isatty") and sys.stderr.isatty()):
        return None, None
    if callable(progress) and progress is not True:
        return progress, None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        if progress is True:
            raise ImportError("progress=True needs tqdm (pip install tqdm)") from None
        return None, None
    bar = tqdm(total=total, unit=what)

    def update(done):
        bar.update(done - bar.n)

    return update, bar


def _split_unit(col):
    if col.endswith("]") and " [" in col:
        name, unit = col[:-1].split(" [", 1)
        return name, unit
    return col, ""


class MonteCarloResult:
    """A Monte Carlo study or slice of one: ``runs``, a dict of numpy arrays keyed by the
    columns of ``runs.csv`` without their units (``runs["rms_error"]`` [m]; ``units`` maps each
    name to its unit), ``status`` and ``reason`` per run, and ``summary`` (percentiles as in
    ``summary.json``). Row i is run i of the study, whatever the slice."""

    def __init__(self, columns, values, status, reason, summary, interrupted):
        values = np.asarray(values, dtype=float).reshape(len(values), len(columns))
        self.units = {}
        self.runs = {}
        for j, col in enumerate(columns):
            name, unit = _split_unit(col)
            self.units[name] = unit
            self.runs[name] = values[:, j]
        self.runs["run"] = self.runs["run"].astype(np.int64)
        self.status = list(status)
        self.reason = list(reason)
        self.summary = summary
        self.interrupted = interrupted

    @property
    def columns(self):
        """``runs.csv``'s header: each column with its unit."""
        return [f"{k} [{u}]" if u else k for k, u in self.units.items()]

    def __len__(self):
        return len(self.status)

    def to_pandas(self):
        """The runs as a pandas DataFrame indexed by run (needs pandas, not a dependency)."""
        import pandas as pd

        df = pd.DataFrame(self.runs)
        df["status"] = self.status
        df["reason"] = self.reason
        return df.set_index("run")

    def __repr__(self):
        return f"<madrc.MonteCarloResult {len(self)} runs>"


def _runs_range(runs):
    if isinstance(runs, range):
        if runs.step != 1:
            raise ScenarioError(f"runs = {runs!r}: allowed a range with step 1")
        return runs.start, runs.stop
    if isinstance(runs, (int, np.integer)) and not isinstance(runs, bool):
        return 0, int(runs)
    raise ScenarioError(f"runs = {runs!r}: allowed a number of runs or a range(i, j)")


def montecarlo(scenario=None, runs=100, seed=1, jobs=None, progress=None):
    """``madrc montecarlo``: ``runs`` samples of the scenario's ``[uncertainty]`` (a count, or
    ``range(i, j)`` for rows i .. j-1 of the full study: identical to those rows whatever the
    slice, for splitting a study over processes or machines; see :mod:`madrc.cluster`), seeded
    (run i uses stream i), on ``jobs`` threads (results do not depend on it).

    Ctrl-C stops after the runs in flight and raises :class:`Interrupted` whose ``result`` holds
    the runs that finished."""
    s = _scenario(scenario)
    start, stop = _runs_range(runs)
    cb, bar = _progress_callback(progress, max(stop - start, 0), "runs")
    try:
        out = _madrc.montecarlo(s._raw, start, stop, seed, jobs, cb)
    finally:
        if bar is not None:
            bar.close()
    res = MonteCarloResult(
        out["columns"], out["values"], out["status"], out["reason"],
        _from_json(out["summary"]), out["interrupted"],
    )
    _raise_if_stopped(out["error"], res, "montecarlo", f"{len(res)} of {stop - start} runs done")
    return res


def _raise_if_stopped(err, result, what, detail):
    if err is None:
        return
    if isinstance(err, KeyboardInterrupt):
        raise Interrupted(f"{what} interrupted: {detail}", result) from None
    err.result = result
    raise err


def sweep(scenario=None, params=(), metric="rms_error", jobs=None, progress=None):
    """``madrc sweep``: one or two parameters on a grid. ``params`` is a list of
    ``"NAME=LO:HI:N[:log]"`` strings or ``(NAME, values)`` pairs (names as the command line's:
    ``k0, gamma, w0, b, a0 .., dead_zone, noise_std, eha.FIELD``). Returns a :class:`Record`
    with ``params``, ``metric``, ``points`` and ``grid`` (the metric as an array of the grid's
    shape, NaN where a point diverged)."""
    s = _scenario(scenario)
    if isinstance(params, (str, tuple)) and (isinstance(params, str) or isinstance(params[0], str)):
        params = [params]
    total = 1
    cb, bar = _progress_callback(progress, None, "points")
    try:
        text, err = _madrc.sweep(s._raw, list(params), metric, jobs, cb)
    finally:
        if bar is not None:
            bar.close()
    r = _from_json(text)
    for p in r["params"]:
        total *= len(p["values"])
    shape = tuple(len(p["values"]) for p in r["params"])
    r["grid"] = np.array(
        [np.nan if p["metric"] is None else p["metric"] for p in r["points"]], dtype=float
    ).reshape(shape)
    _raise_if_stopped(err, r, "sweep", f"{total} points")
    return r
