//! `madrc certify`: a scenario's loop and `[uncertainty]` box as a [`crate::certify`] problem,
//! its robust stability margin, and what the command reports.

use crate::certify::certificate::{Certificate, PlantRecord};
use crate::certify::sensitivity::MsBound;
use crate::certify::{self, ControllerMatrices, Options, Outcome, Params, Verdict};
use crate::control::controller::{ControllerSpec, Observer};
use crate::control::family::{Built, Design, Family};
use crate::scenario::{Model, Scenario};
use serde::Serialize;

/// A scenario's certification problem.
#[derive(Clone, Debug)]
pub struct Problem {
    /// The controller's discrete map.
    pub ctrl: ControllerMatrices,
    /// What the coordinates are.
    pub params: Params,
    /// The box.
    pub bounds: Vec<[f64; 2]>,
    /// Sample time [s].
    pub ts: f64,
    /// The family and gains, for the certificate.
    pub design: serde_json::Value,
    /// Which box, in words.
    pub what: String,
    /// The controller's continuous-time map (the modified ADRC's eqs. 7, 9, 18 and 21
    /// unsampled), for the continuous loop's proof; `None` for another family.
    pub continuous: Option<ControllerMatrices>,
}

/// The modified ADRC of `spec` as a continuous controller `x' = A x + B y`, `u = C x`, state
/// `[sigma_u, zeta_hat, u]`: the controller block of [`crate::control::linear::continuous_loop`].
pub fn continuous_controller(spec: &ControllerSpec) -> ControllerMatrices {
    let n = spec.order;
    // Any plant: the controller's rows and its column of y do not depend on it.
    let sys = crate::control::linear::continuous_loop(&vec![0.0; n], 1.0, spec);
    let m = 2 * n + 2;
    ControllerMatrices {
        a: (0..m)
            .map(|i| (0..m).map(|j| sys.a[(n + i, n + j)]).collect())
            .collect(),
        b: (0..m).map(|i| sys.a[(n + i, 0)]).collect(),
        c: (0..m).map(|j| if j == m - 1 { 1.0 } else { 0.0 }).collect(),
        d: 0.0,
    }
}

/// Why a scenario cannot be certified: the section and what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct Refusal {
    /// The scenario section, e.g. `[uncertainty]`.
    pub section: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

fn refuse(section: &str, message: impl Into<String>) -> Refusal {
    Refusal {
        section: section.into(),
        message: message.into(),
    }
}

/// The family and gains of a built controller as JSON.
pub fn design_json(family: Family, gains: &[(&str, f64)], ts: f64) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    m.insert("family".into(), family.name().into());
    for (k, v) in gains {
        m.insert((*k).into(), (*v).into());
    }
    m.insert("ts".into(), ts.into());
    serde_json::Value::Object(m)
}

/// The modified ADRC's gains as `(name, value)`: gamma, K0, b_sign and w0 or L1 .. L(n+1).
pub fn madrc_gains(spec: &ControllerSpec) -> Vec<(String, f64)> {
    let mut g = vec![
        ("gamma".to_string(), spec.gamma),
        ("k0".to_string(), spec.k0),
        ("b_sign".to_string(), spec.b_sign),
    ];
    match &spec.observer {
        Observer::Bandwidth(w0) => g.push(("w0".into(), *w0)),
        Observer::Explicit(l) => {
            for (i, x) in l.iter().enumerate() {
                g.push((format!("L{}", i + 1), *x));
            }
        }
    }
    g
}

/// The design JSON of `built` (the scenario's or a tuned one).
pub fn built_json(
    built: &Built,
    spec: &ControllerSpec,
    design: Option<&Design>,
    ts: f64,
) -> serde_json::Value {
    match (built, design) {
        (Built::Madrc(_), _) | (_, None) => {
            let g = madrc_gains(spec);
            let g: Vec<(&str, f64)> = g.iter().map(|(k, v)| (k.as_str(), *v)).collect();
            design_json(Family::Madrc, &g, ts)
        }
        (_, Some(d)) => {
            let g: Vec<(&str, f64)> = d
                .family
                .gain_names()
                .iter()
                .copied()
                .zip(d.gains.iter().copied())
                .collect();
            design_json(d.family, &g, ts)
        }
    }
}

