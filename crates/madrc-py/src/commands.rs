//! The commands: each calls the library as the command line does, releases the GIL while it
//! works, and returns plain Python values (JSON text for the nested reports, which the Python
//! layer turns into objects with numpy arrays).

use crate::errors::{guard, scenario_error, SimulationError};
use crate::scenario::{to_toml, RawScenario};
use madrc::solve::sim::{Sample, SimError};
use madrc::study::montecarlo as mc;
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde::Deserialize;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The trajectory columns of `simulate`, in `trajectory.csv`'s order.
const COLUMNS: [&str; 10] = [
    "t",
    "y",
    "y_ref",
    "e",
    "u",
    "u_dot",
    "z",
    "z_hat",
    "omega_hat",
    "y_meas",
];

fn columns_of(samples: &[Sample]) -> [Vec<f64>; 10] {
    let mut c: [Vec<f64>; 10] = std::array::from_fn(|_| Vec::with_capacity(samples.len()));
    for s in samples {
        for (col, v) in c.iter_mut().zip(s.columns()) {
            col.push(v);
        }
    }
    c
}

/// The trajectory's columns, then the plant's own states (`trajectory.csv`'s plant columns:
/// the valve-cylinder's v, p1, p2, x_v and p_s with a supply circuit) under a `plant` dict.
fn arrays<'py>(
    py: Python<'py>,
    samples: &[Sample],
    model: &madrc::scenario::Model,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, col) in COLUMNS.iter().zip(columns_of(samples)) {
        d.set_item(*name, PyArray1::from_vec(py, col))?;
    }
    let plant = PyDict::new(py);
    for (name, _, index) in madrc::io::output::plant_columns(model) {
        let col: Vec<f64> = samples.iter().map(|s| s.state[*index]).collect();
        plant.set_item(*name, PyArray1::from_vec(py, col))?;
    }
    d.set_item("plant", plant)?;
    Ok(d)
}

/// Runs the scenario's closed loop: a dict of the trajectory columns (numpy arrays, one entry
/// per sample, empty when `record` is false) and `summary` (the JSON of `summary.json`).
/// A run that stops early raises `SimulationError` with `time`, `state` and `partial`.
#[pyfunction]
#[pyo3(signature = (scenario, record = true))]
pub fn simulate<'py>(
    py: Python<'py>,
    scenario: &RawScenario,
    record: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let model = &scenario.model;
    let (samples, res, wall) = py.detach(|| {
        guard(|| {
            let cap = if record {
                model.settings.steps() as usize + 1
            } else {
                0
            };
            let mut samples = Vec::with_capacity(cap);
            let start = Instant::now();
            let res = model.run(|s| {
                if record {
                    samples.push(*s)
                }
            });
            Ok((samples, res, start.elapsed().as_secs_f64()))
        })
    })?;
    match res {
        Ok(outcome) => {
            let d = arrays(py, &samples, model)?;
            let summary =
                madrc::io::artifacts::simulate_summary(&scenario.name, model, &outcome, wall);
            d.set_item("summary", summary.to_string())?;
            Ok(d)
        }
        Err(e) => {
            let (time, state) = match &e {
                SimError::Diverged { time, state, .. }
                | SimError::StepSizeTooSmall { time, state } => (*time, state.clone()),
                SimError::Stopped { time } | SimError::PlantFailed { time, .. } => {
                    (*time, Vec::new())
                }
                SimError::Design(_) | SimError::Plant(_) => (0.0, Vec::new()),
            };
            let err = SimulationError::new_err(format!("{}: {e}", scenario.name));
            let v = err.value(py);
            v.setattr("time", time)?;
            v.setattr("state", PyArray1::from_vec(py, state))?;
            v.setattr(
                "partial",
                if record {
                    arrays(py, &samples, model)?.into_any()
                } else {
                    py.None().into_bound(py)
                },
            )?;
            Err(err)
        }
    }
}

/// `madrc analyze --json`: the report as JSON text, and whether the sampled loop is stable.
#[pyfunction]
pub fn analyze(py: Python<'_>, scenario: &RawScenario) -> PyResult<(String, bool)> {
    let model = &scenario.model;
    py.detach(|| {
        guard(|| {
            madrc::io::artifacts::analysis_json(&scenario.scenario, model)
                .map_err(|e| PyValueError::new_err(format!("{}: {e}", scenario.name)))
        })
    })
}

