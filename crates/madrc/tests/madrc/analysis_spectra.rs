//! Analysis: spectra of high-gain loops against an extended-precision reference
//! (`tools/eig_reference.py`, mpmath at 60 digits, kept in `tests/data/eig_reference.json`).

use madrc::analysis::robust;
use madrc::control::controller::{ControllerSpec, Observer};
use madrc_core::{Discretization, Limits};
use serde_json::Value;

fn reference() -> Vec<Value> {
    let text = include_str!("../data/eig_reference.json");
    let v: Value = serde_json::from_str(text).unwrap();
    v["cases"].as_array().unwrap().clone()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn pairs(v: &Value) -> Vec<[f64; 2]> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
        .collect()
}

fn spec_of(case: &Value) -> ControllerSpec {
    let order = floats(&case["a"]).len();
    ControllerSpec {
        order,
        gamma: case["gamma"].as_f64().unwrap(),
        k0: case["k0"].as_f64().unwrap(),
        b_sign: case["b_sign"].as_f64().unwrap(),
        observer: match case["w0"].as_f64() {
            Some(w0) => Observer::Bandwidth(w0),
            None => Observer::Explicit(floats(&case["observer_gains"])),
        },
        limits: Limits::default(),
        discretization: Discretization::ZeroOrderHold,
    }
}

/// Poles of `reference` that are simple: no other pole within `gap` relative.
fn simple(poles: &[[f64; 2]], gap: f64) -> Vec<[f64; 2]> {
    poles
        .iter()
        .filter(|p| {
            let m = p[0].hypot(p[1]);
            poles
                .iter()
                .filter(|q| (p[0] - q[0]).hypot(p[1] - q[1]) < gap * m)
                .count()
                == 1
        })
        .copied()
        .collect()
}

fn nearest(set: &[[f64; 2]], p: [f64; 2]) -> f64 {
    set.iter()
        .map(|q| (p[0] - q[0]).hypot(p[1] - q[1]))
        .fold(f64::INFINITY, f64::min)
}

/// Gains placed by madrc equal the extended-precision placement (same f64 matrices on both sides).
#[test]
fn placed_gains_match_extended_precision() {
    for case in reference() {
        let spec = spec_of(&case);
        let (_, l) = madrc::control::linear::coefficients(&spec);
        for (x, r) in l.iter().zip(floats(&case["observer_gains"])) {
            assert!(
                (x - r).abs() <= 1e-12 * r.abs(),
                "{}: {x} vs {r}",
                case["name"]
            );
        }
    }
}

/// Simple closed-loop poles (continuous and sampled) and the sampled spectral radius to 1e-6
/// relative, for the paper gains, Algorithm 1's gains (entries up to 1e16), its mirror b < 0, a
/// high observer bandwidth and an order-2 loop. Unbalanced, the Algorithm 1 case was off by
/// factors of 3 to 17.
#[test]
fn spectra_match_extended_precision() {
    for case in reference() {
        let name = case["name"].as_str().unwrap();
        let spec = spec_of(&case);
        let a = floats(&case["a"]);
        let b = case["b"].as_f64().unwrap();
        let ts = case["ts"].as_f64().unwrap();
        let poles = robust::loop_poles(&a, b, &spec, ts);
        for (kind, mine, theirs) in [
            ("continuous", &poles.continuous, pairs(&case["continuous"])),
            ("sampled", &poles.sampled, pairs(&case["sampled"])),
        ] {
            assert_eq!(mine.len(), theirs.len());
            let simple_poles = simple(&theirs, 1e-3);
            assert!(
                simple_poles.len() >= 4,
                "{name} {kind}: too few simple poles"
            );
            for p in simple_poles {
                let m = p[0].hypot(p[1]);
                let d = nearest(mine, p);
                assert!(d <= 1e-6 * m, "{name} {kind} pole {p:?}: off by {d:e}");
            }
            // Every pole, multiple ones included, within its own estimated error.
            let unc = if kind == "continuous" {
                &poles.continuous_uncertainty
            } else {
                &poles.sampled_uncertainty
            };
            for (z, u) in mine.iter().zip(unc) {
                let d = nearest(&theirs, *z);
                assert!(
                    d <= *u,
                    "{name} {kind} pole {z:?}: off by {d:e}, estimate {u:e}"
                );
            }
        }
        let rho = case["spectral_radius"].as_f64().unwrap();
        assert!(
            (poles.max_abs_sampled - rho).abs() <= 1e-6 * rho,
            "{name}: spectral radius {} vs {rho}",
            poles.max_abs_sampled
        );
    }
}

/// The observer poles are all -w0 (the rule places them there), for w0 from 1 to 1e4 rad/s, to
/// the accuracy a fourfold root allows (1e-3 relative), for filters no faster than the observer
/// (gamma <= w0; Algorithm 1 puts w0 at 50 gamma or more). With gamma = 15 w0 the fourfold root
/// of the exactly placed matrix (checked in mpmath: exact to 3e-12) comes out 1.7e-3 off, the
/// fourth root of the backward error eps |A| with |A| ~ gamma^3.
#[test]
fn observer_poles_at_minus_w0_across_scales() {
    for w0 in [1.0, 10.0, 100.0, 750.0, 1e3, 3e3, 1e4] {
        for gamma in [0.5, 15.0, 300.0].into_iter().filter(|g| *g <= w0) {
            let spec = ControllerSpec {
                order: 3,
                gamma,
                k0: 1.0,
                b_sign: 1.0,
                observer: Observer::Bandwidth(w0),
                limits: Limits::default(),
                discretization: Discretization::ZeroOrderHold,
            };
            for p in robust::observer_poles(&spec) {
                let d = (p[0] + w0).hypot(p[1]);
                assert!(d <= 1e-3 * w0, "w0 {w0} gamma {gamma}: pole {p:?}");
            }
        }
    }
}

/// The error estimate is of the size of the perturbation, not more: for a diagonal matrix an
/// eigenvalue moves by the perturbation's diagonal entry, at most its Frobenius norm
/// PERTURBATION ||A||_F, plus the eigensolver's own backward error on the perturbed matrix (a
/// few eps ||A||): ten times their sum bounds every estimate.
#[test]
fn error_estimates_are_of_the_perturbation_size() {
    let a = nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
        -1.0, -3.0, -10.0, -30.0, -100.0, -300.0,
    ]));
    let sp = madrc::base::spectrum::spectrum(&a).unwrap();
    let bound = 10.0 * (madrc::base::spectrum::PERTURBATION + 8.0 * f64::EPSILON) * a.norm();
    for (z, u) in sp.values.iter().zip(&sp.uncertainty) {
        assert!(
            *u <= bound && *u > 0.0,
            "{z}: estimate {u:e} vs bound {bound:e}"
        );
    }
}
