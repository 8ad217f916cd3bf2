//! Parameter sweeps: one or two scenario parameters on a grid, a metric per point, in parallel.

use crate::model::plant::{a_unit, b_unit, DeadZone, EhaPhysical};
use crate::model::valve_cylinder::ValveCylinderParams;
use crate::scenario::{Model, Scenario};
use crate::solve::metrics::Metrics;
use rayon::prelude::*;
use serde::Serialize;

/// One swept parameter: `NAME=LO:HI:N` or `NAME=LO:HI:N:log`.
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    /// Name: `k0`, `gamma`, `w0`, `b`, `a0` .. `a7`, `dead_zone` (half-width, V), `noise_std` (m),
    /// or `eha.FIELD`, a physical parameter (SI) of a scenario given by `[plant.eha]`.
    pub name: String,
    /// Grid values.
    pub values: Vec<f64>,
    /// The grid is log-spaced (`:log`).
    pub log: bool,
}

/// Names accepted by [`Param::parse`].
pub const NAMES: &str = "k0, gamma, w0 (modified ADRC), kp, ki, kd, n (PID), wc, wo, b0 (LADRC), b, a0 .. a(n-1), dead_zone, noise_std, eha.FIELD \
     (bulk_modulus, volume, leakage, mass, spring, damper, area, supply_pressure, valve_gain), \
     fmu.NAME (a Real parameter of a plant FMU), valve_cylinder.FIELD (a parameter of \
     [plant.valve_cylinder], SI)";

