//! `madrc identify` on records written as CSV: a plant with known parameters under a PRBS with
//! measurement noise (the JSON's intervals hold the truth, `--out` writes its files, the
//! identified sections load as a scenario), a closed-loop madrc trajectory, and refusals.

use crate::*;
use std::fs;

/// xorshift64*: a seeded stream for the PRBS and the noise (the test needs no rand).
struct Stream(u64);

impl Stream {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Approximately normal (Irwin-Hall of 12 uniforms), unit variance.
    fn normal(&mut self) -> f64 {
        (0..12).map(|_| self.next()).sum::<f64>() - 6.0
    }
}

fn record(a: &[f64], b: f64, ts: f64, len: usize, noise: f64, seed: u64) -> String {
    let mut s = Stream(seed);
    let mut u = Vec::with_capacity(len);
    let mut level = 1.0;
    while u.len() < len {
        if s.next() < 0.5 {
            level = -level;
        }
        u.extend(std::iter::repeat_n(level, 20));
    }
    u.truncate(len);
    let y = madrc::study::identify::simulate(a, b, ts, &u, 0.0);
    let mut csv = String::from("t [s],u [V],y [m]\n");
    for k in 0..len {
        csv += &format!("{},{},{}\n", k as f64 * ts, u[k], y[k] + noise * s.normal());
    }
    csv
}

