//! `madrc certify`.

use crate::{print, Failure};
use madrc::base::text::sig;
use madrc::certify::certificate::{self, Certificate};
use madrc::certify::{Options, Verdict};
use madrc::io::output::Staged;
use madrc::scenario::Scenario;
use madrc::study::certification::{self, Report};
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

/// Budgets of a run.
pub(crate) struct Budget {
    pub max_boxes: usize,
    pub margin_steps: usize,
    pub gain_margin: bool,
    pub ms: bool,
}

fn text(name: &str, r: &Report, seconds: f64, margin_seconds: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "certify {name}: over {}", r.over);
    let _ = writeln!(
        s,
        "  the loop as simulated: the controller's discrete map and the plant of eq. (1) with constant b by exact ZOH (linearised: no dead-zone, no limits; b of a valve-flow EHA at rest)"
    );
    match r.verdict {
        "certified" => {
            let _ = writeln!(
                s,
                "verdict: CERTIFIED: every pole |z| < {} for every plant of the box (proven; the largest found is {} at {})",
                sig(r.worst_radius_bound.unwrap_or(1.0), 8),
                sig(r.worst_found.spectral_radius, 8),
                plant(&r.worst_found.a, r.worst_found.b)
            );
        }
        "counterexample" => {
            if let Some(c) = &r.counterexample {
                let _ = writeln!(
                    s,
                    "verdict: COUNTEREXAMPLE: at {} the loop is unstable (spectral radius {})",
                    plant(&c.a, c.b),
                    sig(c.spectral_radius, 8)
                );
            }
        }
        _ => {
            let _ = writeln!(
                s,
                "verdict: UNDECIDED: the budget ran out with {:.4} % of the box's volume proven; smallest undecided sub-box {}",
                100.0 * r.certified_fraction,
                r.smallest_undecided
                    .as_ref()
                    .map(|b| format!("{b:?}"))
                    .unwrap_or_default()
            );
        }
    }
    let m = &r.margin;
    let _ = writeln!(
        s,
        "robust stability margin (box scaled about its centre): certified up to {}, destabilising plant at {}",
        sig(m.lower, 4),
        m.upper
            .map(|u| sig(u, 4))
            .unwrap_or_else(|| format!("none found up to {}", sig(m.cap, 4)))
    );
    match &r.continuous {
        Some(c) => {
            let _ = writeln!(
                s,
                "continuous loop (unsampled) over the box: {}",
                match (c.verdict, &c.counterexample) {
                    ("certified", _) => format!(
                        "CERTIFIED Hurwitz (largest real part found {} 1/s)",
                        sig(c.worst_real_part, 5)
                    ),
                    ("counterexample", Some((x, re))) => format!(
                        "COUNTEREXAMPLE at {x:?} (a pole at Re = {} 1/s)",
                        sig(*re, 5)
                    ),
                    _ => "undecided within the budget".to_string(),
                }
            );
        }
        None => {
            let _ = writeln!(
                s,
                "continuous loop: not available for this family (its sampled map only)"
            );
        }
    }
    if let Some(g) = &r.gain_margin {
        let _ = writeln!(
            s,
            "upper gain margin over the whole box: b may grow by x{} at every plant (certified){}",
            sig(g.lower, 4),
            g.upper
                .map(|u| format!("; a destabilising plant at x{}", sig(u, 4)))
                .unwrap_or_default()
        );
    }
    if let Some(b) = &r.ms {
        let _ = writeln!(
            s,
            "peak sensitivity over the whole box: {}; the largest found is {} at {} rad/s, {}",
            b.bound
                .map(|m| format!("Ms <= {} (certified)", sig(m, 4)))
                .unwrap_or_else(|| "no bound proven within the budget".into()),
            sig(b.found, 5),
            sig(b.frequency, 4),
            plant(&b.a, b.b)
        );
    }
    let _ = writeln!(
        s,
        "verdict in {:.2} s ({} sub-boxes), margin in {:.2} s; certificate {}",
        seconds,
        r.boxes,
        margin_seconds,
        r.certificate.as_deref().unwrap_or("-")
    );
    s
}

fn plant(a: &[f64], b: f64) -> String {
    let a: Vec<String> = a.iter().map(|x| sig(*x, 10)).collect();
    format!("a = ({}), b = {}", a.join(", "), sig(b, 10))
}

