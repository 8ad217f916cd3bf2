//! Reliability: one test per failure class of the bad-input battery. Every command runs under a
//! timeout (a hang fails the test instead of stalling it).

use std::fs;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const TIMEOUT: Duration = Duration::from_secs(60);

fn spawn(args: &[&str], dir: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_madrc"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the madrc binary runs")
}

/// Runs with a timeout; panics (after killing it) when the command does not return in time.
fn madrc(args: &[&str], dir: &Path) -> Output {
    let mut child = spawn(args, dir);
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > TIMEOUT {
            let _ = child.kill();
            panic!("madrc {args:?} did not return within {TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn paper_with(dir: &Path, name: &str, edit: impl Fn(String) -> String) -> String {
    let text = edit(madrc::scenario::Scenario::paper().to_toml());
    fs::write(dir.join(name), text).unwrap();
    name.to_string()
}

fn short(text: String) -> String {
    text.replace("duration = 60.0", "duration = 1.0")
}

fn tmp_files(dir: &Path) -> Vec<String> {
    fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(".madrc-tmp"))
                .collect()
        })
        .unwrap_or_default()
}

/// Class 1: design coefficients that overflow (huge gamma, huge w0) are refused with exit 2 by
/// every command, naming the field; they used to spin forever.
#[test]
fn overflowing_designs_are_refused_not_run() {
    let tmp = tempfile::tempdir().unwrap();
    let g = paper_with(tmp.path(), "g.toml", |t| {
        short(t).replace("gamma = 15.0", "gamma = 1e102")
    });
    let w = paper_with(tmp.path(), "w.toml", |t| {
        let mut s = String::new();
        for line in short(t).lines() {
            if line.starts_with("observer_gains") {
                s.push_str("w0 = 1e80\n");
            } else {
                s.push_str(line);
                s.push('\n');
            }
        }
        s
    });
    for (file, field) in [(&g, "controller.gamma"), (&w, "controller.w0")] {
        for cmd in ["simulate", "analyze", "compare"] {
            let o = madrc(&[cmd, file, "--out", "o"], tmp.path());
            assert_eq!(o.status.code(), Some(2), "{cmd} {file}: {}", stderr(&o));
            assert!(stderr(&o).contains(field), "{cmd}: {}", stderr(&o));
        }
    }
    let p = paper_with(tmp.path(), "p.toml", short);
    let o = madrc(
        &["sweep", &p, "--param", "w0=1e79:1e80:2:log", "--out", "o"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("controller.w0"), "{}", stderr(&o));
}

/// Class 2: sizes that cannot fit are refused before anything is allocated.
#[test]
fn huge_counts_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    for runs in ["18446744073709551615", "100000000", "-1", "1e12"] {
        let o = madrc(&["montecarlo", "--runs", runs, "--out", "o"], tmp.path());
        assert_eq!(o.status.code(), Some(2), "--runs {runs}: {}", stderr(&o));
        assert!(stderr(&o).contains("--runs"), "{}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    }
}

/// Class 3: --jobs far above the core count is capped (said on stderr) and the run finishes.
#[test]
fn jobs_are_capped() {
    let tmp = tempfile::tempdir().unwrap();
    let s = paper_with(tmp.path(), "u.toml", |_| {
        madrc::scenario::Scenario::paper_uncertain()
            .to_toml()
            .replace("duration = 60.0", "duration = 0.5")
    });
    let o = madrc(
        &[
            "montecarlo",
            &s,
            "--runs",
            "16",
            "--jobs",
            "100000",
            "--out",
            "o",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("capped"), "{}", stderr(&o));
}

/// Class 4 and 5: Algorithm 1 with gains that overflow is exit 2; `--out` receives the design the
/// report recommends: the practical one with --practical, or nothing (exit 1) when none exists.
#[test]
fn design_is_finite_and_the_file_is_the_recommended_one() {
    let tmp = tempfile::tempdir().unwrap();
    let bounds = fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/bounds/paper-eha.toml"),
    )
    .unwrap();
    fs::write(tmp.path().join("b.toml"), &bounds).unwrap();
    fs::write(
        tmp.path().join("nan.toml"),
        bounds.replace("h_rate_max = 0.0", "h_rate_max = 1e200"),
    )
    .unwrap();
    let o = madrc(
        &["design", "--bounds", "nan.toml", "--out", "c.toml"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`h_rate_max` = 1e200"),
        "{}",
        stderr(&o)
    );
    assert!(!tmp.path().join("c.toml").exists());
    // With --practical the file is the practical design of the report.
    let o = madrc(
        &[
            "design",
            "--bounds",
            "b.toml",
            "--practical",
            "--json",
            "--out",
            "c.toml",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let want = v["practical_controller_toml"].as_str().unwrap();
    assert_eq!(fs::read_to_string(tmp.path().join("c.toml")).unwrap(), want);
    assert_ne!(want, v["algorithm1_controller_toml"].as_str().unwrap());
    // No practical design at Ts = 0.2 s: exit 1, no file.
    let slow = paper_with(tmp.path(), "slow.toml", |t| {
        t.replace("ts = 0.001", "ts = 0.2")
            .replace("duration = 60.0", "duration = 20.0")
    });
    let o = madrc(
        &[
            "design",
            "--bounds",
            "b.toml",
            "--practical",
            "--scenario",
            &slow,
            "--out",
            "d.toml",
        ],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("no file written"), "{}", stderr(&o));
    assert!(!tmp.path().join("d.toml").exists());
}

/// Class 6: a directory holds the files of one run. A later analyze without eq. (56) (its
/// simulation diverged) removes the earlier eq56 plots; a failed simulate replaces nothing; SIGINT
/// during writing leaves no staging file.
#[test]
fn outputs_are_never_mixed_or_left_half_written() {
    let tmp = tempfile::tempdir().unwrap();
    let p = paper_with(tmp.path(), "p.toml", short);
    let o = madrc(&["analyze", &p, "--out", "o"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(tmp.path().join("o/eq56.svg").exists());
    // The same loop, but the simulation leaves the divergence bound at once.
    let d = paper_with(tmp.path(), "d.toml", |t| {
        short(t).replace("divergence_bound = 1.0", "divergence_bound = 1e-9")
    });
    let o = madrc(&["analyze", &d, "--out", "o"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !tmp.path().join("o/eq56.svg").exists(),
        "stale eq56.svg left"
    );
    assert!(!tmp.path().join("o/eq56.png").exists());
    // A failed simulate keeps the earlier trajectory.
    let o = madrc(&["simulate", &p, "--out", "s"], tmp.path());
    assert!(o.status.success());
    let before = fs::read(tmp.path().join("s/trajectory.csv")).unwrap();
    let o = madrc(&["simulate", &d, "--out", "s"], tmp.path());
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(
        fs::read(tmp.path().join("s/trajectory.csv")).unwrap(),
        before
    );
    assert!(tmp_files(&tmp.path().join("s")).is_empty());
    // SIGINT while the staged files are being written: they are removed, exit 130.
    let long = paper_with(tmp.path(), "long.toml", |t| {
        t.replace("duration = 60.0", "duration = 2000.0")
    });
    let mut child = spawn(&["simulate", &long, "--out", "l"], tmp.path());
    let dir = tmp.path().join("l");
    let start = Instant::now();
    while tmp_files(&dir).is_empty() && child.try_wait().unwrap().is_none() {
        assert!(start.elapsed() < TIMEOUT, "no staging file appeared");
        std::thread::sleep(Duration::from_millis(2));
    }
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(tmp_files(&dir).is_empty(), "left: {:?}", tmp_files(&dir));
    assert!(!dir.join("trajectory.csv").exists());
}

/// Class 7: sweep points pass the scenario validation a file gets; the same --param twice is
/// refused.
#[test]
fn sweep_points_are_validated_like_files() {
    let tmp = tempfile::tempdir().unwrap();
    let p = paper_with(tmp.path(), "p.toml", short);
    for (param, field) in [
        ("noise_std=-1e-6:1e-6:3", "measurement.noise_std"),
        ("b=-100:100:3", "plant.eha.valve_gain"),
        ("dead_zone=-0.1:0.1:3", "plant.dead_zone.left"),
    ] {
        let o = madrc(&["sweep", &p, "--param", param, "--out", "o"], tmp.path());
        assert_eq!(o.status.code(), Some(2), "{param}: {}", stderr(&o));
        assert!(stderr(&o).contains(field), "{param}: {}", stderr(&o));
    }
    let o = madrc(
        &[
            "sweep", &p, "--param", "k0=1:2:2", "--param", "k0=3:4:2", "--out", "o",
        ],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("twice"), "{}", stderr(&o));
}

/// Class 8: Ctrl-C stops a Monte Carlo within about a second, keeping what finished.
#[test]
fn interrupt_is_prompt() {
    let tmp = tempfile::tempdir().unwrap();
    let s = paper_with(tmp.path(), "u.toml", |_| {
        madrc::scenario::Scenario::paper_uncertain().to_toml()
    });
    let child = spawn(
        &["montecarlo", &s, "--runs", "100000", "--out", "o"],
        tmp.path(),
    );
    std::thread::sleep(Duration::from_millis(2500));
    let sent = Instant::now();
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let out = child.wait_with_output().unwrap();
    let took = sent.elapsed();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Half-second chunks, then writing the finished runs.
    assert!(took < Duration::from_secs(4), "stopped after {took:?}");
    assert!(tmp.path().join("o/runs.csv").exists());
}

/// Class 9: when every run diverges, Monte Carlo and sweep exit 1 with a message.
#[test]
fn all_diverged_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let d = paper_with(tmp.path(), "d.toml", |_| {
        short(madrc::scenario::Scenario::paper_uncertain().to_toml())
            .replace("divergence_bound = 1.0", "divergence_bound = 1e-9")
    });
    let o = madrc(
        &["montecarlo", &d, "--runs", "16", "--out", "o"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("every one of the 16 runs diverged"),
        "{}",
        stderr(&o)
    );
    let o = madrc(
        &["sweep", &d, "--param", "k0=1:3:3", "--out", "s"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("every one of the 3 grid points"),
        "{}",
        stderr(&o)
    );
}

/// Class 10: analyze of an order-6 plant with uncertainty returns promptly: its nominal loop is
/// unstable, so the robust grid is skipped and only the vertices are checked.
#[test]
fn high_order_analysis_is_bounded() {
    let tmp = tempfile::tempdir().unwrap();
    let text = r#"
[plant]
order = 6
a = [1.0, 6.0, 15.0, 20.0, 15.0, 6.0]
b = 2.0
b_law = "constant"
[controller]
gamma = 3.0
k0 = 0.5
b_sign = 1.0
w0 = 40.0
[reference]
kind = "sine"
amplitude = 0.01
frequency = 0.5
[simulation]
ts = 0.001
duration = 1.0
[uncertainty]
a = [{ lo = 0.8, hi = 1.2 }, { lo = 5.0, hi = 7.0 }, { lo = 14.0, hi = 16.0 }, { lo = 19.0, hi = 21.0 }, { lo = 14.0, hi = 16.0 }, { lo = 5.0, hi = 7.0 }]
b = { lo = 1.0, hi = 3.0 }
"#;
    fs::write(tmp.path().join("six.toml"), text).unwrap();
    let start = Instant::now();
    let o = madrc(&["analyze", "six.toml", "--json", "--out", "o"], tmp.path());
    assert!(
        o.status.code() == Some(0) || o.status.code() == Some(1),
        "{}",
        stderr(&o)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // This loop is unstable at its nominal plant, so the grid is skipped: the 2^7 vertices only.
    // (The grid's bound itself is `report::grid_per_axis`, unit-tested.)
    assert_eq!(v["stable_sampled"], false);
    let checked = v["robust"]["full_loop"]["points_checked"].as_u64().unwrap();
    assert_eq!(checked, 128, "{checked} points");
    assert!(start.elapsed() < TIMEOUT);
}

/// Unclear messages: an unusable --out is exit 2 naming the path, before any computing.
#[test]
fn unusable_out_is_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("file"), "x").unwrap();
    for cmd in ["simulate", "analyze", "compare", "sweep"] {
        let mut args = vec![cmd, "--out", "file"];
        if cmd == "sweep" {
            args.extend(["--param", "k0=1:2:2"]);
        }
        let start = Instant::now();
        let o = madrc(&args, tmp.path());
        assert_eq!(o.status.code(), Some(2), "{cmd}: {}", stderr(&o));
        assert!(stderr(&o).contains("--out `file`"), "{cmd}: {}", stderr(&o));
        assert!(!stderr(&o).contains(".madrc-tmp"), "{}", stderr(&o));
        assert!(
            start.elapsed() < Duration::from_secs(2),
            "{cmd} computed first"
        );
    }
}

/// `--help` lists every accepted name: sweep's parameters (eha.FIELD included) and metrics.
#[test]
fn help_lists_every_accepted_name() {
    let tmp = tempfile::tempdir().unwrap();
    let o = madrc(&["sweep", "--help"], tmp.path());
    let help = String::from_utf8_lossy(&o.stdout).replace('\n', " ");
    for name in madrc::study::sweep::METRICS.split(", ") {
        assert!(help.contains(name), "metric {name} missing");
    }
    for (field, _) in madrc::model::plant::EhaPhysical::FIELDS {
        assert!(help.contains(field), "eha.{field} missing");
    }
    for name in ["k0", "gamma", "w0", "dead_zone", "noise_std", "eha.FIELD"] {
        assert!(help.contains(name), "{name} missing");
    }
}

/// A Monte Carlo of a scenario without `[uncertainty]` warns that every run is identical.
#[test]
fn identical_runs_are_warned_of() {
    let tmp = tempfile::tempdir().unwrap();
    let p = paper_with(tmp.path(), "p.toml", short);
    let o = madrc(&["montecarlo", &p, "--runs", "8", "--out", "o"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("every run will be identical"),
        "{}",
        stderr(&o)
    );
}

/// SIGTERM is handled as SIGINT (exit 130, nothing staged left), as docs/SCENARIOS.md says.
#[test]
fn sigterm_is_sigint() {
    let tmp = tempfile::tempdir().unwrap();
    let s = paper_with(tmp.path(), "long.toml", |t| {
        t.replace("duration = 60.0", "duration = 3000.0")
    });
    let child = spawn(&["simulate", &s, "--out", "o"], tmp.path());
    std::thread::sleep(Duration::from_millis(1500));
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let left = tmp_files(&tmp.path().join("o"));
    assert!(left.is_empty(), "staged files left: {left:?}");
}

/// Class: an existing `--out` of `design` or `fmu` that is not a regular file (a folder, a link,
/// a pipe: here a FIFO, as a device would be) is refused, not replaced.
#[test]
fn a_non_regular_out_is_never_replaced() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    fs::create_dir(d.join("folder")).unwrap();
    fs::write(d.join("target.txt"), "keep").unwrap();
    std::os::unix::fs::symlink(d.join("target.txt"), d.join("link")).unwrap();
    assert!(Command::new("mkfifo")
        .arg(d.join("fifo"))
        .status()
        .unwrap()
        .success());
    fs::write(
        d.join("b.toml"),
        "order = 3\na_max = 17000.0\nb_min = 50.0\nb_sign = 1.0\nw0_factor = 1.5\nl0 = 1.2\ngamma = 5.0\n",
    )
    .unwrap();
    for (out, kind) in [
        ("folder", "a folder"),
        ("link", "a symbolic link"),
        ("fifo", "a device, pipe or socket"),
    ] {
        for args in [
            vec!["design", "--bounds", "b.toml", "--out", out],
            vec!["fmu", "--out", out],
            vec!["fmu", "--plant", "--out", out],
        ] {
            let o = madrc(&args, d);
            assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
            let e = stderr(&o);
            assert!(
                e.contains(kind) || (out == "folder" && e.contains("is a directory")),
                "{args:?}: {e}"
            );
        }
    }
    use std::os::unix::fs::FileTypeExt;
    assert!(fs::symlink_metadata(d.join("fifo"))
        .unwrap()
        .file_type()
        .is_fifo());
    assert!(fs::symlink_metadata(d.join("link"))
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(fs::read_to_string(d.join("target.txt")).unwrap(), "keep");
}

/// Class: `compare` exits 1 when every candidate failed (it printed the table and exited 0).
#[test]
fn compare_with_every_candidate_failed_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let s = paper_with(tmp.path(), "d.toml", |t| {
        short(t).replace("divergence_bound = 1.0", "divergence_bound = 1e-12")
    });
    let o = madrc(&["compare", &s, "--out", "o"], tmp.path());
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("every one of the"), "{}", stderr(&o));
}

/// Class: a CSV larger than the disk is refused before the run, naming the fields and the flag;
/// `--record-every K` writes every K-th row (and the last) with the metrics of every sample.
#[test]
fn outputs_larger_than_the_disk_are_refused_and_can_be_thinned() {
    let tmp = tempfile::tempdir().unwrap();
    let s = paper_with(tmp.path(), "huge.toml", |t| {
        t.replace("duration = 60.0", "duration = 999000.0")
    });
    // 1e9 rows, about 220 GB: more than any disk of the test machines has free, and far more
    // than the memory file system (/dev/shm, half the RAM) the output is asked for on.
    let shm = format!("/dev/shm/madrc-test-{}", std::process::id());
    let t = Instant::now();
    let o = madrc(&["simulate", &s, "--out", &shm], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("simulation.duration") && e.contains("GB free") && e.contains("--record-every"),
        "{e}"
    );
    assert!(t.elapsed() < Duration::from_secs(10));
    assert!(!Path::new(&shm).exists() || tmp_files(Path::new(&shm)).is_empty());
    let _ = fs::remove_dir_all(&shm);
    let all = madrc(&["simulate", "--out", "all"], tmp.path());
    assert!(all.status.success());
    let thin = madrc(
        &["simulate", "--out", "thin", "--record-every", "10"],
        tmp.path(),
    );
    assert!(thin.status.success(), "{}", stderr(&thin));
    let rows = |d: &str| {
        fs::read_to_string(tmp.path().join(d).join("trajectory.csv"))
            .unwrap()
            .lines()
            .count()
    };
    assert_eq!(rows("all"), 60_001);
    // 6000 rows at k = 0, 10, .., 59 990, the last sample (k = 59 999) and the header.
    assert_eq!(rows("thin"), 6_002);
    let metrics = |d: &str| {
        let v: serde_json::Value =
            serde_json::from_slice(&fs::read(tmp.path().join(d).join("summary.json")).unwrap())
                .unwrap();
        v["metrics"].clone()
    };
    assert_eq!(metrics("all"), metrics("thin"));
    let bad = madrc(
        &["simulate", "--out", "x", "--record-every", "0"],
        tmp.path(),
    );
    assert_eq!(bad.status.code(), Some(2));
}

/// Class: the tuner's horizon is bounded by what a run can do (1e308 was accepted and ran on).
#[test]
fn the_tuners_horizon_is_bounded() {
    let tmp = tempfile::tempdir().unwrap();
    let o = madrc(
        &["compare", "--tune", "--horizon", "1e308", "--out", "o"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--horizon"), "{}", stderr(&o));
}

/// Class: messages are short and name the right field: a TOML error does not echo a 400 KB
/// line, and a tiny `ts` is blamed on `simulation.ts`, not on the duration.
#[test]
fn messages_are_bounded_and_name_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(
        tmp.path().join("long.toml"),
        format!("[plant]\norder = 3\nb = {}\u{1b}[2J\n", "x".repeat(400_000)),
    )
    .unwrap();
    let o = madrc(&["simulate", "long.toml", "--out", "o"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.len() < 1000, "{} bytes of stderr", e.len());
    assert!(!e.contains('\u{1b}'));
    let s = paper_with(tmp.path(), "tiny.toml", |t| {
        t.replace("ts = 0.001", "ts = 1e-300")
    });
    let o = madrc(&["simulate", &s, "--out", "o"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("simulation.ts"), "{}", stderr(&o));
}
