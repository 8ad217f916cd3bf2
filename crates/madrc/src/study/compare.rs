//! The modified ADRC beside the controllers users know: standard linear ADRC (with the true b0 and
//! with b0 off by 0.25, 0.5, 2 and 4) and PID, on the same scenario.
//!
//! # Tuning rules (reproducible, from the scenario alone)
//! - **LADRC** (Gao 2003, "Scaling and bandwidth-parameterization based controller tuning"):
//!   controller bandwidth `w_c = gamma` (the modified ADRC's filter pole, so both target the same
//!   closed-loop speed), observer bandwidth `w_o = 10 w_c` (the upper end of Gao's `w_o = 3..10 w_c`),
//!   order n, `b0 = factor * b_nominal`, reference feed-forward on, the scenario's magnitude and
//!   rate limits.
//! - **PID** (Ziegler & Nichols 1942, ultimate-sensitivity method): the ultimate point of the
//!   nominal linear plant `b / (s^n + .. + a0)` computed exactly (smallest w > 0 where the phase
//!   is -180 deg), then `Kp = 0.6 Ku`, `Ti = Tu / 2`, `Td = Tu / 8`; derivative filter `Tf = Td / 10`;
//!   back-calculation gain `1 / sqrt(Ti Td)` (Astrom & Hagglund); the scenario's magnitude limits.

use crate::analysis::poly;
use crate::control::controller::Controller;
use crate::control::family::{Built, Design, Family};
use crate::model::plant::NthOrderPlant;
use crate::scenario::Model;
use crate::solve::metrics::Metrics;
use crate::solve::sim;
use madrc_core::baseline::{LadrcConfig, PidConfig};
use rayon::prelude::*;
use serde::Serialize;

/// The b0 factors of the comparison.
pub const B0_FACTORS: [f64; 5] = [1.0, 0.25, 0.5, 2.0, 4.0];

/// A controller of the comparison.
#[derive(Clone, Debug)]
pub enum Candidate {
    /// The scenario's own controller, of its family (by default the modified ADRC).
    Madrc,
    /// Linear ADRC with `b0 = factor * b`.
    Ladrc(f64),
    /// Ziegler-Nichols PID.
    Pid,
}

impl Candidate {
    /// The comparison set, in table order.
    pub fn all() -> Vec<Candidate> {
        let mut v = vec![Candidate::Madrc];
        v.extend(B0_FACTORS.iter().map(|&f| Candidate::Ladrc(f)));
        v.push(Candidate::Pid);
        v
    }

    /// Row label (the first row names the scenario's family when it is not the modified ADRC).
    pub fn label_for(&self, model: &Model) -> String {
        match (self, model.family()) {
            (Candidate::Madrc, Family::Madrc) => self.label(),
            (Candidate::Madrc, f) => format!("the scenario's {}", f.label()),
            _ => self.label(),
        }
    }

    /// Row label.
    pub fn label(&self) -> String {
        match self {
            Candidate::Madrc => "modified ADRC".into(),
            Candidate::Ladrc(f) if *f == 1.0 => "LADRC b0 = b".into(),
            Candidate::Ladrc(f) => format!("LADRC b0 = {f} b"),
            Candidate::Pid => "PID (Ziegler-Nichols)".into(),
        }
    }
}

/// The LADRC tuning of the module docs.
pub fn ladrc_config(model: &Model, factor: f64) -> LadrcConfig {
    let w_c = model.controller.gamma;
    LadrcConfig {
        b0: factor * model.plant.b_nominal(),
        w_c,
        w_o: 10.0 * w_c,
        feedforward: true,
        limits: model.controller.limits,
    }
}

/// The ultimate point `(Ku, wu)` of `b / (s^n + a(n-1) s^(n-1) + .. + a0)`: the smallest w > 0 with
/// `D(jw)` real and negative, and `Ku = -Re D(jw) / b`. `None` when the phase never reaches -180 deg.
pub fn ultimate_point(a: &[f64], b: f64) -> Option<(f64, f64)> {
    let n = a.len();
    let mut d: Vec<f64> = a.to_vec();
    d.push(1.0);
    // Im D(jw) = sum over odd k of d_k (-1)^((k-1)/2) w^k; Re D(jw) = sum over even k of d_k (-1)^(k/2) w^k.
    let im: Vec<f64> = (0..=n)
        .map(|k| {
            if k % 2 == 1 {
                d[k] * if (k / 2) % 2 == 0 { 1.0 } else { -1.0 }
            } else {
                0.0
            }
        })
        .collect();
    let re = |w: f64| -> f64 {
        (0..=n)
            .filter(|k| k % 2 == 0)
            .map(|k| d[k] * if (k / 2) % 2 == 0 { 1.0 } else { -1.0 } * w.powi(k as i32))
            .sum()
    };
    let mut best: Option<(f64, f64)> = None;
    // Im D has a root at w = 0; divide it out.
    let reduced: Vec<f64> = im[1..].to_vec();
    if reduced.iter().all(|c| *c == 0.0) {
        return None;
    }
    let mut top = reduced.len();
    while top > 1 && reduced[top - 1] == 0.0 {
        top -= 1;
    }
    for r in poly::roots(&reduced[..top]) {
        if r.im.abs() < 1e-9 * (1.0 + r.re.abs()) && r.re > 0.0 {
            let w = r.re;
            let rv = re(w);
            if rv * b.signum() < 0.0 && best.is_none_or(|(_, bw)| w < bw) {
                best = Some((-rv / b, w));
            }
        }
    }
    best
}

