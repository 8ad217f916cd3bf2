//! The `madrc` executable: outputs, round trip of the built-in scenario, exit codes and messages.

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

fn madrc(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_madrc"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the madrc binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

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

fn paper_toml_with(edit: impl Fn(&str) -> String) -> String {
    edit(&madrc::scenario::Scenario::paper().to_toml())
}

const GAINS: &str = "observer_gains = [400.0, 60000.0, 4000000.0, 100000000.0]";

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

fn short_uncertain(dir: &Path) -> String {
    let text = madrc::scenario::Scenario::paper_uncertain()
        .to_toml()
        .replace("duration = 60.0", "duration = 2.0");
    fs::write(dir.join("u.toml"), text).unwrap();
    "u.toml".into()
}

/// `madrc montecarlo` writes runs.csv (one row per run), summary.json with percentiles, and the
/// two plots; the same seed gives the same files with 1 and 2 jobs.
#[test]
fn montecarlo_outputs_and_reproducibility() {
    let tmp = tempfile::tempdir().unwrap();
    let s = short_uncertain(tmp.path());
    for (jobs, out) in [("1", "a"), ("2", "b")] {
        let o = madrc(
            &[
                "montecarlo",
                &s,
                "--runs",
                "24",
                "--seed",
                "9",
                "--jobs",
                jobs,
                "--out",
                out,
            ],
            tmp.path(),
        );
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let a = fs::read_to_string(tmp.path().join("a/runs.csv")).unwrap();
    assert_eq!(
        a,
        fs::read_to_string(tmp.path().join("b/runs.csv")).unwrap()
    );
    assert_eq!(a.lines().count(), 25);
    assert!(
        a.starts_with("run [-],a0 [1/s^3],a1 [1/s^2],a2 [1/s],b [m/(s^3 V)],dead_zone_left [V]"),
        "{}",
        a.lines().next().unwrap()
    );
    assert!(a
        .lines()
        .next()
        .unwrap()
        .contains(",x0_1 [m/s],x0_2 [m/s^2],rms_error [m],"));
    let v = summary(&tmp.path().join("a"));
    assert_eq!(v["runs"], 24);
    assert_eq!(v["diverged"], 0);
    for k in ["rms_error", "max_abs_error"] {
        for p in ["p5", "p50", "p95", "max"] {
            assert!(v[k][p].as_f64().unwrap() > 0.0, "{k}.{p}");
        }
        assert!(v[k]["p5"].as_f64() <= v[k]["p95"].as_f64());
    }
    for f in ["rms_error_distribution.svg", "error_envelope.png"] {
        assert!(tmp.path().join("a").join(f).exists(), "{f}");
    }
    let o = madrc(&["montecarlo", &s, "--runs", "0"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
}

/// `text` with its `[simulation] tolerance` line set to `value` [m].
fn with_tolerance(text: &str, value: &str) -> String {
    let out: String = text
        .lines()
        .map(|l| {
            if l.starts_with("tolerance =") {
                format!("tolerance = {value}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    assert_ne!(out, text, "a tolerance line to replace");
    out
}

/// A tolerance the integrator cannot meet (1e-14 m, below rounding) still runs, exit 0, and
/// says so: a warning on stderr naming the scenario and the estimate, `tolerance_met = false` in
/// `simulate`'s summary.json, and the runs that missed it in `montecarlo`'s. At the scenario's
/// own tolerance neither warns.
#[test]
fn a_missed_tolerance_is_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let text = madrc::scenario::Scenario::paper()
        .to_toml()
        .replace("duration = 60.0", "duration = 2.0");
    fs::write(tmp.path().join("ok.toml"), &text).unwrap();
    fs::write(
        tmp.path().join("tight.toml"),
        with_tolerance(&text, "1e-14"),
    )
    .unwrap();
    let o = madrc(&["simulate", "ok.toml", "--out", "a"], tmp.path());
    assert!(
        o.status.success() && !stderr(&o).contains("warning"),
        "{}",
        stderr(&o)
    );
    assert_eq!(summary(&tmp.path().join("a"))["tolerance_met"], true);
    let o = madrc(&["simulate", "tight.toml", "--out", "b"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("warning: tight.toml") && e.contains("tolerance = 1e-14 m was not met"),
        "{e}"
    );
    let v = summary(&tmp.path().join("b"));
    assert_eq!(v["tolerance_met"], false);
    assert!(v["integrator"]["error_estimate"].as_f64().unwrap() > 1e-14);
    assert_eq!(v["integrator"]["tolerance"], 1e-14);
    assert_eq!(v["units"]["integrator"]["tolerance"], "m");

    let s = short_uncertain(tmp.path());
    let u = fs::read_to_string(tmp.path().join(&s)).unwrap();
    // With ETD2RK: ETD3RK's estimates on these 2 s are below 1e-14 m.
    let etd2 = u.replace(
        "integrator = \"exponential3\"",
        "integrator = \"exponential\"",
    );
    assert_ne!(etd2, u);
    fs::write(
        tmp.path().join("tight_u.toml"),
        with_tolerance(&etd2, "1e-14"),
    )
    .unwrap();
    let o = madrc(&["montecarlo", &s, "--runs", "8", "--out", "c"], tmp.path());
    assert!(
        o.status.success() && !stderr(&o).contains("warning"),
        "{}",
        stderr(&o)
    );
    assert_eq!(summary(&tmp.path().join("c"))["over_tolerance"], 0);
    let o = madrc(
        &["montecarlo", "tight_u.toml", "--runs", "8", "--out", "d"],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("runs did not meet [simulation] tolerance = 1e-14 m"),
        "{}",
        stderr(&o)
    );
    let v = summary(&tmp.path().join("d"));
    let over = v["over_tolerance"].as_u64().unwrap();
    assert!((1..=8).contains(&over), "{v}");
    assert!(v["error_estimate_max"].as_f64().unwrap() > 1e-14);
    // runs.csv names them: as many rows above the tolerance.
    let csv = fs::read_to_string(tmp.path().join("d/runs.csv")).unwrap();
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = head
        .iter()
        .position(|c| *c == "error_estimate [m]")
        .unwrap();
    let above = csv
        .lines()
        .skip(1)
        .filter(|r| r.split(',').nth(col).unwrap().parse::<f64>().unwrap() > 1e-14)
        .count();
    assert_eq!(above as u64, over);
}

/// `madrc sweep` over one and two parameters writes the grid as CSV; a bad --param is refused.
#[test]
fn sweep_one_and_two_parameters() {
    let tmp = tempfile::tempdir().unwrap();
    let s = short_uncertain(tmp.path());
    let o = madrc(
        &["sweep", &s, "--param", "k0=1:4:4", "--out", "one"],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = fs::read_to_string(tmp.path().join("one/sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
    assert!(csv.starts_with("k0 [V/m],rms_error [m],failure"), "{csv}");
    let o = madrc(
        &[
            "sweep",
            &s,
            "--param",
            "b=50:400:3:log",
            "--param",
            "w0=50:400:3:log",
            "--metric",
            "max_abs_error",
            "--out",
            "two",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        fs::read_to_string(tmp.path().join("two/sweep.csv"))
            .unwrap()
            .lines()
            .count(),
        10
    );
    assert!(tmp.path().join("two/sweep.png").exists());
    assert!(fs::read_to_string(tmp.path().join("two/sweep.csv"))
        .unwrap()
        .starts_with("b [m/(s^3 V)],w0 [rad/s],max_abs_error [m],failure"));
    // A physical parameter of the [plant.eha] table.
    let o = madrc(
        &[
            "sweep",
            &s,
            "--param",
            "eha.mass=200:300:2",
            "--out",
            "mass",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = fs::read_to_string(tmp.path().join("mass/sweep.csv")).unwrap();
    assert!(
        csv.starts_with("eha.mass [kg],rms_error [m],failure"),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), 3);
    // A grid through zero gets a heatmap on linear axes.
    let o = madrc(
        &[
            "sweep",
            &s,
            "--param",
            "dead_zone=0:0.1:2",
            "--param",
            "k0=1:3:2",
            "--out",
            "zero",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(tmp.path().join("zero/sweep.png").exists());
    assert!(tmp.path().join("zero/sweep.svg").exists());
    let o = madrc(
        &[
            "sweep",
            &s,
            "--param",
            "eha.mass=200:300:2",
            "--param",
            "b=50:100:2",
        ],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not both"), "{}", stderr(&o));
    let o = madrc(&["sweep", &s, "--param", "eha.mass=-1:300:2"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("eha.mass"), "{}", stderr(&o));
    let o = madrc(&["sweep", &s, "--param", "zeta=1:2:3"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("zeta"));
    let o = madrc(&["sweep", &s, "--param", "k0=1:2"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
}

/// `madrc compare` runs the seven controllers and writes the table, the b sweep and the plots.
#[test]
fn compare_writes_table_and_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    let text = madrc::scenario::Scenario::paper()
        .to_toml()
        .replace("duration = 60.0", "duration = 3.0");
    fs::write(tmp.path().join("p.toml"), text).unwrap();
    let o = madrc(&["compare", "p.toml", "--json", "--out", "out"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 7);
    assert_eq!(rows[0]["controller"], "modified ADRC");
    assert!(rows
        .iter()
        .all(|r| r["metrics"]["rms_error"].as_f64().is_some()));
    assert_eq!(v["b_sweep"]["b"].as_array().unwrap().len(), 21);
    for f in [
        "compare.csv",
        "compare.json",
        "b_sweep.csv",
        "errors.svg",
        "b_sweep.png",
    ] {
        assert!(tmp.path().join("out").join(f).exists(), "{f}");
    }
    let csv = fs::read_to_string(tmp.path().join("out/compare.csv")).unwrap();
    assert_eq!(csv.lines().count(), 8);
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

/// Ctrl-C (SIGINT) stops a Monte Carlo cleanly: exit 1, and what finished is written, consistently.
#[test]
fn interrupt_keeps_finished_runs() {
    use std::process::Stdio;
    let tmp = tempfile::tempdir().unwrap();
    // Runs of the full 60 s: 20 000 runs of 2 s can end before the signal (about 0.7 s on two
    // cores), and the test would see no interruption.
    fs::write(
        tmp.path().join("u60.toml"),
        madrc::scenario::Scenario::paper_uncertain().to_toml(),
    )
    .unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_madrc"))
        .args(["montecarlo", "u60.toml", "--runs", "20000", "--out", "out"])
        .current_dir(tmp.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("interrupted"));
    let v = summary(&tmp.path().join("out"));
    assert_eq!(v["interrupted"], true);
    let runs = v["runs"].as_u64().unwrap() as usize;
    assert!(runs > 0 && runs < 20000, "{runs}");
    let csv = fs::read_to_string(tmp.path().join("out/runs.csv")).unwrap();
    assert_eq!(csv.lines().count(), runs + 1);
}

/// `compare --tune` on a short box scenario: the JSON's tuned rows match fair.csv, each tuned
/// family is robustly stable and no worse than its untuned start, the Pareto front's points obey
/// their limits, and the files are all there; bad tuner flags are refused with exit 2, naming
/// the flag, the value and what is allowed, and leave no output.
#[test]
fn compare_tune_writes_the_fair_comparison() {
    let tmp = tempfile::tempdir().unwrap();
    let text = fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper-fair.toml"),
    )
    .unwrap()
    .replace("duration = 60.0", "duration = 2.0");
    fs::write(tmp.path().join("f.toml"), text).unwrap();
    for (flag, value, allowed) in [
        ("--iterations", "0", "1 ..= 100000"),
        ("--horizon", "-1", "a finite number > 0"),
        ("--effort-limit", "inf", "a finite number > 0"),
        ("--pareto", "21", "0 ..= 20"),
        ("--ms-max", "1", "a finite number > 1"),
    ] {
        let o = madrc(
            &["compare", "f.toml", "--tune", flag, value, "--out", "bad"],
            tmp.path(),
        );
        assert_eq!(o.status.code(), Some(2), "{flag}");
        let e = stderr(&o);
        assert!(
            e.contains(&format!("{flag} = {value}")) && e.contains(allowed),
            "{e}"
        );
        assert!(!tmp.path().join("bad").join("fair.json").exists());
    }
    let o = madrc(
        &[
            "compare",
            "f.toml",
            "--tune",
            "--iterations",
            "8",
            "--restarts",
            "0",
            "--pareto",
            "1",
            "--runs",
            "4",
            "--json",
            "--out",
            "out",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let tuned = v["tuned"].as_array().unwrap();
    assert_eq!(tuned.len(), 3);
    let csv = fs::read_to_string(tmp.path().join("out/fair.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 4);
    for (t, line) in tuned.iter().zip(&lines[1..]) {
        let e = &t["evaluation"];
        let worst = e["worst_rms_error"].as_f64().unwrap();
        assert!(e["robustly_stable"].as_bool().unwrap(), "{t}");
        assert!(
            worst
                <= t["start_evaluation"]["worst_rms_error"]
                    .as_f64()
                    .unwrap_or(f64::INFINITY)
        );
        assert!(line.starts_with(
            t["family"]
                .as_str()
                .map(|f| match f {
                    "madrc" => "modified ADRC",
                    "ladrc" => "LADRC",
                    _ => "PID",
                })
                .unwrap()
        ));
        let cols: Vec<&str> = line.rsplit('"').next().unwrap().split(',').collect();
        // serde_json's default float parsing may be one ulp off the shortest round-trip text.
        let in_csv = cols[1].parse::<f64>().unwrap();
        assert!(
            (in_csv - worst).abs() <= 4.0 * f64::EPSILON * worst,
            "{line}"
        );
    }
    for front in v["pareto"].as_array().unwrap() {
        for p in front.as_array().unwrap().iter().skip(1) {
            let lim = p["sensor_u_limit"].as_f64().unwrap();
            assert!(p["sensor_u_rms"].as_f64().unwrap() <= lim * 1.001, "{p}");
        }
    }
    assert_eq!(v["monte_carlo"][0]["runs"], 4);
    for f in [
        "fair.json",
        "fair.csv",
        "fair_b_sweep.csv",
        "pareto.csv",
        "pareto.svg",
        "pareto.png",
        "fair_b_sweep.svg",
        "fair_b_sweep.png",
    ] {
        assert!(tmp.path().join("out").join(f).exists(), "{f}");
    }
}

/// The shipped valve-cylinder scenario, shortened to `seconds`, written into `dir`.
fn short_valve(dir: &Path, seconds: f64) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/valve-cylinder.toml");
    let text = fs::read_to_string(p)
        .unwrap()
        .replace("duration = 60.0", &format!("duration = {seconds:?}"));
    let f = dir.join("valve.toml");
    fs::write(&f, text).unwrap();
    f.display().to_string()
}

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
