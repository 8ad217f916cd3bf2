//! What each command writes, for every front end (CLI, Python, web): the CSV and JSON layouts and
//! the figures, staged into a [`Staged`] set that the caller commits. Full precision in files
//! (shortest round-trip `{:e}`), units in every header.

use crate::io::output::{io_err, OutputError, Staged, TRAJECTORY_COLUMNS};
use crate::io::plot::{self, Figure, Grid2, HeatScale, Panel, Series, PALETTE};
use crate::io::report;
use crate::model::plant::{a_unit, b_unit, state_unit, EhaPhysical};
use crate::scenario::Model;
use crate::solve::sim::{Outcome, Sample};
use crate::study::compare::{self, Row};
use crate::study::montecarlo::{self, Status};
use crate::study::sweep::{self, Param};
use std::fmt::Write as _;
use std::io::Write as _;

/// `madrc analyze --json` of a scenario of any family, as the front ends without figures (the
/// tuning page, Python) give it: the JSON text and whether the sampled-data loop is stable. The
/// modified ADRC gets the paper's analysis ([`report::analyze`]), LADRC and PID their loop's
/// ([`crate::io::family_report::analyze_family`]).
pub fn analysis_json(
    scenario: &crate::scenario::Scenario,
    model: &Model,
) -> Result<(String, bool), String> {
    if model.family().is_madrc() {
        model.madrc("the analysis")?;
        let (r, _) = report::analyze(scenario, model);
        Ok((
            report_json(&r).map_err(|e| e.to_string())?,
            r.stable_sampled,
        ))
    } else {
        let r = crate::io::family_report::analyze_family(scenario, model)?;
        let js = family_report_json(&r).map_err(|e| e.to_string())?;
        Ok((js, r.stable_sampled))
    }
}

/// A LADRC or PID analysis as `analysis.json` and `madrc analyze --json` print it.
pub fn family_report_json(
    r: &crate::io::family_report::FamilyReport,
) -> Result<String, OutputError> {
    Ok(serde_json::to_string_pretty(r)?)
}

/// The analysis report as `analysis.json` and `madrc analyze --json` print it.
pub fn report_json(r: &report::Report) -> Result<String, OutputError> {
    Ok(serde_json::to_string_pretty(r)?)
}

/// `madrc analyze`'s files: `analysis.json` (the report, `js` from [`report_json`]), the Bode plot of M and G, the two
/// stability maps and, when the simulation completed, u against eq. (56).
pub fn analyze_files(st: &mut Staged, js: &str, f: &report::Figures) -> Result<(), OutputError> {
    st.declare_family(&["eq56.svg", "eq56.png"]);
    st.write("analysis.json", js.as_bytes())?;
    st.figure("bode", &f.bode)?;
    for (name, map, ylab) in [
        ("stability_b_k0", &f.map_b_k0, "K0 [V/m]"),
        ("stability_b_w0", &f.map_b_w0, "w0 [rad/s]"),
    ] {
        let title = format!(
            "sampled-data stability map: max |z| over |b| x {}",
            ylab.split(' ').next().unwrap_or("")
        );
        for png in [false, true] {
            let p = st.path(&format!("{name}.{}", if png { "png" } else { "svg" }));
            plot::write_heatmap(map, &title, "|b| [m/(s^3 V)]", ylab, &p, png)?;
        }
    }
    if let Some(fig) = &f.eq56 {
        st.figure("eq56", fig)?;
    }
    st.figure("margins_bode", &f.loop_bode)?;
    st.figure("nyquist", &f.nyquist)?;
    st.figure("sensitivity", &f.sensitivity)?;
    Ok(())
}

