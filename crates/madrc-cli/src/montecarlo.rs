//! `madrc montecarlo` and `madrc sweep`.

use crate::{load, print, Failure};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use madrc::human::num;
use madrc::montecarlo::{self, Status};
use madrc::output::Staged;
use madrc::plant::{a_unit, b_unit, state_unit, EhaPhysical};
use madrc::plot::{self, Figure, Grid2, HeatScale, Panel, Series, PALETTE};
use madrc::sweep::{self, Param};
use std::fmt::Write as _;
use std::io::{IsTerminal, Write as _};
use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::Instant;

fn pool(jobs: Option<usize>) -> Result<rayon::ThreadPool, Failure> {
    if jobs == Some(0) {
        return Err(Failure::Input(anyhow::anyhow!(
            "--jobs = 0: allowed 1 or more"
        )));
    }
    // More workers than cores cannot speed up CPU-bound runs: cap at the core count.
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = match jobs {
        Some(j) if j > cores => {
            eprintln!("note: --jobs {j} capped at the {cores} cores of this machine");
            cores
        }
        Some(j) => j,
        None => cores,
    };
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Failure::Run(e.into()))
}

/// A progress bar on a terminal's stderr; hidden otherwise.
fn progress_bar(len: u64, what: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    b.set_style(
        ProgressStyle::with_template(&format!(
            "{{bar:40}} {{pos}}/{{len}} {what}  {{per_sec}}  eta {{eta}}"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    b
}

/// Memory available to a new allocation [bytes] (Linux's MemAvailable), when known.
fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

pub(crate) fn run(
    path: Option<&Path>,
    runs: usize,
    seed: u64,
    jobs: Option<usize>,
    out: &Path,
) -> Result<(), Failure> {
    if runs == 0 || runs > montecarlo::MAX_RUNS {
        return Err(Failure::Input(anyhow::anyhow!(
            "--runs = {runs}: allowed 1 ..= {} (each run's draw and metrics are kept in memory)",
            montecarlo::MAX_RUNS
        )));
    }
    if let Some(avail) = available_memory() {
        let need = runs as u64 * montecarlo::BYTES_PER_RUN;
        if need > avail / 2 {
            return Err(Failure::Input(anyhow::anyhow!(
                "--runs = {runs}: needs about {} MB for the runs kept in memory, more than half of the {} MB available",
                need / 1_000_000,
                avail / 1_000_000
            )));
        }
    }
    let (name, scenario, model) = load(path)?;
    let pool = pool(jobs)?;
    // Ctrl-C: stop after the runs in flight (chunks last about half a second), then write what
    // is done; a second Ctrl-C exits at once without writing.
    crate::GRACEFUL.store(true, Ordering::SeqCst);
    let stop = &crate::STOP;
    if scenario.uncertainty.is_none() {
        eprintln!(
            "warning: the scenario has no [uncertainty] section: every run will be identical"
        );
    }
    let bar = progress_bar(runs as u64, "runs");
    let start = Instant::now();
    // Chunks only pace progress and Ctrl-C; they do not change results. A small first chunk
    // measures the speed; the library sizes the next ones to about half a second.
    let chunk = 2 * montecarlo::LANES * pool.current_num_threads();
    let outcome = pool.install(|| {
        montecarlo::run(&scenario, &model, runs, seed, chunk, stop, |d| {
            bar.set_position(d as u64)
        })
    });
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let summary = outcome.summary(runs, seed);
    let threads = pool.current_num_threads();
    write_mc(&outcome, &summary, wall, threads, out).map_err(Failure::Run)?;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{name}: {} runs ({} diverged) in {} s on {threads} threads: {} runs/s{}",
        summary.runs,
        summary.diverged,
        num(wall),
        num(summary.runs as f64 / wall),
        if summary.interrupted {
            " (interrupted)"
        } else {
            ""
        }
    );
    let _ = writeln!(
        s,
        "{:<24}{:>13}{:>13}{:>13}{:>13}",
        "metric", "p5", "p50", "p95", "max"
    );
    for (label, p) in [
        ("rms_error [m]", &summary.rms_error),
        ("max_abs_error [m]", &summary.max_abs_error),
        ("rms_error_2nd_half [m]", &summary.rms_error_second_half),
        ("max_abs_u [V]", &summary.max_abs_u),
    ] {
        let _ = writeln!(
            s,
            "{label:<24}{:>13}{:>13}{:>13}{:>13}",
            num(p.p5),
            num(p.p50),
            num(p.p95),
            num(p.max)
        );
    }
    let _ = writeln!(s, "outputs in {}", out.display());
    print(&s).map_err(|e| Failure::Run(e.into()))?;
    if summary.interrupted {
        return Err(Failure::Run(anyhow::anyhow!(
            "interrupted: {} of {} runs written",
            summary.runs,
            runs
        )));
    }
    if summary.runs > 0 && summary.diverged == summary.runs {
        return Err(Failure::Run(anyhow::anyhow!(
            "every one of the {} runs diverged (runs.csv names when each stopped)",
            summary.runs
        )));
    }
    Ok(())
}

fn write_mc(
    o: &montecarlo::Outcome,
    s: &montecarlo::Summary,
    wall: f64,
    threads: usize,
    out: &Path,
) -> anyhow::Result<()> {
    let mut st =
        Staged::new(out)?.family(&["rms_error_distribution.svg", "rms_error_distribution.png"]);
    let csv = st.path("runs.csv");
    {
        let mut w = std::io::BufWriter::new(std::fs::File::create(&csv)?);
        writeln!(w, "{}", run_columns(o).join(","))?;
        for r in &o.runs {
            writeln!(w, "{}", run_row(r).join(","))?;
        }
        w.flush()?;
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
    st.commit()?;
    Ok(())
}

pub(crate) fn sweep(
    path: Option<&Path>,
    specs: &[String],
    metric: &str,
    jobs: Option<usize>,
    out: &Path,
) -> Result<(), Failure> {
    if specs.len() > 2 {
        return Err(Failure::Input(anyhow::anyhow!(
            "--param given {} times: allowed once or twice",
            specs.len()
        )));
    }
    let params: Vec<Param> = specs
        .iter()
        .map(|s| Param::parse(s))
        .collect::<Result<_, _>>()
        .map_err(|e| Failure::Input(anyhow::anyhow!("{e}")))?;
    let (name, scenario, model) = load(path)?;
    let pool = pool(jobs)?;
    let start = Instant::now();
    let total: usize = params.iter().map(|p| p.values.len()).product();
    let bar = progress_bar(total as u64, "points");
    let points = pool
        .install(|| sweep::run(&scenario, &params, metric, &|d| bar.set_position(d as u64)))
        .map_err(|e| Failure::Input(anyhow::anyhow!("{e}")))?;
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let mut st = Staged::new(out).map_err(|e| Failure::Run(e.into()))?;
    let mut csv = String::new();
    let n = model.plant.a().len();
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
    for p in &points {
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
    st.write("sweep.csv", csv.as_bytes())
        .map_err(|e| Failure::Run(e.into()))?;
    let unit = sweep::metric_unit(metric);
    let axis = |p: &Param| format!("{} [{}]", p.name, p.unit(n));
    let draw = |st: &mut Staged| -> anyhow::Result<()> {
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
    draw(&mut st).map_err(Failure::Run)?;
    st.commit().map_err(|e| Failure::Run(e.into()))?;
    let failed = points.iter().filter(|p| p.failure.is_some()).count();
    print(&format!(
        "{name}: {} points ({failed} diverged) in {} s; {metric} in {}/sweep.csv\n",
        points.len(),
        num(wall),
        out.display()
    ))
    .map_err(|e| Failure::Run(e.into()))?;
    if failed == points.len() {
        return Err(Failure::Run(anyhow::anyhow!(
            "every one of the {failed} grid points diverged (sweep.csv names why)"
        )));
    }
    Ok(())
}

/// The header of `runs.csv`: every column with its unit.
fn run_columns(o: &montecarlo::Outcome) -> Vec<String> {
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
    for c in [
        "rms_error [m]",
        "max_abs_error [m]",
        "rms_error_second_half [m]",
        "max_abs_u [V]",
        "total_variation_u [V]",
        "status",
        "diverged_at [s]",
        "reason",
    ] {
        cols.push(c.into());
    }
    cols
}

/// One row of `runs.csv`, in the order of [`run_columns`].
fn run_row(r: &montecarlo::Run) -> Vec<String> {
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
