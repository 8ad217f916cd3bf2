//! The valve-cylinder plant: its stiff integrator converges and agrees with an independent
//! fine-step RK4 reference, its eq. (1) reduction reproduces it where the reduction's assumptions
//! hold, and every command runs on it.

use madrc::model::valve_cylinder::{ValveCylinder, ValveCylinderParams};
use madrc::scenario::{Model, Scenario};
use madrc::solve::integrate::Method;
use madrc::solve::sim::{Sample, Settings};
use std::path::Path;

fn uniform(lo: f64, hi: f64) -> madrc::model::uncertainty::Interval {
    madrc::model::uncertainty::Interval {
        lo,
        hi,
        distribution: madrc::model::uncertainty::Distribution::Uniform,
    }
}

fn shipped() -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/valve-cylinder.toml");
    Scenario::load(&p).expect("the shipped scenario is valid").0
}

fn run(m: &Model) -> Vec<Sample> {
    let mut v = Vec::new();
    m.run(|s| v.push(*s)).expect("runs");
    v
}

fn max_dy(a: &[Sample], b: &[Sample]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(p, q)| (p.y - q.y).abs())
        .fold(0.0, f64::max)
}

fn with_tolerance(s: &Scenario, tol: f64, duration: f64) -> Scenario {
    let mut s = s.clone();
    s.simulation.tolerance = Some(tol);
    s.simulation.duration = duration;
    s
}

/// Halving the tolerance changes y by less than the tolerance, at 1e-7 m and at 1e-8 m, over
/// 10 s of the shipped scenario (friction, overlap, asymmetric cylinder).
#[test]
fn halving_the_tolerance_changes_y_by_less_than_the_tolerance() {
    let s = shipped();
    for tol in [1e-7, 1e-8] {
        let a = run(&with_tolerance(&s, tol, 10.0).build().unwrap());
        let b = run(&with_tolerance(&s, tol / 2.0, 10.0).build().unwrap());
        let d = max_dy(&a, &b);
        assert!(d < tol, "tolerance {tol:e}: max |dy| = {d:e} m");
        // The run moved: this is not the comparison of two resting pistons.
        let ymax = a.iter().map(|x| x.y.abs()).fold(0.0, f64::max);
        assert!(ymax > 1e-3, "{ymax}");
    }
}

/// The stiff integrator against a method that shares nothing with it: classic RK4 at 1 us steps
/// (1000 per sample) on the same right-hand side and the same sampled loop, over 1 s.
#[test]
fn stiff_integrator_agrees_with_fine_step_rk4() {
    let s = with_tolerance(&shipped(), 1e-8, 1.0);
    let m = s.build().unwrap();
    let stiff = run(&m);
    let v = m.valve.unwrap();
    let ctrl =
        madrc::control::controller::AnyMadrc::<f64>::build(&m.controller, m.settings.ts).unwrap();
    let settings = Settings {
        method: Method::Rk4 { substeps: 1000 },
        ..m.settings
    };
    let mut fine = Vec::new();
    madrc::solve::sim::simulate(&v.plant, &ctrl, &m.reference, &settings, &v.x0, |x| {
        fine.push(*x)
    })
    .unwrap();
    let d = max_dy(&stiff, &fine);
    assert!(d < 1e-8, "max |y_esdirk - y_rk4| = {d:e} m");
    // Pressures too (the stiff stepper reports [y, y', y'', p1, p2, ..], the plain integrator
    // the raw state [y, v, p1, p2, ..]) [Pa].
    let dp = stiff
        .iter()
        .zip(&fine)
        .map(|(a, b)| {
            (a.state[3] - b.state[2])
                .abs()
                .max((a.state[4] - b.state[3]).abs())
        })
        .fold(0.0, f64::max);
    assert!(dp < 100.0, "max |dp| = {dp} Pa");
}