/// `madrc compare`'s files: `compare.json` (rows and b sweep), `compare.csv`, `b_sweep.csv`
/// and the error and b-sweep plots.
pub fn compare_files(
    st: &mut Staged,
    rows: &[Row],
    sweep: &compare::BSweep,
) -> Result<(), OutputError> {
    st.write(
        "compare.json",
        serde_json::to_string_pretty(&serde_json::json!({ "rows": rows, "b_sweep": sweep }))?
            .as_bytes(),
    )?;
    let mut csv = String::from(
        "controller,rms_error [m],max_abs_error [m],max_abs_u [V],total_variation_u [V],outcome\n",
    );
    for r in rows {
        let m = r.metrics;
        let f = |v: Option<f64>| v.map(|x| format!("{x:e}")).unwrap_or_default();
        let _ = writeln!(
            csv,
            "{},{},{},{},{},\"{}\"",
            r.controller,
            f(m.map(|m| m.rms_error)),
            f(m.map(|m| m.max_abs_error)),
            f(m.map(|m| m.max_abs_u)),
            f(m.map(|m| m.total_variation_u)),
            r.outcome.replace('"', "'")
        );
    }
    st.write("compare.csv", csv.as_bytes())?;
    st.write("b_sweep.csv", b_sweep_csv(sweep).as_bytes())?;

    let stable: Vec<&Row> = rows.iter().filter(|r| r.metrics.is_some()).collect();
    let fig = Figure {
        title: "tracking error e(t), each controller on the same scenario (diverged runs omitted)"
            .into(),
        x_label: "t [s]".into(),
        panels: stable
            .iter()
            .enumerate()
            .map(|(k, r)| Panel {
                y_label: "e [m]".into(),
                y_range: None,
                series: vec![Series {
                    label: r.controller.clone(),
                    points: r.error_trace.clone(),
                    color: PALETTE[k % PALETTE.len()],
                }],
            })
            .collect(),
    };
    st.figure("errors", &fig)?;
    let fig = b_sweep_figure(
        sweep,
        "RMS error against the true b, designs fixed (jumps: loss of stability, clipped by the valve limit)",
        "log10(b [m/(s^3 V)])",
    );
    st.figure("b_sweep", &fig)?;
    Ok(())
}

/// A b sweep's plot: log10 of each controller's rms error against log10 b (gaps where a run
/// diverged).
fn b_sweep_figure(sweep: &compare::BSweep, title: &str, x_label: &str) -> Figure {
    Figure {
        title: title.into(),
        x_label: x_label.into(),
        panels: vec![Panel {
            y_label: "log10(rms_error [m])".into(),
            y_range: None,
            series: sweep
                .controllers
                .iter()
                .zip(&sweep.rms_error)
                .enumerate()
                .map(|(k, (c, v))| Series {
                    label: c.clone(),
                    points: sweep
                        .b
                        .iter()
                        .zip(v)
                        .map(|(b, r)| {
                            let y = r.filter(|x| *x > 0.0).map_or(f64::NAN, f64::log10);
                            (b.log10(), y)
                        })
                        .collect(),
                    color: PALETTE[k % PALETTE.len()],
                })
                .collect(),
        }],
    }
}

/// A b sweep as CSV: b in the units of y^(n) per V, then each controller's rms_error [m] (empty
/// where the run diverged).
fn b_sweep_csv(sweep: &compare::BSweep) -> String {
    let mut sc = String::from("b [m/(s^n V)]");
    for c in &sweep.controllers {
        let _ = write!(sc, ",{c} rms_error [m]");
    }
    sc.push('\n');
    for (i, b) in sweep.b.iter().enumerate() {
        let _ = write!(sc, "{b:e}");
        for c in &sweep.rms_error {
            let _ = write!(
                sc,
                ",{}",
                c[i].map(|v| format!("{v:e}")).unwrap_or_default()
            );
        }
        sc.push('\n');
    }
    sc
}

