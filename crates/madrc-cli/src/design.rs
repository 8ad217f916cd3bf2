//! `madrc design`: Algorithm 1, and with `--practical` a robust design realisable at the scenario's Ts.

use crate::{load, print, Failure};
use madrc::analysis::paper::{Algorithm1, Bounds};
use madrc::analysis::robust::{
    self, Interval, ParameterBox, PlantPoint, Practical, PracticalOptions,
};
use madrc::controller::{ControllerSpec, Observer};
use madrc::human::{list, sig};
use madrc::scenario::{ControllerSection, Model};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

#[derive(Serialize)]
struct Section<'a> {
    controller: &'a ControllerSection,
}

#[derive(Serialize)]
struct Evaluation {
    worst_abs_z_sampled: f64,
    robustly_stable_sampled: bool,
    robustly_stable_continuous: bool,
    rms_error_nominal: Option<f64>,
}

#[derive(Serialize)]
struct DesignReport {
    algorithm1: Algorithm1,
    algorithm1_controller_toml: String,
    algorithm1_on_box: Option<Evaluation>,
    practical: Option<Practical>,
    practical_controller_toml: Option<String>,
    box_a: Option<Vec<[f64; 2]>>,
    box_b: Option<[f64; 2]>,
}

fn section_toml(c: &ControllerSection) -> String {
    toml::to_string(&Section { controller: c }).unwrap_or_default()
}

fn evaluate(
    spec: &ControllerSpec,
    model: &Model,
    nominal: &PlantPoint,
    bx: &ParameterBox,
    horizon: f64,
) -> Evaluation {
    let ts = model.settings.ts;
    let rb = robust::robust_check(bx, spec, ts, 5);
    let nominal_ok = robust::sampled_margin(&nominal.a, nominal.b, spec, ts) < 1.0;
    let rms = nominal_ok.then(|| {
        let steps = (horizon / ts).round() as usize;
        let r: Vec<f64> = (0..steps)
            .map(|k| model.reference.value(k as f64 * ts))
            .collect();
        robust::nominal_rms(nominal, spec, ts, &r)
    });
    Evaluation {
        worst_abs_z_sampled: rb.worst_sampled,
        robustly_stable_sampled: rb.stable_sampled,
        robustly_stable_continuous: rb.stable_continuous,
        rms_error_nominal: rms,
    }
}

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
    let alg = bounds
        .algorithm1()
        .map_err(|e| Failure::Input(anyhow::anyhow!("{name}: {e}")))?;
    let section = madrc::scenario::ControllerSection::from_algorithm1(&alg);
    let alg_toml = section_toml(&section);

    let mut rep = DesignReport {
        algorithm1: alg.clone(),
        algorithm1_controller_toml: alg_toml.clone(),
        algorithm1_on_box: None,
        practical: None,
        practical_controller_toml: None,
        box_a: None,
        box_b: None,
    };
    if practical {
        let (_, sc, model) = load(scenario)?;
        if model.plant.a().len() != bounds.order {
            return Err(Failure::Input(anyhow::anyhow!(
                "{name}: field `order` = {}: must equal the scenario's plant.order = {}",
                bounds.order,
                model.plant.a().len()
            )));
        }
        let nominal = PlantPoint {
            a: model.plant.a().to_vec(),
            b: model.plant.b_nominal(),
        };
        let bx = match &sc.uncertainty {
            Some(u) if u.a.is_some() || u.b.is_some() || u.eha.is_some() => {
                model.parameter_box(Some(u))
            }
            _ => ParameterBox {
                a: nominal
                    .a
                    .iter()
                    .map(|&x| Interval {
                        lo: x - 0.2 * x.abs(),
                        hi: x + 0.2 * x.abs(),
                        distribution: Default::default(),
                    })
                    .collect(),
                // |b| in [b_min, b_max], with the known sign.
                b: {
                    let (lo, hi) = (bounds.b_min, bounds.b_max.unwrap_or(4.0 * bounds.b_min));
                    let (lo, hi) = if bounds.b_sign < 0.0 {
                        (-hi, -lo)
                    } else {
                        (lo, hi)
                    };
                    Interval {
                        lo,
                        hi,
                        distribution: Default::default(),
                    }
                },
            },
        };
        rep.box_a = Some(bx.a.iter().map(|i| [i.lo, i.hi]).collect());
        rep.box_b = Some([bx.b.lo, bx.b.hi]);
        let horizon = model.settings.duration.min(20.0);
        let mut alg_spec = model.controller.clone();
        alg_spec.gamma = alg.gamma;
        alg_spec.k0 = alg.k0;
        alg_spec.b_sign = bounds.b_sign;
        alg_spec.observer = Observer::Bandwidth(alg.w0);
        rep.algorithm1_on_box = Some(evaluate(&alg_spec, &model, &nominal, &bx, horizon));
        let opt = PracticalOptions {
            ts: model.settings.ts,
            sigma: 1.0,
            grid: 5,
        };
        let mut base = model.controller.clone();
        base.b_sign = bounds.b_sign;
        rep.practical =
            robust::practical_design(&nominal, &bx, &base, &model.reference, horizon, &opt);
        rep.practical_controller_toml = rep.practical.as_ref().map(|p| {
            section_toml(&ControllerSection {
                gamma: p.gamma,
                k0: p.k0,
                b_sign: bounds.b_sign,
                w0: Some(p.w0),
                ..section.clone()
            })
        });
    }
    // The file a user takes away is the design the report recommends: the practical one with
    // --practical (none when no practical design exists), Algorithm 1's otherwise.
    let recommended = if practical {
        rep.practical_controller_toml.clone()
    } else {
        Some(alg_toml.clone())
    };
    if let (Some(path), Some(toml_text)) = (out, recommended.as_ref()) {
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let mut st = madrc::output::Staged::new(dir).map_err(|e| Failure::Run(e.into()))?;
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

fn report_text(name: &str, r: &DesignReport) -> String {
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
        if let Some(t) = &r.practical_controller_toml {
            let _ = writeln!(s, "\npractical design:\n{}", t.trim_end());
        }
    }
    s
}
