//! `madrc compare`.

use crate::{load, print, Failure};
use madrc::io::artifacts;
use madrc::io::output::Staged;
use madrc::study::compare::{self, Row};
use std::fmt::Write as _;
use std::path::Path;

/// Gain margin [x], phase margin [deg], delay margin [samples], disk margin, Ms, as printed.
fn margin_cells(m: &madrc::analysis::margins::Margins) -> [String; 5] {
    let first =
        |v: Option<[f64; 2]>| v.map_or("-".to_string(), |x| madrc::base::text::sig(x[0], 4));
    [
        first(m.gain_margin),
        first(m.phase_margin_deg),
        m.delay_margin_samples
            .map_or("-".to_string(), |d| madrc::base::text::sig(d, 4)),
        madrc::base::text::sig(m.disk_margin[0], 3),
        madrc::base::text::sig(m.ms[0], 3),
    ]
}

fn table(name: &str, rows: &[Row]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{name}");
    let _ = writeln!(
        s,
        "{:<24}{:>14}{:>16}{:>14}{:>14}  outcome",
        "controller", "rms_error [m]", "max_abs_err [m]", "max_abs_u [V]", "TV(u) [V]"
    );
    for r in rows {
        match &r.metrics {
            Some(m) => {
                let _ = writeln!(
                    s,
                    "{:<24}{:>14}{:>16}{:>14}{:>14}  {}",
                    r.controller,
                    madrc::base::text::num(m.rms_error),
                    madrc::base::text::num(m.max_abs_error),
                    madrc::base::text::num(m.max_abs_u),
                    madrc::base::text::num(m.total_variation_u),
                    r.outcome
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "{:<24}{:>14}{:>16}{:>14}{:>14}  {}",
                    r.controller, "-", "-", "-", "-", r.outcome
                );
            }
        }
    }
    let _ = writeln!(
        s,
        "\nmargins, sampled loop with the plant linearised at rest (broken at the plant input):\n{:<24}{:>12}{:>12}{:>14}{:>10}{:>9}{:>9}  closed loop",
        "controller", "gain [x]", "phase [deg]", "delay [samp.]", "disk", "Ms", "Mt"
    );
    for r in rows {
        let Some(m) = &r.margins else { continue };
        let [gm, pm, dm, disk, ms] = margin_cells(m);
        let _ = writeln!(
            s,
            "{:<24}{:>12}{:>12}{:>14}{:>10}{:>9}{:>9}  {}",
            r.controller,
            gm,
            pm,
            dm,
            disk,
            ms,
            madrc::base::text::sig(m.mt[0], 3),
            match m.closed_loop_stable {
                Some(true) => "stable",
                Some(false) => "UNSTABLE (margins not meaningful)",
                None => "-",
            }
        );
    }
    s
}

pub(crate) fn run(path: Option<&Path>, json: bool, out: &Path) -> Result<(), Failure> {
    let (name, _, model) = load(path)?;
    let c = compare::comparison(&model);
    let mut st = Staged::new(out).map_err(|e| Failure::Run(e.into()))?;
    artifacts::compare_files(&mut st, &c.rows, &c.b_sweep)
        .and_then(|()| st.commit().map(|_| ()))
        .map_err(|e| Failure::Run(e.into()))?;
    let text = if json {
        serde_json::to_string_pretty(&c).map_err(|e| Failure::Run(e.into()))? + "\n"
    } else {
        table(&name, &c.rows) + &format!("outputs in {}\n", out.display())
    };
    print(&text).map_err(|e| Failure::Run(e.into()))?;
    if !c.rows.is_empty() && c.rows.iter().all(|r| r.metrics.is_none()) {
        return Err(Failure::Run(anyhow::anyhow!(
            "{name}: every one of the {} controllers failed (first: {}: {})",
            c.rows.len(),
            c.rows[0].controller,
            c.rows[0].outcome
        )));
    }
    Ok(())
}

/// `madrc compare --tune`'s options.
#[derive(clap::Args)]
pub(crate) struct TuneArgs {
    /// Seed of the tuner's restarts (--tune).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Nelder-Mead iterations per start (--tune; 1 ..= 100000).
    #[arg(long, default_value_t = 60)]
    pub iterations: u64,
    /// Restarts besides the untuned design (--tune; 0 ..= 100).
    #[arg(long, default_value_t = 1)]
    pub restarts: usize,
    /// Simulated horizon while tuning [s] (--tune; default: the scenario's duration).
    #[arg(long, allow_hyphen_values = true)]
    pub horizon: Option<f64>,
    /// Limit on the rms of u_dot [V/s] (--tune).
    #[arg(long, allow_hyphen_values = true)]
    pub effort_limit: Option<f64>,
    /// Limit on the sensor-induced rms of u [V] (--tune).
    #[arg(long, allow_hyphen_values = true)]
    pub sensor_u_limit: Option<f64>,
    /// Limit on the peak sensitivity Ms at every vertex of the box and the nominal plant
    /// (--tune; > 1).
    #[arg(long, allow_hyphen_values = true)]
    pub ms_max: Option<f64>,
    /// Limits on the sensor-induced u for the Pareto fronts, log-spaced and common to all
    /// families, from the loudest optimum to a quarter of the quietest (--tune; 0 ..= 20).
    #[arg(long, default_value_t = 5)]
    pub pareto: usize,
    /// Monte Carlo runs of each tuned design (--tune; 0 ..= 100000).
    #[arg(long, default_value_t = 100)]
    pub runs: usize,
}

