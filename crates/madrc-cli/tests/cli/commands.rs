//! The single-run commands: simulate, scenario show, analyze, design, certify, and their refusals.

use crate::*;
use std::fs;
use std::path::Path;

/// `madrc simulate` with no file runs the paper scenario and writes every output.
#[test]
fn simulate_default_writes_all_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let o = madrc(&["simulate", "--out", "out"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let out = tmp.path().join("out");
    let csv = fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for col in [
        "t [s]",
        "y [m]",
        "y_ref [m]",
        "e [m]",
        "u [V]",
        "u_dot [V/s]",
        "z [V]",
        "z_hat [V]",
        "omega_hat [V/s^n]",
        "y_meas [m]",
    ] {
        assert!(header.contains(&col), "missing column {col}");
    }
    assert_eq!(lines.count(), 60_000);
    let s = summary(&out);
    assert_eq!(s["steps"], 60_000);
    for k in [
        "rms_error",
        "max_abs_error",
        "rms_error_second_half",
        "max_abs_u",
    ] {
        let v = s[k].as_f64().unwrap();
        assert!(v.is_finite() && v > 0.0, "{k} = {v}");
    }
    assert!(s["rms_error"].as_f64().unwrap() < 1e-4);
    let svg = fs::read_to_string(out.join("tracking.svg")).unwrap();
    assert!(svg.contains("t [s]") && svg.contains("u [V]"));
    let png = fs::read(out.join("tracking.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // No staging leftovers.
    assert!(fs::read_dir(&out).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .starts_with('.')));
}

/// `madrc scenario show` prints TOML that `madrc simulate` accepts unchanged, with identical results.
#[test]
fn scenario_show_round_trips() {
    let tmp = tempfile::tempdir().unwrap();
    let o = madrc(&["scenario", "show"], tmp.path());
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert_eq!(
        madrc::scenario::Scenario::from_toml(&text, "shown").unwrap(),
        madrc::scenario::Scenario::paper()
    );
    fs::write(tmp.path().join("paper.toml"), &text).unwrap();
    let a = madrc(&["simulate", "paper.toml", "--out", "a"], tmp.path());
    assert!(a.status.success(), "{}", stderr(&a));
    let b = madrc(&["simulate", "--out", "b"], tmp.path());
    assert!(b.status.success());
    let (sa, sb) = (
        summary(&tmp.path().join("a")),
        summary(&tmp.path().join("b")),
    );
    for k in ["rms_error", "max_abs_error", "max_abs_u", "steps"] {
        assert_eq!(sa[k], sb[k], "{k}");
    }
}

/// `madrc scenario show --rhs` exports eq. (1)'s constants as the plant states them: a equal to
/// the physical set's coefficients bit for bit (JSON floats round-trip), and b at rest
/// `k sqrt(Ps)` the paper's b(0, v) of about 99.9.
#[test]
fn scenario_show_exports_the_right_hand_side() {
    let tmp = tempfile::tempdir().unwrap();
    let o = madrc(&["scenario", "show", "paper", "--rhs"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let p = madrc::model::plant::EhaPhysical::default();
    let a: Vec<f64> = r["a"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(a, p.coefficients().to_vec());
    let b = r["k"].as_f64().unwrap() * r["ps"].as_f64().unwrap().sqrt();
    assert_eq!(b, p.gain_at_rest());
    assert!((b - 99.9).abs() < 0.1, "{b}");
}

/// Each kind of bad input exits with 2 and one message naming the file and the field; no output.
#[test]
fn bad_input_is_refused_with_exit_code_2() {
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "malformed.toml",
            "[plant\norder = 3".into(),
            vec!["malformed.toml", "line 1"],
        ),
        (
            "unknown.toml",
            paper_toml_with(|s| s.replace("[controller]\n", "[controller]\nw_0 = 3.0\n")),
            vec!["unknown.toml", "unknown field `w_0`", "line"],
        ),
        (
            "ts.toml",
            paper_toml_with(|s| s.replace("ts = 0.001", "ts = -0.001")),
            vec!["ts.toml", "simulation.ts", "-0.001", "> 0"],
        ),
        (
            "order.toml",
            paper_toml_with(|s| s.replace("order = 3", "order = 0")),
            vec!["order.toml", "plant.order", "1 ..= 8"],
        ),
        (
            "nan.toml",
            paper_toml_with(|s| s.replace("gamma = 15.0", "gamma = nan")),
            vec!["nan.toml", "controller.gamma", "NaN"],
        ),
        (
            "w0.toml",
            paper_toml_with(|s| s.replace(GAINS, "w0 = 0.0")),
            vec!["w0.toml", "controller.w0", "> 0"],
        ),
        (
            "deadzone.toml",
            paper_toml_with(|s| s.replace("left = -0.05", "left = 0.5")),
            vec![
                "deadzone.toml",
                "plant.dead_zone.left",
                "0.5",
                "<= plant.dead_zone.right",
            ],
        ),
        (
            "gains.toml",
            paper_toml_with(|s| s.replace(GAINS, "observer_gains = [400.0]")),
            vec!["gains.toml", "controller.observer_gains", "n + 1 = 4"],
        ),
        (
            "type.toml",
            paper_toml_with(|s| s.replace("k0 = 2.7", "k0 = \"big\"")),
            vec!["type.toml", "k0", "line"],
        ),
    ];
    for (name, text, needles) in cases {
        let tmp = tempfile::tempdir().unwrap();
        fs::write(tmp.path().join(name), text).unwrap();
        let o = madrc(&["simulate", name, "--out", "out"], tmp.path());
        let msg = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {msg}");
        for n in needles {
            assert!(msg.contains(n), "{name}: message lacks {n:?}:\n{msg}");
        }
        assert!(
            !msg.contains("panicked") && !msg.contains("RUST_BACKTRACE"),
            "{msg}"
        );
        assert!(
            !tmp.path().join("out").exists(),
            "{name}: output written for bad input"
        );
    }
    let tmp = tempfile::tempdir().unwrap();
    let o = madrc(&["simulate", "missing.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("missing.toml"));
}

/// A diverging run (the wrong sign of b, no valve limit) exits 1 naming the time, and leaves
/// earlier output untouched.
#[test]
fn divergence_exits_1_and_keeps_previous_output() {
    let tmp = tempfile::tempdir().unwrap();
    let ok = madrc(&["simulate", "--out", "out"], tmp.path());
    assert!(ok.status.success());
    let before = fs::read(tmp.path().join("out/summary.json")).unwrap();
    let text = paper_toml_with(|s| {
        s.replace("b_sign = 1.0", "b_sign = -1.0")
            .replace("u_max = 10.0\nu_min = -10.0\n", "")
    });
    fs::write(tmp.path().join("bad.toml"), text).unwrap();
    let o = madrc(&["simulate", "bad.toml", "--out", "out"], tmp.path());
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("diverged at t ="), "{}", stderr(&o));
    assert_eq!(
        fs::read(tmp.path().join("out/summary.json")).unwrap(),
        before
    );
}

/// Every scenario checked into `scenarios/` loads and validates.
#[test]
fn shipped_scenarios_are_valid() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let mut count = 0;
    for e in fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            madrc::scenario::Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
            count += 1;
        }
    }
    assert!(count >= 1);
}

/// `madrc analyze --json` carries the fields the issue names, with poles as [re, im] pairs.
#[test]
fn analyze_json_fields() {
    let tmp = tempfile::tempdir().unwrap();
    let scen = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper-uncertain.toml");
    let o = madrc(
        &["analyze", scen.to_str().unwrap(), "--json", "--out", "out"],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in [
        "observer_poles",
        "closed_loop_poles_continuous",
        "closed_loop_poles_sampled",
        "stable_continuous",
        "stable_sampled",
        "stable_b_range_continuous",
        "stable_b_range_sampled",
        "paper_polynomial_roots",
        "robust",
    ] {
        assert!(!v[k].is_null(), "missing {k}");
    }
    assert_eq!(
        v["closed_loop_poles_sampled"][0].as_array().unwrap().len(),
        2
    );
    assert_eq!(v["stable_b_range_sampled"].as_array().unwrap().len(), 2);
    // The numbers, against tools/eig_reference.py's mpmath spectral radius and the bisection.
    let rho = v["max_abs_sampled"].as_f64().unwrap();
    assert!((rho - 0.997016553343914).abs() < 1e-9, "max |z| = {rho}");
    let hi = v["stable_b_range_sampled"][1].as_f64().unwrap();
    assert!((hi - 279.9616).abs() < 1e-3, "b_hi = {hi}");
    assert_eq!(v["stable_b_range_sampled"][0].as_f64(), Some(0.0));
    let slowest = &v["closed_loop_poles_continuous"][0];
    assert!((slowest[0].as_f64().unwrap() + 2.9653260244846242).abs() < 1e-8);
    assert_eq!(v["robust"]["full_loop"]["stable_sampled"], false);
    for f in [
        "analysis.json",
        "bode.svg",
        "bode.png",
        "stability_b_k0.svg",
        "stability_b_w0.png",
    ] {
        assert!(tmp.path().join("out").join(f).exists(), "{f}");
    }
}

/// `madrc design` prints every step and writes a controller section that a scenario accepts; bad
/// bounds exit 2 naming the field.
#[test]
fn design_writes_a_usable_controller_section() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(
        tmp.path().join("b.toml"),
        "order = 3\na_max = 17000.0\nb_min = 50.0\nb_sign = 1.0\nw0_factor = 1.5\nl0 = 1.2\ngamma = 5.0\n",
    )
    .unwrap();
    let o = madrc(
        &["design", "--bounds", "b.toml", "--out", "ctrl.toml"],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    for step in ["w_c", "w0", "K0", "beta", "[controller]"] {
        assert!(out.contains(step), "{step} missing:\n{out}");
    }
    let section = fs::read_to_string(tmp.path().join("ctrl.toml")).unwrap();
    let base = madrc::scenario::Scenario::paper().to_toml();
    let start = base.find("[controller]").unwrap();
    let end = start + base[start..].find("\n[reference]").unwrap();
    let scenario = format!("{}{}\n{}", &base[..start], section, &base[end..]);
    let s = madrc::scenario::Scenario::from_toml(&scenario, "spliced").unwrap();
    assert_eq!(s.controller.w0, Some(1.5 * 5.0 * 5.0));
    s.build().unwrap();

    fs::write(
        tmp.path().join("bad.toml"),
        "order = 3\na_max = 17000.0\nb_min = -1.0\nb_sign = 1.0\n",
    )
    .unwrap();
    let o = madrc(&["design", "--bounds", "bad.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("bad.toml") && stderr(&o).contains("b_min"));
}

/// A closed stdout pipe (`madrc scenario show | head -0`) is not an error: exit 0, nothing on stderr.
#[test]
fn closed_stdout_is_not_an_error() {
    use std::process::Stdio;
    for args in [
        &["scenario", "show"][..],
        &["design", "--bounds", "b.toml", "--json"][..],
    ] {
        let tmp = tempfile::tempdir().unwrap();
        fs::write(
            tmp.path().join("b.toml"),
            "order = 3\na_max = 17000.0\nb_min = 50.0\nb_sign = 1.0\n",
        )
        .unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_madrc"))
            .args(args)
            .current_dir(tmp.path())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            out.stderr.is_empty(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// `madrc analyze` of a LADRC scenario: its own loop's analysis in `analysis.json` (family, gains,
/// sampled poles and their radius, the stable range of b, margins, the box), exit code 0.
#[test]
fn analyze_of_a_ladrc_scenario() {
    let tmp = tempfile::tempdir().unwrap();
    let text = madrc::scenario::Scenario::paper().to_toml();
    let a = text.find("[controller]").unwrap();
    let b = text[a..].find("\n[").map(|i| a + i).unwrap();
    let scen = format!(
        "{}[controller]\nfamily = \"ladrc\"\nwc = 15.0\nwo = 150.0\nb0 = 100.0\nu_max = 10.0\nu_min = -10.0\n{}",
        &text[..a],
        &text[b..]
    );
    fs::write(tmp.path().join("l.toml"), scen).unwrap();
    let o = madrc(&["analyze", "l.toml", "--json", "--out", "out"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["family"], "ladrc");
    assert_eq!(v["gains"][2][1].as_f64(), Some(100.0));
    let poles = v["closed_loop_poles_sampled"].as_array().unwrap();
    let radius = poles
        .iter()
        .map(|p| p[0].as_f64().unwrap().hypot(p[1].as_f64().unwrap()))
        .fold(0.0, f64::max);
    let max_abs = v["max_abs_sampled"].as_f64().unwrap();
    assert!(
        (max_abs - radius).abs() <= 1e-15 * radius,
        "{max_abs} {radius}"
    );
    assert!(radius < 1.0 && v["stable_sampled"] == true);
    let [lo, hi] = [0, 1].map(|i| v["stable_b_range_sampled"][i].as_f64().unwrap());
    let b0 = v["plant_b"].as_f64().unwrap();
    assert!(lo < b0 && b0 < hi);
    assert!(v["margins"]["gain_margin"].is_array());
    let saved: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(tmp.path().join("out/analysis.json")).unwrap())
            .unwrap();
    assert_eq!(saved, v);
    let text = madrc(&["analyze", "l.toml", "--out", "out2"], tmp.path());
    assert!(String::from_utf8_lossy(&text.stdout).contains("ladrc (w_c [rad/s] = 15"));
}

/// `madrc certify`: exit 0 with a certificate that `--check` accepts; exit 2 naming
/// `[uncertainty]` for a scenario without a box; exit 1 for the built-in paper box (the paper's
/// gains are unstable at a corner); `--check` of a damaged file is exit 1; `--ms` bounds Ms.
#[test]
fn certify_exit_codes_and_the_check() {
    let tmp = tempfile::tempdir().unwrap();
    let text = fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper-uncertain.toml"),
    )
    .unwrap();
    let a = text.find("[controller]").unwrap();
    let b = a + text[a..].find("\n\n").unwrap();
    let s = format!(
        "{}[controller]\ngamma = 84.1\nk0 = 0.412\nb_sign = 1.0\nw0 = 600.0\n{}",
        &text[..a],
        &text[b..]
    );
    fs::write(tmp.path().join("s.toml"), s).unwrap();
    let o = madrc(
        &[
            "certify",
            "s.toml",
            "--json",
            "--out",
            "c",
            "--margin-steps",
            "0",
            "--ms",
            "--max-boxes",
            "100000",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["verdict"], "certified");
    // This design sits at the edge of stability (radius 0.9988): a large Ms, bounded above.
    let (ms, found) = (
        r["ms"]["bound"].as_f64().unwrap(),
        r["ms"]["found"].as_f64().unwrap(),
    );
    assert!(
        found > 10.0 && ms >= found && ms <= 2.0 * found * (1.0 + 1e-12),
        "{ms} {found}"
    );
    assert!(r["worst_radius_bound"].as_f64().unwrap() < 1.0);
    assert!(r["counterexample"].is_null());
    assert_eq!(r["margin"]["lower"], 1.0);
    let o = madrc(&["certify", "--check", "c/certificate.json"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("VALID certified"));

    let o = madrc(
        &["certify", "../../scenarios/paper.toml"],
        Path::new(env!("CARGO_MANIFEST_DIR")),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("[uncertainty]"), "{}", stderr(&o));

    let o = madrc(
        &["certify", "--json", "--out", "p", "--margin-steps", "0"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(1));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["verdict"], "counterexample");
    assert!(r["counterexample"]["spectral_radius"].as_f64().unwrap() > 1.0);

    let mut c: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(tmp.path().join("c/certificate.json")).unwrap())
            .unwrap();
    c["bounds"][3][1] = 400.0.into();
    fs::write(tmp.path().join("bad.json"), c.to_string()).unwrap();
    let o = madrc(&["certify", "--check", "bad.json"], tmp.path());
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("INVALID"), "{}", stderr(&o));
}
