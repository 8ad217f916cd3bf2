//! `madrc design`: Algorithm 1, and with `--practical` a robust design realisable at the scenario's Ts.

use crate::{load, print, Failure};
use madrc::analysis::paper::Bounds;
use madrc::base::text::{list, sig};
use std::fmt::Write as _;
use std::path::Path;

pub(crate) fn run(
    bounds_path: &Path,
    practical: bool,
    scenario: Option<&Path>,
    json: bool,
    out: Option<&Path>,
) -> Result<(), Failure> {
    let name = bounds_path.display().to_string();
    let text = std::fs::read_to_string(bounds_path)
        .map_err(|e| Failure::Input(anyhow::anyhow!("{name}: cannot read: {e}")))?;
    let bounds: Bounds = toml::from_str(&text)
        .map_err(|e| Failure::Input(anyhow::anyhow!("{name}: {}", e.to_string().trim_end())))?;
    let practical_input = if practical {
        let (sname, sc, model) = load(scenario)?;
        model
            .madrc("`madrc design --practical`")
            .map_err(|e| Failure::Input(anyhow::anyhow!("{sname}: {e}")))?;
        Some((sc, model))
    } else {
        None
    };
    if let Some(path) = out {
        crate::check_out_file(path)?;
    }
    let rep = madrc::study::design::design(&bounds, practical_input.as_ref().map(|(s, m)| (s, m)))
        .map_err(|e| Failure::Input(anyhow::anyhow!("{name}: {e}")))?;
    // The file a user takes away is the design the report recommends: the practical one with
    // --practical (none when no practical design exists), Algorithm 1's otherwise.
    if let (Some(path), Some(toml_text)) = (out, rep.recommended_toml(practical)) {
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let mut st = madrc::io::output::Staged::new(dir).map_err(|e| Failure::Run(e.into()))?;
        let file = path
            .file_name()
            .and_then(|f| f.to_str())
            .unwrap_or("controller.toml");
        st.write(file, toml_text.as_bytes())
            .map_err(|e| Failure::Run(e.into()))?;
        st.commit().map_err(|e| Failure::Run(e.into()))?;
    }
    let shown = if json {
        serde_json::to_string_pretty(&rep).map_err(|e| Failure::Run(e.into()))? + "\n"
    } else {
        report_text(&name, &rep)
    };
    print(&shown).map_err(|e| Failure::Run(e.into()))?;
    if practical && rep.practical.is_none() {
        return Err(Failure::Run(anyhow::anyhow!(
            "{name}: no design in the search range is robustly stable over the box at this Ts{}",
            if out.is_some() {
                "; no file written"
            } else {
                ""
            }
        )));
    }
    Ok(())
}