/// `madrc montecarlo`'s files: `runs.csv` (every run's draw, metrics and status, each column
/// with its unit), `summary.json` (percentiles, wall time, threads, units), the rms_error
/// distribution and the p5-p50-p95 envelope of e(t).
pub fn montecarlo_files(
    st: &mut Staged,
    o: &montecarlo::Outcome,
    s: &montecarlo::Summary,
    wall: f64,
    threads: usize,
) -> Result<(), OutputError> {
    st.declare_family(&["rms_error_distribution.svg", "rms_error_distribution.png"]);
    let csv = st.path("runs.csv");
    {
        let io = io_err(&csv);
        let write = || -> std::io::Result<()> {
            let mut w = std::io::BufWriter::new(std::fs::File::create(&csv)?);
            writeln!(w, "{}", run_columns(o).join(","))?;
            for r in &o.runs {
                writeln!(w, "{}", run_row(r).join(","))?;
            }
            w.flush()
        };
        write().map_err(io)?;
    }
    let mut js = serde_json::to_value(s)?;
    js["wall_time_s"] = serde_json::json!(wall);
    js["threads"] = serde_json::json!(threads);
    js["runs_per_second"] = serde_json::json!(s.runs as f64 / wall);
    js["units"] = serde_json::json!({"rms_error": "m", "max_abs_error": "m", "rms_error_second_half": "m", "max_abs_u": "V", "wall_time_s": "s"});
    st.write(
        "summary.json",
        serde_json::to_string_pretty(&js)?.as_bytes(),
    )?;

    // Distribution of rms_error: counts in 40 log-spaced bins.
    let vals: Vec<f64> = o
        .runs
        .iter()
        .filter_map(|r| r.metrics.map(|m| m.rms_error))
        .filter(|v| *v > 0.0)
        .collect();
    if !vals.is_empty() {
        let (lo, hi) = vals
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        let (lo, hi) = if hi > lo {
            (lo, hi * 1.000001)
        } else {
            (lo * 0.9, lo * 1.1)
        };
        let bins = 40;
        let mut c = vec![0usize; bins];
        for v in &vals {
            let k = (((v / lo).ln() / (hi / lo).ln()) * bins as f64) as usize;
            c[k.min(bins - 1)] += 1;
        }
        // One step outline: down to zero only at the two ends.
        let edge = |k: usize| (lo * (hi / lo).powf(k as f64 / bins as f64)).log10();
        let mut pts = vec![(edge(0), 0.0)];
        for (k, &n) in c.iter().enumerate() {
            pts.extend([(edge(k), n as f64), (edge(k + 1), n as f64)]);
        }
        pts.push((edge(bins), 0.0));
        let fig = Figure {
            title: format!("distribution of rms_error over {} runs", vals.len()),
            x_label: "log10(rms_error [m])".into(),
            panels: vec![Panel {
                y_label: "runs per bin".into(),
                y_range: None,
                series: vec![Series {
                    label: "runs".into(),
                    points: pts,
                    color: PALETTE[0],
                }],
            }],
        };
        st.figure("rms_error_distribution", &fig)?;
    }
    let env = &o.envelope;
    let t = &env.times;
    let q = |p: f64| -> Vec<(f64, f64)> {
        t.iter()
            .copied()
            .zip(env.quantile(p))
            .filter(|(_, v)| v.is_finite())
            .collect()
    };
    let fig = Figure {
        title: format!(
            "e(t) over {} runs: median and p5-p95 envelope",
            o.runs.len()
        ),
        x_label: "t [s]".into(),
        panels: vec![Panel {
            y_label: "e [m]".into(),
            y_range: None,
            series: vec![
                Series {
                    label: "p95".into(),
                    points: q(0.95),
                    color: PALETTE[3],
                },
                Series {
                    label: "p50".into(),
                    points: q(0.5),
                    color: PALETTE[0],
                },
                Series {
                    label: "p5".into(),
                    points: q(0.05),
                    color: PALETTE[2],
                },
            ],
        }],
    };
    st.figure("error_envelope", &fig)?;
    Ok(())
}

