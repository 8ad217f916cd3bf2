//! `madrc analyze`.

use crate::{load, print, Failure};
use madrc::analysis::report::{self, Report};
use madrc::output::Staged;
use madrc::plot;
use std::fmt::Write as _;
use std::path::Path;

fn pole_list(p: &[[f64; 2]]) -> String {
    p.iter()
        .map(|[re, im]| {
            if *im == 0.0 {
                format!("{re:.4}")
            } else {
                format!("{re:.4}{:+.4}j", im)
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn range(r: &Option<[f64; 2]>) -> String {
    match r {
        Some([lo, hi]) => format!("[{lo:.6e}, {hi:.6e}]"),
        None => "none (the nominal loop is unstable)".into(),
    }
}

fn text(name: &str, r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{name}: linearised loop (b constant = {:.4} m/(s^3 V), no dead-zone), Ts = {} s",
        r.plant_b, r.ts
    );
    let _ = writeln!(
        s,
        "observer poles (A_m - L C, eq. 20) [rad/s]: {}",
        pole_list(&r.observer_poles)
    );
    let _ = writeln!(
        s,
        "closed loop, continuous [rad/s]: {}",
        pole_list(&r.closed_loop_poles_continuous)
    );
    let _ = writeln!(
        s,
        "  stable: {} (max Re = {:.6e} rad/s)",
        r.stable_continuous, r.max_real_continuous
    );
    let _ = writeln!(
        s,
        "closed loop, sampled data (z): {}",
        pole_list(&r.closed_loop_poles_sampled)
    );
    let _ = writeln!(
        s,
        "  stable: {} (max |z| = {:.9})",
        r.stable_sampled, r.max_abs_sampled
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
        pole_list(&r.paper_polynomial_roots)
    );
    let _ = writeln!(
        s,
        "  approximation (36) roots [rad/s]: {}",
        pole_list(&r.paper_approximation_roots)
    );
    let l = &r.lemma1;
    let _ = writeln!(
        s,
        "Lemma 1 (d0 = gamma, B0 = c0 K0 b): d0 > 2 {}, d0 > n {}, B0 > 10 d0/n {}; largest relative root distance {:.4}",
        l.d0_gt_2, l.d0_gt_n, l.b0_condition, l.max_relative_root_distance
    );
    if let Some(t) = &r.theorem1 {
        match &t.simulation_error {
            Some(e) => {
                let _ = writeln!(s, "Theorem 1: simulation failed: {e}");
            }
            None => {
                let _ = writeln!(s, "Theorem 1 (eq. 54), H + D = {:.4e}: k, bound on lim sup |e^(k)|, simulated max over the second half", t.h_plus_d);
                for k in 0..t.bound.len() {
                    let _ = writeln!(
                        s,
                        "  k = {}: {:.4e} vs {:.4e} m/s^{}  {}",
                        k + 1,
                        t.bound[k],
                        t.simulated[k],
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
            "eq. (56): rms u = {:.4e} V; rms(u - eq. 56 as printed) = {:.4e} V; rms(u - eq. 56 rescaled by 1/b) = {:.4e} V",
            e.rms_u, e.rms_diff_as_written, e.rms_diff_rescaled
        );
    }
    if let Some(rb) = &r.robust {
        let w = &rb.full_loop.worst_sampled_point;
        let _ = writeln!(
            s,
            "robust ({} points): {}",
            rb.full_loop.points_checked, rb.verdict
        );
        let _ = writeln!(s, "  worst sampled point: a = {:?}, b = {:.4}", w.a, w.b);
    }
    s
}

pub(crate) fn run(path: Option<&Path>, json: bool, out: &Path) -> Result<(), Failure> {
    let (name, scenario, model) = load(path)?;
    let (r, figs) = report::analyze(&scenario, &model);
    let js = serde_json::to_string_pretty(&r).map_err(|e| Failure::Run(e.into()))?;
    write(&js, &figs, out).map_err(Failure::Run)?;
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

fn write(js: &str, f: &report::Figures, out: &Path) -> anyhow::Result<()> {
    let mut st = Staged::new(out)?;
    st.write("analysis.json", js.as_bytes())?;
    st.figure("bode", &f.bode)?;
    for (name, map, ylab) in [
        ("stability_b_k0", &f.map_b_k0, "K0 [V/m]"),
        ("stability_b_w0", &f.map_b_w0, "w0 [rad/s]"),
    ] {
        let title = format!(
            "sampled-data stability map: max |z| over b x {}",
            ylab.split(' ').next().unwrap_or("")
        );
        for png in [false, true] {
            let p = st.path(&format!("{name}.{}", if png { "png" } else { "svg" }));
            plot::write_heatmap(map, &title, "b [m/(s^3 V)]", ylab, &p, png)?;
        }
    }
    if let Some(fig) = &f.eq56 {
        st.figure("eq56", fig)?;
    }
    st.commit()?;
    Ok(())
}