fn report_text(name: &str, r: &madrc::study::design::DesignReport) -> String {
    let a = &r.algorithm1;
    let mut s = String::new();
    let _ = writeln!(s, "Algorithm 1 for {name} (n = {}):", a.order);
    let _ = writeln!(
        s,
        "  Filter Q0, step 1: gamma = {} rad/s (> n); alpha = {}",
        sig(a.gamma, 6),
        list(&a.alpha, 6)
    );
    let _ = writeln!(
        s,
        "  ESO, step 2: w_c = max(H_bar, D_bar, 5 gamma) = {} rad/s",
        sig(a.w_c, 6)
    );
    let _ = writeln!(s, "  ESO, step 3: w0 = {} rad/s", sig(a.w0, 6));
    let _ = writeln!(
        s,
        "  ESO, step 4: L = {} (poles of A_m - L C at -w0, A_m as in eq. 17)",
        list(&a.observer_gains, 6)
    );
    let _ = writeln!(s, "  gain, step 2: c0 = {}", a.c0);
    let _ = writeln!(
        s,
        "  gain, step 3: K0 > 20 gamma a_M / (n b_m) = {}; l0 = {}",
        sig(a.k0_min, 6),
        sig(a.l0, 6)
    );
    let _ = writeln!(
        s,
        "  gain, step 4: K0 = l0 a_M / b_m = {}, beta = {}",
        sig(a.k0, 6),
        sig(a.beta, 6)
    );
    let _ = writeln!(s, "\n{}", r.algorithm1_controller_toml.trim_end());
    if let (Some(e), Some(ba), Some(bb)) = (&r.algorithm1_on_box, &r.box_a, &r.box_b) {
        let ba: Vec<String> = ba.iter().map(|r| list(r, 6)).collect();
        let _ = writeln!(
            s,
            "\nbox: a = [{}], b = {}; Ts = {} s",
            ba.join(", "),
            list(bb, 6),
            sig(a.ts, 6)
        );
        let _ = writeln!(s, "{:<28}{:>18}{:>18}", "", "Algorithm 1", "practical");
        let p = r.practical.as_ref();
        let col = |v: Option<String>| v.unwrap_or_else(|| "-".into());
        let rows = [
            (
                "gamma [rad/s]",
                Some(sig(a.gamma, 5)),
                p.map(|p| sig(p.gamma, 5)),
            ),
            ("K0", Some(sig(a.k0, 5)), p.map(|p| sig(p.k0, 5))),
            ("w0 [rad/s]", Some(sig(a.w0, 5)), p.map(|p| sig(p.w0, 5))),
            (
                "worst max |z| over box",
                Some(sig(e.worst_abs_z_sampled, 7)),
                p.map(|p| sig(p.worst_abs_z, 7)),
            ),
            (
                "rms error nominal [m]",
                Some(e.rms_error_nominal.map_or("unstable".into(), |v| sig(v, 5))),
                p.map(|p| sig(p.rms_error_nominal, 5)),
            ),
        ];
        for (label, x, y) in rows {
            let _ = writeln!(s, "{:<28}{:>18}{:>18}", label, col(x), col(y));
        }
        if let Some(c) = &r.algorithm1_certification {
            let _ = writeln!(s, "{:<28}{}", "Algorithm 1 over the box:", verdict(c));
        }
        if let Some(c) = &r.practical_certification {
            let _ = writeln!(s, "{:<28}{}", "practical over the box:", verdict(c));
        }
        if let Some(t) = &r.practical_controller_toml {
            let _ = writeln!(s, "\npractical design:\n{}", t.trim_end());
        }
    }
    if let Some(c) = &r.corrected {
        let _ = writeln!(s, "\nAlgorithm 1 corrected (docs/CERTIFY.md):");
        for (k, step) in c.steps.iter().enumerate() {
            let _ = writeln!(s, "  {}. {step}", k + 1);
        }
        let _ = writeln!(
            s,
            "  rms error nominal {}; {}\n{}",
            c.evaluation
                .rms_error_nominal
                .map_or("unstable".into(), |v| format!("{} m", sig(v, 5))),
            verdict(&c.certification),
            c.controller_toml.trim_end()
        );
    }
    s
}

/// A proof's verdict in one line.
fn verdict(c: &madrc::study::design::Certification) -> String {
    let cuts = if c.added_plants.is_empty() {
        String::new()
    } else {
        format!(
            " ({} searches, {} destabilising plants added)",
            c.rounds,
            c.added_plants.len()
        )
    };
    match (c.verdict.as_str(), &c.counterexample) {
        ("certified", _) => format!(
            "CERTIFIED, every pole |z| < {}{cuts}",
            sig(c.worst_radius_bound.unwrap_or(1.0), 7)
        ),
        ("counterexample", Some(x)) => format!(
            "NOT certified: unstable at a = {}, b = {} (|z| = {}){cuts}",
            list(&x.a, 7),
            sig(x.b, 7),
            sig(x.spectral_radius, 7)
        ),
        ("undecided", _) => format!("NOT certified: undecided within the budget{cuts}"),
        (v, _) => format!("{v}: {}", c.note.as_deref().unwrap_or("")),
    }
}
