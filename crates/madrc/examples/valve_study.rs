//! The study of docs/VALVE-CYLINDER.md: the modified ADRC, LADRC and PID, each tuned alike on the
//! eq. (1) reduction of `scenarios/valve-cylinder.toml` (rms tracking error, Ms <= 2), then run on
//! the full valve-cylinder while one physical factor moves: valve bandwidth, dry friction, supply
//! pressure, load force. Writes `docs/valve-study/` (CSV, SVG and PNG figures, `tables.md`).
//!
//! `cargo run --release -p madrc --example valve_study [OUT_DIR]`

use madrc::io::plot::{Figure, Panel, Series, PALETTE};
use madrc::scenario::Scenario;
use madrc::study::tune::{Design, Family, Problem, TuneOptions};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One factor of the study: its name, unit, grid and how it changes the plant.
struct Factor {
    key: &'static str,
    label: &'static str,
    unit: &'static str,
    values: Vec<f64>,
    apply: fn(&mut madrc::model::valve_cylinder::ValveCylinderParams, f64),
}

/// One run of a design on the full plant.
#[derive(Clone)]
struct Cell {
    rms: f64,
    rms_second_half: f64,
    max_u: f64,
    tv_u: f64,
    outcome: String,
}

/// Tracking is lost when the second half's rms error exceeds a fifth of the 5 mm amplitude.
const LOST: f64 = 1e-3;

fn run(s: &Scenario, d: &Design) -> Cell {
    let m = match s.build() {
        Ok(m) => m,
        Err(e) => return failed(e.to_string()),
    };
    let c = match d.build(&m) {
        Ok(c) => c,
        Err(e) => return failed(e),
    };
    let lim = m.controller.limits;
    let half = 0.5 * m.settings.duration;
    let mut at_limit = 0usize;
    let r = m.simulate(&c, &m.settings, |x| {
        if x.t >= half && (x.u >= lim.u_max || x.u <= lim.u_min) {
            at_limit += 1;
        }
    });
    match r {
        Ok(o) => {
            let mt = o.metrics;
            let outcome = if mt.rms_error_second_half > LOST {
                "tracking lost".to_string()
            } else if at_limit > 0 {
                format!("at the valve limit {at_limit} samples")
            } else {
                "ok".to_string()
            };
            Cell {
                rms: mt.rms_error,
                rms_second_half: mt.rms_error_second_half,
                max_u: mt.max_abs_u,
                tv_u: mt.total_variation_u,
                outcome,
            }
        }
        Err(e) => failed(e.to_string()),
    }
}

