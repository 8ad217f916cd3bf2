//! Analysis: a negative control gain b with `b_sign = -1` is the mirror of b > 0 (Assumption 3 fixes
//! only that the sign is known), and the verdicts agree with simulation on both sides of the
//! stability boundary, for both signs.

use madrc::analysis::robust;
use madrc::io::report::{analyze, Report};
use madrc::scenario::Scenario;

/// A constant-b plant of order 3 (the paper EHA's a at rest) or 2, with the paper's controller
/// form, optionally with an uncertainty box of |b|.
fn scenario(order: usize, b: f64, uncertain: bool, duration: f64) -> Scenario {
    let (a, gains, gamma, k0) = match order {
        3 => (
            "[28.0, 16837.994515199996, 93.73]",
            "observer_gains = [400.0, 60000.0, 4000000.0, 100000000.0]",
            15.0,
            2.7,
        ),
        _ => ("[4.0, 3.0]", "w0 = 40.0", 5.0, 1.5),
    };
    let sign = b.signum();
    let unc = if uncertain {
        "[uncertainty]\nb = { lo = 60.0, hi = 140.0 }\n"
    } else {
        ""
    };
    let text = format!(
        r#"
[plant]
order = {order}
a = {a}
b = {b:?}
b_law = "constant"
[controller]
gamma = {gamma:?}
k0 = {k0:?}
b_sign = {sign:?}
{gains}
[reference]
kind = "paper"
amplitude = 0.005
w1 = 0.2
w2 = 0.5
[simulation]
ts = 0.001
duration = {duration:?}
divergence_bound = 1.0
{unc}"#
    );
    Scenario::from_toml(&text, "test.toml").unwrap()
}

fn report(s: &Scenario) -> Report {
    let m = s.build().unwrap();
    analyze(s, &m).0
}

fn close(x: f64, y: f64, rel: f64) -> bool {
    (x - y).abs() <= rel * x.abs().max(y.abs()).max(1e-300) || (x.is_infinite() && x == y)
}

fn assert_mirror(pos: &Report, neg: &Report, what: &str) {
    assert_eq!(pos.beta, -neg.beta, "{what}: beta");
    assert_eq!(pos.plant_b, -neg.plant_b, "{what}: b");
    assert_eq!(pos.stable_continuous, neg.stable_continuous, "{what}");
    assert_eq!(pos.stable_sampled, neg.stable_sampled, "{what}");
    assert!(
        close(pos.max_abs_sampled, neg.max_abs_sampled, 1e-12),
        "{what}"
    );
    assert!(
        close(pos.max_real_continuous, neg.max_real_continuous, 1e-9),
        "{what}"
    );
    // Pole by pole, within 1e-9 relative or the poles' own error estimates (the filter's
    // threefold -gamma is only known to about eps^(1/3)).
    for (p, q, u) in pos
        .closed_loop_poles_continuous
        .iter()
        .zip(&neg.closed_loop_poles_continuous)
        .zip(&pos.closed_loop_poles_continuous_uncertainty)
        .map(|((p, q), u)| (p, q, u))
    {
        let d = (p[0] - q[0]).hypot(p[1] - q[1]);
        assert!(
            d <= (1e-9 * p[0].hypot(p[1])).max(*u),
            "{what}: {p:?} {q:?} +- {u}"
        );
    }
    for (rp, rn) in [
        (pos.stable_b_range_continuous, neg.stable_b_range_continuous),
        (pos.stable_b_range_sampled, neg.stable_b_range_sampled),
    ] {
        let (rp, rn) = (rp.unwrap(), rn.unwrap());
        assert!(
            close(rp[0], -rn[1], 1e-12) && close(rp[1], -rn[0], 1e-12),
            "{what}: {rp:?} {rn:?}"
        );
        assert!(
            rn[0] <= rn[1] && rn[1] <= 0.0,
            "{what}: ordered and negative {rn:?}"
        );
        assert!(!rn[1].is_sign_negative() || rn[1] != 0.0, "{what}: no -0");
    }
    assert_eq!(pos.paper_polynomial, neg.paper_polynomial, "{what}: P(s)");
    assert_eq!(pos.lemma1.b0_condition, neg.lemma1.b0_condition, "{what}");
    let (e1, e2) = (pos.eq56.as_ref().unwrap(), neg.eq56.as_ref().unwrap());
    assert!(close(e1.rms_u, e2.rms_u, 1e-9), "{what}: rms u");
    assert!(
        close(e1.rms_diff_rescaled, e2.rms_diff_rescaled, 1e-6),
        "{what}: eq. 56"
    );
    match (&pos.robust, &neg.robust) {
        (Some(p), Some(q)) => {
            assert_eq!(
                p.full_loop.stable_sampled, q.full_loop.stable_sampled,
                "{what}"
            );
            assert_eq!(
                p.full_loop.stable_continuous, q.full_loop.stable_continuous,
                "{what}"
            );
            assert!(
                close(p.full_loop.worst_sampled, q.full_loop.worst_sampled, 1e-12),
                "{what}"
            );
            assert_eq!(
                p.full_loop.worst_sampled_point.b,
                -q.full_loop.worst_sampled_point.b
            );
            assert_eq!(
                p.kharitonov.robustly_stable, q.kharitonov.robustly_stable,
                "{what}"
            );
        }
        (None, None) => {}
        _ => panic!("{what}: robust section on one side only"),
    }
}

