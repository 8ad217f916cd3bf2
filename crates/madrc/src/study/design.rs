//! `madrc design`: Algorithm 1 from parameter bounds and, on request, a practical robust design
//! realisable at a scenario's Ts, beside Algorithm 1's design evaluated on the same box. Returns
//! a typed, serialisable report; front ends render and write it.

use crate::analysis::paper::{Algorithm1, Bounds, BoundsError};
use crate::analysis::robust::{
    self, Interval, ParameterBox, PlantPoint, Practical, PracticalOptions,
};
use crate::certify::{ControllerMatrices, Options, Params, Verdict};
use crate::control::controller::{AnyMadrc, ControllerSpec, Observer};
use crate::control::family::Built;
use crate::scenario::{ControllerSection, Model, Scenario};
use crate::study::certification;
pub use crate::study::tune::Certification;
use serde::Serialize;

#[derive(Serialize)]
struct Section<'a> {
    controller: &'a ControllerSection,
}

/// A design evaluated on the box.
#[derive(Clone, Debug, Serialize)]
pub struct Evaluation {
    /// Worst sampled |z| over the box's vertices and a 5-point grid.
    pub worst_abs_z_sampled: f64,
    /// Robustly stable, sampled-data loop.
    pub robustly_stable_sampled: bool,
    /// Robustly stable, continuous loop.
    pub robustly_stable_continuous: bool,
    /// RMS tracking error of the nominal linearised loop [m]; `None` when it is unstable.
    pub rms_error_nominal: Option<f64>,
}

/// What `madrc design` reports (`--json` serialises it).
#[derive(Clone, Debug, Serialize)]
pub struct DesignReport {
    /// Algorithm 1 step by step.
    pub algorithm1: Algorithm1,
    /// Its `[controller]` section.
    pub algorithm1_controller_toml: String,
    /// Algorithm 1's design on the practical search's box (with a scenario).
    pub algorithm1_on_box: Option<Evaluation>,
    /// The practical design, when one exists.
    pub practical: Option<Practical>,
    /// Its `[controller]` section.
    pub practical_controller_toml: Option<String>,
    /// The box's a intervals.
    pub box_a: Option<Vec<[f64; 2]>>,
    /// The box's (signed) b interval [m/(s^n V)].
    pub box_b: Option<[f64; 2]>,
    /// Algorithm 1's design proven or refuted over the box (`madrc certify`).
    pub algorithm1_certification: Option<Certification>,
    /// The practical design's proof after its cutting planes: a failed proof's plant joins the
    /// search's stability set and the search runs again.
    pub practical_certification: Option<Certification>,
    /// Algorithm 1 corrected, certified over the box at the scenario's Ts.
    pub corrected: Option<Corrected>,
}

/// Algorithm 1 with the step the paper's analysis misses (docs/CERTIFY.md, "Algorithm 1"): the
/// loop's fast pole `c0 K0 |b|` of eq. (36) kept a decade below the observer bandwidth, the
/// observer below the sampling rate, and the result proven over the box, K0 halved until it is.
#[derive(Clone, Debug, Serialize)]
pub struct Corrected {
    /// Filter pole gamma [rad/s] (Algorithm 1's).
    pub gamma: f64,
    /// Output gain K0 [V/m].
    pub k0: f64,
    /// Observer bandwidth w0 [rad/s].
    pub w0: f64,
    /// The steps taken, in words with their numbers.
    pub steps: Vec<String>,
    /// The proof of the design returned.
    pub certification: Certification,
    /// Its evaluation on the box (grid) and the nominal plant.
    pub evaluation: Evaluation,
    /// Its `[controller]` section.
    pub controller_toml: String,
}

impl DesignReport {
    /// The `[controller]` section the report recommends: the practical one when a practical
    /// search ran (`None` when it found nothing), Algorithm 1's otherwise.
    pub fn recommended_toml(&self, practical: bool) -> Option<&str> {
        if practical {
            self.practical_controller_toml.as_deref()
        } else {
            Some(&self.algorithm1_controller_toml)
        }
    }
}