/// With the reduction's assumptions made true (symmetric cylinder, a spool 100 times faster than
/// the hydraulics, no dry friction, no end stop reached, no load, no laminar region or gas release
/// in play, a small motion), the full plant and its eq. (1) reduction track alike: their outputs
/// differ by less than 0.1 % of the 4.8 mm motion (measured: 2.2e-7 m over 20 s; what is left is
/// mostly the volumes' change with the stroke, which eq. (1) freezes at the operating point).
/// With the shipped plant (asymmetric, slower valve, friction) they differ by more than a hundred
/// times that (measured: 3.5e-4 m).
#[test]
fn reduction_matches_the_full_plant_when_its_assumptions_hold() {
    let mut s = shipped();
    let mut p = ValveCylinderParams::default();
    p.annulus_area = p.piston_area;
    p.spool_frequency = 100.0 * p.hydraulic_frequency();
    p.coulomb_friction = 0.0;
    p.static_friction = 0.0;
    p.external_leakage = 0.0;
    p.laminar_pressure = 1.0;
    p.vapour_pressure = 0.0;
    s.plant.valve_cylinder = Some(p);
    s.simulation.duration = 20.0;
    let m = s.build().unwrap();
    let r = m.reduction().unwrap();
    for a in &r.assumptions {
        assert!(a.holds, "{} = {}", a.name, a.value);
    }
    let full = run(&m);
    let reduced = run(&s.reduced().unwrap().build().unwrap());
    let d = max_dy(&full, &reduced);
    let amp = m.reference_amplitude();
    assert!(
        d < 1e-3 * amp,
        "max |y_full - y_eq1| = {d:e} m of {amp:e} m"
    );

    // The shipped plant breaks three assumptions; the reduction is then visibly off.
    let mut t = shipped();
    t.simulation.duration = 20.0;
    let tm = t.build().unwrap();
    let broken: Vec<_> = tm
        .reduction()
        .unwrap()
        .assumptions
        .into_iter()
        .filter(|a| !a.holds)
        .map(|a| a.name)
        .collect();
    assert_eq!(
        broken,
        [
            "symmetric cylinder",
            "fast valve",
            "no dry friction",
            "damped slow sliding"
        ]
    );
    let d2 = max_dy(&run(&tm), &run(&t.reduced().unwrap().build().unwrap()));
    assert!(d2 > 100.0 * d, "{d2:e} vs {d:e}");
}

/// A step load force is resisted: the rest state balances it at t = 0, and a load applied later
/// shows as a transient error the loop removes; pressures stay physical (>= 0) throughout.
#[test]
fn load_step_transient_and_physical_pressures() {
    let mut s = shipped();
    let mut p = s.plant.valve_cylinder.unwrap();
    p.load_force = 10_000.0;
    p.load_time = 5.0;
    s.plant.valve_cylinder = Some(p);
    s.simulation.duration = 10.0;
    let m = s.build().unwrap();
    let v = run(&m);
    let k = (5.0 / m.settings.ts) as usize;
    let before = v[k - 500..k].iter().map(|x| x.e.abs()).fold(0.0, f64::max);
    let after = v[k..k + 500].iter().map(|x| x.e.abs()).fold(0.0, f64::max);
    let end = v[v.len() - 500..]
        .iter()
        .map(|x| x.e.abs())
        .fold(0.0, f64::max);
    assert!(after > 3.0 * before, "{after:e} vs {before:e}");
    assert!(end < after / 3.0, "{end:e} vs {after:e}");
    // The load opposes extension (m v' = A1 p1 - A2 p2 - F_L - ...): the piston gives way
    // below y* before the loop recovers, never above by as much.
    let (low, high) = v[k..k + 500]
        .iter()
        .fold((0.0f64, 0.0f64), |(lo, hi), x| (lo.min(x.e), hi.max(x.e)));
    assert!(-low > 3.0 * high, "e after the load in [{low:e}, {high:e}]");
    assert!(v.iter().all(|x| x.state[3] >= 0.0 && x.state[4] >= 0.0));
    // The load is carried by a pressure difference: A1 p1 - A2 p2 ~ F_L at the end.
    let last = v.last().unwrap().state;
    let force = p.piston_area * last[3] - p.annulus_area * last[4];
    assert!((force - 10_000.0).abs() < 1_000.0, "{force} N");
}

/// An end stop holds the piston: driven open loop into the stop, x stays within a millimetre of
/// the stroke.
#[test]
fn end_stop_holds_the_piston() {
    let plant = ValveCylinder::new(ValveCylinderParams::default());
    let x0 = plant.rest_state(0.0);
    let set = madrc::solve::stiff::StiffSettings::for_position(&plant, 1e-8);
    let y = madrc::solve::stiff::with_stepper(&plant, set, x0, |st| {
        let mut ymax = f64::MIN;
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            st.advance(t, t + 1e-3, 5.0).unwrap();
            ymax = ymax.max(st.output());
        }
        ymax
    })
    .unwrap();
    let p = plant.params;
    let top = p.stroke - p.operating_position;
    assert!(y > top - 1e-3 && y < top + 1e-3, "{y} vs {top}");
}