/// The b < 0 report is the mirror of the b > 0 one: poles, ranges, verdicts, P(s), Lemma 1,
/// eq. (56) and the robust box. Before the fix the b < 0 loop was reported unstable.
#[test]
fn negative_b_is_the_mirror() {
    for (order, b, uncertain) in [(3, 99.9, false), (3, 99.9, true), (2, 2.0, false)] {
        let pos = report(&scenario(order, b, uncertain, 2.0));
        let neg = report(&scenario(order, -b, uncertain, 2.0));
        assert!(
            pos.stable_sampled,
            "order {order}: the positive case is stable"
        );
        assert_mirror(
            &pos,
            &neg,
            &format!("order {order}, b = {b}, box {uncertain}"),
        );
    }
}

/// Just inside the sampled-data stable range of b the simulation stays bounded; just outside it
/// diverges; for both signs of b.
#[test]
fn verdict_matches_simulation_at_the_boundary() {
    let base = report(&scenario(3, 99.9, false, 1.0));
    let hi = base.stable_b_range_sampled.unwrap()[1];
    for sign in [1.0, -1.0] {
        for (factor, stable) in [(0.97, true), (1.03, false)] {
            let b = sign * factor * hi;
            let s = scenario(3, b, false, 30.0);
            let m = s.build().unwrap();
            let margin = robust::sampled_margin(m.plant.a(), b, &m.controller, 1e-3);
            assert_eq!(margin < 1.0, stable, "b = {b}: |z| = {margin}");
            let run = m.run(|_| {});
            assert_eq!(run.is_ok(), stable, "b = {b}: simulation {:?}", run.err());
        }
    }
}

/// Eq. (56) corrected (scale -1/b, g with the sign the loop's steady state needs) follows the
/// simulated u as closely with a constant disturbance of either sign as without one; with g
/// entering as in eq. (55) it missed u by 0.43 V rms at g = 20.
#[test]
fn eq56_follows_u_with_disturbances_of_both_signs() {
    let diff = |g: f64| {
        let mut s = Scenario::paper();
        s.simulation.duration = 20.0;
        let text =
            s.to_toml() + &format!("\n[[plant.disturbance]]\nkind = \"constant\"\nvalue = {g:?}\n");
        let s = Scenario::from_toml(&text, "g.toml").unwrap();
        let e = report(&s).eq56.unwrap();
        (e.rms_diff_rescaled, e.rms_u)
    };
    let (d0, u0) = diff(0.0);
    assert!(d0 < 0.25 * u0, "no disturbance: {d0} V of {u0} V");
    for g in [20.0, -20.0] {
        let (d, u) = diff(g);
        assert!(
            d < 1.5 * d0 + 0.01,
            "g = {g}: misses u by {d} V rms (u {u} V, without g {d0} V)"
        );
    }
}

/// What `design --practical` and the stability maps evaluate is mirrored too: the robust check
/// over a mirrored box, the nominal RMS of the linear loop, and a b x K0 map.
#[test]
fn practical_design_inputs_and_maps_are_mirrored() {
    use madrc::analysis::robust::{Interval, MapParam, ParameterBox, PlantPoint};
    let s = scenario(3, 99.9, false, 1.0);
    let m = s.build().unwrap();
    let a = m.plant.a().to_vec();
    let mut neg_spec = m.controller.clone();
    neg_spec.b_sign = -1.0;
    let bx = |sign: f64| ParameterBox {
        a: a.iter()
            .map(|&x| Interval {
                lo: 0.9 * x,
                hi: 1.1 * x,
                distribution: Default::default(),
            })
            .collect(),
        b: if sign > 0.0 {
            Interval {
                lo: 60.0,
                hi: 140.0,
                distribution: Default::default(),
            }
        } else {
            Interval {
                lo: -140.0,
                hi: -60.0,
                distribution: Default::default(),
            }
        },
    };
    let rp = robust::robust_check(&bx(1.0), &m.controller, 1e-3, 3);
    let rn = robust::robust_check(&bx(-1.0), &neg_spec, 1e-3, 3);
    assert!(rp.stable_sampled && rn.stable_sampled);
    assert!(close(rp.worst_sampled, rn.worst_sampled, 1e-12));
    let r: Vec<f64> = (0..500).map(|k| 0.005 * (k as f64 * 1e-3).sin()).collect();
    let jp = robust::nominal_rms(
        &PlantPoint {
            a: a.clone(),
            b: 99.9,
        },
        &m.controller,
        1e-3,
        &r,
    );
    let jn = robust::nominal_rms(
        &PlantPoint {
            a: a.clone(),
            b: -99.9,
        },
        &neg_spec,
        1e-3,
        &r,
    );
    assert!(close(jp, jn, 1e-9), "{jp} {jn}");
    let map = |b: f64, spec| {
        robust::stability_map(
            &a,
            b,
            spec,
            1e-3,
            MapParam::B,
            (10.0, 1000.0),
            MapParam::K0,
            (0.3, 30.0),
            6,
        )
    };
    let (mp, mn) = (map(99.9, &m.controller), map(-99.9, &neg_spec));
    for (rp, rn) in mp.margin.iter().zip(&mn.margin) {
        for (x, y) in rp.iter().zip(rn) {
            assert!(close(*x, *y, 1e-12), "{x} {y}");
        }
    }
    // The map crosses the boundary: it is no constant.
    assert!(
        mp.margin.iter().flatten().any(|&z| z > 1.0)
            && mp.margin.iter().flatten().any(|&z| z < 1.0)
    );
}
