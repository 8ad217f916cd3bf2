//! `madrc identify`: eq. (1) fitted to a recorded experiment; the estimates with their
//! intervals, the fit, the residual checks and the scenario sections, as text or JSON, and with
//! `--out` the files.

use crate::{print, Failure};
use madrc::base::text::sig;
use madrc::io::output::Staged;
use madrc::io::plot::{decimate, Figure, Panel, Series, PALETTE};
use madrc::model::plant::{a_unit, b_unit};
use madrc::study::identify::{
    identify_with, into_scenario, read_csv, scenario_sections, Columns, Correlation,
};
use std::fmt::Write as _;
use std::path::Path;

/// A record larger than this is refused before it is read [bytes].
const MAX_BYTES: u64 = 1 << 30;

#[allow(clippy::too_many_arguments)]
pub(crate) fn run(
    data: &Path,
    order: usize,
    json: bool,
    out: Option<&Path>,
    cols: &Columns,
    widen: f64,
    into: Option<&Path>,
    dead_zone: bool,
) -> Result<(), Failure> {
    let input = |m: String| Failure::Input(anyhow::anyhow!(m));
    let name = data.display().to_string();
    if !(widen.is_finite() && widen >= 1.0) {
        return Err(input(format!(
            "--widen `{widen}`: allowed a finite number >= 1"
        )));
    }
    let len = std::fs::metadata(data)
        .map_err(|e| input(format!("{name}: cannot read: {e}")))?
        .len();
    if len > MAX_BYTES {
        return Err(input(format!(
            "{name}: {len} bytes: allowed at most {MAX_BYTES} (decimate the record first)"
        )));
    }
    let text =
        std::fs::read_to_string(data).map_err(|e| input(format!("{name}: cannot read: {e}")))?;
    let rec = read_csv(&text, &name, cols).map_err(input)?;
    let fit = identify_with(&rec, order, dead_zone).map_err(|e| input(format!("{name}: {e}")))?;
    let sections = scenario_sections(&fit, widen);
    // The whole scenario before anything is written: a base that does not fit is refused.
    let scenario = match into {
        Some(base) => {
            let bname = base.display().to_string();
            let text = std::fs::read_to_string(base)
                .map_err(|e| input(format!("--into {bname}: cannot read: {e}")))?;
            Some(into_scenario(&text, &bname, &fit, widen).map_err(input)?)
        }
        None => None,
    };
    let js = serde_json::to_string_pretty(&fit).map_err(|e| Failure::Run(e.into()))? + "\n";
    if let Some(dir) = out {
        let mut st = Staged::new(dir).map_err(|e| Failure::Run(e.into()))?;
        st.declare_family(&[
            "identified.toml",
            "scenario.toml",
            "fit.json",
            "fit.csv",
            "fit.svg",
            "fit.png",
        ]);
        st.write("identified.toml", sections.as_bytes())
            .map_err(|e| Failure::Run(e.into()))?;
        if let Some(text) = &scenario {
            st.write("scenario.toml", text.as_bytes())
                .map_err(|e| Failure::Run(e.into()))?;
        }
        st.write("fit.json", js.as_bytes())
            .map_err(|e| Failure::Run(e.into()))?;
        let mut csv = format!("t [s],{},{},y_sim [m],residual [m]\n", cols.u, cols.y);
        for k in 0..fit.samples {
            let _ = writeln!(
                csv,
                "{},{},{},{},{}",
                k as f64 * fit.ts,
                rec.u[k],
                rec.y[k],
                fit.y_sim[k],
                rec.y[k] - fit.y_sim[k]
            );
        }
        st.write("fit.csv", csv.as_bytes())
            .map_err(|e| Failure::Run(e.into()))?;
        let t = |v: &[f64]| -> Vec<(f64, f64)> {
            decimate(
                &v.iter()
                    .enumerate()
                    .map(|(k, x)| (k as f64 * fit.ts, *x))
                    .collect::<Vec<_>>(),
                1500,
            )
        };
        let residual: Vec<f64> = rec.y.iter().zip(&fit.y_sim).map(|(y, s)| y - s).collect();
        let fig = Figure {
            title: format!(
                "{name}: measured y and eq. (1)'s simulated y, order {order} (fit {} %)",
                sig(fit.fit_percent, 4)
            ),
            x_label: "t [s]".into(),
            panels: vec![
                Panel {
                    y_label: "y [m]".into(),
                    series: vec![
                        Series {
                            label: "measured".into(),
                            points: t(&rec.y),
                            color: PALETTE[0],
                        },
                        Series {
                            label: "simulated".into(),
                            points: t(&fit.y_sim),
                            color: PALETTE[1],
                        },
                    ],
                    y_range: None,
                },
                Panel {
                    y_label: "y - y_sim [m]".into(),
                    series: vec![Series {
                        label: "simulation error".into(),
                        points: t(&residual),
                        color: PALETTE[3],
                    }],
                    y_range: None,
                },
            ],
        };
        st.figure("fit", &fig).map_err(|e| Failure::Run(e.into()))?;
        st.commit().map_err(|e| Failure::Run(e.into()))?;
    }
    if json {
        return print(&js).map_err(|e| Failure::Run(e.into()));
    }
    let mut s = format!(
        "{name}: {} samples at Ts = {} s; eq. (1) of order {order}, output-error fit ({} iterations)\n",
        fit.samples,
        sig(fit.ts, 6),
        fit.iterations
    );
    let row = |s: &mut String, label: &str, e: &madrc::study::identify::Estimate, unit: &str| {
        let _ = writeln!(
            s,
            "  {label:<4} = {:<12} [{unit}]   95 % interval [{}, {}]",
            sig(e.value, 6),
            sig(e.interval[0], 6),
            sig(e.interval[1], 6)
        );
    };
    for (i, e) in fit.a.iter().enumerate() {
        row(&mut s, &format!("a_{i}"), e, &a_unit(order, i));
    }
    row(&mut s, "b", &fit.b, &b_unit(order));
    if let Some(dz) = &fit.dead_zone {
        row(&mut s, "dz_l", &dz.left, "V");
        row(&mut s, "dz_r", &dz.right, "V");
    }
    let _ = writeln!(
        s,
        "fit {} % (100 (1 - |y - y_sim| / |y - mean y|), MATLAB compare's measure), simulation error rms {} m",
        sig(fit.fit_percent, 5),
        sig(fit.residual_rms, 4)
    );
    let check = |c: &Correlation, what: &str, good: &str, bad: &str| {
        format!(
            "{what}: Q = {} against the 99 % chi-squared quantile {} (largest |rho| {} at lag {}, per-lag bound {}): {}",
            sig(c.statistic, 4),
            sig(c.threshold, 4),
            sig(c.max_abs, 3),
            c.at_lag,
            sig(c.bound, 3),
            if c.pass { good } else { bad }
        )
    };
    let _ = writeln!(
        s,
        "{}\n{}",
        check(
            &fit.whiteness,
            "residual autocorrelation (lags 1-25)",
            "white",
            "not white: the noise is coloured or the model misses dynamics, and the intervals are too narrow"
        ),
        check(
            &fit.input_correlation,
            "residual against past u (lags 1-25)",
            "independent of u",
            "correlated with u: the model misses dynamics (another order, the dead-zone, the valve law?)"
        )
    );
    let _ = writeln!(s, "\nfor a scenario:\n{sections}");
    print(&s).map_err(|e| Failure::Run(e.into()))
}

