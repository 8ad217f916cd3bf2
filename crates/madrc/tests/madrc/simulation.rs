//! Simulation: the paper scenario, the simulator's integrators and sensor, faults, regressions.

use super::*;

mod paper_scenario {
    use super::*;

    /// The paper scenario (EHA, valve-flow b, dead-zone, eq. 57 for 60 s).
    ///
    /// Bound: by eq. (36) the loop behaves as y = p/(s + p) y* with p = c0 K0 b; then
    /// |e| <= ||y*'||_inf / p. With c0 = 0.5 (Remark 3), K0 = 2.7, b = b(0) = 99.9 and
    /// ||y*'|| <= 0.005 (0.7 + 0.3)/2 = 0.0025 m/s this gives e_lin = 1.85e-5 m. The RMS error over
    /// the second half must stay below 2 e_lin (c0 may be as low as 0.25) and the peak, which
    /// includes the dead-zone crossings where the valve passes no flow, below 10 e_lin. Measured:
    /// rms 2.16e-5 m, max 9.5e-5 m (rms over the whole run 2.25e-5 m).
    #[test]
    fn tracks_within_the_derived_bound_and_f32_agrees() {
        let model = Scenario::paper().build().unwrap();
        let b0 = model.plant.b_nominal();
        let y_dot_max = Reference::paper().derivative_bounds(1, 60.0)[1];
        let e_lin = y_dot_max / (0.5 * 2.7 * b0);
        assert!((e_lin - 1.853e-5).abs() < 1e-8, "{e_lin}");

        let mut y64 = Vec::new();
        let o64 = model.run_as::<f64>(|s| y64.push(s.y)).unwrap();
        let m = o64.metrics;
        assert_eq!(m.steps, 60_000);
        assert!(
            m.rms_error_second_half < 2.0 * e_lin,
            "rms {:e} vs bound {:e}",
            m.rms_error_second_half,
            2.0 * e_lin
        );
        assert!(
            m.max_abs_error < 10.0 * e_lin,
            "max {:e} vs bound {:e}",
            m.max_abs_error,
            10.0 * e_lin
        );
        // Not trivially small either: the dead-zone costs accuracy (a test that would catch a
        // simulation that never applied the dead-zone).
        assert!(m.max_abs_error > 2.0 * e_lin, "max {:e}", m.max_abs_error);
        assert!(m.max_abs_u < 10.0, "the valve limit must stay inactive");

        let mut y32 = Vec::new();
        let o32 = model.run_as::<f32>(|s| y32.push(s.y)).unwrap();
        let dy = y64
            .iter()
            .zip(&y32)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(dy < 2e-6, "f32 and f64 trajectories differ by {dy:e} m");
        let rel = (o32.metrics.rms_error - m.rms_error).abs() / m.rms_error;
        assert!(
            rel < 0.05,
            "rms f32 {:e} vs f64 {:e}",
            o32.metrics.rms_error,
            m.rms_error
        );
    }

    /// Corollary 1 in the simulator: for a constant reference, with the dead-zone removed, the
    /// error goes to zero.
    #[test]
    fn constant_reference_error_vanishes() {
        let plant = linear_paper_plant();
        let r = Reference::Polynomial {
            coefficients: vec![2e-3],
        };
        // The slowest closed-loop pole is near -3 rad/s: 8 s is about 24 time constants.
        let sim = run(&plant, &paper_controller(), &r, &settings(1e-3, 8.0, 10));
        let last = sim.last().unwrap();
        assert!(last.e.abs() < 1e-10, "e(8 s) = {:e}", last.e);
    }

    /// A divergent design stops with the time and the state: K0 far too large.
    #[test]
    fn divergence_is_reported_with_time_and_state() {
        let plant = linear_paper_plant();
        let mut spec = paper_controller();
        spec.k0 = 500.0;
        spec.limits = Limits::default();
        let ctrl = AnyMadrc::<f64>::build(&spec, 1e-3).unwrap();
        let err = simulate(
            &plant,
            &ctrl,
            &Reference::paper(),
            &settings(1e-3, 10.0, 10),
            &[0.0; 3],
            |_| {},
        )
        .unwrap_err();
        match err {
            madrc::solve::sim::SimError::Diverged { time, state, .. } => {
                assert!(time > 0.0 && time < 10.0);
                assert_eq!(state.len(), 3);
            }
            other => panic!("unexpected {other:?}"),
        }
    }
}