impl Param {
    /// Parses `NAME=LO:HI:N[:log]`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (name, range) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: expected NAME=LO:HI:N[:log]"))?;
        let parts: Vec<&str> = range.split(':').collect();
        if parts.len() < 3 || parts.len() > 4 || (parts.len() == 4 && parts[3] != "log") {
            return Err(format!("`{s}`: expected NAME=LO:HI:N[:log]"));
        }
        let num = |x: &str, what: &str| {
            x.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("`{s}`: {what} = `{x}` is not a finite number"))
        };
        let (lo, hi) = (num(parts[0], "LO")?, num(parts[1], "HI")?);
        let n: usize = parts[2]
            .parse()
            .ok()
            .filter(|&n| (1..=1000).contains(&n))
            .ok_or_else(|| format!("`{s}`: N = `{}` must be an integer in 1 ..= 1000", parts[2]))?;
        let log = parts.len() == 4;
        if log && (lo <= 0.0 || hi <= 0.0) {
            return Err(format!("`{s}`: a log grid needs LO, HI > 0"));
        }
        let values = (0..n)
            .map(|i| {
                let f = if n == 1 {
                    0.0
                } else {
                    i as f64 / (n - 1) as f64
                };
                if log {
                    lo * (hi / lo).powf(f)
                } else {
                    lo + f * (hi - lo)
                }
            })
            .collect();
        Ok(Param {
            name: name.to_string(),
            values,
            log,
        })
    }

    /// The parameter's unit (SI) for a plant of order `n`.
    pub fn unit(&self, n: usize) -> String {
        match self.name.as_str() {
            "k0" => "V/m".into(),
            "gamma" | "w0" | "wc" | "wo" => "rad/s".into(),
            "kp" => "V/m".into(),
            "ki" => "V/(m s)".into(),
            "kd" => "V s/m".into(),
            "n" => "-".into(),
            "b0" => b_unit(n),
            "b" => b_unit(n),
            "dead_zone" => "V".into(),
            "noise_std" => "m".into(),
            f if f.starts_with("eha.") => EhaPhysical::unit(&f[4..]).unwrap_or("-").into(),
            f if f.starts_with("fmu.") => "FMU's".into(),
            f if f.starts_with("valve_cylinder.") => {
                ValveCylinderParams::unit(&f[15..]).unwrap_or("-").into()
            }
            a => a[1..].parse().map_or_else(|_| "-".into(), |i| a_unit(n, i)),
        }
    }

    /// Sets the parameter on a scenario, as if the file had said so; [`Scenario::build`] then
    /// validates the point exactly as it validates a file.
    ///
    /// `b` on a plant given by `[plant.eha]` scales `valve_gain` so that b at rest is `v`; `a_i`
    /// needs a plant given by `a` (with `[plant.eha]`, a follows from the physical parameters:
    /// sweep `eha.FIELD`).
    pub fn apply(&self, s: &mut Scenario, v: f64) -> Result<(), String> {
        let n = s.plant.order;
        let plant_param = matches!(self.name.as_str(), "b" | "dead_zone")
            || self.name.starts_with("eha.")
            || (self.name.starts_with('a') && self.name[1..].parse::<usize>().is_ok());
        if plant_param && s.plant.fmu.is_some() {
            return Err(format!(
                "--param `{}`: the scenario's plant is an FMU ([plant.fmu]): sweep its parameters as fmu.NAME",
                self.name
            ));
        }
        if plant_param && s.plant.valve_cylinder.is_some() {
            return Err(format!(
                "--param `{}`: the scenario's plant is a valve-cylinder ([plant.valve_cylinder]): sweep its parameters as valve_cylinder.FIELD",
                self.name
            ));
        }
        match self.name.as_str() {
            field if field.starts_with("valve_cylinder.") => {
                let vc = s.plant.valve_cylinder.as_mut().ok_or_else(|| {
                    format!("--param `{field}`: the scenario has no [plant.valve_cylinder]")
                })?;
                let slot = vc.field_mut(&field[15..]).ok_or_else(|| {
                    format!(
                        "--param `{field}`: not a field of [plant.valve_cylinder] ({})",
                        ValveCylinderParams::FIELDS
                            .iter()
                            .map(|f| f.0)
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                })?;
                *slot = v;
            }
            field if field.starts_with("fmu.") => {
                let f =
                    s.plant.fmu.as_mut().ok_or_else(|| {
                        format!("--param `{field}`: the scenario has no [plant.fmu]")
                    })?;
                f.start.insert(field[4..].to_string(), v);
            }
            "k0" => s.controller.k0 = Some(v),
            "gamma" => s.controller.gamma = Some(v),
            "kp" => s.controller.kp = Some(v),
            "ki" => s.controller.ki = Some(v),
            "kd" => s.controller.kd = Some(v),
            "n" => s.controller.n = Some(v),
            "wc" => s.controller.wc = Some(v),
            "wo" => s.controller.wo = Some(v),
            "b0" => s.controller.b0 = Some(v),
            "w0" => {
                s.controller.w0 = Some(v);
                s.controller.observer_gains = None;
            }
            "b" => match &mut s.plant.eha {
                Some(e) => {
                    let rest = e.gain_at_rest();
                    e.valve_gain *= v / rest;
                }
                None => s.plant.b = Some(v),
            },
            "dead_zone" => {
                let (slope_left, slope_right) = s
                    .plant
                    .dead_zone
                    .map_or((1.0, 1.0), |d| (d.slope_left, d.slope_right));
                s.plant.dead_zone = Some(DeadZone {
                    left: -v,
                    right: v,
                    slope_left,
                    slope_right,
                });
            }
            field if field.starts_with("eha.") => {
                let name = &field[4..];
                let e = s.plant.eha.as_mut().ok_or_else(|| {
                    format!("--param `{field}`: the scenario has no [plant.eha] table")
                })?;
                let slot = e
                    .field_mut(name)
                    .ok_or_else(|| format!("--param `{field}`: allowed {NAMES}"))?;
                *slot = v;
            }
            "noise_std" => s.measurement.noise_std = v,
            a if a.starts_with('a') && a[1..].parse::<usize>().is_ok_and(|i| i < n) => {
                let i: usize = a[1..].parse().unwrap_or(0);
                let c = s.plant.a.as_mut().ok_or_else(|| {
                    format!(
                        "--param `{a}`: the scenario's plant is given by [plant.eha] (a follows from it): sweep eha.FIELD"
                    )
                })?;
                c[i] = v;
            }
            other => return Err(format!("--param `{other}`: allowed {NAMES}")),
        }
        Ok(())
    }
}

/// The scenario at one grid point: every parameter applied, then built (validated) as a file.
fn build_point(base: &Scenario, params: &[Param], vals: &[f64]) -> Result<Model, String> {
    let mut s = base.clone();
    for (p, &v) in params.iter().zip(vals) {
        p.apply(&mut s, v)?;
    }
    s.build().map_err(|e| {
        let at: Vec<String> = params
            .iter()
            .zip(vals)
            .map(|(p, v)| format!("{} = {}", p.name, madrc_core::error::Shown(*v)))
            .collect();
        format!("--param {}: {e}", at.join(", "))
    })
}