/// Why no design report could be made.
#[derive(Debug, thiserror::Error)]
pub enum DesignFailure {
    /// A bounds field out of range.
    #[error(transparent)]
    Bounds(#[from] BoundsError),
    /// The bounds and the scenario disagree on the order.
    #[error("field `order` = {bounds}: must equal the scenario's plant.order = {scenario}")]
    Order {
        /// Order in the bounds.
        bounds: usize,
        /// Order of the scenario's plant.
        scenario: usize,
    },
}

/// A `[controller]` section as TOML.
pub fn section_toml(c: &ControllerSection) -> String {
    toml::to_string(&Section { controller: c }).unwrap_or_default()
}

/// Evaluates `spec` on the box and on the nominal plant's reference tracking over `horizon` [s].
pub fn evaluate(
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

/// The proof of the modified ADRC `spec` over `bounds` of `params` at `ts`, as a
/// [`Certification`], and the destabilising plant when there is one.
fn prove(
    spec: &ControllerSpec,
    params: &Params,
    bounds: &[[f64; 2]],
    ts: f64,
) -> (Certification, Option<PlantPoint>) {
    let built = match AnyMadrc::<f64>::build(spec, ts) {
        Ok(c) => Built::Madrc(c),
        Err(e) => return (Certification::refused(e.to_string()), None),
    };
    let p = certification::Problem {
        ctrl: ControllerMatrices::of(&built),
        params: params.clone(),
        bounds: bounds.to_vec(),
        ts,
        design: certification::built_json(&built, spec, None, ts),
        what: String::new(),
        continuous: None,
    };
    let opts = Options {
        max_boxes: crate::study::tune::CERTIFY_BOXES,
        ..Default::default()
    };
    match certification::certify(&p, &opts) {
        Ok((o, cert)) => {
            let point = cert.counterexample.as_ref().map(|c| PlantPoint {
                a: c.a.clone(),
                b: c.b,
            });
            (
                Certification {
                    verdict: o.verdict.name().into(),
                    worst_radius_bound: (o.verdict == Verdict::Certified).then_some(o.rho),
                    counterexample: cert.counterexample,
                    added_plants: Vec::new(),
                    rounds: 1,
                    note: None,
                },
                point,
            )
        }
        Err(e) => (Certification::refused(e), None),
    }
}

/// The spectral radius of the controller's own sampled map (its poles with the plant removed;
/// the held command's integrator sits at z = 1).
pub fn controller_radius(spec: &ControllerSpec, ts: f64) -> f64 {
    match AnyMadrc::<f64>::build(spec, ts) {
        Ok(c) => {
            let m = ControllerMatrices::of(&Built::Madrc(c));
            let a = nalgebra::DMatrix::from_fn(m.order(), m.order(), |i, j| m.a[i][j]);
            crate::base::spectrum::eigenvalues(&a).map_or(f64::INFINITY, |e| {
                e.iter().map(|z| z.norm()).fold(0.0, f64::max)
            })
        }
        Err(_) => f64::INFINITY,
    }
}

/// The observer's bandwidth at most `W0_TS / Ts`: its sampled poles `exp(-w0 Ts)` stay above
/// 0.6, where the zero-order-hold ESO still resolves them.
pub const W0_TS: f64 = 0.5;

/// Algorithm 1 corrected (docs/CERTIFY.md): gamma and c0 as the paper's; w0 = min(10 w_c,
/// W0_TS/Ts), lowered until the controller's own sampled map is stable; K0 = w0 / (10 c0 |b|_max)
/// so that the fast pole c0 K0 |b| of eq. (36) stays a decade inside the observer's bandwidth;
/// then proven over the box, K0 halved up to three times on counterexamples, then gamma doubled.
#[allow(clippy::too_many_arguments)]
fn corrected(
    alg: &Algorithm1,
    bounds: &Bounds,
    base: &ControllerSpec,
    model: &Model,
    nominal: &PlantPoint,
    bx: &ParameterBox,
    horizon: f64,
    prove: &dyn Fn(&ControllerSpec) -> (Certification, Option<PlantPoint>),
) -> Corrected {
    let ts = model.settings.ts;
    let b_max = bx.b.lo.abs().max(bx.b.hi.abs());
    let mut steps = Vec::new();
    let gamma = alg.gamma;
    steps.push(format!(
        "filter: gamma = {gamma} rad/s (Algorithm 1, gamma > n); w_c = max(H_bar, D_bar, 5 gamma) = {} rad/s",
        alg.w_c
    ));
    let own = |gamma: f64, w0: f64| {
        let mut s = base.clone();
        s.gamma = gamma;
        s.k0 = 1.0;
        s.observer = Observer::Bandwidth(w0);
        controller_radius(&s, ts)
    };
    let paper_own = own(alg.gamma, alg.w0);
    let mut gamma = gamma;
    let mut spec = base.clone();
    let mut cert;
    let mut tries = 0;
    loop {
        let mut w0 = (10.0 * alg.w_c).min(W0_TS / ts);
        let first = w0;
        while own(gamma, w0) > 1.0 + 1e-9 && w0 > 1e-3 {
            w0 *= 0.8;
        }
        // One step more inside: the boundary itself is a marginal map.
        if w0 < first {
            w0 *= 0.8;
        }
        steps.push(format!(
            "observer at gamma = {gamma} rad/s: w0 = {w0:.6} rad/s, from min(10 w_c, {W0_TS}/Ts) = {first} lowered by 0.8 until the controller's own sampled map (filter, ESO and u(k) = u(k-1) + Ts u_dot, K0 aside) has no pole outside |z| = 1, and once more (Algorithm 1's w0 = {} at gamma = {}: its own map has |z| = {paper_own:.6})",
            alg.w0, alg.gamma
        ));
        let mut k0 = w0 / (10.0 * alg.c0 * b_max);
        steps.push(format!(
            "gain: K0 = w0 / (10 c0 |b|max) = {k0:.6} V/m: the fast pole c0 K0 |b| of eq. (36) stays at or below w0/10 for every b of the box (Algorithm 1's K0 = {} puts it at {:.4e} rad/s, past w0 and past pi/Ts = {:.1} rad/s)",
            alg.k0,
            alg.c0 * alg.k0 * b_max,
            std::f64::consts::PI / ts
        ));
        spec.gamma = gamma;
        spec.observer = Observer::Bandwidth(w0);
        let mut halvings = 0;
        loop {
            spec.k0 = k0;
            cert = prove(&spec).0;
            tries += 1;
            if cert.verdict == "certified" || halvings >= 3 {
                break;
            }
            k0 *= 0.5;
            halvings += 1;
        }
        steps.push(format!(
            "proof over the box at Ts = {ts} s with K0 = {:.6}: {}{}",
            spec.k0,
            cert.verdict,
            cert.worst_radius_bound
                .map(|r| format!(" (every pole |z| < {r:.7})"))
                .unwrap_or_default()
        ));
        if cert.verdict == "certified" || 2.0 * gamma > w0 / 4.0 || tries > 24 {
            break;
        }
        gamma *= 2.0;
        steps.push(format!(
            "K0 halved three times without a proof: gamma doubled to {gamma} rad/s"
        ));
    }
    let evaluation = evaluate(&spec, model, nominal, bx, horizon);
    let w0 = match spec.observer {
        Observer::Bandwidth(w) => w,
        Observer::Explicit(_) => f64::NAN,
    };
    let controller_toml = section_toml(&ControllerSection {
        gamma: Some(gamma),
        k0: Some(spec.k0),
        b_sign: Some(bounds.b_sign),
        w0: Some(w0),
        ..ControllerSection::from_algorithm1(alg)
    });
    Corrected {
        gamma,
        k0: spec.k0,
        w0,
        steps,
        certification: cert,
        evaluation,
        controller_toml,
    }
}

/// Algorithm 1 for `bounds`; with `practical` (a scenario giving the nominal plant, the reference,
/// Ts and optionally the box), also the best practical robust design, beside Algorithm 1's design
/// evaluated on the same box. Without `[uncertainty]` the box is a_i +-20 % and |b| in
/// [b_min, b_max] (b_max = 4 b_min when absent), with the known sign.
///
/// ```
/// use madrc::analysis::paper::Bounds;
/// let b: Bounds = toml::from_str(
///     "order = 3\nh_max = 0.0\nd_max = 0.0\nh_rate_max = 0.0\nd_rate_max = 0.0\n\
///      a_max = 17000.0\nb_min = 50.0\nb_sign = 1.0",
/// )
/// .unwrap();
/// let r = madrc::study::design::design(&b, None).unwrap();
/// assert_eq!(r.algorithm1.w0, 750.0);
/// assert!(r.recommended_toml(false).unwrap().contains("k0 = 37400.0"));
/// ```
pub fn design(
    bounds: &Bounds,
    practical: Option<(&Scenario, &Model)>,
) -> Result<DesignReport, DesignFailure> {
    let alg = bounds.algorithm1()?;
    let section = ControllerSection::from_algorithm1(&alg);
    let alg_toml = section_toml(&section);

    let mut rep = DesignReport {
        algorithm1: alg.clone(),
        algorithm1_controller_toml: alg_toml.clone(),
        algorithm1_on_box: None,
        practical: None,
        practical_controller_toml: None,
        box_a: None,
        box_b: None,
        algorithm1_certification: None,
        practical_certification: None,
        corrected: None,
    };
    if let Some((sc, model)) = practical {
        if model.plant.a().len() != bounds.order {
            return Err(DesignFailure::Order {
                bounds: bounds.order,
                scenario: model.plant.a().len(),
            });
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
        rep.algorithm1_on_box = Some(evaluate(&alg_spec, model, &nominal, &bx, horizon));
        let opt = PracticalOptions {
            ts: model.settings.ts,
            sigma: 1.0,
            grid: 5,
        };
        let mut base = model.controller.clone();
        base.b_sign = bounds.b_sign;
        // The proof's box: the scenario's own (physical, when [uncertainty.eha]) when it has a
        // certifiable one, else the practical search's box of a and b.
        let (params, cbounds) = match certification::plant_box(sc, model) {
            Ok((p, b, _)) => (p, b),
            Err(_) => {
                let mut b: Vec<[f64; 2]> = bx.a.iter().map(|i| [i.lo, i.hi]).collect();
                b.push([bx.b.lo, bx.b.hi]);
                (Params::Plant { order: bx.a.len() }, b)
            }
        };
        let prove = |spec: &ControllerSpec| prove(spec, &params, &cbounds, model.settings.ts);
        rep.algorithm1_certification = Some(prove(&alg_spec).0);
        let mut extra: Vec<PlantPoint> = Vec::new();
        for round in 1..=crate::study::tune::CUT_ROUNDS {
            let found = robust::practical_design(
                &nominal,
                &bx,
                &base,
                &model.reference,
                horizon,
                &opt,
                &extra,
            );
            let Some(found) = found else {
                rep.practical = None;
                break;
            };
            let mut spec = base.clone();
            spec.gamma = found.gamma;
            spec.k0 = found.k0;
            spec.observer = Observer::Bandwidth(found.w0);
            let (mut c, point) = prove(&spec);
            c.rounds = round;
            c.added_plants = extra.clone();
            rep.practical = Some(found);
            let again = c.verdict == "counterexample" && round < crate::study::tune::CUT_ROUNDS;
            rep.practical_certification = Some(c);
            match point {
                Some(p) if again => extra.push(p),
                _ => break,
            }
        }
        rep.corrected = Some(corrected(
            &alg, bounds, &base, model, &nominal, &bx, horizon, &prove,
        ));
        rep.practical_controller_toml = rep.practical.as_ref().map(|p| {
            section_toml(&ControllerSection {
                gamma: Some(p.gamma),
                k0: Some(p.k0),
                b_sign: Some(bounds.b_sign),
                w0: Some(p.w0),
                ..section.clone()
            })
        });
    }
    Ok(rep)
}