/// The box of `scenario`: `[uncertainty.eha]` as physical coordinates, else the a and b
/// intervals (b signed).
pub fn plant_box(
    scenario: &Scenario,
    model: &Model,
) -> Result<(Params, Vec<[f64; 2]>, String), Refusal> {
    let u = scenario.uncertainty.as_ref().ok_or_else(|| {
        refuse(
            "[uncertainty]",
            "the scenario has no [uncertainty] section: certify proves stability over a box; add intervals of a and b ([[uncertainty.a]], [uncertainty.b]) or of physical parameters ([uncertainty.eha])",
        )
    })?;
    if scenario.plant.fmu.is_some() {
        return Err(refuse("[plant.fmu]", "a plant FMU has no equations to enclose: certify needs the linear plant of eq. (1) ([plant] a and b, or [plant.eha])"));
    }
    if scenario.plant.valve_cylinder.is_some() {
        return Err(refuse("[plant.valve_cylinder]", "the valve-cylinder is nonlinear: certify needs the linear plant of eq. (1) ([plant] a and b, or [plant.eha]); `madrc scenario reduce` gives its linearisation"));
    }
    if !u.fmu.is_empty() || !u.valve_cylinder.is_empty() {
        return Err(refuse("[uncertainty]", "intervals of FMU or valve-cylinder parameters cannot be enclosed: allowed [[uncertainty.a]], [uncertainty.b] and [uncertainty.eha]"));
    }
    if let Some(e) = &u.eha {
        let nominal = model
            .physical
            .ok_or_else(|| refuse("[uncertainty.eha]", "needs [plant.eha]"))?;
        let mut fields = Vec::new();
        let mut bounds = Vec::new();
        for (name, iv) in e.fields() {
            if let Some(iv) = iv {
                fields.push(name.to_string());
                bounds.push([iv.lo, iv.hi]);
            }
        }
        if fields.is_empty() {
            return Err(refuse(
                "[uncertainty.eha]",
                "no interval given: allowed any of the fields of [plant.eha]",
            ));
        }
        for (f, b) in fields.iter().zip(&bounds) {
            if b[0].partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
                && f != "leakage"
                && f != "spring"
                && f != "damper"
            {
                return Err(refuse(
                    "[uncertainty.eha]",
                    format!("`{f}`.lo = {}: allowed > 0", b[0]),
                ));
            }
        }
        let what = format!("the physical box [uncertainty.eha] ({})", fields.join(", "));
        return Ok((
            Params::Eha {
                nominal: nominal.values().to_vec(),
                fields,
            },
            bounds,
            what,
        ));
    }
    let bx = model.parameter_box(Some(u));
    if u.a.is_none() && u.b.is_none() {
        return Err(refuse("[uncertainty]", "no interval of a or b: certify needs [[uncertainty.a]] or [uncertainty.b] (or [uncertainty.eha])"));
    }
    if bx.b.lo <= 0.0 && bx.b.hi >= 0.0 {
        return Err(refuse("[uncertainty.b]", format!("[{}, {}] reaches b = 0, where no controller acts: allowed an interval of |b| above 0", bx.b.lo, bx.b.hi)));
    }
    let mut bounds: Vec<[f64; 2]> = bx.a.iter().map(|i| [i.lo, i.hi]).collect();
    bounds.push([bx.b.lo, bx.b.hi]);
    Ok((
        Params::Plant { order: bx.a.len() },
        bounds,
        "the box of a and b ([uncertainty])".into(),
    ))
}

/// The certification problem of `scenario` with its own controller.
pub fn problem(scenario: &Scenario, model: &Model) -> Result<Problem, Refusal> {
    let (params, bounds, what) = plant_box(scenario, model)?;
    if scenario.simulation.precision == crate::scenario::Precision::F32 {
        return Err(refuse(
            "[simulation]",
            "precision = \"f32\": the proof is for the controller's f64 map; allowed \"f64\"",
        ));
    }
    let built = model.built().map_err(|e| refuse("[controller]", e))?;
    let ts = model.settings.ts;
    Ok(Problem {
        ctrl: ControllerMatrices::of(&built),
        continuous: matches!(built, Built::Madrc(_))
            .then(|| continuous_controller(&model.controller)),
        design: built_json(&built, &model.controller, model.design.as_ref(), ts),
        params,
        bounds,
        ts,
        what,
    })
}

