//! `madrc montecarlo` and `madrc sweep`.

use crate::{load, print, Failure};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use madrc::base::text::num;
use madrc::io::artifacts;
use madrc::io::output::Staged;
use madrc::study::montecarlo::{self};
use madrc::study::sweep::{self, Param};
use std::fmt::Write as _;
use std::io::IsTerminal;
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

/// A counter without a known end on a terminal's stderr (its message names the stage); hidden
/// otherwise.
pub(crate) fn spinner(what: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
    b.set_style(
        ProgressStyle::with_template(&format!("{{spinner}} {{msg}}: {{pos}} {what}  {{elapsed}}"))
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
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
    montecarlo::check(&scenario, &model)
        .map_err(|e| Failure::Input(anyhow::anyhow!("{name}: {e}")))?;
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
    let mut st = Staged::new(out).map_err(|e| Failure::Run(e.into()))?;
    artifacts::montecarlo_files(&mut st, &outcome, &summary, wall, threads)
        .and_then(|()| st.commit().map(|_| ()))
        .map_err(|e| Failure::Run(e.into()))?;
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
    if summary.over_tolerance > 0 {
        eprintln!(
            "warning: {name}: {} of {} runs did not meet [simulation] tolerance = {} m (largest \
             estimated global position error {} m; runs.csv's error_estimate [m] names them). \
             Where rounding sets the error, more substeps do not lower it; a larger tolerance \
             costs less.",
            summary.over_tolerance,
            summary.runs,
            num(scenario.simulation.tolerance.unwrap_or(0.0)),
            num(summary.error_estimate_max),
        );
    }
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
    let n = model.plant.a().len();
    artifacts::sweep_files(&mut st, &name, &params, &points, metric, n)
        .map_err(|e| Failure::Run(e.into()))?;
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