#[test]
fn identify_recovers_a_known_plant_with_intervals_that_hold_it() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (a, b) = ([30.0, 8.0], 120.0);
    fs::write(d.join("log.csv"), record(&a, b, 2e-3, 8_000, 0.02, 11)).unwrap();
    let o = madrc(
        &[
            "identify", "log.csv", "--order", "2", "--json", "--out", "id",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let js: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let check = |e: &serde_json::Value, want: f64| {
        let (v, lo, hi) = (
            e["value"].as_f64().unwrap(),
            e["interval"][0].as_f64().unwrap(),
            e["interval"][1].as_f64().unwrap(),
        );
        assert!(
            lo <= want && want <= hi,
            "{want} outside [{lo}, {hi}] (estimate {v})"
        );
        assert!((v - want).abs() < 0.05 * want, "{v} vs {want}");
    };
    check(&js["a"][0], a[0]);
    check(&js["a"][1], a[1]);
    check(&js["b"], b);
    assert!(js["fit_percent"].as_f64().unwrap() > 90.0, "{js}");
    assert!(js["whiteness"]["pass"].is_boolean());
    for f in [
        "identified.toml",
        "fit.json",
        "fit.csv",
        "fit.svg",
        "fit.png",
    ] {
        assert!(d.join("id").join(f).exists(), "{f}");
    }
    // The sections make a scenario: the paper's with its plant replaced by them, under a PID,
    // and its box drives a Monte Carlo study.
    let sections = fs::read_to_string(d.join("id/identified.toml")).unwrap();
    let paper = madrc::scenario::Scenario::paper().to_toml();
    let i = paper.find("[reference]").unwrap();
    let (plant_part, box_part) = sections.split_at(sections.find("[[uncertainty.a]]").unwrap());
    let text = format!(
        "{plant_part}\n[controller]\nfamily = \"pid\"\nkp = 0.5\nki = 1.0\nkd = 0.01\nu_max = 10.0\n\n{}\n{box_part}",
        &paper[i..]
    )
    .replace("duration = 60.0", "duration = 5.0");
    fs::write(d.join("s.toml"), &text).unwrap();
    let o = madrc(&["montecarlo", "s.toml", "--runs", "20", "--out", "mc"], d);
    assert!(o.status.success(), "{}\n{text}", stderr(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("20 runs (0 diverged)"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // Text output: the estimates with units, the checks, the sections.
    let o = madrc(&["identify", "log.csv", "--order", "2"], d);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        out.contains("a_0") && out.contains("[1/s^2]") && out.contains("[m/(s^2 V)]"),
        "{out}"
    );
    assert!(
        out.contains("residual autocorrelation") && out.contains("[plant]"),
        "{out}"
    );
}

#[test]
fn identify_refusals_name_the_file_and_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    fs::write(
        d.join("uneven.csv"),
        "t [s],u [V],y [m]\n0,1,0\n0.1,1,0\n0.2,1,0\n0.4,1,0\n0.5,1,0\n",
    )
    .unwrap();
    let o = madrc(&["identify", "uneven.csv", "--order", "2"], d);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("uneven.csv line 5") && stderr(&o).contains("evenly sampled"),
        "{}",
        stderr(&o)
    );
    // A slow, smooth command: only the plant's static gain shows.
    let u: Vec<f64> = (0..10_000)
        .map(|k| 1.0 - (0.2 * k as f64 * 1e-3).cos())
        .collect();
    let y = madrc::study::identify::simulate(&[400.0, 30.0], 400.0, 1e-3, &u, 0.0);
    let mut noise = Stream(3);
    let slow: String = std::iter::once("t [s],u [V],y [m]\n".to_string())
        .chain((0..u.len()).map(|k| {
            format!(
                "{},{},{}\n",
                k as f64 * 1e-3,
                u[k],
                y[k] + 1e-3 * noise.normal()
            )
        }))
        .collect();
    fs::write(d.join("slow.csv"), slow).unwrap();
    let o = madrc(&["identify", "slow.csv", "--order", "2"], d);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(
        stderr(&o).contains("slow.csv: ") && stderr(&o).contains("excite"),
        "{}",
        stderr(&o)
    );
    let o = madrc(
        &["identify", "slow.csv", "--order", "2", "--widen", "0.5"],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--widen `0.5`"), "{}", stderr(&o));
    let o = madrc(
        &["identify", "slow.csv", "--order", "2", "--y-column", "pos"],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no column `pos`"), "{}", stderr(&o));
    assert!(!d.join("id").exists());
}

/// `madrc experiment` writes a plan that, played on a known plant, identifies it; its band comes
/// from the scenario's design; bad arguments are refused by name.
#[test]
fn experiment_plans_identify_the_plant() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let o = madrc(
        &[
            "experiment",
            "--kind",
            "chirp",
            "--amplitude",
            "2",
            "--out",
            "chirp.csv",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // The paper's design: gamma = 15 rad/s, w0 = 100 rad/s (its first ESO gain 400 = 4 w0).
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("over 1.5 to 200 rad/s"), "{out}");
    let o = madrc(
        &[
            "experiment",
            "--kind",
            "prbs",
            "--amplitude",
            "1",
            "--band",
            "1,60",
            "--duration",
            "20",
            "--out",
            "plan.csv",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let plan = fs::read_to_string(d.join("plan.csv")).unwrap();
    let mut lines = plan.lines();
    assert_eq!(lines.next(), Some("t [s],u [V]"));
    let u: Vec<f64> = lines
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(u.len(), 20_000);
    assert!(u.iter().all(|v| v.abs() == 1.0));
    let (a, b, ts) = ([400.0, 20.0], 900.0, 1e-3);
    let y = madrc::study::identify::simulate(&a, b, ts, &u, 0.0);
    let mut log = String::from("t [s],u [V],y [m]\n");
    for k in 0..u.len() {
        log += &format!("{},{},{}\n", k as f64 * ts, u[k], y[k]);
    }
    fs::write(d.join("log.csv"), log).unwrap();
    let o = madrc(&["identify", "log.csv", "--order", "2", "--json"], d);
    assert!(o.status.success(), "{}", stderr(&o));
    let js: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let bv = js["b"]["value"].as_f64().unwrap();
    assert!((bv / b - 1.0).abs() < 1e-6, "{bv}");
    for (args, want) in [
        (
            vec!["--kind", "sweep", "--amplitude", "1"],
            "--kind `sweep`",
        ),
        (vec!["--amplitude=-1"], "--amplitude `-1`"),
        (vec!["--amplitude", "1", "--band", "10,5"], "--band"),
        (vec!["--amplitude", "1", "--band", "1,5000"], "Nyquist"),
    ] {
        let mut all = vec!["experiment"];
        all.extend(args);
        all.extend(["--out", "bad.csv"]);
        let o = madrc(&all, d);
        assert_eq!(o.status.code(), Some(2), "{all:?}");
        assert!(stderr(&o).contains(want), "{all:?}: {}", stderr(&o));
    }
    assert!(!d.join("bad.csv").exists());
}

/// A closed-loop record: madrc's own trajectory.csv of a PID on a known plant with measurement
/// noise; identify on the measured y recovers the plant inside its intervals, and both residual
/// checks pass (lag 0 of u, which the noise reaches through the controller, is left out).
#[test]
fn identify_reads_a_closed_loop_trajectory() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let scenario = "[plant]\norder = 2\na = [30.0, 8.0]\nb = 120.0\nb_law = \"constant\"\n\n\
        [controller]\nfamily = \"pid\"\nkp = 2.0\nki = 4.0\nkd = 0.05\nu_max = 10.0\n\n\
        [reference]\nkind = \"paper\"\namplitude = 0.5\nw1 = 3.0\nw2 = 11.0\n\n\
        [simulation]\nts = 0.002\nduration = 20.0\n\n[measurement]\nnoise_std = 0.001\nseed = 4\n";
    fs::write(d.join("cl.toml"), scenario).unwrap();
    let o = madrc(&["simulate", "cl.toml", "--out", "sim"], d);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = madrc(
        &[
            "identify",
            "sim/trajectory.csv",
            "--order",
            "2",
            "--y-column",
            "y_meas [m]",
            "--json",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let js: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for (e, want) in [(&js["a"][0], 30.0), (&js["a"][1], 8.0), (&js["b"], 120.0)] {
        let (lo, hi) = (
            e["interval"][0].as_f64().unwrap(),
            e["interval"][1].as_f64().unwrap(),
        );
        assert!(lo <= want && want <= hi, "{want} outside [{lo}, {hi}]");
    }
    assert_eq!(js["whiteness"]["pass"], true, "{js}");
    assert_eq!(js["input_correlation"]["pass"], true, "{js}");
}

/// `--into BASE` writes the whole scenario for the identified plant: its box goes straight into
/// `certify` (whose certificate re-checks) and `compare --tune` (every family tuned and proven on
/// it); a base whose observer gains fit neither the order nor one pole is refused by name.
#[test]
fn identify_into_a_scenario_feeds_certify_and_compare_tune() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    fs::write(
        d.join("log.csv"),
        record(&[400.0, 20.0], 900.0, 1e-3, 8000, 1e-5, 7),
    )
    .unwrap();
    let base = madrc::scenario::Scenario::paper_uncertain()
        .to_toml()
        .replace("duration = 60.0", "duration = 2.0");
    fs::write(d.join("base.toml"), &base).unwrap();
    let o = madrc(
        &[
            "identify",
            "log.csv",
            "--order",
            "2",
            "--into",
            "base.toml",
            "--out",
            "id",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = fs::read_to_string(d.join("id/scenario.toml")).unwrap();
    let s = madrc::scenario::Scenario::from_toml(&text, "scenario.toml").unwrap();
    assert_eq!((s.plant.order, s.controller.w0), (2, Some(100.0)));
    assert!(text.contains("# a_0 [1/s^2]"), "{text}");
    // The paper's gains (made for b up to 200) are not stable over this box (b near 900).
    let o = madrc(&["certify", "id/scenario.toml", "--out", "cert"], d);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("verdict: COUNTEREXAMPLE"));
    let o = madrc(&["certify", "--check", "cert/certificate.json"], d);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = madrc(
        &[
            "compare",
            "id/scenario.toml",
            "--tune",
            "--horizon",
            "1",
            "--iterations",
            "20",
            "--restarts",
            "0",
            "--pareto",
            "0",
            "--runs",
            "0",
            "--out",
            "tune",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let js: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join("tune/fair.json")).unwrap()).unwrap();
    let tuned = js["tuned"].as_array().unwrap();
    assert_eq!(tuned.len(), 3);
    for t in tuned {
        assert_eq!(t["certification"]["verdict"], "certified", "{t}");
        assert!(
            t["evaluation"]["worst_rms_error"].as_f64().unwrap() < 1e-4,
            "{t}"
        );
    }
    // Observer gains of another order that are not one pole: refused, nothing written.
    fs::write(
        d.join("odd.toml"),
        base.replace(
            "observer_gains = [400.0, 60000.0, 4000000.0, 100000000.0]",
            "observer_gains = [400.0, 50000.0, 4000000.0, 100000000.0]",
        ),
    )
    .unwrap();
    let o = madrc(
        &[
            "identify", "log.csv", "--order", "2", "--into", "odd.toml", "--out", "id2",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("odd.toml: [controller] observer_gains has 4 gains, not 3"),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("id2").exists());
    // --into needs --out.
    let o = madrc(
        &["identify", "log.csv", "--order", "2", "--into", "base.toml"],
        d,
    );
    assert_eq!(o.status.code(), Some(2));
}

/// A scenario of eq. (1) with a = [400, 20], b = 900 at Ts = 1 ms (`tables`, such as a
/// `[plant.dead_zone]`, after its `[plant]`), the paper's gains with the ESO at w0 = 100 rad/s,
/// its accuracy absolute (an open-loop run's error against the reference is large).
fn second_order(tables: &str) -> String {
    format!(
        "[plant]\norder = 2\na = [400.0, 20.0]\nb = 900.0\nb_law = \"constant\"\n\n{tables}\
         [controller]\ngamma = 15.0\nk0 = 2.7\nw0 = 100.0\nb_sign = 1.0\nu_max = 10.0\nu_min = -10.0\n\n\
         [reference]\nkind = \"paper\"\namplitude = 0.005\nw1 = 0.2\nw2 = 0.5\n\n\
         [simulation]\nts = 0.001\nduration = 60.0\nrelative_tolerance = 0.0\n"
    )
}

/// `simulate --play` runs a plan open loop on the scenario's plant: on eq. (1) the record is the
/// exact discretisation's, `identify` on it recovers the plant, and a plan at another Ts is
/// refused by name.
#[test]
fn a_plan_played_on_the_scenario_plant_is_a_record_for_identify() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (a, b, ts) = ([400.0, 20.0], 900.0, 1e-3);
    fs::write(d.join("s.toml"), second_order("")).unwrap();
    let o = madrc(
        &[
            "experiment",
            "s.toml",
            "--kind",
            "prbs",
            "--amplitude",
            "0.1",
            "--band",
            "1,60",
            "--duration",
            "5",
            "--out",
            "plan.csv",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = madrc(
        &["simulate", "s.toml", "--play", "plan.csv", "--out", "run"],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("5000 samples") && out.contains("open loop: the 5000 commands of plan.csv"),
        "{out}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join("run/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["played"], "plan.csv");
    assert!(summary.get("observer_gains").is_none());
    let traj = fs::read_to_string(d.join("run/trajectory.csv")).unwrap();
    let mut lines = traj.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (iy, iu) = (col("y [m]"), col("u [V]"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let u: Vec<f64> = rows.iter().map(|r| r[iu]).collect();
    let plan = fs::read_to_string(d.join("plan.csv")).unwrap();
    let planned: Vec<f64> = plan
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(u, planned);
    let exact = madrc::study::identify::simulate(&a, b, ts, &u, 0.0);
    let worst = rows
        .iter()
        .zip(&exact)
        .map(|(r, e)| (r[iy] - e).abs())
        .fold(0.0, f64::max);
    let peak = exact.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(worst < 1e-9 && peak > 0.05, "{worst} {peak}");
    let o = madrc(
        &["identify", "run/trajectory.csv", "--order", "2", "--json"],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let js: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let got = js["b"]["value"].as_f64().unwrap();
    assert!((got / b - 1.0).abs() < 1e-6, "{got}");
    // A plan at 2 ms on a 1 ms scenario.
    let slow: String = std::iter::once("t [s],u [V]".to_string())
        .chain((0..100).map(|k| format!("{},{}", k as f64 * 2e-3, 0.1)))
        .collect::<Vec<_>>()
        .join("\n");
    fs::write(d.join("slow.csv"), slow).unwrap();
    let o = madrc(
        &["simulate", "s.toml", "--play", "slow.csv", "--out", "run2"],
        d,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(
            "--play slow.csv: steps by 0.002 s: allowed the scenario's simulation.ts = 0.001 s"
        ),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("run2").exists());
    // The valve-cylinder played open loop: the piston drifts under the PRBS, against friction
    // and with its valve's overlap, far from eq. (1) at its operating point; identify fits it
    // (fit about 99 %) but both residual checks say the model misses dynamics, so its narrow
    // intervals are not to be trusted.
    let vc = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/valve-cylinder.toml");
    let vc = vc.to_str().unwrap();
    let o = madrc(
        &[
            "experiment",
            vc,
            "--kind",
            "prbs",
            "--amplitude",
            "0.5",
            "--duration",
            "20",
            "--out",
            "vplan.csv",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = madrc(&["simulate", vc, "--play", "vplan.csv", "--out", "vc"], d);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = madrc(
        &["identify", "vc/trajectory.csv", "--order", "3", "--json"],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let js: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(js["whiteness"]["pass"], false);
    assert_eq!(js["input_correlation"]["pass"], false);
}

/// The whole loop for a valve with a dead-zone: a chirp from `madrc experiment`, played on a
/// scenario whose plant has one, and `identify --dead-zone` finds its breakpoints and the plant.
#[test]
fn a_dead_zone_is_identified_from_a_played_chirp() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    fs::write(
        d.join("s.toml"),
        second_order("[plant.dead_zone]\nleft = -0.05\nright = 0.08\n\n"),
    )
    .unwrap();
    let o = madrc(
        &[
            "experiment",
            "s.toml",
            "--kind",
            "chirp",
            "--amplitude",
            "0.3",
            "--band",
            "1,100",
            "--duration",
            "10",
            "--out",
            "plan.csv",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = madrc(
        &["simulate", "s.toml", "--play", "plan.csv", "--out", "run"],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = madrc(
        &[
            "identify",
            "run/trajectory.csv",
            "--order",
            "2",
            "--dead-zone",
            "--json",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let js: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let v = |p: &serde_json::Value| p["value"].as_f64().unwrap();
    let dz = &js["dead_zone"];
    assert!((v(&dz["left"]) + 0.05).abs() < 1e-4, "{dz}");
    assert!((v(&dz["right"]) - 0.08).abs() < 1e-4, "{dz}");
    assert!((v(&js["b"]) / 900.0 - 1.0).abs() < 1e-4, "{js}");
    let o = madrc(
        &[
            "identify",
            "run/trajectory.csv",
            "--order",
            "2",
            "--dead-zone",
        ],
        d,
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("dz_l") && out.contains("[plant.dead_zone]"),
        "{out}"
    );
}
