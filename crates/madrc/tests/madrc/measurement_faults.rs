//! Simulation: the sensor (noise, quantisation), measurement faults and divergence, each checked
//! by the exact effect it must have, not by a bound the fault-free run already meets.

use madrc::scenario::{FaultsSection, Scenario};
use madrc::solve::sim::Sample;
use std::sync::atomic::AtomicBool;

fn samples(s: &Scenario) -> Vec<Sample> {
    let mut v = Vec::new();
    s.build().unwrap().run(|x| v.push(*x)).unwrap();
    v
}

fn paper(duration: f64) -> Scenario {
    let mut s = Scenario::paper();
    s.simulation.duration = duration;
    s
}

/// Quantisation rounds to the nearest level: |y_meas - y| <= q/2 at every sample and the
/// quantisation error averages to about zero (truncation would give up to q and a mean of -q/2).
#[test]
fn quantisation_rounds_to_nearest() {
    let mut s = paper(2.0);
    let q = 1e-6;
    s.measurement.quantization = q;
    let v = samples(&s);
    let mut sum = 0.0;
    for x in &v {
        let d = x.y_meas - x.y;
        assert!(d.abs() <= 0.5 * q * (1.0 + 1e-9), "t = {}: {d:e}", x.t);
        sum += d;
    }
    let mean = sum / v.len() as f64;
    assert!(mean.abs() < 0.05 * q, "mean quantisation error {mean:e}");
}

/// Gaussian noise of the stated standard deviation and zero mean.
#[test]
fn noise_has_its_standard_deviation() {
    let mut s = paper(5.0);
    let sd = 2e-6;
    s.measurement.noise_std = sd;
    s.measurement.seed = 3;
    let v = samples(&s);
    let n = v.len() as f64;
    let mean = v.iter().map(|x| x.y_meas - x.y).sum::<f64>() / n;
    let var = v
        .iter()
        .map(|x| (x.y_meas - x.y - mean).powi(2))
        .sum::<f64>()
        / n;
    assert!((var.sqrt() / sd - 1.0).abs() < 0.03, "sd {:e}", var.sqrt());
    assert!(mean.abs() < 5.0 * sd / n.sqrt(), "mean {mean:e}");
}

/// A delay of d samples: the controller sees exactly y(k - d) (y(0) before that).
#[test]
fn delay_shifts_the_measurement_exactly() {
    let d = 7;
    let mut s = paper(1.0);
    s.faults = Some(FaultsSection {
        delay_samples: d,
        ..FaultsSection::default()
    });
    let v = samples(&s);
    for k in 0..v.len() {
        let want = if k >= d { v[k - d].y } else { v[0].y };
        assert_eq!(v[k].y_meas, want, "k = {k}");
    }
    // And the loop does react to it: the error differs from the undelayed run.
    let base = samples(&paper(1.0));
    let diff = base
        .iter()
        .zip(&v)
        .map(|(a, b)| (a.e - b.e).abs())
        .fold(0.0, f64::max);
    assert!(diff > 1e-7, "a delay that changes nothing: {diff:e}");
}

/// Random drops hold the last value: about the stated fraction of samples repeat the previous
/// measurement while y moves, the others are fresh.
#[test]
fn drops_hold_the_last_value_at_the_stated_rate() {
    let mut s = paper(10.0);
    s.faults = Some(FaultsSection {
        drop_probability: 0.3,
        ..FaultsSection::default()
    });
    let v = samples(&s);
    let mut held = 0usize;
    for k in 1..v.len() {
        if v[k].y_meas == v[k - 1].y_meas && v[k].y != v[k - 1].y {
            held += 1;
        } else {
            assert_eq!(v[k].y_meas, v[k].y, "k = {k}: neither fresh nor held");
        }
    }
    let frac = held as f64 / (v.len() - 1) as f64;
    assert!((frac - 0.3).abs() < 0.02, "held fraction {frac}");
}

/// Divergence stops the run when |y| passes the bound, and says when: the reported state has
/// |y| beyond it and the time is that of the first sample past it.
#[test]
fn divergence_is_where_y_leaves_the_bound() {
    let mut s = paper(10.0);
    // The linearised plant without limits: K0 = 500 is far past the stable range.
    s.plant.b_law = Some(madrc::scenario::GainLawName::Constant);
    s.plant.dead_zone = None;
    s.controller.u_max = None;
    s.controller.u_min = None;
    s.controller.k0 = Some(500.0);
    s.simulation.divergence_bound = 0.01;
    let model = s.build().unwrap();
    let mut last = Vec::new();
    let err = model.run(|x| last.push(x.y)).unwrap_err();
    match err {
        madrc::solve::sim::SimError::Diverged { time, state, .. } => {
            assert!(state[0].abs() > 0.01, "state {state:?}");
            assert!(
                last.iter().all(|y| y.abs() <= 0.01),
                "samples past the bound were recorded"
            );
            let t_last = last.len() as f64 * s.simulation.ts;
            assert!(
                (time - t_last).abs() <= s.simulation.ts * 1.0001,
                "{time} vs {t_last}"
            );
        }
        other => panic!("unexpected {other:?}"),
    }
}

/// Monte Carlo runs get their own noise: with noise as the only uncertainty, two runs differ,
/// and a run's noise is that of its index whatever else runs beside it.
#[test]
fn monte_carlo_noise_depends_on_the_run() {
    let mut s = paper(1.0);
    s.measurement.noise_std = 1e-6;
    let model = s.build().unwrap();
    let stop = AtomicBool::new(false);
    let out = madrc::study::montecarlo::run(&s, &model, 10, 1, 16, &stop, |_| {});
    let rms: Vec<f64> = out
        .runs
        .iter()
        .map(|r| r.metrics.unwrap().rms_error)
        .collect();
    for i in 1..rms.len() {
        assert_ne!(rms[i], rms[0], "runs 0 and {i} had the same noise");
    }
    let two = madrc::study::montecarlo::run(&s, &model, 3, 1, 16, &stop, |_| {});
    for i in 0..3 {
        assert_eq!(two.runs[i].metrics, out.runs[i].metrics);
    }
}