/// `madrc design --json`: Algorithm 1 on `bounds` (TOML text or a dict of the bounds file's
/// fields), with `scenario` also the practical design.
#[pyfunction]
#[pyo3(signature = (bounds, scenario = None))]
pub fn design(
    py: Python<'_>,
    bounds: &Bound<'_, PyAny>,
    scenario: Option<&RawScenario>,
) -> PyResult<String> {
    let value = match bounds.extract::<String>() {
        Ok(text) => toml::from_str::<toml::Value>(&text).map_err(|e| {
            scenario_error(format!(
                "bounds: {}",
                crate::scenario::one_line(&e.to_string())
            ))
        })?,
        Err(_) => to_toml(bounds)?,
    };
    let b = madrc::analysis::paper::Bounds::deserialize(value).map_err(|e| {
        scenario_error(format!(
            "bounds: {}",
            crate::scenario::one_line(&e.to_string())
        ))
    })?;
    let practical = scenario.map(|s| (&s.scenario, &s.model));
    py.detach(|| {
        guard(|| {
            let rep = madrc::study::design::design(&b, practical)
                .map_err(|e| scenario_error(format!("bounds: {e}")))?;
            serde_json::to_string(&rep).map_err(|e| PyValueError::new_err(e.to_string()))
        })
    })
}

/// `madrc compare --json`: every candidate on the scenario's plant and the b sweep.
#[pyfunction]
pub fn compare(py: Python<'_>, scenario: &RawScenario) -> PyResult<String> {
    let model = &scenario.model;
    py.detach(|| {
        guard(|| {
            let c = madrc::study::compare::comparison(model);
            serde_json::to_string(&c).map_err(|e| PyValueError::new_err(e.to_string()))
        })
    })
}

/// `madrc compare --tune --json`: every family tuned alike, then compared; `opts` are the
/// command line's flags by their Python names. Returns `(fair_json, error)`; after Ctrl-C the
/// JSON is None and the error the KeyboardInterrupt.
#[pyfunction]
#[pyo3(signature = (scenario, seed = 1, iterations = 60, restarts = 1, horizon = None,
    effort_limit = None, sensor_u_limit = None, ms_max = None, pareto = 5, runs = 100,
    progress = None))]
#[allow(clippy::too_many_arguments)]
pub fn compare_tuned<'py>(
    py: Python<'py>,
    scenario: &RawScenario,
    seed: u64,
    iterations: u64,
    restarts: usize,
    horizon: Option<f64>,
    effort_limit: Option<f64>,
    sensor_u_limit: Option<f64>,
    ms_max: Option<f64>,
    pareto: usize,
    runs: usize,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Option<String>, Option<Py<PyAny>>)> {
    let model = &scenario.model;
    let opts = madrc::study::tune::FairOptions {
        tune: madrc::study::tune::TuneOptions {
            seed,
            iterations,
            restarts,
        },
        horizon,
        effort_limit,
        sensor_u_limit,
        ms_max,
        pareto_points: pareto,
        monte_carlo_runs: runs,
        monte_carlo_seed: seed,
    };
    opts.check(model.settings.ts)
        .map_err(|(f, v, a)| scenario_error(format!("{f} = {v}: allowed {a}")))?;
    let (fair, raised) = long_call(py, progress, |halt, done| {
        madrc::study::tune::fair_until(
            &scenario.scenario,
            model,
            &opts,
            &|_, _| {
                done.fetch_add(1, Ordering::Relaxed);
            },
            halt,
        )
    })?;
    let raised = raised.map(|e| e.into_value(py).into_any());
    match fair {
        Ok(f) => Ok((
            Some(serde_json::to_string(&f).map_err(|e| PyValueError::new_err(e.to_string()))?),
            raised,
        )),
        Err(_) if raised.is_some() => Ok((None, raised)),
        Err(e) => Err(PyValueError::new_err(format!("{}: {e}", scenario.name))),
    }
}