/// `madrc sweep`'s files: `sweep.csv` (each grid point's values, the metric and why a point
/// failed, every column with its unit) and the line plot (one parameter) or heatmap (two).
pub fn sweep_files(
    st: &mut Staged,
    name: &str,
    params: &[Param],
    points: &[sweep::Point],
    metric: &str,
    n: usize,
) -> Result<(), OutputError> {
    let mut csv = String::new();
    let names: Vec<String> = params
        .iter()
        .map(|p| format!("{} [{}]", p.name, p.unit(n)))
        .collect();
    let _ = writeln!(
        csv,
        "{},{metric} [{}],failure",
        names.join(","),
        sweep::metric_unit(metric)
    );
    for p in points {
        let v: Vec<String> = p.values.iter().map(|x| format!("{x:e}")).collect();
        let _ = writeln!(
            csv,
            "{},{},{}",
            v.join(","),
            if p.metric.is_finite() {
                format!("{:e}", p.metric)
            } else {
                String::new()
            },
            p.failure
                .as_deref()
                .map(|f| format!("\"{}\"", f.replace('"', "'")))
                .unwrap_or_default()
        );
    }
    st.write("sweep.csv", csv.as_bytes())?;
    let unit = sweep::metric_unit(metric);
    let axis = |p: &Param| format!("{} [{}]", p.name, p.unit(n));
    let draw = |st: &mut Staged| -> Result<(), OutputError> {
        if params.len() == 1 {
            let pts: Vec<(f64, f64)> = points
                .iter()
                .filter(|p| p.metric.is_finite())
                .map(|p| (p.values[0], p.metric))
                .collect();
            let fig = Figure {
                title: format!("{metric} against {} ({name})", params[0].name),
                x_label: axis(&params[0]),
                panels: vec![Panel {
                    y_label: format!("{metric} [{unit}]"),
                    y_range: None,
                    series: vec![Series {
                        label: metric.into(),
                        points: pts,
                        color: PALETTE[0],
                    }],
                }],
            };
            st.figure("sweep", &fig)?;
        } else {
            // Log axes for log grids (`:log`), linear ones otherwise.
            let (nx, ny) = (params[0].values.len(), params[1].values.len());
            let z: Vec<Vec<f64>> = (0..ny)
                .map(|j| (0..nx).map(|i| points[i * ny + j].metric).collect())
                .collect();
            let g = Grid2 {
                x: params[0].values.clone(),
                y: params[1].values.clone(),
                z,
                log_x: params[0].log,
                log_y: params[1].log,
            };
            let title = format!("{metric} [{unit}], grey: diverged");
            for png in [false, true] {
                let p = st.path(if png { "sweep.png" } else { "sweep.svg" });
                plot::write_grid(
                    &g,
                    HeatScale::LogValue,
                    &title,
                    &axis(&params[0]),
                    &axis(&params[1]),
                    &p,
                    png,
                )?;
            }
        }
        Ok(())
    };
    draw(st)
}

/// The header of `runs.csv`: every column with its unit.
pub fn run_columns(o: &montecarlo::Outcome) -> Vec<String> {
    let first = o.runs.first();
    let n = first.map_or(0, |r| r.draw.a.len());
    let mut cols = vec!["run [-]".to_string()];
    if first.is_some_and(|r| r.draw.eha.is_some()) {
        for (name, unit) in EhaPhysical::FIELDS {
            cols.push(format!("{name} [{unit}]"));
        }
    }
    for i in 0..n {
        cols.push(format!("a{i} [{}]", a_unit(n, i)));
    }
    cols.push(format!("b [{}]", b_unit(n)));
    for c in [
        "dead_zone_left [V]",
        "dead_zone_right [V]",
        "dead_zone_slope_left [-]",
        "dead_zone_slope_right [-]",
        "disturbance_scale [-]",
        "noise_std [m]",
    ] {
        cols.push(c.into());
    }
    for i in 0..first.map_or(0, |r| r.draw.x0.len()) {
        cols.push(format!("x0_{i} [{}]", state_unit(i)));
    }
    // Parameters of a plant FMU, in the FMU's own units.
    for (name, _) in first.map_or(&[][..], |r| &r.draw.fmu[..]) {
        cols.push(format!("fmu.{name} [FMU units]"));
    }
    for c in [
        "rms_error [m]",
        "max_abs_error [m]",
        "rms_error_second_half [m]",
        "max_abs_u [V]",
        "total_variation_u [V]",
        "error_estimate [m]",
        "status",
        "diverged_at [s]",
        "reason",
    ] {
        cols.push(c.into());
    }
    cols
}

