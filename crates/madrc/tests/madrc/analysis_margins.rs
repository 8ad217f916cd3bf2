//! Analysis: stability margins checked by consistency with parts of the tool that do not use the
//! margin code (the bisected stable range of b, a simulation with an extra measurement delay).

use madrc::analysis::{margins, robust};
use madrc::scenario::{FaultsSection, GainLawName, Scenario};
use madrc::study::models::{linear_paper_plant, paper_controller};

/// The upper gain margin times b is the upper end of the stable range of b found by bisection,
/// sampled and continuous (the loop gain is linear in b).
#[test]
fn gain_margin_is_the_stable_range_of_b() {
    let plant = linear_paper_plant();
    let spec = paper_controller();
    let a = plant.a().to_vec();
    let b = plant.b_nominal();
    let ts = 1e-3;
    let (_, hi_s) =
        robust::stable_range(b, 1e-9, |x| robust::sampled_margin(&a, x, &spec, ts) < 1.0).unwrap();
    let (_, hi_c) =
        robust::stable_range(b, 1e-9, |x| robust::continuous_margin(&a, x, &spec) < 0.0).unwrap();
    let ms = margins::sampled_margins(&a, b, &spec, ts);
    let mc = margins::continuous_margins(&a, b, &spec);
    let gs = ms.gain_margin.unwrap()[0] * b;
    let gc = mc.gain_margin.unwrap()[0] * b;
    assert!((gs / hi_s - 1.0).abs() < 1e-6, "sampled: {gs} vs {hi_s}");
    assert!((gc / hi_c - 1.0).abs() < 1e-6, "continuous: {gc} vs {hi_c}");
    // The loop is stable down to b -> 0: no lower gain margin.
    assert!(ms.gain_margin_lower.is_none(), "{:?}", ms.gain_margin_lower);
    assert!(ms.ms[0] > 1.0 && ms.mt[0] > 0.0 && ms.disk_margin[0] > 0.0);
    assert!(
        ms.disk_gain_range[1] <= ms.gain_margin.unwrap()[0] + 1e-9,
        "the disk is inside the gain margin"
    );
}

/// The delay margin, applied as an extra measurement delay rounded down, leaves the loop stable;
/// rounded up, unstable: simulated on the linearised plant from an initial offset with y* = 0,
/// the oscillation at the crossover decays (down) or grows (up, possibly past the divergence
/// bound) from one 50 s window to the next.
#[test]
fn delay_margin_matches_a_delayed_simulation() {
    let mut s = Scenario::paper();
    s.plant.b_law = Some(GainLawName::Constant);
    s.plant.dead_zone = None;
    s.plant.initial_state = Some(vec![1e-3, 0.0, 0.0]);
    s.controller.u_max = None;
    s.controller.u_min = None;
    s.reference = madrc::model::reference::Reference::Polynomial {
        coefficients: vec![0.0],
    };
    s.simulation.duration = 200.0;
    let m = s.build().unwrap();
    let mg = margins::sampled_margins(m.plant.a(), m.plant.b_nominal(), &m.controller, 1e-3);
    let d = mg.delay_margin_samples.unwrap();
    assert!((1.0..1000.0).contains(&d), "delay margin {d} samples");
    let growth = |delay: usize| {
        let mut s = s.clone();
        s.faults = Some(FaultsSection {
            delay_samples: delay,
            ..FaultsSection::default()
        });
        let mut y = Vec::new();
        if s.build().unwrap().run(|x| y.push(x.y)).is_err() {
            return f64::INFINITY; // grew past the divergence bound
        }
        let peak = |a: usize, b: usize| y[a..b].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        peak(150_000, 200_000) / peak(100_000, 150_000)
    };
    let (lo, hi) = (d.floor() as usize, d.ceil() as usize);
    let (g_lo, g_hi) = (growth(lo), growth(hi));
    assert!(
        g_lo < 1.0,
        "{lo} samples of delay (margin {d}): grows by {g_lo}"
    );
    assert!(
        g_hi > 1.0,
        "{hi} samples of delay (margin {d}): decays by {g_hi}"
    );
}