/// Runs `work` on a worker thread with the GIL released; the calling thread wakes every 50 ms
/// to run Python's signal handlers and report `done` to `progress`. A KeyboardInterrupt (or any
/// exception from a handler or from `progress`) sets `stop`; the work then ends early and the
/// exception is returned beside its result.
fn long_call<T: Send>(
    py: Python<'_>,
    progress: Option<&Bound<'_, PyAny>>,
    work: impl FnOnce(&AtomicBool, &AtomicUsize) -> T + Send,
) -> PyResult<(T, Option<PyErr>)> {
    let stop = AtomicBool::new(false);
    let done = AtomicUsize::new(0);
    let progress = progress.map(|p| p.clone().unbind());
    let (result, raised) = py.detach(|| {
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| {
                crate::errors::guarded(|| {
                    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&stop, &done)))
                })
            });
            let mut raised: Option<PyErr> = None;
            let mut shown = usize::MAX;
            while !worker.is_finished() {
                std::thread::sleep(Duration::from_millis(50));
                Python::attach(|py| {
                    if raised.is_none() {
                        if let Err(e) = py.check_signals() {
                            stop.store(true, Ordering::SeqCst);
                            raised = Some(e);
                        }
                    }
                    let d = done.load(Ordering::Relaxed);
                    if let (Some(p), true) = (&progress, d != shown) {
                        shown = d;
                        if let Err(e) = p.call1(py, (d,)) {
                            stop.store(true, Ordering::SeqCst);
                            raised.get_or_insert(e);
                        }
                    }
                });
            }
            (worker.join(), raised)
        })
    });
    match result {
        Ok(Ok(r)) => {
            let mut raised = raised;
            if let (Some(p), None) = (&progress, &raised) {
                if let Err(e) = p.call1(py, (done.load(Ordering::Relaxed),)) {
                    raised = Some(e);
                }
            }
            Ok((r, raised))
        }
        Ok(Err(payload)) | Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(crate::errors::InternalError::new_err(format!(
                "internal error in madrc (please report it): {what}"
            )))
        }
    }
}

fn pool(jobs: Option<usize>) -> PyResult<rayon::ThreadPool> {
    if jobs == Some(0) {
        return Err(scenario_error("jobs = 0: allowed 1 or more"));
    }
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(j) = jobs {
        b = b.num_threads(j);
    }
    b.build().map_err(|e| PyValueError::new_err(e.to_string()))
}

/// A Monte Carlo slice: runs `start .. stop` of the study with `seed` (row i equals row i of the
/// full study, whatever the slice). Returns `(columns, values, status, reason, summary_json,
/// interrupted, error)`: `values` the numeric columns of `runs.csv` as rows of floats (NaN
/// where the CSV cell is empty), `status` and `reason` per run.
#[pyfunction]
#[pyo3(signature = (scenario, start, stop, seed, jobs = None, progress = None))]
#[allow(clippy::type_complexity)]
pub fn montecarlo<'py>(
    py: Python<'py>,
    scenario: &RawScenario,
    start: usize,
    stop: usize,
    seed: u64,
    jobs: Option<usize>,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    if start >= stop || stop - start > mc::MAX_RUNS {
        return Err(scenario_error(format!(
            "runs = range({start}, {stop}): allowed a non-empty range of at most {} runs",
            mc::MAX_RUNS
        )));
    }
    let model = &scenario.model;
    mc::check(&scenario.scenario, model)
        .map_err(|e| scenario_error(format!("{}: {e}", scenario.name)))?;
    let pool = pool(jobs)?;
    let began = Instant::now();
    let (outcome, raised) = long_call(py, progress, |halt, done| {
        let chunk = 2 * mc::LANES * pool.current_num_threads();
        pool.install(|| {
            mc::run_range(
                &scenario.scenario,
                model,
                start..stop,
                seed,
                chunk,
                halt,
                |d| done.store(d, Ordering::Relaxed),
            )
        })
    })?;
    let wall = began.elapsed().as_secs_f64();
    let summary = outcome.summary(stop - start, seed);
    let columns = madrc::io::artifacts::run_columns(&outcome);
    let text_cols = ["status", "reason"];
    let mut values: Vec<Vec<f64>> = Vec::with_capacity(outcome.runs.len());
    let mut status = Vec::with_capacity(outcome.runs.len());
    let mut reason = Vec::with_capacity(outcome.runs.len());
    for r in &outcome.runs {
        let row = madrc::io::artifacts::run_row(r);
        let mut v = Vec::with_capacity(row.len());
        for (c, cell) in columns.iter().zip(&row) {
            match c.as_str() {
                "status" => status.push(cell.clone()),
                "reason" => reason.push(cell.trim_matches('"').to_string()),
                _ => v.push(cell.parse::<f64>().unwrap_or(f64::NAN)),
            }
        }
        values.push(v);
    }
    let numeric: Vec<String> = columns
        .iter()
        .filter(|c| !text_cols.contains(&c.as_str()))
        .cloned()
        .collect();
    let d = PyDict::new(py);
    d.set_item("columns", numeric)?;
    d.set_item("values", values)?;
    d.set_item("status", status)?;
    d.set_item("reason", reason)?;
    let mut js =
        serde_json::to_value(&summary).map_err(|e| PyValueError::new_err(e.to_string()))?;
    js["wall_time_s"] = serde_json::json!(wall);
    js["threads"] = serde_json::json!(pool.current_num_threads());
    d.set_item("summary", js.to_string())?;
    d.set_item("interrupted", outcome.interrupted)?;
    d.set_item("error", raised.map(|e| e.into_value(py)))?;
    Ok(d)
}

