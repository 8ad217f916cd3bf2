//! `madrc compare`.

use crate::{load, print, Failure};
use madrc::artifacts;
use madrc::compare::{self, Row};
use madrc::output::Staged;
use std::fmt::Write as _;
use std::path::Path;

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
                    madrc::human::num(m.rms_error),
                    madrc::human::num(m.max_abs_error),
                    madrc::human::num(m.max_abs_u),
                    madrc::human::num(m.total_variation_u),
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
        let first = |v: Option<[f64; 2]>| v.map_or("-".to_string(), |x| madrc::human::sig(x[0], 4));
        let _ = writeln!(
            s,
            "{:<24}{:>12}{:>12}{:>14}{:>10}{:>9}{:>9}  {}",
            r.controller,
            first(m.gain_margin),
            first(m.phase_margin_deg),
            m.delay_margin_samples
                .map_or("-".to_string(), |d| madrc::human::sig(d, 4)),
            madrc::human::sig(m.disk_margin[0], 3),
            madrc::human::sig(m.ms[0], 3),
            madrc::human::sig(m.mt[0], 3),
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
    let rows = compare::compare(&model);
    let bs = madrc::analysis::paper::logspace(10.0, 1000.0, 21);
    let sweep = compare::b_sweep(&model, &bs);
    let mut st = Staged::new(out).map_err(|e| Failure::Run(e.into()))?;
    artifacts::compare_files(&mut st, &rows, &sweep)
        .and_then(|()| st.commit().map(|_| ()))
        .map_err(|e| Failure::Run(e.into()))?;
    let text = if json {
        serde_json::to_string_pretty(&serde_json::json!({ "rows": rows, "b_sweep": sweep }))
            .map_err(|e| Failure::Run(e.into()))?
            + "\n"
    } else {
        table(&name, &rows) + &format!("outputs in {}\n", out.display())
    };
    print(&text).map_err(|e| Failure::Run(e.into()))
}
