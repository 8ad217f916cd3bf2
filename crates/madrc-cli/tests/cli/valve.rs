//! Every command on the valve-cylinder, its trajectory columns and its refusals.

use crate::*;
use std::fs;
use std::path::Path;

/// Every command runs on the valve-cylinder: simulate, analyze (of the reduction), compare,
/// sweep over a physical field, Monte Carlo over physical fields; `scenario reduce` prints a
/// scenario on the reduced plant that simulates; the plant FMU export is refused, naming why.
#[test]
fn commands_run_on_the_valve_cylinder() {
    let tmp = tempfile::tempdir().unwrap();
    let s = short_valve(tmp.path(), 2.0);
    let o = madrc(&["simulate", &s, "--out", "sim"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let sm = summary(&tmp.path().join("sim"));
    assert_eq!(sm["steps"], 2000);
    let rms = sm["rms_error"].as_f64().unwrap();
    assert!(rms > 0.0 && rms < 1e-4, "{rms}");

    let o = madrc(&["analyze", &s, "--out", "an"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("analysed plant: the eq. (1) reduction"),
        "{text}"
    );

    let o = madrc(&["scenario", "reduce", &s], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    for want in [
        "symmetric cylinder",
        "FAILS",
        "fast valve",
        "holds",
        "[plant.eha]",
    ] {
        assert!(text.contains(want), "missing {want}: {text}");
    }
    let toml = &text[text.find("[plant]").unwrap()..];
    fs::write(tmp.path().join("reduced.toml"), toml).unwrap();
    let o = madrc(&["simulate", "reduced.toml", "--out", "red"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let red = summary(&tmp.path().join("red"))["rms_error"]
        .as_f64()
        .unwrap();
    // The same task on another plant: close, not equal.
    assert!(red != rms && (red / rms).ln().abs() < 2.0, "{red} vs {rms}");
    let o = madrc(&["scenario", "reduce", "reduced.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("no [plant.valve_cylinder]"),
        "{}",
        stderr(&o)
    );

    let o = madrc(&["compare", &s, "--out", "cmp"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));

    let o = madrc(
        &[
            "sweep",
            &s,
            "--param",
            "valve_cylinder.spool_frequency=250:2000:2",
            "--out",
            "sw",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = fs::read_to_string(tmp.path().join("sw/sweep.csv")).unwrap();
    assert!(
        csv.starts_with("valve_cylinder.spool_frequency [rad/s],rms_error [m]"),
        "{csv}"
    );
    let vals: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    // A slower valve tracks worse.
    assert!(vals[0] > vals[1], "{vals:?}");

    let mc = fs::read_to_string(&s).unwrap()
        + "\n[uncertainty.valve_cylinder]\nmass = { lo = 80.0, hi = 150.0 }\n";
    fs::write(tmp.path().join("mc.toml"), mc).unwrap();
    let o = madrc(
        &["montecarlo", "mc.toml", "--runs", "4", "--out", "mc"],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let runs = fs::read_to_string(tmp.path().join("mc/runs.csv")).unwrap();
    assert_eq!(runs.lines().count(), 5, "{runs}");

    // The plant FMU of the valve-cylinder: its pressures among the outputs (the loop through
    // it is tested under FMPy, crates/madrc-fmu/tests/test_fmu.py). Only the description is
    // read here, so any file stands in for the FMU's shared library.
    let o = Command::new(env!("CARGO_BIN_EXE_madrc"))
        .args(["fmu", &s, "--plant", "--out", "p.fmu"])
        .env("MADRC_FMU_BINARY", env!("CARGO_BIN_EXE_madrc"))
        .current_dir(tmp.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let f = fs::File::open(tmp.path().join("p.fmu")).unwrap();
    let mut z = zip::ZipArchive::new(f).unwrap();
    let mut xml = String::new();
    std::io::Read::read_to_string(&mut z.by_name("modelDescription.xml").unwrap(), &mut xml)
        .unwrap();
    for name in ["\"p1\"", "\"p2\"", "\"x_v\"", "\"v\""] {
        assert!(xml.contains(&format!("name={name}")), "{name}");
    }
}

/// Hopsan's position servo as a user runs it: a PID scenario on the valve-cylinder with a
/// supply circuit, starting on the end stop; `trajectory.csv` carries the plant's states (the
/// chamber that empties while braking reads 0 Pa, then refills), `summary.json` their units.
#[test]
fn trajectory_carries_the_valve_cylinders_states() {
    let tmp = tempfile::tempdir().unwrap();
    let p =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/hopsan-position-servo.toml");
    let text = fs::read_to_string(p)
        .unwrap()
        .replace("duration = 3.0", "duration = 0.3");
    fs::write(tmp.path().join("servo.toml"), text).unwrap();
    let o = madrc(&["simulate", "servo.toml", "--out", "sim"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = fs::read_to_string(tmp.path().join("sim/trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(
        header.ends_with(",y_meas [m],v [m/s],p1 [Pa],p2 [Pa],x_v [m],p_s [Pa]"),
        "{header}"
    );
    let p1: Vec<f64> = lines
        .map(|l| l.split(',').nth(11).unwrap().parse().unwrap())
        .collect();
    assert_eq!(p1.len(), 3000);
    let empty = p1
        .iter()
        .position(|p| *p == 0.0)
        .expect("chamber 1 empties");
    assert!(p1[empty..].iter().any(|p| *p > 5e6), "and refills");
    let sm = summary(&tmp.path().join("sim"));
    assert_eq!(sm["units"]["trajectory_columns"]["p_s"], "Pa");
}

/// Bad valve-cylinder input is one message naming the file, the field, the value and the range.
#[test]
fn valve_cylinder_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let s = short_valve(tmp.path(), 1.0);
    let text = fs::read_to_string(&s).unwrap();
    for (from, to, field) in [
        (
            "supply_pressure = 20.0e6",
            "supply_pressure = -1.0",
            "plant.valve_cylinder.supply_pressure",
        ),
        (
            "integrator = \"esdirk34\"",
            "integrator = \"rk4\"",
            "simulation.integrator",
        ),
        ("load_force = 0.0", "load_forse = 0.0", "load_forse"),
        (
            "load_force = 0.0",
            "load_force = 0.0\noperating_position = 0.8",
            "plant.valve_cylinder.operating_position",
        ),
        (
            "load_force = 0.0",
            "load_force = 0.0\noverlap_negative = -0.02",
            "plant.valve_cylinder.overlap_negative",
        ),
        (
            "load_force = 0.0",
            "load_force = 0.0\ninitial_pressure_1 = -5.0",
            "plant.valve_cylinder.initial_pressure_1",
        ),
        (
            "load_force = 0.0",
            "load_force = 0.0\n[plant.valve_cylinder.supply]\npump_flow = 0.0\nrelief_pressure = 2.1e7\nrelief_gradient = 1e-9\nvolume = 1e-3",
            "plant.valve_cylinder.supply.pump_flow",
        ),
    ] {
        fs::write(tmp.path().join("bad.toml"), text.replace(from, to)).unwrap();
        let o = madrc(&["simulate", "bad.toml", "--out", "o"], tmp.path());
        assert_eq!(o.status.code(), Some(2), "{from}");
        let e = stderr(&o);
        assert!(e.contains("bad.toml") && e.contains(field), "{e}");
        // A value out of range is one line (a parse error shows the line it points at).
        if field != "load_forse" {
            assert_eq!(e.trim().lines().count(), 1, "{e}");
        }
    }
}