fn failed(why: String) -> Cell {
    Cell {
        rms: f64::NAN,
        rms_second_half: f64::NAN,
        max_u: f64::NAN,
        tv_u: f64::NAN,
        outcome: why,
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out: PathBuf = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("docs/valve-study"));
    std::fs::create_dir_all(&out)?;
    let (scenario, model) = Scenario::load(&root.join("scenarios/valve-cylinder.toml"))?;
    let reduced = scenario.reduced().expect("a valve-cylinder scenario");
    let red_model = reduced.build()?;

    // 1. Tune every family alike on the reduction.
    let bx = red_model.parameter_box(None);
    let mut problem = Problem::new(&red_model, &bx, None);
    problem.ms_max = Some(2.0);
    let opts = TuneOptions::default();
    let tuned: Vec<_> = Family::ALL
        .par_iter()
        .map(|&f| madrc::study::tune::tune(&problem, f, &opts, &|_| {}).expect("tunes"))
        .collect();
    let designs: Vec<Design> = tuned.iter().map(|t| t.design.clone()).collect();
    let mut md = String::new();
    writeln!(
        md,
        "### Designs, tuned on the eq. (1) reduction (rms error, Ms <= 2)\n"
    )?;
    writeln!(md, "| family | gains | rms on eq. (1) [m] | worst Ms |")?;
    writeln!(md, "|---|---|---|---|")?;
    for t in &tuned {
        let g: Vec<String> = t
            .gain_names
            .iter()
            .zip(&t.design.gains)
            .map(|(n, g)| format!("{n} = {}", madrc::base::text::sig(*g, 4)))
            .collect();
        writeln!(
            md,
            "| {} | {} | {} | {} |",
            t.family.label(),
            g.join(", "),
            madrc::base::text::sig(t.evaluation.worst_rms_error, 3),
            madrc::base::text::sig(t.evaluation.worst_ms, 3)
        )?;
    }

    // 2. Each design on the full plant, nominal.
    writeln!(
        md,
        "\n### On the full valve-cylinder, shipped parameters (60 s)\n"
    )?;
    writeln!(md, "| family | rms e [m] | rms e, 2nd half [m] | max abs u [V] | total variation u [V] | outcome |")?;
    writeln!(md, "|---|---|---|---|---|---|")?;
    let nominal: Vec<Cell> = designs.par_iter().map(|d| run(&scenario, d)).collect();
    for (t, c) in tuned.iter().zip(&nominal) {
        writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} |",
            t.family.label(),
            madrc::base::text::sig(c.rms, 3),
            madrc::base::text::sig(c.rms_second_half, 3),
            madrc::base::text::sig(c.max_u, 3),
            madrc::base::text::sig(c.tv_u, 3),
            c.outcome
        )?;
    }

    // 3. One factor at a time.
    let factors = [
        Factor {
            key: "valve_bandwidth",
            label: "spool natural frequency w_v",
            unit: "rad/s",
            values: vec![150.0, 250.0, 400.0, 600.0, 1070.0, 2000.0, 5000.0],
            apply: |p, v| p.spool_frequency = v,
        },
        Factor {
            key: "friction",
            label: "Coulomb friction F_c (F_s = 1.5 F_c)",
            unit: "N",
            values: vec![0.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 4000.0],
            apply: |p, v| {
                p.coulomb_friction = v;
                p.static_friction = 1.5 * v;
            },
        },
        Factor {
            key: "supply_pressure",
            label: "supply pressure Ps",
            unit: "Pa",
            values: vec![2e6, 3e6, 5e6, 7e6, 10e6, 14e6, 20e6],
            apply: |p, v| p.supply_pressure = v,
        },
        Factor {
            key: "load_force",
            label: "load force F_L, a step at t = 30 s",
            unit: "N",
            values: vec![0.0, 5e3, 10e3, 15e3, 20e3, 25e3, 30e3],
            apply: |p, v| {
                p.load_force = v;
                p.load_time = 30.0;
            },
        },
    ];
    for f in &factors {
        let jobs: Vec<(usize, usize)> = (0..f.values.len())
            .flat_map(|i| (0..designs.len()).map(move |j| (i, j)))
            .collect();
        let cells: Vec<Cell> = jobs
            .par_iter()
            .map(|&(i, j)| {
                let mut s = scenario.clone();
                let p = s.plant.valve_cylinder.as_mut().expect("valve-cylinder");
                (f.apply)(p, f.values[i]);
                run(&s, &designs[j])
            })
            .collect();
        let at = |i: usize, j: usize| &cells[i * designs.len() + j];
        let mut csv = format!("{} [{}]", f.key, f.unit);
        for t in &tuned {
            let l = t.family.label();
            write!(
                csv,
                ",{l} rms e [m],{l} rms e second half [m],{l} max abs u [V],{l} total variation u [V],{l} outcome"
            )?;
        }
        csv.push('\n');
        writeln!(md, "\n### {} [{}]\n", f.label, f.unit)?;
        write!(md, "| {} [{}] |", f.key, f.unit)?;
        for t in &tuned {
            write!(md, " {} rms e [m] |", t.family.label())?;
        }
        writeln!(md)?;
        writeln!(md, "|---{}|", "|---".repeat(tuned.len()))?;
        for (i, v) in f.values.iter().enumerate() {
            write!(csv, "{v}")?;
            write!(md, "| {} |", madrc::base::text::sig(*v, 4))?;
            for j in 0..designs.len() {
                let c = at(i, j);
                write!(
                    csv,
                    ",{},{},{},{},\"{}\"",
                    c.rms, c.rms_second_half, c.max_u, c.tv_u, c.outcome
                )?;
                let mark = if c.outcome == "ok" {
                    String::new()
                } else {
                    format!(" ({})", c.outcome.split(';').next().unwrap_or(""))
                };
                write!(md, " {}{mark} |", madrc::base::text::sig(c.rms, 3))?;
            }
            csv.push('\n');
            writeln!(md)?;
        }
        std::fs::write(out.join(format!("{}.csv", f.key)), csv)?;
        // rms error (log10) and the command's total variation against the factor.
        let series = |g: &dyn Fn(&Cell) -> f64| -> Vec<Series> {
            tuned
                .iter()
                .enumerate()
                .map(|(j, t)| Series {
                    label: t.family.label().into(),
                    points: f
                        .values
                        .iter()
                        .enumerate()
                        .map(|(i, v)| (*v, g(at(i, j))))
                        .filter(|p| p.1.is_finite())
                        .collect(),
                    color: PALETTE[j],
                })
                .collect()
        };
        let fig = Figure {
            title: format!(
                "Designed on eq. (1), run on the valve-cylinder: {}",
                f.label
            ),
            x_label: format!("{} [{}]", f.key, f.unit),
            panels: vec![
                Panel {
                    y_label: "log10 rms e [m]".into(),
                    series: series(&|c| c.rms.log10()),
                    y_range: None,
                },
                Panel {
                    y_label: "log10 total variation u [V]".into(),
                    series: series(&|c| c.tv_u.log10()),
                    y_range: None,
                },
            ],
        };
        madrc::io::plot::write_svg(&fig, &out.join(format!("{}.svg", f.key)))?;
        madrc::io::plot::write_png(&fig, &out.join(format!("{}.png", f.key)))?;
    }

    // 4. Speed: the shipped scenario on the full plant and on its reduction (median of 5).
    let time = |m: &madrc::scenario::Model| {
        let mut v: Vec<f64> = (0..5)
            .map(|_| {
                let t = std::time::Instant::now();
                m.run(|_| {}).expect("runs");
                t.elapsed().as_secs_f64()
            })
            .collect();
        v.sort_by(f64::total_cmp);
        v[2]
    };
    let (full, red) = (time(&model), time(&red_model));
    writeln!(
        md,
        "\n### Speed (paper-length run, 60 000 samples, no recording, median of 5)\n\n\
         | plant | integrator | wall time [s] |\n|---|---|---|\n\
         | valve-cylinder (6 states) | ESDIRK34, 1e-8 m | {} |\n\
         | eq. (1) reduction (3 states) | RK4 to 1e-8 m | {} |",
        madrc::base::text::sig(full, 3),
        madrc::base::text::sig(red, 3)
    )?;
    std::fs::write(out.join("tables.md"), &md)?;
    print!("{md}");
    Ok(())
}
