//! The tuner of `madrc compare --tune`: reproducible, better than where it starts, honest about
//! robust stability, and ranking the families as theory says where the answer is known.

use madrc::scenario::Scenario;
use madrc::study::tune::{self, Design, Family, Problem, TuneOptions};
use rand::{Rng, SeedableRng};

/// A double integrator b/s^2 (b = 100 m/(s^2 V), uncertain within [80, 125] when `box_b`),
/// tracking a 2 rad/s sine of 1 cm for 2 s at Ts = 1 ms, with a sensor of `noise` m rms.
fn chain(box_b: bool, noise: f64) -> (Scenario, madrc::scenario::Model) {
    let mut text = format!(
        r#"
[plant]
order = 2
a = [0.0, 0.0]
b = 100.0

[controller]
gamma = 10.0
k0 = 0.5
b_sign = 1.0
w0 = 100.0
u_max = 10.0
u_min = -10.0

[reference]
kind = "sine"
amplitude = 0.01
frequency = 2.0

[simulation]
ts = 0.001
duration = 2.0
integrator = "rk4"
substeps = 2

[measurement]
noise_std = {noise:e}
seed = 3
"#
    );
    if box_b {
        text.push_str("\n[uncertainty.b]\nlo = 80.0\nhi = 125.0\n");
    }
    let s = Scenario::from_toml(&text, "chain.toml").unwrap();
    let m = s.build().unwrap();
    (s, m)
}

fn problem(s: &Scenario, m: &madrc::scenario::Model) -> Problem {
    Problem::new(m, &m.parameter_box(s.uncertainty.as_ref()), None)
}

const OPTS: TuneOptions = TuneOptions {
    seed: 5,
    iterations: 40,
    restarts: 1,
};

/// The same seed gives the same gains to the last bit (parallel evaluation reduces in a fixed
/// order), and every family ends strictly better than its untuned design, robustly stable.
#[test]
fn reproducible_and_better_than_untuned() {
    let (s, m) = chain(true, 1e-5);
    let p = problem(&s, &m);
    for f in Family::ALL {
        let a = tune::tune(&p, f, &OPTS, &|_| {}).unwrap();
        let b = tune::tune(&p, f, &OPTS, &|_| {}).unwrap();
        assert_eq!(a.design, b.design, "{f:?}");
        assert_eq!(a.evaluation, b.evaluation, "{f:?}");
        assert!(
            a.evaluation.cost < a.start_evaluation.cost,
            "{f:?}: {} vs untuned {}",
            a.evaluation.cost,
            a.start_evaluation.cost
        );
        assert!(a.evaluation.robustly_stable, "{f:?}");
        assert!(a.evaluation.worst_rms_error.is_finite());
        assert!(
            a.evaluation.sensor_u_rms > 0.0,
            "{f:?}: the sensor noise moves u"
        );
    }
}

/// A design reported robustly stable simulates bounded at every vertex and at random points of
/// the box, and the reported worst rms (over the vertices and the nominal plant) bounds the
/// maximum over 40 random plants of the box to 2 %, which it also reaches to within a factor 2.
#[test]
fn robust_verdict_holds_in_simulation() {
    let (s, m) = chain(true, 1e-5);
    let p = problem(&s, &m);
    let bx = m.parameter_box(s.uncertainty.as_ref());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for f in Family::ALL {
        let t = tune::tune(&p, f, &OPTS, &|_| {}).unwrap();
        assert!(t.evaluation.robustly_stable);
        let c = t.design.build(&m).unwrap();
        let mut mc_max: f64 = 0.0;
        for _ in 0..40 {
            let b = bx.b.lo + (bx.b.hi - bx.b.lo) * rng.gen::<f64>();
            let plant = m.plant.with_b(b);
            let o =
                madrc::solve::sim::simulate(&plant, &c, &m.reference, &m.settings, &m.x0, |_| {})
                    .unwrap_or_else(|e| panic!("{f:?} at b = {b}: {e}"));
            mc_max = mc_max.max(o.metrics.rms_error);
        }
        for v in [bx.b.lo, bx.b.hi] {
            let o = madrc::solve::sim::simulate(
                &m.plant.with_b(v),
                &c,
                &m.reference,
                &m.settings,
                &m.x0,
                |_| {},
            );
            assert!(o.is_ok(), "{f:?} at the vertex b = {v}");
        }
        let w = t.evaluation.worst_rms_error;
        assert!(
            mc_max <= 1.02 * w,
            "{f:?}: MC max {mc_max} above the reported worst {w}"
        );
        assert!(
            mc_max >= 0.5 * w,
            "{f:?}: MC max {mc_max} far below the reported worst {w}"
        );
    }
}

