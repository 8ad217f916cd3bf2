//! The valve-cylinder against Hopsan (github.com/Hopsan/hopsan), an established open-source
//! simulator: its reference results of two validation cases, extracted by
//! `tools/hopsan/extract.py` into `tests/data/hopsan/`, reproduced with the same parameters and
//! inputs. Where and why the models differ: docs/VALVE-CYLINDER.md, "Checked against Hopsan".

use madrc::model::plant::Plant;
use madrc::model::valve_cylinder::{ValveCylinder, ValveCylinderParams, DIM};
use madrc::scenario::Scenario;
use std::path::Path;

/// Rows of a CSV of `tests/data/hopsan/` (comment lines and the header skipped).
fn reference(name: &str) -> Vec<Vec<f64>> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/hopsan")
        .join(name);
    let text = std::fs::read_to_string(&p).expect("reference data");
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|x| x.trim().parse().expect("a number"))
                .collect()
        })
        .collect()
}

/// One classic RK4 step of length `h` [s] of the plant's own right-hand side under the command
/// `u(t)` [V], advancing only the states `moving` (the others held).
fn rk4_step(
    plant: &ValveCylinder,
    t: f64,
    s: &mut [f64; DIM],
    u: impl Fn(f64) -> f64,
    h: f64,
    moving: std::ops::Range<usize>,
) {
    let f = |t: f64, s: &[f64; DIM]| {
        let mut d = [0.0; DIM];
        plant.deriv(t, s, u(t), &mut d);
        d
    };
    let add = |a: &[f64; DIM], k: &[f64; DIM], c: f64| {
        let mut o = *a;
        for i in moving.clone() {
            o[i] += c * k[i];
        }
        o
    };
    let k1 = f(t, s);
    let k2 = f(t + h / 2.0, &add(s, &k1, h / 2.0));
    let k3 = f(t + h / 2.0, &add(s, &k2, h / 2.0));
    let k4 = f(t + h, &add(s, &k3, h));
    for i in moving {
        s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

/// Hopsan's 4/3 servo valve: C_q 0.67, rho 890 kg/m^3, spool diameter 10 mm fully ported
/// (w = pi d), stroke 10 mm.
fn hopsan_valve() -> ValveCylinderParams {
    ValveCylinderParams {
        discharge_coefficient: 0.67,
        density: 890.0,
        area_gradient: std::f64::consts::PI * 0.01,
        spool_stroke: 0.01,
        spool_gain: 1.0,
        laminar_pressure: 0.0,
        ..Default::default()
    }
}

/// `Hydraulic43ValveTest`: all four edges underlapped by 0.1 mm, P at 20 MPa, A and B at 10 MPa,
/// T at 0.1 MPa, the spool command ramped from -1 mm to +1 mm over 1 s through the spool's
/// second-order response (1000 rad/s, damping 1). The four port flows agree with Hopsan's to
/// 0.5 % of the largest flow (3.5e-3 m^3/s; measured: see the assertion's message).
#[test]
fn four_three_valve_flows_match_hopsan() {
    let r = reference("hydraulic_43_valve.csv");
    let plant = ValveCylinder::new(ValveCylinderParams {
        overlap_positive: -1e-4,
        overlap_negative: -1e-4,
        spool_frequency: 1000.0,
        spool_damping: 1.0,
        supply_pressure: 2e7,
        tank_pressure: 1e5,
        ..hopsan_valve()
    });
    let (pa, pb, ps) = (1e7, 1e7, 2e7);
    // The spool alone, by RK4 at 10 us on the plant's own right-hand side (pressures held).
    let mut s = plant.rest_state(0.0);
    s[2] = pa;
    s[3] = pb;
    s[4] = -1e-3;
    let h = 1e-5;
    let mut t = 0.0;
    let mut worst: f64 = 0.0;
    let qmax = r.iter().map(|row| row[1].abs()).fold(0.0, f64::max);
    let command = |t: f64| -1e-3 + 2e-3 * t.clamp(0.0, 1.0);
    for row in r.iter().skip(2) {
        while t < row[0] - 1e-12 {
            rk4_step(&plant, t, &mut s, command, h, 4..6);
            t += h;
        }
        let e = plant.edge_flows(s[4], pa, pb, ps);
        // Hopsan's port flows: into A and B, out of P (negative), into T.
        let ours = [e[0] - e[1], e[2] - e[3], -(e[0] + e[2]), e[1] + e[3]];
        for (k, q) in ours.iter().enumerate() {
            worst = worst.max((q - row[k + 1]).abs());
        }
    }
    assert!(
        worst < 5e-3 * qmax,
        "largest flow difference {worst:e} m^3/s of {qmax:e} m^3/s"
    );
}

/// The shipped scenario of Hopsan's Position Servo (`family = "pid"`: Hopsan's PI on the
/// spool), run at a position accuracy `tolerance` [m].
fn servo_run(tolerance: f64) -> Vec<madrc::solve::sim::Sample> {
    let p =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/hopsan-position-servo.toml");
    let mut s = Scenario::load(&p).expect("valid").0;
    s.simulation.tolerance = Some(tolerance);
    let m = s.build().expect("builds");
    assert_eq!(m.family(), madrc::control::family::Family::Pid);
    let mut v = Vec::new();
    m.run(|s| v.push(*s)).expect("runs");
    v
}

/// Hopsan's Position Servo: the piston leaves its end stop, overshoots the 0.2 m set point,
/// brakes so hard that chamber 1 falls to zero pressure (cavitation) and refills, and then hunts
/// about the set point (no friction, PI with overlap); likewise after the 0.5 m step at 1 s.
/// Measured against Hopsan's result (2048 points over 3 s): rms position difference 4.5 mm
/// (0.9 % of the step), the two overshoot peaks within 0.6 and 5 mm; the largest difference,
/// 20 mm, is in the phase of the hunting, which neither model damps.
#[test]
fn position_servo_matches_hopsan() {
    let r = reference("position_servo.csv");
    let v = servo_run(1e-6);
    let at = |t: f64| v[((t / 1e-4).round() as usize).min(v.len() - 1)];
    let mut rms = 0.0;
    for row in &r {
        rms += (at(row[0]).y - row[1]).powi(2);
    }
    rms = (rms / r.len() as f64).sqrt();
    assert!(rms < 6e-3, "rms position difference {rms:e} m");
    // The overshoot peaks after each step.
    for (lo, hi, tol) in [(0.0, 0.5, 2e-3), (1.0, 1.5, 1e-2)] {
        let ours = v
            .iter()
            .filter(|s| s.t >= lo && s.t < hi)
            .map(|s| s.y)
            .fold(f64::MIN, f64::max);
        let theirs = r
            .iter()
            .filter(|x| x[0] >= lo && x[0] < hi)
            .map(|x| x[1])
            .fold(f64::MIN, f64::max);
        assert!(
            (ours - theirs).abs() < tol,
            "peak in [{lo}, {hi}) s: {ours} m, Hopsan {theirs} m"
        );
    }
    // Chamber 1 empties while braking and refills: zero pressure, then above 5 MPa again, and
    // the piston then follows the set point (mean over the last second within 5 mm of 0.7 m).
    let empty = v
        .iter()
        .position(|s| s.state[3] == 0.0)
        .expect("chamber 1 cavitates");
    assert!(v[empty].t < 0.1, "first cavitation at {} s", v[empty].t);
    assert!(
        v[empty..].iter().any(|s| s.state[3] > 5e6),
        "chamber 1 refills"
    );
    let tail: Vec<f64> = v.iter().filter(|s| s.t >= 2.0).map(|s| s.y).collect();
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    assert!(
        (mean - 0.7).abs() < 5e-3,
        "mean position over [2, 3] s: {mean} m"
    );
    // The supply circuit holds the relief valve's pressure at rest (Hopsan: 21.85 MPa).
    let ps = at(3.0).state[7];
    assert!((ps - 21.85e6).abs() < 0.2e6, "supply pressure {ps} Pa");
}

/// Through the first cavitation event of the Position Servo (0.07 s) and its refilling,
/// halving the tolerance changes the position by less than the tolerance. (Over the whole 3 s
/// the undamped hunting lets the difference grow to 8e-6 m: the limit cycle's phase is
/// sensitive to every perturbation.)
#[test]
fn position_servo_converges_through_cavitation() {
    let (a, b) = (servo_run(1e-6), servo_run(5e-7));
    let d = a
        .iter()
        .zip(&b)
        .filter(|(p, _)| p.t <= 0.3)
        .map(|(p, q)| (p.y - q.y).abs())
        .fold(0.0, f64::max);
    assert!(d < 1e-6, "max |dy| over [0, 0.3] s = {d:e} m");
}

/// A closed valve and a moving piston: chamber 1 expands until it cavitates, the piston stops
/// on chamber 2's oil spring and comes back, and chamber 1 refills. Without friction or leakage
/// the kinetic energy plus the oil's stored energy (`beta V (e^x - 1 - x)`, x = p / beta, the
/// energy of oil of density rho0 exp(p / beta), zero in a void at 0 Pa) is conserved, and each
/// chamber's oil volume at reference density `(V - V_void) e^x` is constant: mass balance.
#[test]
fn a_cavitating_chamber_keeps_mass_and_energy_and_refills() {
    let p = ValveCylinderParams {
        coulomb_friction: 0.0,
        static_friction: 0.0,
        viscous_friction: 0.0,
        internal_leakage: 0.0,
        vapour_pressure: 0.0,
        ..Default::default()
    };
    let plant = ValveCylinder::new(p);
    let mut s = plant.rest_state(0.0);
    s[1] = 0.5; // [m/s]
    s[2] = 1e6;
    s[3] = 1e6;
    let beta = p.bulk_modulus;
    let measures = |s: &[f64; DIM]| {
        let (v1, v2) = p.volumes(p.operating_position + s[0]);
        let oil =
            |st: f64, v: f64| (v - plant.void_volume(st, v)) * (plant.pressure(st) / beta).exp();
        let stored = |st: f64, v: f64| {
            let x = plant.pressure(st) / beta;
            beta * v * (x.exp_m1() - x)
        };
        (
            0.5 * p.mass * s[1] * s[1] + stored(s[2], v1) + stored(s[3], v2),
            oil(s[2], v1),
            oil(s[3], v2),
        )
    };
    let (e0, m10, m20) = measures(&s);
    let h = 1e-6;
    let (mut void_seen, mut refilled, mut t) = (false, false, 0.0);
    for _ in 0..400_000 {
        rk4_step(&plant, t, &mut s, |_| 0.0, h, 0..DIM);
        t += h;
        void_seen |= s[2] < -1e5;
        refilled |= void_seen && s[2] > 1e6;
        let (e, m1, m2) = measures(&s);
        assert!(
            (e - e0).abs() < 1e-6 * e0,
            "energy {e} J, was {e0} J, at t = {t} s"
        );
        assert!(
            (m1 / m10 - 1.0).abs() < 1e-9 && (m2 / m20 - 1.0).abs() < 1e-9,
            "oil at t = {t} s"
        );
    }
    assert!(
        void_seen && refilled,
        "void {void_seen}, refilled {refilled}"
    );
}