mod simulator {
    use super::*;
    use madrc::model::plant::{GainLaw, NthOrderPlant};
    use madrc::model::signal::Signal;

    /// The paper scenario under adaptive Dormand-Prince (rtol 1e-10) and under RK4 with 10
    /// substeps agree to 1e-9 m: RK4's step is small enough and the event-free ZOH interval
    /// handling of both is the same.
    #[test]
    fn dopri5_and_rk4_agree_on_the_paper_scenario() {
        let mut s = Scenario::paper();
        s.simulation.duration = 5.0;
        let rk4 = s.build().unwrap();
        s.simulation.integrator = madrc::scenario::IntegratorName::Dopri5;
        s.simulation.tolerance = None;
        s.simulation.rtol = 1e-10;
        s.simulation.atol = 1e-14;
        let dp = s.build().unwrap();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        rk4.run(|x| a.push(x.y)).unwrap();
        let out = dp.run(|x| b.push(x.y)).unwrap();
        let d = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(d < 1e-9, "max |y_rk4 - y_dopri5| = {d:e}");
        assert!(out.integrator.steps >= 5000);
    }

    /// Noise is reproducible from its seed and changes with it; quantisation puts every measured
    /// value on the grid.
    #[test]
    fn measurement_noise_is_seeded_and_quantised() {
        let mut s = Scenario::paper();
        s.simulation.duration = 1.0;
        s.measurement.noise_std = 1e-6;
        s.measurement.quantization = 1e-6;
        s.measurement.seed = 7;
        let run = |s: &Scenario| {
            let mut v = Vec::new();
            s.build().unwrap().run(|x| v.push(x.y_meas)).unwrap();
            v
        };
        let a = run(&s);
        assert_eq!(a, run(&s));
        assert!(a
            .iter()
            .all(|y| ((y / 1e-6) - (y / 1e-6).round()).abs() < 1e-6));
        s.measurement.seed = 8;
        assert_ne!(a, run(&s));
    }

    /// A constant disturbance g on a plant of the class of eq. (3) is part of Omega (eq. 14):
    /// the ESO estimates it and the set-point error still goes to zero (Corollary 1).
    #[test]
    fn constant_disturbance_is_rejected() {
        let plant = NthOrderPlant::new(&[0.0, 4.0], GainLaw::Constant(2.0)).with_disturbance(vec![
            Signal::Constant { value: 3.0 },
            Signal::Step {
                time: 2.0,
                value: -5.0,
            },
        ]);
        let mut spec = paper_controller();
        spec.order = 2;
        spec.gamma = 4.0;
        spec.k0 = 10.0;
        spec.observer = Observer::Bandwidth(60.0);
        spec.limits = Limits::default();
        let r = Reference::Polynomial {
            coefficients: vec![0.5],
        };
        let sim = run(&plant, &spec, &r, &settings(1e-3, 12.0, 10));
        let before = sim[(1.9 / 1e-3) as usize].e.abs();
        let end = sim.last().unwrap().e.abs();
        assert!(before < 1e-4, "e(1.9 s) = {before:e}");
        assert!(end < 1e-6, "e(12 s) = {end:e}");
        let bump = sim
            .iter()
            .filter(|x| x.t > 2.0)
            .map(|x| x.e.abs())
            .fold(0.0, f64::max);
        assert!(bump > 10.0 * end, "the step must disturb the loop");
        // The step of g is negative (3 -> -2): it pulls y below y* before the ESO catches it, so
        // the disturbance's direction shows in the error's (a flipped g would push y above).
        let (low, high) = sim
            .iter()
            .filter(|x| x.t > 2.0)
            .fold((0.0f64, 0.0f64), |(lo, hi), x| (lo.min(x.e), hi.max(x.e)));
        assert!(-low > 3.0 * high, "e after the step in [{low:e}, {high:e}]");
    }
}

mod faults {
    use super::*;
    use madrc::scenario::{FaultsSection, ParameterStep, ValveForced};

    /// The paper scenario for 20 s with `f`; returns (max |e| over [t0, t1), max |e| over the last
    /// 5 s) [m], or the divergence.
    fn run_with(
        f: FaultsSection,
        t0: f64,
        t1: f64,
        linear: bool,
    ) -> Result<(f64, f64), madrc::solve::sim::SimError> {
        signed_run(f, t0, t1, linear).map(|r| (r.during, r.late))
    }

    /// What a faulty run shows [m]: max |e| over [t0, t1) and over the last 5 s, the signed
    /// extremes of e over [t0, t1), and the mean of e over the last 5 s.
    #[derive(Debug)]
    struct Signed {
        during: f64,
        late: f64,
        low: f64,
        high: f64,
        mean_late: f64,
    }

