//! `madrc analyze`.

use crate::{load, print, Failure};
use madrc::base::text::{num, sig};
use madrc::io::artifacts;
use madrc::io::family_report::{analyze_family, FamilyReport};
use madrc::io::output::Staged;
use madrc::io::report::{self, Report};
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::Path;

/// Poles to six significant digits; one whose estimated error exceeds 1e-6 of its size is marked
/// `~` (a multiple or clustered pole: only its first digits are known).
fn pole_list(p: &[[f64; 2]], unc: Option<&[f64]>) -> String {
    p.iter()
        .enumerate()
        .map(|(k, [re, im])| {
            let rough = unc
                .and_then(|u| u.get(k))
                .is_some_and(|u| *u > 1e-6 * re.hypot(*im));
            let mark = if rough { "~" } else { "" };
            if *im == 0.0 {
                format!("{mark}{}", sig(*re, 6))
            } else {
                let sign = if *im < 0.0 { "-" } else { "+" };
                format!("{mark}{}{sign}{}j", sig(*re, 6), sig(im.abs(), 6))
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn range(r: &Option<[f64; 2]>) -> String {
    match r {
        Some([lo, hi]) => format!("[{}, {}]", sig(*lo, 7), sig(*hi, 7)),
        None => "none (the nominal loop is unstable)".into(),
    }
}

fn trusted(t: bool) -> &'static str {
    if t {
        ""
    } else {
        " (NOT TRUSTED: a pole's estimated error reaches across the stability boundary)"
    }
}

/// The two lines of a loop's margins.
fn margins_lines(s: &mut String, label: &str, m: &madrc::analysis::margins::Margins) {
    let opt = |v: Option<[f64; 2]>, unit: &str| match v {
        Some([x, w]) => format!("{} {unit} at {} rad/s", sig(x, 5), sig(w, 5)),
        None => "none".into(),
    };
    let _ = writeln!(
            s,
            "margins, {label} (broken at the plant input = at the output){}: gain {}; lower gain {}; phase {}; delay {}{}",
            if m.closed_loop_stable == Some(false) {
                " [closed loop UNSTABLE: not margins]"
            } else {
                ""
            },
            opt(m.gain_margin, "x"),
            opt(m.gain_margin_lower, "x"),
            opt(m.phase_margin_deg, "deg"),
            opt(m.delay_margin_s, "s"),
            m.delay_margin_samples
                .map(|d| format!(" ({} samples)", sig(d, 5)))
                .unwrap_or_default()
        );
    let _ = writeln!(
            s,
            "  disk margin {} at {} rad/s (gain x{} .. x{}, phase +-{} deg); Ms {} at {} rad/s; Mt {} at {} rad/s; bandwidth {}",
            sig(m.disk_margin[0], 4),
            sig(m.disk_margin[1], 4),
            sig(m.disk_gain_range[0], 4),
            sig(m.disk_gain_range[1], 4),
            sig(m.disk_phase_deg, 4),
            sig(m.ms[0], 4),
            sig(m.ms[1], 4),
            sig(m.mt[0], 4),
            sig(m.mt[1], 4),
            m.bandwidth.map_or("above the range".into(), |b| format!("{} rad/s", sig(b, 4)))
        );
}

fn text(name: &str, r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{name}: linearised loop (b constant = {} m/(s^3 V), beta = {} V/m, no dead-zone), Ts = {} s",
        sig(r.plant_b, 6),
        sig(r.beta, 6),
        sig(r.ts, 6)
    );
    if let Some(note) = &r.analysed_plant {
        let _ = writeln!(s, "  analysed plant: {note}");
    }
    let _ = writeln!(
        s,
        "observer poles (A_m - L C, eq. 20) [rad/s]: {}",
        pole_list(&r.observer_poles, None)
    );
    let _ = writeln!(
        s,
        "closed loop, continuous [rad/s]: {}",
        pole_list(
            &r.closed_loop_poles_continuous,
            Some(&r.closed_loop_poles_continuous_uncertainty)
        )
    );
    let _ = writeln!(
        s,
        "  stable: {} (max Re = {} rad/s){}",
        r.stable_continuous,
        sig(r.max_real_continuous, 6),
        trusted(r.continuous_verdict_trusted)
    );
    let _ = writeln!(
        s,
        "closed loop, sampled data (z): {}",
        pole_list(
            &r.closed_loop_poles_sampled,
            Some(&r.closed_loop_poles_sampled_uncertainty)
        )
    );
    let _ = writeln!(
        s,
        "  stable: {} (max |z| = {}){}",
        r.stable_sampled,
        sig(r.max_abs_sampled, 9),
        trusted(r.sampled_verdict_trusted)
    );
    let _ = writeln!(
        s,
        "stable range of b, continuous [m/(s^3 V)]: {}",
        range(&r.stable_b_range_continuous)
    );
    let _ = writeln!(
        s,
        "stable range of b, sampled    [m/(s^3 V)]: {}",
        range(&r.stable_b_range_sampled)
    );
    let _ = writeln!(
        s,
        "paper's P(s) (eq. 29, c0 = {}) roots [rad/s]: {}",
        r.c0,
        pole_list(&r.paper_polynomial_roots, None)
    );
    let _ = writeln!(
        s,
        "  approximation (36) roots [rad/s]: {}",
        pole_list(&r.paper_approximation_roots, None)
    );
    let l = &r.lemma1;
    let _ = writeln!(
        s,
        "Lemma 1 (d0 = gamma, B0 = c0 beta b): d0 > 2 {}, d0 > n {}, B0 > 10 d0/n {}; largest relative root distance {}",
        l.d0_gt_2, l.d0_gt_n, l.b0_condition, num(l.max_relative_root_distance)
    );
    if let Some(t) = &r.theorem1 {
        match &t.simulation_error {
            Some(e) => {
                let _ = writeln!(s, "Theorem 1: simulation failed: {e}");
            }
            None => {
                let _ = writeln!(s, "Theorem 1 (eq. 54), H + D = {}: k, bound on lim sup |e^(k)|, simulated max over the second half", num(t.h_plus_d));
                for k in 0..t.bound.len() {
                    let _ = writeln!(
                        s,
                        "  k = {}: {:>10} vs {:>10} m/s^{}  {}",
                        k + 1,
                        num(t.bound[k]),
                        num(t.simulated[k]),
                        k + 1,
                        if t.holds[k] { "holds" } else { "EXCEEDED" }
                    );
                }
            }
        }
    }
    if let Some(e) = &r.eq56 {
        let _ = writeln!(
            s,
            "eq. (56): rms u = {} V; rms(u - eq. 56 as printed, -p/(s+p) (g + A(s) y*)) = {} V; rms(u - corrected, -(1/b) p/(s+p) (g - A(s) y*)) = {} V (p = c0 beta b)",
            num(e.rms_u), num(e.rms_diff_as_written), num(e.rms_diff_rescaled)
        );
    }
    for (label, m) in [
        ("sampled-data loop at Ts", &r.margins.sampled),
        ("continuous loop", &r.margins.continuous),
    ] {
        margins_lines(&mut s, label, m);
    }
    if let Some(w) = &r.margins.worst_over_box {
        let show = |v: &Option<(f64, madrc::analysis::robust::PlantPoint)>, unit: &str| match v {
            Some((x, p)) => format!("{} {unit} (b = {})", sig(*x, 5), sig(p.b, 5)),
            None => "none".into(),
        };
        let _ = writeln!(
            s,
            "  worst over the box ({} vertices, sampled loop; {} unstable, left out): gain {}; phase {}; delay {}; disk {}; Ms {}",
            w.points_checked,
            w.unstable.len(),
            show(&w.gain_margin, "x"),
            show(&w.phase_margin_deg, "deg"),
            show(&w.delay_margin_s, "s"),
            show(&w.disk_margin, ""),
            show(&w.ms, "")
        );
    }
    let o = &r.observer_response;
    let _ = writeln!(
        s,
        "observer M(s), G(s): {} (largest |G_real - G_formula| = {} at {} rad/s, | |G_real| - |G_formula| | up to {}; formula with w0 = {} rad/s)",
        if o.formula_holds {
            "the real ESO (A_m - L C) is eq. (24)-(25)'s formula"
        } else {
            "the real ESO (A_m - L C) DIFFERS from eq. (24)-(25)'s formula"
        },
        num(o.max_abs_difference),
        num(o.frequency_of_max_difference),
        num(o.max_magnitude_difference_g),
        num(o.w0_formula)
    );
    if let Some(rb) = &r.robust {
        let w = &rb.full_loop.worst_sampled_point;
        let _ = writeln!(
            s,
            "robust ({} points): {}",
            rb.full_loop.points_checked, rb.verdict
        );
        let a: Vec<String> = w.a.iter().map(|x| sig(*x, 6)).collect();
        let _ = writeln!(
            s,
            "  worst sampled point: a = [{}], b = {}",
            a.join(", "),
            sig(w.b, 6)
        );
    }
    s
}

/// The text of a LADRC or PID scenario's analysis.
fn family_text(name: &str, r: &FamilyReport) -> String {
    let mut s = String::new();
    let gains: Vec<String> = r
        .gains
        .iter()
        .map(|(n, g)| format!("{n} = {}", sig(*g, 6)))
        .collect();
    let _ = writeln!(
        s,
        "{name}: {} ({}), linearised loop (b constant = {} m/(s^n V)), Ts = {} s",
        r.family,
        gains.join(", "),
        sig(r.plant_b, 6),
        sig(r.ts, 6)
    );
    if let Some(note) = &r.analysed_plant {
        let _ = writeln!(s, "  analysed plant: {note}");
    }
    let _ = writeln!(
        s,
        "closed loop, sampled data (z): {}",
        pole_list(&r.closed_loop_poles_sampled, None)
    );
    let _ = writeln!(
        s,
        "  stable: {} (max |z| = {})",
        r.stable_sampled,
        sig(r.max_abs_sampled, 9)
    );
    let _ = writeln!(
        s,
        "stable range of b, sampled [m/(s^n V)]: {}",
        range(&r.stable_b_range_sampled)
    );
    margins_lines(&mut s, "sampled-data loop at Ts", &r.margins);
    if let Some(rb) = &r.robust {
        let a: Vec<String> = rb.worst_a.iter().map(|x| sig(*x, 6)).collect();
        let _ = writeln!(
            s,
            "robust over {} ({} points): {} unstable; worst max |z| = {} at a = [{}], b = {}",
            rb.over,
            rb.points_checked,
            rb.unstable,
            sig(rb.worst_max_abs, 9),
            a.join(", "),
            sig(rb.worst_b, 6)
        );
    }
    let _ = writeln!(
        s,
        "  (the paper's analysis, eq. 20-56, is of the modified ADRC; this is the {} loop's own)",
        r.family
    );
    s
}

fn run_family(
    name: &str,
    scenario: &madrc::scenario::Scenario,
    model: &madrc::scenario::Model,
    json: bool,
    out: &Path,
) -> Result<(), Failure> {
    let r = analyze_family(scenario, model)
        .map_err(|e| Failure::Input(anyhow::anyhow!("{name}: {e}")))?;
    let js = madrc::io::artifacts::family_report_json(&r).map_err(|e| Failure::Run(e.into()))?;
    let mut st = Staged::new(out).map_err(|e| Failure::Run(e.into()))?;
    st.write("analysis.json", js.as_bytes())
        .and_then(|()| st.commit().map(|_| ()))
        .map_err(|e| Failure::Run(e.into()))?;
    let shown = if json {
        js + "\n"
    } else {
        family_text(name, &r) + &format!("outputs in {}\n", out.display())
    };
    print(&shown).map_err(|e| Failure::Run(e.into()))?;
    if !r.stable_sampled {
        return Err(Failure::Run(anyhow::anyhow!(
            "{name}: the sampled-data loop is unstable (max |z| = {})",
            r.max_abs_sampled
        )));
    }
    Ok(())
}

pub(crate) fn run(path: Option<&Path>, json: bool, out: &Path) -> Result<(), Failure> {
    let (name, scenario, model) = load(path)?;
    if !model.family().is_madrc() {
        return run_family(&name, &scenario, &model, json, out);
    }
    model
        .madrc("`madrc analyze` (the paper's analysis of the modified ADRC)")
        .map_err(|e| Failure::Input(anyhow::anyhow!("{name}: {e}")))?;
    // Progress of the robust check on a terminal.
    let bar = if std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(0)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let (r, figs) = report::analyze_with_progress(&scenario, &model, &|d, total| {
        bar.set_length(total as u64);
        bar.set_position(d as u64);
    });
    bar.finish_and_clear();
    let js = artifacts::report_json(&r).map_err(|e| Failure::Run(e.into()))?;
    let mut st = Staged::new(out).map_err(|e| Failure::Run(e.into()))?;
    artifacts::analyze_files(&mut st, &js, &figs)
        .and_then(|()| st.commit().map(|_| ()))
        .map_err(|e| Failure::Run(e.into()))?;
    let shown = if json {
        js + "\n"
    } else {
        text(&name, &r) + &format!("outputs in {}\n", out.display())
    };
    print(&shown).map_err(|e| Failure::Run(e.into()))?;
    if !r.stable_sampled {
        return Err(Failure::Run(anyhow::anyhow!(
            "{name}: the sampled-data loop is unstable (max |z| = {})",
            r.max_abs_sampled
        )));
    }
    Ok(())
}