/// The loop gain against python-control's (tools/margins_reference.py: the plant by
/// `control.c2d`, the controller's discrete state space, `control.series`), at 24 frequencies up
/// to the Nyquist frequency, to 1e-9 relative. python-control's own `margin()` on the same loop
/// reports a gain margin of 1.25 and a phase margin of 1 deg for the paper loop, which is stable
/// for b up to 2.8 times the nominal (the test above): its polynomial path is ill-conditioned.
#[test]
fn loop_gain_matches_python_control() {
    use madrc::control::controller::{ControllerSpec, Observer};
    let v: serde_json::Value =
        serde_json::from_str(include_str!("../data/margins_reference.json")).unwrap();
    for case in v["cases"].as_array().unwrap() {
        let f = |k: &str| case[k].as_f64().unwrap();
        let list = |k: &str| -> Vec<f64> {
            case[k]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        let a = list("a");
        let spec = ControllerSpec {
            order: a.len(),
            gamma: f("gamma"),
            k0: f("k0"),
            b_sign: f("b").signum(),
            observer: Observer::Explicit(list("observer_gains")),
            limits: Default::default(),
            discretization: Default::default(),
        };
        let ws = list("frequencies");
        let mine = margins::sampled_loop_gain(&a, f("b"), &spec, f("ts"), &ws);
        for (k, z) in mine.iter().enumerate() {
            let r = &case["loop_gain"][k];
            let theirs = nalgebra::Complex::new(r[0].as_f64().unwrap(), r[1].as_f64().unwrap());
            let d = (z - theirs).norm() / theirs.norm();
            assert!(
                d < 1e-9,
                "{} at {} rad/s: {z} vs {theirs} ({d:e})",
                case["name"],
                ws[k]
            );
        }
    }
}

/// Margins of any controller from its identified linear map: for the modified ADRC they equal
/// the ones from the loop built by hand (`linear::sampled_loop_broken`); for LADRC and PID the
/// upper gain margin times b is where their own closed loop (the identified map closed, spectral
/// radius by the balanced eigensolver) loses stability.
#[test]
fn every_controller_has_consistent_margins() {
    use madrc::control::controller::{AnyLadrc, AnyMadrc, PidController};
    use madrc::study::compare::{ladrc_config, pid_config};
    let s = Scenario::paper();
    let m = s.build().unwrap();
    let (a, b, ts) = (m.plant.a().to_vec(), m.plant.b_nominal(), 1e-3);
    let adrc = AnyMadrc::<f64>::build(&m.controller, ts).unwrap();
    let by_hand = margins::sampled_margins(&a, b, &m.controller, ts);
    let identified = margins::controller_margins(&a, b, &adrc, ts);
    let (g1, g2) = (
        by_hand.gain_margin.unwrap(),
        identified.gain_margin.unwrap(),
    );
    assert!((g1[0] / g2[0] - 1.0).abs() < 1e-9, "{g1:?} {g2:?}");
    let (p1, p2) = (
        by_hand.phase_margin_deg.unwrap(),
        identified.phase_margin_deg.unwrap(),
    );
    assert!((p1[0] - p2[0]).abs() < 1e-7, "{p1:?} {p2:?}");

    let radius = |closed: nalgebra::DMatrix<f64>| {
        madrc::base::spectrum::eigenvalues(&closed)
            .unwrap()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max)
    };
    let check = |name: &str, mg: margins::Margins, stable_at: &dyn Fn(f64) -> bool| {
        let gm = mg.gain_margin.expect(name)[0];
        assert!(
            stable_at(b * gm * (1.0 - 1e-6)),
            "{name}: unstable below its gain margin {gm}"
        );
        assert!(
            !stable_at(b * gm * (1.0 + 1e-6)),
            "{name}: stable above its gain margin {gm}"
        );
    };
    let ladrc = AnyLadrc::build(3, &ladrc_config(&m, 1.0), ts).unwrap();
    check(
        "LADRC",
        margins::controller_margins(&a, b, &ladrc, ts),
        &|bb| {
            let (al, bl, cl) = madrc::control::linear::controller_loop_broken(&a, bb, &ladrc, ts);
            radius(&al + &bl * cl.transpose()) < 1.0
        },
    );
    let pid = PidController::build(&pid_config(&m).unwrap(), ts).unwrap();
    check("PID", margins::controller_margins(&a, b, &pid, ts), &|bb| {
        let (al, bl, cl) = madrc::control::linear::controller_loop_broken(&a, bb, &pid, ts);
        radius(&al + &bl * cl.transpose()) < 1.0
    });
}

/// A conditionally stable loop, L(s) = (s + 1)^2 / s^3: the phase crosses -180 deg where
/// 2 atan(w) = 90 deg, w = 1, with |L(j)| = 2, so the gain may fall by half (lower margin 0.5)
/// and rise without bound (no upper margin).
#[test]
fn lower_gain_margin_of_a_conditionally_stable_loop() {
    use nalgebra::Complex;
    let l = |w: f64| {
        let s = Complex::new(0.0, w);
        (s + 1.0) * (s + 1.0) / (s * s * s)
    };
    let m = margins::margins_of(l, 1e-3, 1e3, None);
    let [g, w] = m.gain_margin_lower.expect("a lower gain margin");
    assert!(
        (g - 0.5).abs() < 1e-9 && (w - 1.0).abs() < 1e-9,
        "{g} at {w}"
    );
    assert!(m.gain_margin.is_none(), "{:?}", m.gain_margin);
}