    fn signed_run(
        f: FaultsSection,
        t0: f64,
        t1: f64,
        linear: bool,
    ) -> Result<Signed, madrc::solve::sim::SimError> {
        let mut s = Scenario::paper();
        s.simulation.duration = 20.0;
        if linear {
            s.controller.u_max = None;
            s.controller.u_min = None;
            s.plant.b_law = Some(madrc::scenario::GainLawName::Constant);
            s.plant.dead_zone = None;
        }
        s.faults = Some(f);
        let m = s.build().unwrap();
        let (mut during, mut late, mut low, mut high) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let (mut sum, mut count) = (0.0, 0usize);
        m.run(|x| {
            if x.t >= t0 && x.t < t1 {
                during = during.max(x.e.abs());
                low = low.min(x.e);
                high = high.max(x.e);
            }
            if x.t >= 15.0 {
                late = late.max(x.e.abs());
                sum += x.e;
                count += 1;
            }
        })?;
        Ok(Signed {
            during,
            late,
            low,
            high,
            mean_late: sum / count as f64,
        })
    }

    fn run(f: FaultsSection, t0: f64, t1: f64) -> (f64, f64) {
        run_with(f, t0, t1, false).unwrap()
    }

    /// max |e| over the last 5 s without faults: 6.39e-5 m.
    fn nominal_late() -> f64 {
        run(FaultsSection::default(), 0.0, 0.0).1
    }

    /// Delay of k samples. Measured: 5 samples 9.2e-5 m, 40 samples 1.0e-4 m (max |e| over the run).
    #[test]
    fn measurement_delay() {
        let late = nominal_late();
        for (k, bound) in [(5, 1.4e-4), (40, 1.5e-4)] {
            let v = run(
                FaultsSection {
                    delay_samples: k,
                    ..Default::default()
                },
                0.0,
                20.0,
            );
            assert!(v.0 < bound, "delay {k}: {v:?}");
            assert!(v.1 < 1.5 * late, "delay {k}: {v:?}");
        }
    }

    /// Dropped samples, the last value held. Measured: 30 % lost at random 9.4e-5 m over the run;
    /// every sample lost for 0.2 s 4.4e-4 m during and just after, back to nominal by 15 s.
    #[test]
    fn dropped_samples() {
        let late = nominal_late();
        let v = run(
            FaultsSection {
                drop_probability: 0.3,
                ..Default::default()
            },
            0.0,
            20.0,
        );
        assert!(v.0 < 1.4e-4 && v.1 < 1.5 * late, "{v:?}");
        let v = run(
            FaultsSection {
                drop_interval: Some([5.0, 5.2]),
                ..Default::default()
            },
            5.0,
            6.0,
        );
        assert!(v.0 < 7e-4 && v.0 > 2.0 * late, "{v:?}");
        assert!(v.1 < 1.5 * late, "{v:?}");
    }

    /// A valve stuck for 0.5 s (measured 1.15e-4 m) and forced to +1 V for 0.2 s (measured
    /// 1.42e-3 m), then recovery to the nominal error.
    #[test]
    fn valve_faults() {
        let late = nominal_late();
        let v = run(
            FaultsSection {
                valve_stuck: Some([5.0, 5.5]),
                ..Default::default()
            },
            5.0,
            7.0,
        );
        assert!(v.0 < 1.8e-4 && v.1 < 1.5 * late, "{v:?}");
        let v = run(
            FaultsSection {
                valve_forced: Some(ValveForced {
                    start: 5.0,
                    end: 5.2,
                    value: 1.0,
                }),
                ..Default::default()
            },
            5.0,
            7.0,
        );
        assert!(v.0 < 2.2e-3 && v.0 > 5e-4 && v.1 < 1.5 * late, "{v:?}");
        // The forced command's sign is the error's: +1 V drives the piston (b > 0) above y*,
        // -1 V below it.
        for value in [1.0, -1.0] {
            let r = signed_run(
                FaultsSection {
                    valve_forced: Some(ValveForced {
                        start: 5.0,
                        end: 5.2,
                        value,
                    }),
                    ..Default::default()
                },
                5.0,
                5.3,
                false,
            )
            .unwrap();
            let (toward, away) = if value > 0.0 {
                (r.high, -r.low)
            } else {
                (-r.low, r.high)
            };
            assert!(toward > 5e-4 && toward > 3.0 * away, "{value} V: {r:?}");
        }
    }

