//! `madrc::certify`: an analytic boundary, the paper's box (a certified design and the tuned design
//! of docs/COMPARISON.md with its destabilising plant), the certificate re-checked and tampered.

use madrc::certify::certificate::{self, Certificate, TreeNode};
use madrc::certify::{self as cf, ControllerMatrices, Options, Params, Verdict};
use madrc::scenario::{Model, Scenario};
use madrc::study::certification;
use rand::{Rng, SeedableRng};
use std::path::Path;

fn paper_box_with(controller: &str) -> (Scenario, Model) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper-uncertain.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let start = text.find("[controller]").unwrap();
    let end = start + text[start..].find("\n\n").unwrap();
    let text = format!(
        "{}[controller]\n{controller}\n{}",
        &text[..start],
        &text[end..]
    );
    let s: Scenario = toml::from_str(&text).unwrap();
    let m = s.build().map_err(|e| e.to_string()).unwrap();
    (s, m)
}

/// The practical design of `madrc design --practical` (docs): stable over the paper's box.
const PRACTICAL: &str =
    "gamma = 84.1\nk0 = 0.412\nb_sign = 1.0\nw0 = 600.0\nu_max = 10.0\nu_min = -10.0";
/// The tuned modified ADRC of docs/COMPARISON.md, as printed there.
const TUNED: &str =
    "gamma = 83.5\nk0 = 0.523\nb_sign = 1.0\nw0 = 639.0\nu_max = 10.0\nu_min = -10.0";

/// y' + a0 y = b u under u = -K y: the sampled pole is z = e^(-a0 Ts) - K b (1 - e^(-a0 Ts))/a0,
/// stable for b < b* = a0 (1 + e^(-a0 Ts)) / (K (1 - e^(-a0 Ts))). A box of b ending 1e-3 below
/// b* is certified with a bound at least the true worst radius; one ending 1e-3 above has a
/// counterexample beyond b*.
#[test]
fn a_static_gain_on_a_first_order_plant_meets_its_analytic_boundary() {
    let (a0, k, ts): (f64, f64, f64) = (20.0, 5.0, 0.01);
    let e = (-a0 * ts).exp();
    let b_star = a0 * (1.0 + e) / (k * (1.0 - e));
    let ctrl = ControllerMatrices {
        a: vec![],
        b: vec![],
        c: vec![],
        d: -k,
    };
    let params = Params::Plant { order: 1 };
    let pole = |b: f64| (e - k * b * (1.0 - e) / a0).abs();
    let below = [[a0, a0], [1.0, b_star * (1.0 - 1e-3)]];
    let o = cf::certify(&ctrl, &params, &below, ts, &Options::default()).unwrap();
    assert_eq!(o.verdict, Verdict::Certified);
    let worst = pole(1.0).max(pole(b_star * (1.0 - 1e-3)));
    assert!(o.rho >= worst && o.rho < 1.0, "{} vs {worst}", o.rho);
    let above = [[a0, a0], [1.0, b_star * (1.0 + 1e-3)]];
    let o = cf::certify(&ctrl, &params, &above, ts, &Options::default()).unwrap();
    assert_eq!(o.verdict, Verdict::Counterexample);
    let (p, r) = o.counterexample.unwrap();
    assert!(
        p[1] > b_star && r >= 1.0 && (r - pole(p[1])).abs() < 1e-9,
        "{p:?} {r}"
    );
}