/// The same problem with another controller (a tuned or designed one).
pub fn with_controller(
    p: &Problem,
    built: &Built,
    spec: &ControllerSpec,
    design: Option<&Design>,
) -> Problem {
    Problem {
        ctrl: ControllerMatrices::of(built),
        continuous: matches!(built, Built::Madrc(_)).then(|| continuous_controller(spec)),
        design: built_json(built, spec, design, p.ts),
        ..p.clone()
    }
}

/// Runs the proof.
pub fn certify(p: &Problem, opts: &Options) -> Result<(Outcome, Certificate), String> {
    certify_until(p, opts, &std::sync::atomic::AtomicBool::new(false))
}

/// [`certify`], ending "undecided" once `stop` is set.
pub fn certify_until(
    p: &Problem,
    opts: &Options,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<(Outcome, Certificate), String> {
    let o = certify::certify_until(&p.ctrl, &p.params, &p.bounds, p.ts, opts, stop)?;
    let cert = Certificate::new(&o, &p.ctrl, &p.params, &p.bounds, p.ts, p.design.clone());
    Ok((o, cert))
}

/// The robust stability margin (as MATLAB's `robstab` reports it): the box scaled about its
/// centre by `lower` is certified stable, and by `upper` it holds a plant with radius >= 1
/// (`None`: none found up to the largest scaling that keeps b's sign and physical parameters
/// positive, `cap`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Margin {
    /// Largest scaling proven stable.
    pub lower: f64,
    /// Smallest scaling with a destabilising plant found.
    pub upper: Option<f64>,
    /// The largest scaling examined.
    pub cap: f64,
}

fn scaled(p: &Problem, s: f64) -> Vec<[f64; 2]> {
    p.bounds
        .iter()
        .map(|b| {
            let (c, h) = (0.5 * (b[0] + b[1]), 0.5 * (b[1] - b[0]));
            [c - s * h, c + s * h]
        })
        .collect()
}

/// The scaling of the box that reaches the point `x`.
fn scale_of(p: &Problem, x: &[f64]) -> f64 {
    p.bounds
        .iter()
        .zip(x)
        .filter(|(b, _)| b[1] > b[0])
        .map(|(b, x)| (x - 0.5 * (b[0] + b[1])).abs() / (0.5 * (b[1] - b[0])))
        .fold(0.0, f64::max)
}

/// The margin by bisection on the scaling, each step a certification with `opts`' budget;
/// `first` is the outcome at scaling 1.
pub fn margin(p: &Problem, opts: &Options, first: &Outcome, steps: usize) -> Margin {
    // b keeps its sign and physical parameters stay positive up to `cap` (a little below).
    let cap = p
        .bounds
        .iter()
        .enumerate()
        .filter(|(k, b)| {
            b[1] > b[0]
                && match &p.params {
                    Params::Plant { order } => k == order,
                    Params::Eha { .. } => true,
                }
        })
        .map(|(_, b)| {
            let (c, h) = (0.5 * (b[0] + b[1]), 0.5 * (b[1] - b[0]));
            0.999 * c.abs() / h
        })
        .fold(8.0, f64::min)
        .max(1.0);
    let opts = Options {
        rho: Some(1.0),
        ..opts.clone()
    };
    let mut lower = if first.verdict == Verdict::Certified {
        1.0
    } else {
        0.0
    };
    let mut upper = first.counterexample.as_ref().map(|(x, _)| scale_of(p, x));
    let mut hi = upper.unwrap_or(cap);
    for _ in 0..steps {
        if hi - lower <= 0.03 * hi {
            break;
        }
        let s = if lower == 0.0 && hi > 1.0 && first.verdict != Verdict::Certified {
            0.5
        } else {
            0.5 * (lower + hi)
        };
        let bounds = scaled(p, s);
        match certify::certify(&p.ctrl, &p.params, &bounds, p.ts, &opts) {
            Ok(o) if o.verdict == Verdict::Certified => lower = s,
            Ok(o) if o.verdict == Verdict::Counterexample => {
                let at = o.counterexample.as_ref().map_or(s, |(x, _)| scale_of(p, x));
                upper = Some(upper.map_or(at, |u: f64| u.min(at)));
                hi = at.min(s);
            }
            _ => hi = s,
        }
    }
    Margin { lower, upper, cap }
}