/// A metric of a run, by name.
pub fn metric(m: &Metrics, name: &str) -> Option<f64> {
    Some(match name {
        "rms_error" => m.rms_error,
        "max_abs_error" => m.max_abs_error,
        "rms_error_second_half" => m.rms_error_second_half,
        "max_abs_error_second_half" => m.max_abs_error_second_half,
        "iae" => m.iae,
        "itae" => m.itae,
        "max_abs_u" => m.max_abs_u,
        "total_variation_u" => m.total_variation_u,
        _ => return None,
    })
}

/// The unit of a metric accepted by [`metric`] (SI).
pub fn metric_unit(name: &str) -> &'static str {
    match name {
        "iae" => "m s",
        "itae" => "m s^2",
        "max_abs_u" | "total_variation_u" => "V",
        _ => "m",
    }
}

/// Metric names accepted by [`metric`].
pub const METRICS: &str = "rms_error, max_abs_error, rms_error_second_half, max_abs_error_second_half, iae, itae, max_abs_u, total_variation_u";

/// The failure of a grid point skipped because the sweep was stopped.
pub const NOT_RUN: &str = "not run: the sweep was interrupted";

/// One grid point.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Point {
    /// Parameter values, in the order given.
    pub values: Vec<f64>,
    /// The metric (NaN when the run diverged or the design was refused).
    pub metric: f64,
    /// Why there is no metric.
    pub failure: Option<String>,
}

/// Runs the grid (row-major over the parameters, the last fastest), in parallel. Every grid
/// point is validated as a scenario file before anything runs; the same name twice is refused.
/// `progress(done)` is called (from any worker) after each point.
pub fn run(
    scenario: &Scenario,
    params: &[Param],
    metric_name: &str,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Vec<Point>, String> {
    run_until(
        scenario,
        params,
        metric_name,
        progress,
        &std::sync::atomic::AtomicBool::new(false),
    )
}

/// [`run`], stopping early once `stop` is set: points not yet started are kept with the
/// failure [`NOT_RUN`] and a NaN metric; finished points are kept as they are.
pub fn run_until(
    scenario: &Scenario,
    params: &[Param],
    metric_name: &str,
    progress: &(dyn Fn(usize) + Sync),
    stop: &std::sync::atomic::AtomicBool,
) -> Result<Vec<Point>, String> {
    if metric(&Metrics::default(), metric_name).is_none() {
        return Err(format!("--metric `{metric_name}`: allowed {METRICS}"));
    }
    for (i, p) in params.iter().enumerate() {
        if params[..i].iter().any(|q| q.name == p.name) {
            return Err(format!(
                "--param `{}` given twice: each parameter at most once",
                p.name
            ));
        }
    }
    // a and b follow from the physical parameters: sweeping both would let the later override.
    let physical = params.iter().find(|p| p.name.starts_with("eha."));
    let derived = params.iter().find(|p| {
        p.name == "b" || (p.name.starts_with('a') && p.name[1..].parse::<usize>().is_ok())
    });
    if let (Some(e), Some(d)) = (physical, derived) {
        return Err(format!(
            "--param `{}` with `{}`: sweep either physical parameters or a and b, not both",
            e.name, d.name
        ));
    }
    let total: usize = params.iter().map(|p| p.values.len()).product();
    let values_at = |idx: usize| {
        let mut r = idx;
        let mut vals = vec![0.0; params.len()];
        for (k, p) in params.iter().enumerate().rev() {
            vals[k] = p.values[r % p.values.len()];
            r /= p.values.len();
        }
        vals
    };
    // Validate every grid point before running anything.
    (0..total)
        .into_par_iter()
        .try_for_each(|idx| build_point(scenario, params, &values_at(idx)).map(|_| ()))?;
    let done = std::sync::atomic::AtomicUsize::new(0);
    Ok((0..total)
        .into_par_iter()
        .map(|idx| {
            let vals = values_at(idx);
            if stop.load(std::sync::atomic::Ordering::Relaxed) {
                return Point {
                    values: vals,
                    metric: f64::NAN,
                    failure: Some(NOT_RUN.into()),
                };
            }
            let res = build_point(scenario, params, &vals)
                .and_then(|m| m.run(|_| {}).map_err(|e| e.to_string()));
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
            match res {
                Ok(o) => Point {
                    values: vals,
                    metric: metric(&o.metrics, metric_name).unwrap_or(f64::NAN),
                    failure: None,
                },
                Err(e) => Point {
                    values: vals,
                    metric: f64::NAN,
                    failure: Some(e),
                },
            }
        })
        .collect())
}