/// A certified outcome's bound holds at random plants of the box (a wrong enclosure or winding
/// count would let some exceed it), and the certificate is re-verified.
#[test]
fn the_practical_design_is_certified_over_the_paper_box() {
    let (s, m) = paper_box_with(PRACTICAL);
    let p = certification::problem(&s, &m).unwrap();
    let (o, cert) = certification::certify(&p, &Options::default()).unwrap();
    assert_eq!(o.verdict, Verdict::Certified);
    assert!(
        o.rho < 1.0 && o.rho > o.worst.1 && o.worst.1 > 0.998,
        "{} {}",
        o.rho,
        o.worst.1
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for _ in 0..300 {
        let x: Vec<f64> = p
            .bounds
            .iter()
            .map(|b| rng.gen_range(b[0]..=b[1]))
            .collect();
        let (a, b) = p.params.plant_at(&x);
        assert!(cf::radius_at(&p.ctrl, &a, b, p.ts) < o.rho);
    }
    let c = certificate::check(&cert).unwrap();
    assert_eq!((c.verdict, c.fraction), (Verdict::Certified, 1.0));
    // Through JSON and back, bit for bit.
    let back: Certificate = serde_json::from_str(&serde_json::to_string(&cert).unwrap()).unwrap();
    assert_eq!(back, cert);
    tampered_certificates_fail(&cert);
}

fn tampered_certificates_fail(cert: &Certificate) {
    let mut wide = cert.clone();
    wide.bounds[3][1] = 400.0;
    let mut gain = cert.clone();
    let m = gain.controller.b.len();
    gain.controller.a[m - 1][m - 1] *= 1.001;
    let mut rho = cert.clone();
    rho.rho = cert.worst_found.spectral_radius * 0.9999;
    let mut cut = cert.clone();
    let k = cut
        .tree
        .iter()
        .position(|n| matches!(n, TreeNode::Leaf(_)))
        .unwrap();
    cut.tree.remove(k);
    let mut moved = cert.clone();
    if let Some(TreeNode::Split { at, .. }) = moved.tree.first_mut() {
        *at *= 1.01;
    }
    for (what, bad) in [
        ("wider box", wide),
        ("controller", gain),
        ("rho", rho),
        ("a leaf removed", cut),
        ("a split moved", moved),
    ] {
        assert!(certificate::check(&bad).is_err(), "{what} passed");
    }
}

/// The tuned design of docs/COMPARISON.md: a 3-point grid calls it stable, the plant
/// a = (22.4, 13470.4, 112.476), b = 87.5 has radius 1.00028, and certify returns a plant of the
/// box at least as bad, which the counterexample check confirms.
#[test]
fn the_tuned_design_of_the_comparison_has_a_counterexample() {
    let (s, m) = paper_box_with(TUNED);
    let p = certification::problem(&s, &m).unwrap();
    let r = cf::radius_at(&p.ctrl, &[22.4, 13470.4, 112.476], 87.5, p.ts);
    assert!((r - 1.00028).abs() < 5e-6, "{r}");
    let grid = madrc::analysis::robust::box_points(&m.parameter_box(s.uncertainty.as_ref()), 3);
    let on_grid = grid
        .iter()
        .map(|q| cf::radius_at(&p.ctrl, &q.a, q.b, p.ts))
        .fold(0.0, f64::max);
    assert!(on_grid < 1.0, "{on_grid}");
    let (o, cert) = certification::certify(&p, &Options::default()).unwrap();
    assert_eq!(o.verdict, Verdict::Counterexample);
    let (x, rx) = o.counterexample.clone().unwrap();
    assert!(
        rx >= r
            && p.bounds
                .iter()
                .zip(&x)
                .all(|(b, v)| b[0] <= *v && *v <= b[1])
    );
    assert_eq!(
        certificate::check(&cert).unwrap().verdict,
        Verdict::Counterexample
    );
    // A counterexample moved to a stable plant is refused.
    let mut bad = cert.clone();
    let c = bad.counterexample.as_mut().unwrap();
    c.point = vec![28.0, 16838.0, 93.73, 100.0];
    assert!(certificate::check(&bad).is_err());
}

/// A physical box (bulk modulus, mass, supply pressure and valve gain +-5 % about
/// scenarios/paper-physical-uncertain.toml's nominal set): the map to a and b is nonlinear; a
/// certified verdict bounds the radius at random physical sets. (The scenario's own +-30 % box is
/// undecided within the default budget: its corners correlate a and b, which the enclosures lose;
/// docs/CERTIFY.md.)
#[test]
fn a_physical_box_is_certified_through_its_nonlinear_map() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper-physical-uncertain.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let start = text.find("[controller]").unwrap();
    let end = start + text[start..].find("\n\n").unwrap();
    let text = format!(
        "{}[controller]\n{PRACTICAL}\n{}",
        &text[..start],
        &text[end..]
    );
    let mut s: Scenario = toml::from_str(&text).unwrap();
    let nominal = s.plant.eha.unwrap();
    let e = s.uncertainty.as_mut().unwrap().eha.as_mut().unwrap();
    for (iv, x) in [
        (&mut e.bulk_modulus, nominal.bulk_modulus),
        (&mut e.mass, nominal.mass),
        (&mut e.supply_pressure, nominal.supply_pressure),
        (&mut e.valve_gain, nominal.valve_gain),
    ] {
        let iv = iv.as_mut().unwrap();
        iv.lo = 0.95 * x;
        iv.hi = 1.05 * x;
    }
    let m = s.build().map_err(|e| e.to_string()).unwrap();
    let p = certification::problem(&s, &m).unwrap();
    assert!(matches!(p.params, Params::Eha { .. }));
    let (o, cert) = certification::certify(&p, &Options::default()).unwrap();
    assert_eq!(o.verdict, Verdict::Certified, "{:?}", o.smallest_undecided);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    for _ in 0..200 {
        let x: Vec<f64> = p
            .bounds
            .iter()
            .map(|b| rng.gen_range(b[0]..=b[1]))
            .collect();
        let (a, b) = p.params.plant_at(&x);
        assert!(cf::radius_at(&p.ctrl, &a, b, p.ts) < o.rho);
    }
    assert!(certificate::check(&cert).is_ok());
}