fn bad(flag: &str, value: impl std::fmt::Display, allowed: &str) -> Failure {
    Failure::Input(anyhow::anyhow!("--{flag} = {value}: allowed {allowed}"))
}

fn fair_table(name: &str, f: &madrc::study::tune::Fair) -> String {
    use madrc::base::text::num;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{name}: every family tuned on the worst rms error over {} plants (box vertices and nominal, {} s runs), \
         stable over {} plants of the box",
        f.sim_points, madrc::base::text::sig(f.horizon, 4), f.stability_points
    );
    let _ = writeln!(
        s,
        "{:<15}{:>14}{:>14}{:>14}{:>12}{:>14}{:>14}{:>9}{:>16}{:>14}",
        "family",
        "worst rms [m]",
        "mean rms [m]",
        "untuned [m]",
        "max|u| [V]",
        "rms u' [V/s]",
        "sensor u [V]",
        "radius",
        "MC p50 rms [m]",
        "MC max [m]"
    );
    for (t, mc) in f.tuned.iter().zip(&f.monte_carlo) {
        let e = &t.evaluation;
        let _ = writeln!(
            s,
            "{:<15}{:>14}{:>14}{:>14}{:>12}{:>14}{:>14}{:>9}{:>16}{:>14}",
            t.family.label(),
            num(e.worst_rms_error),
            num(e.mean_rms_error),
            format!(
                "{}{}",
                num(t.start_evaluation.worst_rms_error),
                if t.start_evaluation.robustly_stable {
                    ""
                } else {
                    " (U)"
                }
            ),
            num(e.max_abs_u),
            num(e.rms_u_dot),
            num(e.sensor_u_rms),
            madrc::base::text::sig(e.worst_radius, 4),
            mc.as_ref().map_or("-".into(), |m| num(m.rms_error.p50)),
            mc.as_ref().map_or("-".into(), |m| format!(
                "{}{}",
                num(m.rms_error.max),
                if m.diverged > 0 {
                    format!(" ({} div.)", m.diverged)
                } else {
                    String::new()
                }
            )),
        );
    }
    if f.tuned.iter().any(|t| !t.start_evaluation.robustly_stable) {
        let _ = writeln!(
            s,
            "(U): the untuned design is not stable over the whole box (its worst rms is still simulated)"
        );
    }
    if !f.own_plant.is_empty() {
        let _ = writeln!(
            s,
            "on the scenario's own plant (designs tuned on its eq. (1) model above, run on the plant itself, {} s):\n{:<15}{:>14}{:>14}{:>12}  outcome",
            madrc::base::text::sig(f.full_duration, 4),
            "family",
            "rms [m]",
            "max|e| [m]",
            "max|u| [V]"
        );
        for (t, r) in f.tuned.iter().zip(&f.own_plant) {
            let cell = |g: fn(&madrc::solve::metrics::Metrics) -> f64| {
                r.metrics.as_ref().map_or("-".into(), |m| num(g(m)))
            };
            let _ = writeln!(
                s,
                "{:<15}{:>14}{:>14}{:>12}  {}",
                t.family.label(),
                cell(|m| m.rms_error),
                cell(|m| m.max_abs_error),
                cell(|m| m.max_abs_u),
                r.outcome
            );
        }
    }
    let _ = writeln!(
        s,
        "MC: {} runs of {} s each over the scenario's [uncertainty] (on the plant the scenario simulates)\n\ntuned gains:",
        f.monte_carlo
            .iter()
            .flatten()
            .map(|m| m.runs)
            .next()
            .unwrap_or(0),
        madrc::base::text::sig(f.full_duration, 4)
    );
    for t in &f.tuned {
        let g: Vec<String> = t
            .gain_names
            .iter()
            .zip(&t.design.gains)
            .map(|(n, g)| format!("{n} = {}", madrc::base::text::sig(*g, 5)))
            .collect();
        let _ = writeln!(
            s,
            "  {:<15}{}  (worst Ms over the vertices {}; {} designs evaluated{})",
            t.family.label(),
            g.join(", "),
            madrc::base::text::sig(t.evaluation.worst_ms, 3),
            t.evaluations,
            if t.evaluation.robustly_stable {
                ""
            } else {
                "; NOT robustly stable"
            }
        );
        if let Some(c) = &t.certification {
            let cuts = if c.added_plants.is_empty() {
                String::new()
            } else {
                format!(
                    "; {} tunings, {} destabilising plants added to the stability set",
                    c.rounds,
                    c.added_plants.len()
                )
            };
            let line = match (c.verdict.as_str(), &c.counterexample) {
                ("certified", _) => format!(
                    "proven over the whole box (madrc certify): every pole |z| < {}{cuts}",
                    madrc::base::text::sig(c.worst_radius_bound.unwrap_or(1.0), 7)
                ),
                ("counterexample", Some(x)) => format!(
                    "NOT certified: unstable at a = {:?}, b = {} (|z| = {}){cuts}",
                    x.a.iter()
                        .map(|v| madrc::base::text::sig(*v, 7))
                        .collect::<Vec<_>>(),
                    madrc::base::text::sig(x.b, 7),
                    madrc::base::text::sig(x.spectral_radius, 7)
                ),
                ("undecided", _) => {
                    format!("NOT certified: the proof's budget ran out (undecided){cuts}")
                }
                (_, _) => format!("not certifiable: {}", c.note.as_deref().unwrap_or("")),
            };
            let _ = writeln!(s, "  {:<15}{line}", "");
        }
    }
    let _ = writeln!(
        s,
        "\nmargins of the tuned designs, sampled loop, nominal plant linearised (broken at the plant input):\n{:<15}{:>12}{:>12}{:>14}{:>10}{:>9}",
        "family", "gain [x]", "phase [deg]", "delay [samp.]", "disk", "Ms"
    );
    for (t, m) in f.tuned.iter().zip(&f.margins) {
        let Some(m) = m else { continue };
        let [gm, pm, dm, disk, ms] = margin_cells(m);
        let _ = writeln!(
            s,
            "{:<15}{gm:>12}{pm:>12}{dm:>14}{disk:>10}{ms:>9}",
            t.family.label(),
        );
    }
    s
}