/// The PID tuning of the module docs.
pub fn pid_config(model: &Model) -> Result<PidConfig, String> {
    let (ku, wu) = ultimate_point(model.plant.a(), model.plant.b_nominal()).ok_or_else(|| {
        "Ziegler-Nichols needs a -180 deg phase crossing (plant order >= 3)".to_string()
    })?;
    let tu = std::f64::consts::TAU / wu;
    let kp = 0.6 * ku;
    let (ti, td) = (tu / 2.0, tu / 8.0);
    Ok(PidConfig {
        kp,
        ki: kp / ti,
        kd: kp * td,
        tf: td / 10.0,
        kb: 1.0 / (ti * td).sqrt(),
        limits: model.controller.limits,
    })
}

/// One row of the comparison.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// Controller.
    pub controller: String,
    /// Metrics, when the run finished.
    pub metrics: Option<Metrics>,
    /// `"completed"`, `"completed, but at the valve limit .."` (a clipped unstable loop), `"diverged
    /// at t = .. s: .."`, or why the controller could not be built.
    pub outcome: String,
    /// e(t), decimated for plotting [s, m].
    #[serde(skip)]
    pub error_trace: Vec<(f64, f64)>,
    /// Margins of the sampled loop with the nominal plant linearised (b at rest, no dead-zone),
    /// broken at the plant input; `None` when the controller could not be built.
    pub margins: Option<crate::analysis::margins::Margins>,
}

fn run_with<C: Controller>(
    model: &Model,
    plant: &NthOrderPlant,
    c: &C,
    trace: bool,
) -> (Option<Metrics>, String, Vec<(f64, f64)>) {
    let mut tr = Vec::new();
    let stride = (model.settings.steps() as usize / 3000).max(1);
    let mut k = 0usize;
    // A loop whose linearisation is unstable but whose command is clipped by the valve limit
    // settles into a limit cycle instead of diverging: count second-half samples at the limit.
    let lim = model.controller.limits;
    let half = 0.5 * model.settings.duration;
    let mut at_limit = 0usize;
    let sink = |s: &sim::Sample| {
        if trace && k.is_multiple_of(stride) {
            tr.push((s.t, s.e));
        }
        if s.t >= half && (s.u >= lim.u_max || s.u <= lim.u_min) {
            at_limit += 1;
        }
        k += 1;
    };
    // The scenario's own plant is its FMU or its valve-cylinder when the scenario gives one (the
    // other plants of the table, with another b, are eq. (1)).
    let own = model.plant_fmu.is_some() || model.valve.is_some();
    let r = if own && std::ptr::eq(plant, &model.plant) {
        model.simulate(c, &model.settings, sink)
    } else {
        sim::simulate(plant, c, &model.reference, &model.settings, &model.x0, sink)
    };
    match r {
        Ok(o) if at_limit > 0 => (
            Some(o.metrics),
            format!("completed, but at the valve limit for {at_limit} samples of the second half (limit cycle)"),
            tr,
        ),
        Ok(o) => (Some(o.metrics), "completed".into(), tr),
        Err(e) => (None, e.to_string(), tr),
    }
}

/// The candidate as a [`Design`] of its family, built: the scenario's own controller, or the
/// rules of the module docs (the LADRC's `w_c` is the scenario's gamma, or its `wc` when the
/// scenario is an LADRC).
pub fn candidate(model: &Model, c: &Candidate) -> Result<Built, String> {
    match c {
        Candidate::Madrc => model.built(),
        Candidate::Ladrc(f) => {
            let mut cfg = ladrc_config(model, *f);
            if let (false, Some(d)) = (cfg.w_c.is_finite(), &model.design) {
                if d.family == Family::Ladrc {
                    (cfg.w_c, cfg.w_o) = (d.gains[0], 10.0 * d.gains[0]);
                }
            }
            if !cfg.w_c.is_finite() {
                return Err(model
                    .madrc("the LADRC rule (w_c = the modified ADRC's gamma)")
                    .unwrap_err());
            }
            Design::of_ladrc(&cfg).build_with(
                &model.controller,
                model.plant.b_nominal(),
                model.settings.ts,
            )
        }
        Candidate::Pid => Design::of_pid(&pid_config(model)?).build_with(
            &model.controller,
            model.plant.b_nominal(),
            model.settings.ts,
        ),
    }
}