    /// Steps at 5 s: b doubled (measured 8.4e-5 m), halved (8.5e-5 m), a_i by (1.2, 0.8, 0.8)
    /// (6.3e-5 m). Quadrupled, b = 400 is past the stable range (about 280): on the EHA the
    /// valve-flow law and the dead-zone bound the oscillation (a 0.74 mm limit cycle); on the
    /// linearised plant (constant b, no dead-zone, no valve limit) the run is reported as diverged,
    /// after the step, with the plant state.
    #[test]
    fn parameter_steps() {
        for (b, a, bound) in [
            (2.0, None, 1.3e-4),
            (0.5, None, 1.3e-4),
            (1.0, Some(vec![1.2, 0.8, 0.8]), 1.0e-4),
        ] {
            let v = run(
                FaultsSection {
                    parameter_step: Some(ParameterStep {
                        time: 5.0,
                        b_factor: b,
                        a_factor: a.clone(),
                    }),
                    ..Default::default()
                },
                5.0,
                20.0,
            );
            assert!(v.0 < bound, "b x {b}, a x {a:?}: {v:?}");
        }
        let cycle = run(
            FaultsSection {
                parameter_step: Some(ParameterStep {
                    time: 5.0,
                    b_factor: 4.0,
                    a_factor: None,
                }),
                ..Default::default()
            },
            10.0,
            20.0,
        );
        assert!(cycle.0 > 3e-4 && cycle.0 < 2e-3, "{cycle:?}");
        let r = run_with(
            FaultsSection {
                parameter_step: Some(ParameterStep {
                    time: 5.0,
                    b_factor: 4.0,
                    a_factor: None,
                }),
                ..Default::default()
            },
            0.0,
            20.0,
            true,
        );
        match r {
            Err(madrc::solve::sim::SimError::Diverged { time, state, .. }) => {
                assert!(time > 5.0 && time < 20.0, "diverged at {time}");
                assert_eq!(state.len(), 3);
            }
            other => panic!("expected a divergence, got {other:?}"),
        }
    }

    /// A 1 mm sensor bias from 5 s: the loop tracks the biased measurement y + bias, so the true
    /// error e = y - y* settles at minus the bias (max |e| over the last 5 s measured 1.06e-3 m)
    /// and never runs away; a negative bias mirrors it.
    #[test]
    fn sensor_bias() {
        for bias in [1e-3, -1e-3] {
            let v = signed_run(
                FaultsSection {
                    sensor_bias: bias,
                    sensor_bias_time: 5.0,
                    ..Default::default()
                },
                5.0,
                20.0,
                false,
            )
            .unwrap();
            assert!(
                (v.late - 1e-3).abs() < 1.5e-4 && v.during < 1.5e-3,
                "{bias}: {v:?}"
            );
            assert!((v.mean_late + bias).abs() < 1e-4, "{bias}: {v:?}");
        }
    }

    /// Faults in a scenario file are validated with the field named.
    #[test]
    fn invalid_faults_are_named() {
        let mut s = Scenario::paper();
        s.faults = Some(FaultsSection {
            drop_probability: 1.5,
            ..Default::default()
        });
        assert_eq!(s.build().unwrap_err().field, "faults.drop_probability");
        s.faults = Some(FaultsSection {
            delay_samples: 5000,
            ..Default::default()
        });
        assert_eq!(s.build().unwrap_err().field, "faults.delay_samples");
        s.faults = Some(FaultsSection {
            valve_stuck: Some([3.0, 1.0]),
            ..Default::default()
        });
        assert_eq!(s.build().unwrap_err().field, "faults.valve_stuck");
    }
}

mod regressions {
    use madrc::scenario::Scenario;

    /// Found by the fuzzer: an observer gain beyond f32's range with `precision = "f32"` passed
    /// validation (checked in f64 only) and then panicked when run. It is now refused, naming the
    /// controller.
    #[test]
    fn f32_design_out_of_range_is_refused() {
        let mut s = Scenario::paper();
        s.simulation.precision = madrc::scenario::Precision::F32;
        s.controller.observer_gains = Some(vec![400.0, 6.0e40, 4.0e6, 1.0e8]);
        let e = s.build().unwrap_err();
        assert_eq!(e.field, "controller");
        assert!(e.allowed.contains("f32"), "{e}");
        s.simulation.precision = madrc::scenario::Precision::F64;
        assert!(s.build().is_ok());
    }
}