pub(crate) fn run(
    path: Option<&Path>,
    json: bool,
    out: &Path,
    budget: &Budget,
) -> Result<(), Failure> {
    let (name, s, m) = match path {
        Some(_) => crate::load(path)?,
        None => {
            let s = Scenario::paper_uncertain();
            let m = s.build().map_err(|e| Failure::Input(e.into()))?;
            ("built-in paper-uncertain scenario".to_string(), s, m)
        }
    };
    let p = certification::problem(&s, &m)
        .map_err(|r| Failure::Input(anyhow::anyhow!("{name}: {}: {}", r.section, r.message)))?;
    let opts = Options {
        max_boxes: budget.max_boxes,
        ..Options::default()
    };
    let t = Instant::now();
    let (o, cert) = certification::certify(&p, &opts)
        .map_err(|e| Failure::Input(anyhow::anyhow!("{name}: {e}")))?;
    let seconds = t.elapsed().as_secs_f64();
    // Each margin step is a proof near the stability boundary, the costliest kind: a tenth of the
    // budget each.
    let margin_opts = Options {
        max_boxes: (budget.max_boxes / 10).max(1000),
        ..opts.clone()
    };
    let t = Instant::now();
    let margin = certification::margin(&p, &margin_opts, &o, budget.margin_steps);
    let gain = if budget.gain_margin {
        certification::gain_margin(&p, &margin_opts, budget.margin_steps.max(3))
    } else {
        None
    };
    let ms = (budget.ms && o.verdict == Verdict::Certified)
        .then(|| certification::ms_bound(&p, margin_opts.max_boxes));
    let continuous = p.continuous.as_ref().map(|c| {
        madrc::certify::continuous::certify_continuous(
            c,
            &p.params,
            &p.bounds,
            margin_opts.max_boxes,
        )
    });
    let margin_seconds = t.elapsed().as_secs_f64();
    let mut r = certification::report(&p, &o, &cert, margin);
    r.gain_margin = gain;
    r.ms = ms;
    r.continuous = continuous;
    let cert_json = serde_json::to_string(&cert).map_err(|e| Failure::Run(e.into()))?;
    r.certificate = Some(out.join("certificate.json").display().to_string());
    let js = serde_json::to_string_pretty(&r).map_err(|e| Failure::Run(e.into()))?;
    let mut st = Staged::new(out).map_err(|e| Failure::Run(e.into()))?;
    st.write("certificate.json", cert_json.as_bytes())
        .and_then(|()| st.write("certify.json", js.as_bytes()))
        .and_then(|()| st.commit().map(|_| ()))
        .map_err(|e| Failure::Run(e.into()))?;
    let shown = if json {
        js + "\n"
    } else {
        text(&name, &r, seconds, margin_seconds)
    };
    print(&shown).map_err(|e| Failure::Run(e.into()))?;
    if o.verdict == Verdict::Counterexample {
        return Err(Failure::Run(anyhow::anyhow!(
            "{name}: a plant of the box makes the sampled-data loop unstable"
        )));
    }
    Ok(())
}

/// `madrc certify --check CERT.json`.
pub(crate) fn check(path: &Path, json: bool) -> Result<(), Failure> {
    let what = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| Failure::Input(anyhow::anyhow!("--check `{what}`: {e}")))?;
    let cert: Certificate = serde_json::from_str(&text).map_err(|e| {
        Failure::Input(anyhow::anyhow!(
            "--check `{what}`: not a madrc certificate ({e})"
        ))
    })?;
    let t = Instant::now();
    let res = certificate::check(&cert);
    let seconds = t.elapsed().as_secs_f64();
    match res {
        Ok(c) => {
            let shown = if json {
                format!(
                    "{{\"valid\": true, \"verdict\": \"{}\", \"leaves\": {}, \"fraction\": {}, \"rho\": {}}}\n",
                    c.verdict.name(),
                    c.leaves,
                    c.fraction,
                    cert.rho
                )
            } else {
                format!(
                    "{what}: VALID {} certificate: {} leaves re-verified covering {:.6} of the box, every pole |z| < {} ({seconds:.2} s)\n",
                    c.verdict.name(),
                    c.leaves,
                    c.fraction,
                    sig(cert.rho, 8)
                )
            };
            print(&shown).map_err(|e| Failure::Run(e.into()))
        }
        Err(e) => Err(Failure::Run(anyhow::anyhow!(
            "{what}: INVALID certificate: {e}"
        ))),
    }
}