/// Runs one candidate on `plant` (the scenario's, or one with another b).
pub fn run_candidate(model: &Model, plant: &NthOrderPlant, c: &Candidate, trace: bool) -> Row {
    let ts = model.settings.ts;
    // Margins only for the main table (`trace`), on the plant under test linearised.
    let margins = |ctrl: &dyn Fn() -> crate::analysis::margins::Margins| trace.then(ctrl);
    let (a, b) = (plant.a().to_vec(), plant.b_nominal());
    let built = candidate(model, c);
    let ((metrics, outcome, error_trace), m) = match built {
        Ok(ctrl) => (
            run_with(model, plant, &ctrl, trace),
            margins(&|| crate::analysis::margins::controller_margins(&a, b, &ctrl, ts)),
        ),
        Err(e) => ((None, format!("not built: {e}"), Vec::new()), None),
    };
    Row {
        controller: c.label_for(model),
        metrics,
        outcome,
        error_trace,
        margins: m,
    }
}

/// The comparison table for the scenario, in parallel.
pub fn compare(model: &Model) -> Vec<Row> {
    Candidate::all()
        .par_iter()
        .map(|c| run_candidate(model, &model.plant, c, true))
        .collect()
}

/// RMS error against the true b (each controller's design fixed): `rms[c][i]` for `bs[i]`, `None`
/// where the run diverged.
#[derive(Clone, Debug, Serialize)]
pub struct BSweep {
    /// True b values [m/(s^3 V)].
    pub b: Vec<f64>,
    /// Controller labels.
    pub controllers: Vec<String>,
    /// RMS tracking error [m] per controller and b; null when diverged. Under a valve limit an
    /// unstable loop shows as a jump of the RMS error (a limit cycle), not as a divergence.
    pub rms_error: Vec<Vec<Option<f64>>>,
}

impl BSweep {
    /// `rms(c, b)` for every controller index `c < labels.len()` and every b of `bs`, in
    /// parallel (`None` where the run diverged).
    pub fn over(
        labels: Vec<String>,
        bs: &[f64],
        rms: impl Fn(usize, f64) -> Option<f64> + Sync,
    ) -> BSweep {
        let cells: Vec<(usize, usize)> = (0..labels.len())
            .flat_map(|c| (0..bs.len()).map(move |i| (c, i)))
            .collect();
        let vals: Vec<Option<f64>> = cells.par_iter().map(|&(c, i)| rms(c, bs[i])).collect();
        BSweep {
            b: bs.to_vec(),
            controllers: labels,
            rms_error: vals.chunks(bs.len()).map(|c| c.to_vec()).collect(),
        }
    }
}

/// The true b of the standard sweep: 21 log-spaced values from 10 to 1000 [m/(s^n V)].
pub fn default_b_values() -> Vec<f64> {
    crate::base::grid::logspace(10.0, 1000.0, 21)
}

/// `madrc compare`'s result (its `--json`): every candidate on the scenario's plant and the b
/// sweep over [`default_b_values`].
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// One row per candidate.
    pub rows: Vec<Row>,
    /// RMS error against the true b.
    pub b_sweep: BSweep,
}

/// Runs [`compare`] and the b sweep over [`default_b_values`].
pub fn comparison(model: &Model) -> Comparison {
    Comparison {
        rows: compare(model),
        b_sweep: b_sweep(model, &default_b_values()),
    }
}

/// Sweeps the true b over `bs` (log-spaced, say 10 to 1000), designs fixed.
pub fn b_sweep(model: &Model, bs: &[f64]) -> BSweep {
    let cands = Candidate::all();
    BSweep::over(cands.iter().map(|c| c.label()).collect(), bs, |c, b| {
        run_candidate(model, &model.plant.with_b(b), &cands[c], false)
            .metrics
            .map(|m| m.rms_error)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// s^3 + 3 s^2 + 2 s: Routh gives Ku b = 3 * 2 = 6 at wu = sqrt(2).
    #[test]
    fn ultimate_point_of_textbook_plant() {
        let (ku, wu) = ultimate_point(&[0.0, 2.0, 3.0], 1.0).unwrap();
        assert!(
            (ku - 6.0).abs() < 1e-9 && (wu - 2f64.sqrt()).abs() < 1e-9,
            "{ku} {wu}"
        );
        let (ku, _) = ultimate_point(&[0.0, 2.0, 3.0], 2.0).unwrap();
        assert!((ku - 3.0).abs() < 1e-9);
        assert!(
            ultimate_point(&[1.0, 1.0], 1.0).is_none(),
            "second order never reaches -180 deg"
        );
    }
}
