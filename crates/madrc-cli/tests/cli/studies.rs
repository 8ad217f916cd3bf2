//! The studies: Monte Carlo, tolerances, sweeps, compare and compare --tune, interrupts.

use crate::*;
use std::fs;
use std::path::Path;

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

/// A tolerance the integrator cannot meet (1e-14 m, below rounding) still runs, exit 0, and
/// says so: a warning on stderr naming the scenario and the estimate, `tolerance_met = false` in
/// `simulate`'s summary.json, and the runs that missed it in `montecarlo`'s. At the scenario's
/// own tolerance neither warns.
#[test]
fn a_missed_tolerance_is_reported() {
    let tmp = tempfile::tempdir().unwrap();
    // ETD2RK, whose rounding floor on these 2 s lies above 1e-14 m.
    let text = madrc::scenario::Scenario::paper()
        .to_toml()
        .replace("duration = 60.0", "duration = 2.0")
        .replace("integrator = \"rk4\"", "integrator = \"exponential\"");
    assert!(text.contains("integrator = \"exponential\""));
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
        e.contains("warning: tight.toml") && e.contains("the accuracy asked, 1e-14 m"),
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
