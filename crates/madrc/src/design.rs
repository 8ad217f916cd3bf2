//! `madrc design`: Algorithm 1 from parameter bounds and, on request, a practical robust design
//! realisable at a scenario's Ts, beside Algorithm 1's design evaluated on the same box. Returns
//! a typed, serialisable report; front ends render and write it.

use crate::analysis::paper::{Algorithm1, Bounds, BoundsError};
use crate::analysis::robust::{
    self, Interval, ParameterBox, PlantPoint, Practical, PracticalOptions,
};
use crate::controller::{ControllerSpec, Observer};
use crate::scenario::{ControllerSection, Model, Scenario};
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
/// let r = madrc::design::design(&b, None).unwrap();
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
        rep.practical =
            robust::practical_design(&nominal, &bx, &base, &model.reference, horizon, &opt);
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
