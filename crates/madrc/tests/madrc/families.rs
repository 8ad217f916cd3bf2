//! `[controller] family`: a scenario holds an LADRC or a PID as well as the modified ADRC, built
//! by the same code path as `compare`'s candidates (`madrc::control::family::Design`), and validated with
//! the usual messages.

use madrc::control::family::Family;
use madrc::scenario::Scenario;
use madrc::study::compare::{self, Candidate};

/// The paper scenario with `[controller]` replaced by `section` (TOML lines), for 2 s.
fn with_controller(section: &str) -> Scenario {
    let text = Scenario::paper().to_toml();
    let a = text.find("[controller]").unwrap();
    let b = text[a..].find("\n[").map(|i| a + i).unwrap();
    let t = format!("{}[controller]\n{section}\n{}", &text[..a], &text[b..]);
    let mut s = Scenario::from_toml(&t, "s.toml").expect("parses");
    s.simulation.duration = 2.0;
    s
}

fn error_of(section: &str) -> String {
    with_controller(section).build().unwrap_err().to_string()
}

/// A scenario's LADRC and PID run exactly as `compare` runs the same gains: the scenario with
/// LADRC at compare's rule (w_c = gamma = 15, w_o = 150, b0 = b) gives compare's "LADRC b0 = b"
/// metrics bit for bit, and the scenario with compare's Ziegler-Nichols gains gives its PID row.
#[test]
fn scenario_families_run_as_compare_runs_them() {
    let paper = Scenario::paper();
    let mut short = paper.clone();
    short.simulation.duration = 2.0;
    let m = short.build().unwrap();
    let rows = compare::compare(&m);
    let b = m.plant.b_nominal();
    let ladrc = with_controller(&format!(
        "family = \"ladrc\"\nwc = 15.0\nwo = 150.0\nb0 = {b:e}\nu_max = 10.0\nu_min = -10.0"
    ))
    .build()
    .unwrap();
    assert_eq!(ladrc.family(), Family::Ladrc);
    assert_eq!(ladrc.run(|_| {}).unwrap().metrics, rows[1].metrics.unwrap());
    let z = compare::pid_config(&m).unwrap();
    let pid = with_controller(&format!(
        "family = \"pid\"\nkp = {:e}\nki = {:e}\nkd = {:e}\nn = {:e}\nu_max = 10.0\nu_min = -10.0",
        z.kp,
        z.ki,
        z.kd,
        z.kd / (z.kp * z.tf)
    ))
    .build()
    .unwrap();
    let own = pid.run(|_| {}).unwrap().metrics;
    let zn = rows
        .iter()
        .find(|r| r.controller.starts_with("PID"))
        .unwrap();
    // The gains went through TOML text (`{:e}` is exact for f64): the same bits.
    assert_eq!(own, zn.metrics.unwrap());
    // The scenario's own candidate is its PID.
    let r = compare::run_candidate(&pid, &pid.plant, &Candidate::Madrc, false);
    assert_eq!(r.controller, "the scenario's PID");
    assert_eq!(r.metrics.unwrap(), own);
}

/// Each family's fields are checked, a gain of another family is refused, and a command that
/// needs the modified ADRC says so.
#[test]
fn family_fields_are_validated() {
    for (section, field, allowed) in [
        (
            "family = \"pid\"\nki = 1.0\nkd = 0.0",
            "controller.kp",
            "required with family = \"pid\"",
        ),
        (
            "family = \"pid\"\nkp = -1.0\nki = 1.0\nkd = 0.0",
            "controller.kp",
            "> 0",
        ),
        (
            "family = \"pid\"\nkp = 1.0\nki = -1.0\nkd = 0.0",
            "controller.ki",
            ">= 0",
        ),
        (
            "family = \"pid\"\nkp = 1.0\nki = 1.0\nkd = 0.0\nwc = 3.0",
            "controller.wc",
            "absent with family = \"pid\"",
        ),
        (
            "family = \"ladrc\"\nwc = 10.0\nwo = 50.0\nb0 = -5.0",
            "controller.b0",
            "sign of the plant's b",
        ),
        (
            "family = \"ladrc\"\nwc = 10.0\nb0 = 5.0",
            "controller.wo",
            "required",
        ),
        (
            "kp = 1.0\ngamma = 15.0\nk0 = 2.7\nb_sign = 1.0\nw0 = 100.0",
            "controller.kp",
            "absent with family = \"madrc\"",
        ),
        (
            "w0 = 100.0",
            "controller.gamma",
            "required for the modified ADRC",
        ),
    ] {
        let e = error_of(section);
        assert!(e.contains(field) && e.contains(allowed), "{section}: {e}");
    }
    let m = with_controller("family = \"pid\"\nkp = 1.0\nki = 0.5\nkd = 0.0")
        .build()
        .unwrap();
    let e = m.madrc("`madrc analyze`").unwrap_err();
    assert!(e.contains("family = \"pid\"") && e.contains("gamma"), "{e}");
    // f32 is the modified ADRC's precision.
    let mut s = with_controller("family = \"pid\"\nkp = 1.0\nki = 0.5\nkd = 0.0");
    s.simulation.precision = madrc::scenario::Precision::F32;
    assert!(s
        .build()
        .unwrap_err()
        .to_string()
        .contains("simulation.precision"));
}

