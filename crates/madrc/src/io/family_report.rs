//! `madrc analyze` of a scenario whose controller is LADRC or PID: the sampled-data loop of the
//! linearised plant (eq. (1) with b constant, the nominal `a` and `b`; a valve-cylinder's
//! reduction) and the controller's own discrete map, identified from its step function
//! ([`crate::control::linear::identify`]): its poles, the range of b it is stable for, its margins, and
//! its stability over the scenario's uncertainty box. The paper's analysis (eq. 20-56) belongs to
//! the modified ADRC and is not repeated for other families.

use crate::analysis::margins::{controller_closed_radius, controller_margins, Margins};
use crate::analysis::robust;
use crate::control::controller::Controller;
use crate::scenario::{Model, Scenario};
use serde::Serialize;

/// The analysis of a LADRC or PID scenario.
#[derive(Clone, Debug, Serialize)]
pub struct FamilyReport {
    /// `ladrc` or `pid`.
    pub family: String,
    /// The gains as `(name [unit], value)`.
    pub gains: Vec<(String, f64)>,
    /// Plant a0 .. a(n-1) [1/s^(n-i)] of eq. (1).
    pub plant_a: Vec<f64>,
    /// Plant b [m/(s^n V)].
    pub plant_b: f64,
    /// Sample time [s].
    pub ts: f64,
    /// The plant actually analysed, when it is not the scenario's eq. (1) (a valve-cylinder's
    /// reduction).
    pub analysed_plant: Option<String>,
    /// Poles of the closed sampled-data loop, `[re, im]` in z.
    pub closed_loop_poles_sampled: Vec<[f64; 2]>,
    /// Their largest |z|.
    pub max_abs_sampled: f64,
    /// Below 1.
    pub stable_sampled: bool,
    /// The interval of b (same sign as the nominal) over which the sampled loop is stable
    /// [m/(s^n V)]; `None` when the nominal loop is not.
    pub stable_b_range_sampled: Option<[f64; 2]>,
    /// Margins of the sampled-data loop broken at the plant input.
    pub margins: Margins,
    /// Over the scenario's uncertainty box (vertices and grid, or its physical sets), when it
    /// has one.
    pub robust: Option<FamilyRobust>,
}

/// The stability of a LADRC or PID loop over a set of plants.
#[derive(Clone, Debug, Serialize)]
pub struct FamilyRobust {
    /// What the points are.
    pub over: String,
    /// How many plants were checked.
    pub points_checked: usize,
    /// How many are unstable.
    pub unstable: usize,
    /// The largest |z| met, and the plant `(a, b)` where.
    pub worst_max_abs: f64,
    /// a of the worst plant.
    pub worst_a: Vec<f64>,
    /// b of the worst plant.
    pub worst_b: f64,
}

fn poles(a: &[f64], b: f64, ctrl: &impl Controller, ts: f64) -> Vec<[f64; 2]> {
    let (am, bm, cm) = crate::control::linear::controller_loop_broken(a, b, ctrl, ts);
    crate::base::spectrum::eigenvalues(&(am + bm * cm.transpose()))
        .map(|e| e.iter().map(|z| [z.re, z.im]).collect())
        .unwrap_or_default()
}

/// The analysis of `model`, whose family is not the modified ADRC (see the module).
pub fn analyze_family(scenario: &Scenario, model: &Model) -> Result<FamilyReport, String> {
    let design = model
        .design
        .as_ref()
        .ok_or("the modified ADRC is analysed by `report::analyze`")?;
    let ctrl = model.built()?;
    let ts = model.settings.ts;
    let a = model.plant.a().to_vec();
    let b = model.plant.b_nominal();
    let z = poles(&a, b, &ctrl, ts);
    let max_abs = z.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
    let radius = |bb: f64| controller_closed_radius(&a, bb, &ctrl, ts);
    let range = robust::stable_range_signed(b, 1e-6, |bb| radius(bb) < 1.0);
    let mut margins = controller_margins(&a, b, &ctrl, ts);
    margins.closed_loop_stable = Some(max_abs < 1.0);
    let robust = scenario.uncertainty.as_ref().map(|u| {
        let (points, over) = match model.physical_points(Some(u), 20_000) {
            Some(p) => (
                p,
                "physical parameter sets of [uncertainty.eha] mapped to a and b",
            ),
            None => (
                robust::box_points(&model.parameter_box(Some(u)), 7),
                "the box of a and b (vertices and a 7-point grid per axis)",
            ),
        };
        let radii: Vec<f64> = points
            .iter()
            .map(|p| controller_closed_radius(&p.a, p.b, &ctrl, ts))
            .collect();
        let (worst, r) = radii
            .iter()
            .enumerate()
            .fold((0, f64::NEG_INFINITY), |(i, m), (j, r)| {
                if r.is_nan() || *r > m {
                    (j, *r)
                } else {
                    (i, m)
                }
            });
        FamilyRobust {
            over: over.into(),
            points_checked: points.len(),
            unstable: radii.iter().filter(|r| r.is_nan() || **r >= 1.0).count(),
            worst_max_abs: r,
            worst_a: points[worst].a.clone(),
            worst_b: points[worst].b,
        }
    });
    Ok(FamilyReport {
        family: design.family.name().into(),
        gains: design
            .family
            .gain_names()
            .iter()
            .zip(&design.gains)
            .map(|(n, g)| (n.to_string(), *g))
            .collect(),
        plant_a: a,
        plant_b: b,
        ts,
        analysed_plant: model.valve.as_ref().map(|_| {
            "the valve-cylinder's eq. (1) reduction at its null point (`madrc scenario reduce`)"
                .into()
        }),
        closed_loop_poles_sampled: z,
        max_abs_sampled: max_abs,
        stable_sampled: max_abs < 1.0,
        stable_b_range_sampled: range,
        margins,
        robust,
    })
}