/// Theory on the double integrator with b known and an ideal sensor: LADRC with b0 = b and
/// reference feed-forward inverts the plant exactly (u = (y*'' + k(e)) / b; the ESO sees no
/// disturbance), so its error is set by sampling alone, while PID and the modified ADRC act on
/// the error only and lag the reference by |S(j w_r)|. Tuned, LADRC ranks first by a wide
/// margin, and its b0 is the true b.
#[test]
fn families_rank_as_theory_says_on_a_known_plant() {
    let (s, m) = chain(false, 0.0);
    let p = problem(&s, &m);
    let r: Vec<tune::Tuned> = Family::ALL
        .iter()
        .map(|&f| tune::tune(&p, f, &OPTS, &|_| {}).unwrap())
        .collect();
    let e: Vec<f64> = r.iter().map(|t| t.evaluation.worst_rms_error).collect();
    assert!(e[1] * 10.0 < e[0] && e[1] * 10.0 < e[2], "{e:?}");
    let b0 = r[1].design.gains[2];
    assert!((b0 / 100.0 - 1.0).abs() < 0.05, "LADRC's tuned b0 = {b0}");
    assert_eq!(
        r[0].evaluation.sensor_u_rms, 0.0,
        "no sensor: no sensor-induced u"
    );
}

/// The untuned designs follow the comparison's rules: the scenario's own modified ADRC, LADRC
/// with b0 = b, and (no Ziegler-Nichols point on b/s^2) the PID placed at (s + gamma)^3.
#[test]
fn untuned_designs_follow_the_rules() {
    let (_, m) = chain(false, 0.0);
    assert_eq!(
        Design::untuned(&m, Family::Madrc).unwrap().gains,
        vec![10.0, 0.5, 100.0]
    );
    assert_eq!(
        Design::untuned(&m, Family::Ladrc).unwrap().gains,
        vec![10.0, 100.0, 100.0]
    );
    let g = 10.0f64;
    assert_eq!(
        Design::untuned(&m, Family::Pid).unwrap().gains,
        vec![
            3.0 * g * g / 100.0,
            g * g * g / 100.0,
            3.0 * g / 100.0,
            10.0
        ]
    );
}

/// On the paper's box the untuned modified ADRC and Ziegler-Nichols PID are unstable at some
/// plant; detuning finds the first power-of-two reduction of the loop gain that is stable at all
/// 81 plants of the box, and the next smaller reduction is not.
#[test]
fn detuning_finds_the_first_stable_reduction() {
    let mut s = Scenario::paper_uncertain();
    s.simulation.duration = 0.5;
    let m = s.build().unwrap();
    let p = problem(&s, &m);
    let ts = m.settings.ts;
    for f in [Family::Madrc, Family::Pid] {
        let start = Design::untuned(&m, f).unwrap();
        let radius =
            |d: &Design| tune::worst_radius(&d.build(&m).unwrap(), &p.stability_points, ts);
        assert!(radius(&start) >= 1.0, "{f:?} starts unstable on the box");
        let d = tune::detuned(&p, &start).unwrap();
        assert!(radius(&d) < 1.0, "{f:?}");
        let ratio = d.gains[if f == Family::Madrc { 1 } else { 0 }]
            / start.gains[if f == Family::Madrc { 1 } else { 0 }];
        let k = -ratio.log2();
        assert_eq!(k.fract(), 0.0, "{f:?}: a power of two, {ratio}");
        assert!(k >= 1.0);
        if k > 1.0 {
            // one halving less is still unstable (the first stable one was returned)
            let mut g = d.clone();
            let undo = |x: &mut f64| *x *= 2.0;
            match f {
                Family::Madrc => undo(&mut g.gains[1]),
                _ => g.gains[..3].iter_mut().for_each(undo),
            }
            assert!(radius(&g) >= 1.0, "{f:?}");
        }
    }
}

/// The Pareto limits are common, descending, strictly below the loudest optimum, and end at a
/// quarter of the quietest.
#[test]
fn pareto_levels_span_the_optima() {
    let (s, m) = chain(true, 1e-5);
    let p = problem(&s, &m);
    let t: Vec<tune::Tuned> = Family::ALL
        .iter()
        .map(|&f| {
            tune::tune(
                &p,
                f,
                &TuneOptions {
                    iterations: 5,
                    ..OPTS
                },
                &|_| {},
            )
            .unwrap()
        })
        .collect();
    let tops: Vec<f64> = t.iter().map(|t| t.evaluation.sensor_u_rms).collect();
    let (lo, hi) = madrc::base::grid::extent(tops.iter().copied());
    let l = tune::pareto_levels(&t, 4);
    assert_eq!(l.len(), 4);
    assert!(l[0] < hi && l.windows(2).all(|w| w[1] < w[0]), "{l:?}");
    assert!((l[3] / (lo / 4.0) - 1.0).abs() < 1e-12, "{l:?} {lo}");
    assert!(tune::pareto_levels(&t, 0).is_empty());
}