/// `madrc experiment`: the command sequence for an identification, as CSV (`t [s]`, `u [V]`).
pub(crate) fn experiment(
    scenario: Option<&Path>,
    kind: &str,
    amplitude: f64,
    duration: Option<f64>,
    band: Option<&[f64]>,
    out: &Path,
) -> Result<(), Failure> {
    use madrc::study::identify::{experiment, experiment_band, Excitation};
    let input = |m: String| Failure::Input(anyhow::anyhow!(m));
    let kind = match kind {
        "chirp" => Excitation::Chirp,
        "prbs" => Excitation::Prbs,
        other => return Err(input(format!("--kind `{other}`: allowed chirp or prbs"))),
    };
    if !(amplitude.is_finite() && amplitude > 0.0) {
        return Err(input(format!(
            "--amplitude `{amplitude}`: allowed a finite number > 0 [V]"
        )));
    }
    crate::check_out_file(out)?;
    let (name, _, model) = crate::load(scenario)?;
    let ts = model.settings.ts;
    let band = match band {
        Some([lo, hi]) if lo.is_finite() && *lo > 0.0 && hi > lo && hi.is_finite() => (*lo, *hi),
        Some(b) => {
            return Err(input(format!(
                "--band `{b:?}`: allowed two frequencies 0 < LO < HI [rad/s]"
            )))
        }
        None => {
            let spec = model
                .madrc("`madrc experiment` without --band")
                .map_err(|e| input(format!("{name}: {e}")))?;
            let w0 = match &spec.observer {
                madrc::control::controller::Observer::Bandwidth(w) => *w,
                // The bandwidth parameterisation's first gain is (n + 1) w0.
                madrc::control::controller::Observer::Explicit(l) => l[0] / (spec.order + 1) as f64,
            };
            experiment_band(spec.gamma, w0, ts)
        }
    };
    let nyquist = std::f64::consts::PI / ts;
    if band.1 > nyquist {
        return Err(input(format!(
            "--band: {} rad/s is above the Nyquist frequency {} rad/s of Ts = {ts} s",
            sig(band.1, 4),
            sig(nyquist, 4)
        )));
    }
    // Default: ten periods of the lowest frequency, at least 10 s, at most 10 minutes.
    let duration = duration.unwrap_or((20.0 * std::f64::consts::PI / band.0).clamp(10.0, 600.0));
    if !(duration.is_finite() && duration >= 50.0 * ts && duration <= 3600.0) {
        return Err(input(format!(
            "--duration `{duration}`: allowed {} to 3600 s",
            50.0 * ts
        )));
    }
    let u = experiment(kind, amplitude, band, ts, duration);
    let mut csv = String::from("t [s],u [V]\n");
    for (k, v) in u.iter().enumerate() {
        let _ = writeln!(csv, "{},{v}", k as f64 * ts);
    }
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let file = out
        .file_name()
        .and_then(|f| f.to_str())
        .unwrap_or("plan.csv");
    let mut st = Staged::new(dir).map_err(|e| Failure::Run(e.into()))?;
    st.write(file, csv.as_bytes())
        .map_err(|e| Failure::Run(e.into()))?;
    st.commit().map_err(|e| Failure::Run(e.into()))?;
    print(&format!(
        "{name}: a {} of +-{amplitude} V over {} to {} rad/s, {} s at Ts = {ts} s ({} samples) in {}\n",
        if kind == Excitation::Chirp { "logarithmic chirp" } else { "PRBS" },
        sig(band.0, 4),
        sig(band.1, 4),
        sig(duration, 4),
        u.len(),
        out.display()
    ))
    .map_err(|e| Failure::Run(e.into()))
}