/// `analyze` of a PID scenario: a PI on a first-order plant `y' = -a0 y + b u` has, in closed
/// loop, the poles of `[[phi - gamma kp, gamma], [-ki Ts, 1]]` (the plant's exact ZOH
/// `phi = exp(-a0 Ts)`, `gamma = b (1 - phi) / a0`; the integrator by forward Euler), beside the
/// unused derivative filter's `Tf / (Tf + Ts)` and two delays' 0.
#[test]
fn the_analysis_of_a_pi_loop_has_its_exact_poles() {
    let (a0, b, kp, ki) = (4.0, 20.0, 0.5, 10.0);
    let mut s = with_controller(&format!("family = \"pid\"\nkp = {kp}\nki = {ki}\nkd = 0.0"));
    s.plant.eha = None;
    s.plant.dead_zone = None;
    s.plant.b_law = None;
    s.plant.order = 1;
    s.plant.a = Some(vec![a0]);
    s.plant.b = Some(b);
    s.plant.initial_state = None;
    s.uncertainty = None;
    let m = s.build().expect("a first-order PI scenario");
    let r = madrc::io::family_report::analyze_family(&s, &m).expect("analysed");
    let ts = m.settings.ts;
    let phi = (-a0 * ts).exp();
    let g = b * (1.0 - phi) / a0;
    // The 2 x 2 block's eigenvalues: z^2 - tr z + det = 0.
    let (tr, det) = (phi - g * kp + 1.0, phi - g * kp + g * ki * ts);
    let disc = tr * tr - 4.0 * det;
    let want: Vec<[f64; 2]> = if disc >= 0.0 {
        vec![
            [(tr + disc.sqrt()) / 2.0, 0.0],
            [(tr - disc.sqrt()) / 2.0, 0.0],
        ]
    } else {
        vec![
            [tr / 2.0, (-disc).sqrt() / 2.0],
            [tr / 2.0, -(-disc).sqrt() / 2.0],
        ]
    };
    let filter = 1.0 / (1.0 + ts); // Tf = 1 s without a derivative
    for w in want.iter().chain([[filter, 0.0], [0.0, 0.0]].iter()) {
        assert!(
            r.closed_loop_poles_sampled
                .iter()
                .any(|p| (p[0] - w[0]).hypot(p[1] - w[1]) < 1e-7),
            "{w:?} not among {:?}",
            r.closed_loop_poles_sampled
        );
    }
    // Five states: the plant's y, the integrator, the filter, the stored y and the held u (the
    // last two delays, poles at 0).
    assert_eq!(r.closed_loop_poles_sampled.len(), 5);
    let at_zero = r
        .closed_loop_poles_sampled
        .iter()
        .filter(|p| p[0].hypot(p[1]) < 1e-9);
    assert_eq!(at_zero.count(), 2);
    assert!(r.stable_sampled && r.family == "pid");
    // The stable range of b: the loop's radius crosses 1 at its upper end.
    let [lo, hi] = r.stable_b_range_sampled.expect("stable");
    assert!(lo < b && b < hi, "{lo} {hi}");
    let radius = |bb: f64| {
        madrc::analysis::margins::controller_closed_radius(&[a0], bb, &m.built().unwrap(), ts)
    };
    assert!(radius(hi * 0.999) < 1.0 && radius(hi * 1.001) >= 1.0);
}