/// Bad valve-cylinder input names the field, the value and what is allowed.
#[test]
fn bad_input_names_the_field() {
    let check = |edit: &dyn Fn(&mut Scenario), field: &str| {
        let mut s = shipped();
        edit(&mut s);
        let e = s.build().expect_err("invalid");
        assert_eq!(e.field, field, "{e}");
    };
    check(
        &|s| s.plant.valve_cylinder.as_mut().unwrap().mass = -1.0,
        "plant.valve_cylinder.mass",
    );
    check(
        &|s| {
            let p = s.plant.valve_cylinder.as_mut().unwrap();
            p.annulus_area = 2.0 * p.piston_area
        },
        "plant.valve_cylinder.annulus_area",
    );
    check(
        &|s| s.simulation.integrator = madrc::scenario::IntegratorName::Rk4,
        "simulation.integrator",
    );
    check(&|s| s.plant.b = Some(1.0), "plant.b");
    check(&|s| s.plant.order = 2, "plant.order");
    check(
        &|s| s.plant.initial_state = Some(vec![0.5, 0.0, 0.0]),
        "plant.initial_state[0]",
    );
    check(
        &|s| {
            s.uncertainty = Some(Default::default());
            s.uncertainty
                .as_mut()
                .unwrap()
                .valve_cylinder
                .insert("mas".into(), uniform(1.0, 2.0));
        },
        "uncertainty.valve_cylinder.mas",
    );
    // esdirk34 is for the valve-cylinder only.
    let mut p = Scenario::paper();
    p.simulation.integrator = madrc::scenario::IntegratorName::Esdirk34;
    assert_eq!(p.build().unwrap_err().field, "simulation.integrator");
}

/// Monte Carlo over physical parameters: draws reach the plant (a heavier mass changes the
/// error), runs are reproducible, and eq. (1)-only uncertainty is refused.
#[test]
fn montecarlo_over_physical_parameters() {
    let mut s = shipped();
    s.simulation.duration = 5.0;
    let mut u = madrc::scenario::UncertaintySection::default();
    u.valve_cylinder.insert("mass".into(), uniform(50.0, 400.0));
    u.valve_cylinder
        .insert("supply_pressure".into(), uniform(10e6, 20e6));
    s.uncertainty = Some(u);
    let m = s.build().unwrap();
    madrc::study::montecarlo::check(&s, &m).unwrap();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let a = madrc::study::montecarlo::run(&s, &m, 4, 7, 4, &stop, |_| {});
    let b = madrc::study::montecarlo::run(&s, &m, 4, 7, 1, &stop, |_| {});
    assert_eq!(a.runs, b.runs);
    let rms: Vec<f64> = a
        .runs
        .iter()
        .map(|r| r.metrics.unwrap().rms_error)
        .collect();
    assert!(rms.windows(2).any(|w| w[0] != w[1]), "{rms:?}");
    let masses: Vec<f64> = a.runs.iter().map(|r| r.draw.valve_cylinder[0].1).collect();
    assert!(masses.iter().all(|&x| (50.0..=400.0).contains(&x)));
    let mut bad = s.clone();
    bad.uncertainty.as_mut().unwrap().b = Some(uniform(1.0, 2.0));
    let e = madrc::study::montecarlo::check(&bad, &bad.build().unwrap()).unwrap_err();
    assert!(
        e.contains("uncertainty.b") && e.contains("valve_cylinder"),
        "{e}"
    );
}

/// A sweep of a valve-cylinder field runs on the plant: a lower supply pressure lowers the flow
/// gain and the tracking degrades; an unknown field is refused with the list of fields.
#[test]
fn sweep_of_supply_pressure() {
    let mut s = shipped();
    s.simulation.duration = 5.0;
    let p = madrc::study::sweep::Param::parse("valve_cylinder.supply_pressure=5e6:20e6:2").unwrap();
    assert_eq!(p.unit(3), "Pa");
    let rms = |v: f64| {
        let mut t = s.clone();
        p.apply(&mut t, v).unwrap();
        let m = t.build().unwrap();
        m.run(|_| {}).unwrap().metrics.rms_error
    };
    let (lo, hi) = (rms(5e6), rms(20e6));
    assert!(lo > hi, "{lo:e} vs {hi:e}");
    let q = madrc::study::sweep::Param::parse("valve_cylinder.bogus=1:2:2").unwrap();
    let e = q.apply(&mut s.clone(), 1.0).unwrap_err();
    assert!(e.contains("supply_pressure"), "{e}");
    let b = madrc::study::sweep::Param::parse("b=1:2:2").unwrap();
    assert!(b
        .apply(&mut s.clone(), 1.0)
        .unwrap_err()
        .contains("valve_cylinder.FIELD"));
}
