//! `madrc compare`.

use crate::{load, print, Failure};
use madrc::compare::{self, Row};
use madrc::output::Staged;
use madrc::plot::{Figure, Panel, Series, PALETTE};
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
    s
}

pub(crate) fn run(path: Option<&Path>, json: bool, out: &Path) -> Result<(), Failure> {
    let (name, _, model) = load(path)?;
    let rows = compare::compare(&model);
    let bs = madrc::analysis::paper::logspace(10.0, 1000.0, 21);
    let sweep = compare::b_sweep(&model, &bs);
    write(&rows, &sweep, out).map_err(Failure::Run)?;
    let text = if json {
        serde_json::to_string_pretty(&serde_json::json!({ "rows": rows, "b_sweep": sweep }))
            .map_err(|e| Failure::Run(e.into()))?
            + "\n"
    } else {
        table(&name, &rows) + &format!("outputs in {}\n", out.display())
    };
    print(&text).map_err(|e| Failure::Run(e.into()))
}

fn write(rows: &[Row], sweep: &compare::BSweep, out: &Path) -> anyhow::Result<()> {
    let mut st = Staged::new(out)?;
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
    // b in the units of y^(n) per V; every other column is that controller's rms_error [m].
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
    st.write("b_sweep.csv", sc.as_bytes())?;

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
    let fig = Figure {
        title: "RMS error against the true b, designs fixed (jumps: loss of stability, clipped by the valve limit)".into(),
        x_label: "log10(b [m/(s^3 V)])".into(),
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
                        .map(|(b, r)| (b.log10(), r.filter(|x| *x > 0.0).map_or(f64::NAN, |x| x.log10())))
                        .collect(),
                    color: PALETTE[k % PALETTE.len()],
                })
                .collect(),
        }],
    };
    st.figure("b_sweep", &fig)?;
    st.commit()?;
    Ok(())
}