/// One row of `runs.csv`, in the order of [`run_columns`].
pub fn run_row(r: &montecarlo::Run) -> Vec<String> {
    let d = &r.draw;
    let num = |v: f64| format!("{v:e}");
    let mut row = vec![r.index.to_string()];
    if let Some(p) = &d.eha {
        row.extend(p.values().map(num));
    }
    row.extend(d.a.iter().map(|&x| num(x)));
    row.push(num(d.b));
    let dz = d.dead_zone.map_or([f64::NAN; 4], |z| {
        [z.left, z.right, z.slope_left, z.slope_right]
    });
    row.extend(dz.map(num));
    row.push(num(d.disturbance_scale));
    row.push(num(d.noise_std));
    row.extend(d.x0.iter().map(|&x| num(x)));
    row.extend(d.fmu.iter().map(|(_, x)| num(*x)));
    let metric = |v: f64| {
        if r.metrics.is_some() {
            num(v)
        } else {
            String::new()
        }
    };
    let m = r.metrics.unwrap_or_default();
    for v in [
        m.rms_error,
        m.max_abs_error,
        m.rms_error_second_half,
        m.max_abs_u,
        m.total_variation_u,
        r.error_estimate,
    ] {
        row.push(metric(v));
    }
    match &r.status {
        Status::Ok => row.extend(["ok".into(), String::new(), String::new()]),
        Status::Diverged { time, reason } => row.extend([
            "diverged".into(),
            num(*time),
            format!("\"{}\"", reason.replace('"', "'")),
        ]),
    }
    row
}

/// Every file `madrc simulate` can write: a run's output directory holds one run's files, so a
/// run removes those of the family it did not write (a failed run's `failure.json` beside a
/// trajectory, or a finished run's summary and figures).
pub const SIMULATE_FAMILY: [&str; 5] = [
    "trajectory.csv",
    "summary.json",
    "tracking.svg",
    "tracking.png",
    "failure.json",
];