/// An Ms limit below the unconstrained optimum's is met at every vertex (checked afresh by the
/// margins of each vertex's loop), at a cost in tracking error.
#[test]
fn ms_limit_is_met_at_every_vertex() {
    let (s, m) = chain(true, 1e-5);
    let mut p = problem(&s, &m);
    let free = tune::tune(&p, Family::Madrc, &OPTS, &|_| {}).unwrap();
    let limit = 1.0 + 0.5 * (free.evaluation.worst_ms - 1.0);
    assert!(
        limit > 1.05,
        "the free optimum has Ms = {}",
        free.evaluation.worst_ms
    );
    p.ms_max = Some(limit);
    let held = tune::tune_from(&p, &free.design, &OPTS, &|_| {}).unwrap();
    let c = held.design.build(&m).unwrap();
    for v in &p.sim_points {
        let ms = madrc::analysis::margins::controller_margins(&v.a, v.b, &c, m.settings.ts).ms[0];
        assert!(ms <= limit * 1.0001, "Ms {ms} above {limit} at b = {}", v.b);
    }
    assert!(held.evaluation.worst_rms_error >= free.evaluation.worst_rms_error);
}

/// The same on the paper's four-dimensional box (a0, a1, a2 within +-20 %, b in [50, 200]) with
/// its valve-flow EHA and dead-zone, for the tuned PID and modified ADRC: 30 random plants of the
/// box (drawn as the Monte Carlo draws them) simulate bounded, and their largest rms stays within
/// 2 % of the reported worst over the vertices and the nominal plant.
#[test]
fn robust_verdict_holds_on_the_paper_box() {
    let mut s = Scenario::paper_uncertain();
    s.simulation.duration = 1.0;
    s.measurement.noise_std = 2e-6;
    let m = s.build().unwrap();
    let p = problem(&s, &m);
    let sampler = madrc::study::montecarlo::Sampler::new(&s, &m, 17);
    for f in [Family::Pid, Family::Madrc] {
        let t = tune::tune(
            &p,
            f,
            &TuneOptions {
                iterations: 15,
                ..OPTS
            },
            &|_| {},
        )
        .unwrap();
        assert!(t.evaluation.robustly_stable, "{f:?}");
        let c = t.design.build(&m).unwrap();
        let mut mc_max: f64 = 0.0;
        for i in 0..30 {
            let d = sampler.draw(i);
            let plant = sampler.plant(&d);
            let o =
                madrc::solve::sim::simulate(&plant, &c, &m.reference, &m.settings, &m.x0, |_| {})
                    .unwrap_or_else(|e| panic!("{f:?}, draw {i}: {e}"));
            mc_max = mc_max.max(o.metrics.rms_error);
        }
        let w = t.evaluation.worst_rms_error;
        assert!(
            mc_max <= 1.02 * w,
            "{f:?}: MC max {mc_max} above the reported worst {w}"
        );
    }
}

/// The cutting-plane loop reports the family's untuned design as its start, whatever the rounds:
/// a retuning starts from the last round's design, which the report showed as "untuned" (the
/// paper box's modified ADRC, three rounds: 1.87e-6 m where the untuned design has 8.8e-4 m).
#[test]
fn a_retuned_family_reports_its_untuned_start() {
    let s: Scenario = toml::from_str(
        &std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../scenarios/paper-fair.toml"),
        )
        .unwrap(),
    )
    .unwrap();
    // As `compare --tune --horizon 30` runs it (about 17 s; shorter horizons certify at once).
    let m = s.build().unwrap();
    let p = Problem::new(&m, &m.parameter_box(s.uncertainty.as_ref()), Some(30.0));
    let opts = TuneOptions::default();
    let start = Design::untuned(&p.model, Family::Madrc).unwrap();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let (t, _) = tune::certified(&s, &p, start.clone(), &opts, &|_| {}, &stop).unwrap();
    let c = t.certification.as_ref().unwrap();
    assert!(c.rounds >= 2, "one round: the test sees nothing ({c:?})");
    assert_eq!(t.start, start);
    // Worst rms 8.8e-4 m and unstable somewhere in the box, as docs/COMPARISON.md says.
    let want = tune::evaluate_all(&p, &start);
    let got = &t.start_evaluation;
    assert_eq!(
        (got.worst_rms_error, got.worst_radius, got.robustly_stable),
        (want.worst_rms_error, want.worst_radius, false)
    );
    assert!(
        got.worst_rms_error > 100.0 * t.evaluation.worst_rms_error,
        "{got:?}"
    );
}