/// Refusals name the section.
#[test]
fn scenarios_without_a_box_are_refused() {
    let (mut s, m) = paper_box_with(PRACTICAL);
    s.uncertainty = None;
    let e = certification::problem(&s, &m).unwrap_err();
    assert_eq!(e.section, "[uncertainty]");
}

/// `madrc design` on the paper's bounds and box: Algorithm 1's design has a destabilising plant
/// and its controller alone is already unstable at Ts = 1 ms (the inner loop of filter, ESO and
/// held command: docs/CERTIFY.md); the practical design and Algorithm 1 corrected are certified,
/// and the corrected gains' proof re-checks and bounds the radius at random plants of the box.
#[test]
fn algorithm1_fails_and_its_correction_is_certified() {
    use madrc::analysis::paper::Bounds;
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let bounds: Bounds = toml::from_str(
        &std::fs::read_to_string(root.join("scenarios/bounds/paper-eha.toml")).unwrap(),
    )
    .unwrap();
    let (s, m) = Scenario::load(&root.join("scenarios/paper-uncertain.toml"))
        .map_err(|e| e.to_string())
        .unwrap();
    let r = madrc::study::design::design(&bounds, Some((&s, &m))).unwrap();
    let a1 = r.algorithm1_certification.as_ref().unwrap();
    assert_eq!(a1.verdict, "counterexample");
    assert!(a1.counterexample.as_ref().unwrap().spectral_radius > 1.5);
    let mut spec = m.controller.clone();
    spec.gamma = r.algorithm1.gamma;
    spec.k0 = r.algorithm1.k0;
    spec.observer = madrc::control::controller::Observer::Bandwidth(r.algorithm1.w0);
    assert!(madrc::study::design::controller_radius(&spec, m.settings.ts) > 1.1);
    assert_eq!(
        r.practical_certification.as_ref().unwrap().verdict,
        "certified"
    );
    let c = r.corrected.as_ref().unwrap();
    assert_eq!(c.certification.verdict, "certified", "{:?}", c.steps);
    assert!(c.w0 <= 0.5 / m.settings.ts && c.k0 <= c.w0 / (10.0 * 0.5 * 200.0) * (1.0 + 1e-12));
    // The corrected gains as a scenario: certify again, re-check, sample.
    let mut sc = s.clone();
    sc.controller.gamma = Some(c.gamma);
    sc.controller.k0 = Some(c.k0);
    sc.controller.w0 = Some(c.w0);
    sc.controller.observer_gains = None;
    let mc = sc.build().map_err(|e| e.to_string()).unwrap();
    let p = certification::problem(&sc, &mc).unwrap();
    let (o, cert) = certification::certify(&p, &Options::default()).unwrap();
    assert_eq!(o.verdict, Verdict::Certified);
    assert!(certificate::check(&cert).is_ok());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200 {
        let x: Vec<f64> = p
            .bounds
            .iter()
            .map(|b| rng.gen_range(b[0]..=b[1]))
            .collect();
        let (a, b) = p.params.plant_at(&x);
        assert!(cf::radius_at(&p.ctrl, &a, b, p.ts) < o.rho);
    }
}