/// `madrc sweep`: the grid of `params` (each `NAME=LO:HI:N[:log]`, or `(NAME, values)`),
/// returning `(points_json, error)`; points not run after an interrupt have the failure
/// `sweep::NOT_RUN`.
#[pyfunction]
#[pyo3(signature = (scenario, params, metric = "rms_error", jobs = None, progress = None))]
pub fn sweep<'py>(
    py: Python<'py>,
    scenario: &RawScenario,
    params: Vec<Bound<'py, PyAny>>,
    metric: &str,
    jobs: Option<usize>,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<(String, Option<Py<PyAny>>)> {
    if params.is_empty() || params.len() > 2 {
        return Err(scenario_error(format!(
            "params given {} times: allowed once or twice",
            params.len()
        )));
    }
    let mut ps = Vec::new();
    for p in &params {
        let param = match p.extract::<String>() {
            Ok(spec) => madrc::study::sweep::Param::parse(&spec).map_err(scenario_error)?,
            Err(_) => {
                let (name, values): (String, Vec<f64>) = p.extract().map_err(|_| {
                    scenario_error("a sweep parameter is \"NAME=LO:HI:N[:log]\" or (NAME, values)")
                })?;
                if values.is_empty() || values.iter().any(|v| !v.is_finite()) {
                    return Err(scenario_error(format!(
                        "`{name}`: values must be one or more finite numbers"
                    )));
                }
                let spec = format!("{name}=0:1:2");
                let mut param = madrc::study::sweep::Param::parse(&spec).map_err(scenario_error)?;
                param.values = values;
                param
            }
        };
        ps.push(param);
    }
    let pool = pool(jobs)?;
    let (points, raised) = long_call(py, progress, |halt, done| {
        pool.install(|| {
            madrc::study::sweep::run_until(
                &scenario.scenario,
                &ps,
                metric,
                &|d| {
                    done.fetch_max(d, Ordering::Relaxed);
                },
                halt,
            )
        })
    })?;
    let points = points.map_err(|e| scenario_error(format!("{}: {e}", scenario.name)))?;
    let js = serde_json::json!({
        "params": ps.iter().map(|p| serde_json::json!({"name": p.name, "values": p.values, "log": p.log})).collect::<Vec<_>>(),
        "metric": metric,
        "points": points,
    });
    Ok((js.to_string(), raised.map(|e| e.into_value(py).into_any())))
}

/// Percentiles p5, p50, p95 and the maximum of `values` (linear interpolation, as numpy's
/// default), as `madrc montecarlo`'s summary computes them.
#[pyfunction]
pub fn percentiles(values: Vec<f64>) -> (f64, f64, f64, f64) {
    let p = mc::percentiles(&values);
    (p.p5, p.p50, p.p95, p.max)
}

/// Removes the folders of the plant FMUs this process extracted (called at interpreter exit).
#[pyfunction]
pub fn _remove_extracted_fmus() {
    madrc::solve::fmu_plant::remove_extracted();
}

/// Raises a Rust panic inside the guard: the test that no panic crosses the boundary.
#[pyfunction]
pub fn _panic_for_test() -> PyResult<()> {
    guard(|| -> PyResult<()> { panic!("deliberate panic for the boundary test") })
}