/// Most samples of the tuner's horizon (`--horizon` / Ts).
const HORIZON_SAMPLES: f64 = 1e7;

pub(crate) fn run_tuned(
    path: Option<&Path>,
    json: bool,
    out: &Path,
    a: &TuneArgs,
) -> Result<(), Failure> {
    let (name, scenario, model) = load(path)?;
    model
        .madrc("`madrc compare --tune` (it tunes the modified ADRC from the scenario's)")
        .map_err(|e| Failure::Input(anyhow::anyhow!("{name}: {e}")))?;
    let opts = madrc::study::tune::FairOptions {
        tune: madrc::study::tune::TuneOptions {
            seed: a.seed,
            iterations: a.iterations,
            restarts: a.restarts,
        },
        horizon: a.horizon,
        effort_limit: a.effort_limit,
        sensor_u_limit: a.sensor_u_limit,
        ms_max: a.ms_max,
        pareto_points: a.pareto,
        monte_carlo_runs: a.runs,
        monte_carlo_seed: a.seed,
    };
    opts.check(model.settings.ts)
        .map_err(|(field, value, allowed)| bad(&field.replace('_', "-"), value, &allowed))?;
    let horizon = a.horizon.unwrap_or(model.settings.duration);
    let samples = horizon / model.settings.ts;
    if samples > HORIZON_SAMPLES {
        return Err(bad(
            "horizon",
            horizon,
            &format!(
                "at most {HORIZON_SAMPLES:e} samples of Ts = {} s ({} s): every design the tuner tries is simulated over the horizon on each plant of the box",
                madrc::base::text::sig(model.settings.ts, 6),
                madrc::base::text::sig(HORIZON_SAMPLES * model.settings.ts, 6)
            ),
        ));
    }
    eprintln!(
        "{name}: tuning each family from {} starts of up to {} Nelder-Mead iterations, every design simulated for {} s ({} samples) on each plant of the box",
        a.restarts + 1,
        a.iterations,
        madrc::base::text::sig(horizon, 6),
        samples.round()
    );
    let bar = crate::montecarlo::spinner("designs evaluated");
    let fair = madrc::study::tune::fair(&scenario, &model, &opts, &|what, k| {
        bar.set_message(what.to_string());
        bar.set_position(k as u64);
    })
    .map_err(|e| Failure::Run(anyhow::anyhow!(e)))?;
    bar.finish_and_clear();
    let mut st = Staged::new(out).map_err(|e| Failure::Run(e.into()))?;
    artifacts::fair_files(&mut st, &fair)
        .and_then(|()| st.commit().map(|_| ()))
        .map_err(|e| Failure::Run(e.into()))?;
    let text = if json {
        serde_json::to_string_pretty(&fair).map_err(|e| Failure::Run(e.into()))? + "\n"
    } else {
        fair_table(&name, &fair) + &format!("outputs in {}\n", out.display())
    };
    print(&text).map_err(|e| Failure::Run(e.into()))
}