/// `madrc simulate`'s files besides the streamed `trajectory.csv`: `summary.json` (every metric,
/// the integrator's work, the gains, units) and the tracking figure. For a plan played open loop
/// (`played`: its file), the summary names the plan in `played` in place of the gains.
pub fn simulate_files(
    staged: &mut Staged,
    name: &str,
    model: &Model,
    samples: &[Sample],
    outcome: &Outcome,
    wall: f64,
    played: Option<&str>,
) -> Result<(), OutputError> {
    let mut summary = simulate_summary(name, model, outcome, wall);
    if let (Some(plan), Some(o)) = (played, summary.as_object_mut()) {
        o.remove("observer_gains");
        o.insert("played".into(), serde_json::Value::from(plan));
    }
    staged.write(
        "summary.json",
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    let fig =
        crate::io::output::tracking_figure_of(samples, &format!("madrc: tracking, {name}"), model);
    staged.figure("tracking", &fig)?;
    Ok(())
}

/// `summary.json` of `madrc simulate`: every metric, the integrator's work, the gains and the
/// units, for the scenario `name` run in `wall` seconds.
pub fn simulate_summary(
    name: &str,
    model: &Model,
    outcome: &Outcome,
    wall: f64,
) -> serde_json::Value {
    let m = &outcome.metrics;
    let units: serde_json::Map<String, serde_json::Value> = TRAJECTORY_COLUMNS
        .iter()
        .copied()
        .chain(
            crate::io::output::plant_columns(model)
                .iter()
                .map(|(c, u, _)| (*c, *u)),
        )
        .map(|(c, u)| (c.to_string(), serde_json::Value::from(u)))
        .collect();
    serde_json::json!({
        "scenario": name,
        "rms_error": m.rms_error,
        "max_abs_error": m.max_abs_error,
        "rms_error_second_half": m.rms_error_second_half,
        "max_abs_error_second_half": m.max_abs_error_second_half,
        "iae": m.iae,
        "itae": m.itae,
        "max_abs_u": m.max_abs_u,
        "total_variation_u": m.total_variation_u,
        "steps": m.steps,
        "ts": model.settings.ts,
        "duration": model.settings.duration,
        "wall_time_s": wall,
        "integrator": outcome.integrator,
        "tolerance_met": outcome.integrator.tolerance_met(),
        "observer_gains": model_gains(model),
        "units": {
            "rms_error": "m", "max_abs_error": "m", "rms_error_second_half": "m",
            "max_abs_error_second_half": "m", "iae": "m s", "itae": "m s^2", "max_abs_u": "V",
            "total_variation_u": "V", "ts": "s", "duration": "s", "wall_time_s": "s",
            "integrator": {"error_estimate": "m", "tolerance": "m"},
            "trajectory_columns": units,
        },
    })
}

fn model_gains(model: &Model) -> Vec<f64> {
    crate::control::controller::AnyMadrc::<f64>::build(&model.controller, model.settings.ts)
        .map(|c| c.observer_gains().to_vec())
        .unwrap_or_default()
}

/// `madrc compare --tune`'s files: `fair.json` (everything), `fair.csv` (one row per family:
/// gains, worst and mean rms error, effort, sensor-induced u, radius, Monte Carlo), `fair_b_sweep.csv`,
/// `pareto.csv`, and the Pareto and b-sweep plots.
pub fn fair_files(st: &mut Staged, fair: &crate::study::tune::Fair) -> Result<(), OutputError> {
    st.write("fair.json", serde_json::to_string_pretty(fair)?.as_bytes())?;
    let mut csv = String::from(
        "family,gains,worst_rms_error [m],mean_rms_error [m],max_abs_u [V],rms_u_dot [V/s],\
         total_variation_u [V],sensor_u_rms [V],worst_radius [1],worst_ms [1],robustly_stable,\
         untuned_worst_rms_error [m],mc_runs,mc_diverged,mc_rms_error_p50 [m],mc_rms_error_max [m]\n",
    );
    for (t, mc) in fair.tuned.iter().zip(&fair.monte_carlo) {
        let e = &t.evaluation;
        let gains: Vec<String> = t
            .gain_names
            .iter()
            .zip(&t.design.gains)
            .map(|(n, g)| format!("{n} = {g:e}"))
            .collect();
        let _ = writeln!(
            csv,
            "{},\"{}\",{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{:e},{},{},{},{}",
            t.family.label(),
            gains.join("; "),
            e.worst_rms_error,
            e.mean_rms_error,
            e.max_abs_u,
            e.rms_u_dot,
            e.total_variation_u,
            e.sensor_u_rms,
            e.worst_radius,
            e.worst_ms,
            e.robustly_stable,
            t.start_evaluation.worst_rms_error,
            mc.as_ref().map_or(0, |m| m.runs),
            mc.as_ref().map_or(0, |m| m.diverged),
            mc.as_ref()
                .map_or(String::new(), |m| format!("{:e}", m.rms_error.p50)),
            mc.as_ref()
                .map_or(String::new(), |m| format!("{:e}", m.rms_error.max)),
        );
    }
    st.write("fair.csv", csv.as_bytes())?;
    let s = &fair.b_sweep;
    st.write("fair_b_sweep.csv", b_sweep_csv(s).as_bytes())?;
    let mut pc =
        String::from("family,sensor_u_limit [V],sensor_u_rms [V],worst_rms_error [m],gains\n");
    for (t, front) in fair.tuned.iter().zip(&fair.pareto) {
        for p in front {
            let g: Vec<String> = p.gains.iter().map(|g| format!("{g:e}")).collect();
            let _ = writeln!(
                pc,
                "{},{},{:e},{:e},\"{}\"",
                t.family.label(),
                p.sensor_u_limit.map_or(String::new(), |l| format!("{l:e}")),
                p.sensor_u_rms,
                p.worst_rms_error,
                g.join(" ")
            );
        }
    }
    st.write("pareto.csv", pc.as_bytes())?;
    let log = |x: f64| if x > 0.0 { x.log10() } else { f64::NAN };
    let fig = Figure {
        title: "tuned under a limit on the sensor-induced command: worst rms error over the box"
            .into(),
        x_label: "log10(sensor-induced rms u [V])".into(),
        panels: vec![Panel {
            y_label: "log10(worst rms error [m])".into(),
            y_range: None,
            series: fair
                .tuned
                .iter()
                .zip(&fair.pareto)
                .enumerate()
                .map(|(k, (t, front))| {
                    let mut pts: Vec<(f64, f64)> = front
                        .iter()
                        .map(|p| (log(p.sensor_u_rms), log(p.worst_rms_error)))
                        .collect();
                    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                    Series {
                        label: t.family.label().into(),
                        points: pts,
                        color: PALETTE[k % PALETTE.len()],
                    }
                })
                .collect(),
        }],
    };
    st.figure("pareto", &fig)?;
    let fig = b_sweep_figure(
        s,
        "tuned designs: rms error against the true b (nominal a, full run)",
        "log10(|b| [m/(s^n V)])",
    );
    st.figure("fair_b_sweep", &fig)?;
    Ok(())
}