/// The continuous loop of the practical design: over the paper's box it is refuted (a corner with
/// a pole in the right half-plane, which `linear::continuous_loop`'s eigenvalues confirm: the
/// design is for the sampled loop); over a box of a_i and b within +-10 % it is certified Hurwitz
/// and the continuous poles at random plants of it have negative real parts.
#[test]
fn the_continuous_loop_is_proven_over_the_box() {
    use madrc::certify::continuous::{certify_continuous, ContinuousLoop};
    let (s, m) = paper_box_with(PRACTICAL);
    let p = certification::problem(&s, &m).unwrap();
    let c = p.continuous.clone().unwrap();
    let o = certify_continuous(&c, &p.params, &p.bounds, 50_000);
    assert_eq!(o.verdict, "counterexample", "{o:?}");
    let (x, re) = o.counterexample.clone().unwrap();
    let (a, b) = p.params.plant_at(&x);
    let want = madrc::analysis::robust::continuous_margin(&a, b, &m.controller);
    assert!(
        re > 0.0 && (re - want).abs() < 1e-6 * want.abs().max(1.0),
        "{re} vs {want}"
    );
    let small = [
        [26.0, 30.0],
        [16000.0, 17500.0],
        [90.0, 97.0],
        [90.0, 110.0],
    ];
    let o = certify_continuous(&c, &p.params, &small, 50_000);
    assert_eq!(o.verdict, "certified", "{o:?}");
    let lp = ContinuousLoop::new(&c, 3);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for _ in 0..200 {
        let x: Vec<f64> = small.iter().map(|b| rng.gen_range(b[0]..=b[1])).collect();
        let (a, b) = p.params.plant_at(&x);
        let re = lp.max_real_part(&a, b);
        let want = madrc::analysis::robust::continuous_margin(&a, b, &m.controller);
        assert!(
            re < 0.0 && (re - want).abs() < 1e-6 * want.abs().max(1.0),
            "{x:?}: {re} vs {want}"
        );
    }
}

/// The Ms bound over the box of the corrected Algorithm 1 design (gamma 60, K0 0.5, w0 500): the
/// float search's Ms agrees with the margins module's state-space sensitivity at its plant, and the
/// certified bound holds above that module's Ms at 200 random plants of the box (a bound that
/// dropped the box's spread or an arc would fall below some), within a stated gap of the worst.
#[test]
fn the_ms_bound_holds_over_the_box() {
    let (s, m) = paper_box_with(
        "gamma = 60.0\nk0 = 0.5\nb_sign = 1.0\nw0 = 500.0\nu_max = 10.0\nu_min = -10.0",
    );
    let p = certification::problem(&s, &m).unwrap();
    let r = certification::ms_bound(&p, 20_000);
    let bound = r.bound.expect("a bound within the budget");
    let ms_of = |a: &[f64], b: f64| {
        madrc::analysis::margins::sampled_margins(a, b, &m.controller, p.ts).ms[0]
    };
    let at = ms_of(&r.a, r.b);
    assert!((at - r.found).abs() < 1e-6 * at, "{at} vs {}", r.found);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut worst = 0.0f64;
    for _ in 0..200 {
        let a: Vec<f64> = p.bounds[..3]
            .iter()
            .map(|b| rng.gen_range(b[0]..=b[1]))
            .collect();
        let b = rng.gen_range(p.bounds[3][0]..=p.bounds[3][1]);
        worst = worst.max(ms_of(&a, b));
    }
    assert!(
        worst <= r.found * (1.0 + 1e-9),
        "sampled {worst} above the search's {}",
        r.found
    );
    assert!(
        bound >= r.found && bound <= 1.6 * r.found,
        "{bound} vs {}",
        r.found
    );
}