/// The upper gain margin over the whole box: the loop gain (b, for a plant of eq. 1) may rise by
/// `lower` at every plant of the box and the loop stays stable (certified); at `upper` a
/// destabilising plant was found. Only for a box of a and b.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GainMargin {
    /// Certified factor on b [1].
    pub lower: f64,
    /// Factor with a destabilising plant found, if any up to 64.
    pub upper: Option<f64>,
}

/// [`GainMargin`] by doubling then bisection (`steps` proofs after the doubling), each proof with
/// `opts`' budget; `None` for a physical box.
pub fn gain_margin(p: &Problem, opts: &Options, steps: usize) -> Option<GainMargin> {
    let Params::Plant { order } = p.params else {
        return None;
    };
    let opts = Options {
        rho: Some(1.0),
        ..opts.clone()
    };
    let at = |k: f64| {
        let mut b = p.bounds.clone();
        let [lo, hi] = b[order];
        b[order] = if hi > 0.0 { [lo, hi * k] } else { [lo * k, hi] };
        certify::certify(&p.ctrl, &p.params, &b, p.ts, &opts).map(|o| o.verdict)
    };
    let (mut lower, mut upper) = (1.0, None);
    if at(1.0) != Ok(Verdict::Certified) {
        return Some(GainMargin {
            lower: 0.0,
            upper: None,
        });
    }
    let mut k = 2.0;
    while k <= 64.0 {
        match at(k) {
            Ok(Verdict::Certified) => lower = k,
            Ok(Verdict::Counterexample) => {
                upper = Some(k);
                break;
            }
            _ => break,
        }
        k *= 2.0;
    }
    let mut hi = upper.unwrap_or(k.min(64.0));
    for _ in 0..steps {
        if hi <= lower * 1.02 {
            break;
        }
        let m = (lower * hi).sqrt();
        match at(m) {
            Ok(Verdict::Certified) => lower = m,
            Ok(Verdict::Counterexample) => {
                upper = Some(m);
                hi = m;
            }
            _ => hi = m,
        }
    }
    Some(GainMargin { lower, upper })
}

/// A certified upper bound on the peak sensitivity Ms over `p`'s box, each target's proof within
/// `max_boxes` sub-boxes; meaningful where `p` is certified stable.
pub fn ms_bound(p: &Problem, max_boxes: usize) -> MsBound {
    let lp = certify::Loop::new(&p.ctrl, p.params.order(), p.ts);
    certify::sensitivity::ms_bound(&lp, &p.params, &p.bounds, max_boxes)
}

/// What `madrc certify --json` prints.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// `"certified"`, `"counterexample"` or `"undecided"`.
    pub verdict: &'static str,
    /// Which box.
    pub over: String,
    /// The plant with spectral radius >= 1 (coordinates, a, b and the radius).
    pub counterexample: Option<PlantRecord>,
    /// A certified upper bound on the spectral radius over the box (when certified).
    pub worst_radius_bound: Option<f64>,
    /// The largest radius the float search found, and where.
    pub worst_found: PlantRecord,
    /// The robust stability margin.
    pub margin: Margin,
    /// The upper gain margin over the box (`--gain-margin`, a box of a and b).
    pub gain_margin: Option<GainMargin>,
    /// The certified upper bound on Ms over the box (`--ms`, a certified box).
    pub ms: Option<MsBound>,
    /// The continuous-time loop over the same box (the modified ADRC only).
    pub continuous: Option<crate::certify::continuous::ContinuousOutcome>,
    /// The certified fraction of the box's volume.
    pub certified_fraction: f64,
    /// The smallest undecided sub-box, when undecided.
    pub smallest_undecided: Option<Vec<[f64; 2]>>,
    /// Sub-boxes examined.
    pub boxes: usize,
    /// The certificate file.
    pub certificate: Option<String>,
}

/// The report of a certification.
pub fn report(p: &Problem, o: &Outcome, cert: &Certificate, margin: Margin) -> Report {
    Report {
        verdict: o.verdict.name(),
        over: p.what.clone(),
        counterexample: cert.counterexample.clone(),
        worst_radius_bound: (o.verdict == Verdict::Certified).then_some(o.rho),
        worst_found: cert.worst_found.clone(),
        margin,
        gain_margin: None,
        ms: None,
        continuous: None,
        certified_fraction: o.certified_fraction,
        smallest_undecided: o.smallest_undecided.clone(),
        boxes: o.boxes,
        certificate: None,
    }
}
