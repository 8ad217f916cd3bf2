//! Integration tests: the controller against exact linear references, analytic transfer
//! functions, and the paper scenario.

use madrc::controller::{AnyMadrc, ControllerSpec, Observer};
use madrc::integrate::Method;
use madrc::linear;
use madrc::models::{linear_paper_plant, paper_controller};
use madrc::reference::Reference;
use madrc::scenario::Scenario;
use madrc::sim::{simulate, Measurement, Sample, Settings};
use madrc_core::design::{filter_alpha, observer_matrix, place_observer};
use madrc_core::{Discretization, Eso, FilterQ0, Limits};
use nalgebra::{Complex, DMatrix, DVector};

fn settings(ts: f64, duration: f64, substeps: usize) -> Settings {
    Settings {
        ts,
        duration,
        method: Method::Rk4 { substeps },
        divergence_bound: 1.0,
        measurement: Measurement::default(),
        faults: Default::default(),
    }
}

fn run(
    plant: &madrc::plant::NthOrderPlant,
    spec: &ControllerSpec,
    r: &Reference,
    s: &Settings,
) -> Vec<Sample> {
    let ctrl = AnyMadrc::<f64>::build(spec, s.ts).unwrap();
    let mut out = Vec::new();
    simulate(plant, &ctrl, r, s, &[0.0; 8], |x| out.push(*x)).unwrap();
    out
}

/// A_m - L C as nalgebra matrix.
fn observer_error_matrix(alpha: &[f64], l: &[f64]) -> DMatrix<f64> {
    let a = observer_matrix(alpha);
    let m = alpha.len() + 1;
    DMatrix::from_fn(m, m, |i, j| a.a[i][j] - if j == 0 { l[i] } else { 0.0 })
}

mod observer_design {
    use super::*;

    macro_rules! check_order {
        ($n:literal, $m:literal) => {
            for &(gamma, w0) in &[(15.0, 100.0), (4.0, 30.0), (40.0, 800.0)] {
                let alpha = filter_alpha::<$n>(gamma);
                let l = place_observer::<$n, $m>(&alpha, w0);
                let a = observer_error_matrix(&alpha, &l);
                // Similarity S A S^-1 / w0 with S = diag(w0^-i): same eigenvalues over w0, entries
                // of order one, so the eigen-solver is not misled by the spread of L.
                let b =
                    DMatrix::from_fn($m, $m, |i, j| a[(i, j)] * w0.powi(j as i32 - i as i32) / w0);
                // Eigenvalues at -1 (i.e. -w0). A pole of multiplicity n+1 is perturbed by about
                // eps^(1/(n+1)), hence the order-dependent tolerance.
                let tol = 20.0 * f64::EPSILON.powf(1.0 / $m as f64);
                for ev in b.complex_eigenvalues().iter() {
                    let d = (ev - Complex::new(-1.0, 0.0)).norm();
                    assert!(
                        d < tol,
                        "n={} gamma={gamma} w0={w0}: eigenvalue {} (rel. dist {d:e} > {tol:e})",
                        $n,
                        ev * w0
                    );
                }
                // Exact statement: (B + I)^(n+1) = 0 (Cayley-Hamilton for (s + 1)^(n+1)).
                let shifted = &b + DMatrix::identity($m, $m);
                let mut p = DMatrix::identity($m, $m);
                for _ in 0..$m {
                    p = &p * &shifted;
                }
                let scale = (b.norm() + 1.0).powi($m);
                assert!(
                    p.norm() / scale < 1e-13,
                    "n={}: nilpotency residual {:e}",
                    $n,
                    p.norm() / scale
                );
            }
        };
    }

    /// det[sI - (A_m - L C)] = (s + w0)^(n+1) for A_m as written in eq. (17), orders 1 to 6.
    #[test]
    fn placed_poles_are_all_at_minus_w0() {
        check_order!(1, 2);
        check_order!(2, 3);
        check_order!(3, 4);
        check_order!(4, 5);
        check_order!(5, 6);
        check_order!(6, 7);
    }

    /// The paper's published L applied to A_m as written is not (s + 100)^4: its
    /// poles differ from -100, though they are stable.
    #[test]
    fn published_gains_are_not_placed_for_the_alpha_row() {
        let alpha = filter_alpha::<3>(15.0);
        let a = observer_error_matrix(&alpha, &[400.0, 6.0e4, 4.0e6, 1.0e8]);
        let evs = a.complex_eigenvalues();
        assert!(evs.iter().all(|e| e.re < 0.0), "{evs}");
        assert!(
            evs.iter()
                .any(|e| (e - Complex::new(-100.0, 0.0)).norm() > 1.0),
            "{evs}"
        );
    }
}

mod filter_q0 {
    use super::*;

    /// Steady-state response of the discrete Q0 to u = sin(w t) equals s/(s + gamma)^n at jw in
    /// magnitude and phase. The rate u_dot is sampled at mid-interval, so the held input is
    /// second-order accurate and Ts = 1e-5 s leaves errors below 1e-4.
    #[test]
    fn matches_s_over_s_plus_gamma_to_the_n() {
        fn check<const N: usize>(gamma: f64) {
            let ts = 1e-5;
            let f = FilterQ0::<f64, N>::new(
                &filter_alpha::<N>(gamma),
                ts,
                Discretization::ZeroOrderHold,
            );
            for &w in &[1.0, 7.0, 15.0, 60.0, 250.0] {
                let mut s = [0.0; N];
                // settle for 12 / gamma, then fit over whole periods
                let settle = (12.0 / gamma * N as f64 / ts) as usize;
                let period = (2.0 * std::f64::consts::PI / w / ts).round() as usize;
                let periods = (0.2 / (period as f64 * ts)).ceil().max(1.0) as usize;
                let (mut sc, mut cc, mut ss, mut scc, mut sss) = (0.0, 0.0, 0.0, 0.0, 0.0);
                for k in 0..settle + periods * period {
                    let t = k as f64 * ts;
                    if k >= settle {
                        let (sn, cs) = (w * t).sin_cos();
                        sc += s[0] * cs;
                        ss += s[0] * sn;
                        scc += cs * cs;
                        sss += sn * sn;
                        cc += 1.0;
                    }
                    f.step(&mut s, w * (w * (t + 0.5 * ts)).cos());
                }
                let _ = cc;
                // u_f = A sin(w t) + B cos(w t) = |G| sin(w t + phase)
                let (a, b) = (ss / sss, sc / scc);
                let jw = Complex::new(0.0, w);
                let g = jw / (jw + gamma).powi(N as i32);
                let mag = (a * a + b * b).sqrt();
                let phase = b.atan2(a);
                assert!(
                    (mag - g.norm()).abs() <= 1e-4 * g.norm(),
                    "n={N} w={w}: |G| {mag} vs {}",
                    g.norm()
                );
                let dphi = (phase - g.arg() + std::f64::consts::PI)
                    .rem_euclid(2.0 * std::f64::consts::PI)
                    - std::f64::consts::PI;
                assert!(
                    dphi.abs() < 1e-4 + w * ts,
                    "n={N} w={w}: phase {phase} vs {}",
                    g.arg()
                );
            }
        }
        check::<1>(5.0);
        check::<2>(8.0);
        check::<3>(15.0);
    }
}

mod eso {
    use super::*;

    /// With Omega and z constant (z = Omega / alpha0, u_dot = 0), the ZOH ESO error at every
    /// sample equals exp((A_m - L C) t) e(0) exactly, and decays at the designed rate w0.
    #[test]
    fn converges_at_the_designed_rate() {
        let (gamma, w0, ts) = (15.0, 100.0, 1e-3);
        let alpha = filter_alpha::<3>(gamma);
        let l = place_observer::<3, 4>(&alpha, w0);
        let eso = Eso::<f64, 4>::new(&alpha, &l, ts, Discretization::ZeroOrderHold);
        let omega = 2.0;
        let z = omega / alpha[0];
        let zeta = DVector::from_vec(vec![z, 0.0, 0.0, omega]);
        let a = observer_error_matrix(&alpha, &l);
        let mut est = [0.0; 4];
        let mut q = Vec::new();
        for k in 0..=240 {
            let t = k as f64 * ts;
            let err = DVector::from_column_slice(&[
                zeta[0] - est[0],
                zeta[1] - est[1],
                zeta[2] - est[2],
                zeta[3] - est[3],
            ]);
            let exact = (&a * t).exp() * &zeta;
            assert!(
                (&err - &exact).norm() <= 1e-9 * zeta.norm(),
                "t={t}: {err} vs {exact}"
            );
            // Designed rate: e(t) = e^(-w0 t) p(t) with p a polynomial of degree n.
            q.push(err[3] * (w0 * t).exp());
            eso.step(&mut est, z, 0.0);
        }
        // Cubic through q at 40, 80, 120, 160 ms extrapolated to 240 ms: exact only if every pole
        // is at -w0 (a rate off by 5 % misses by about 9 %).
        let nodes = [40usize, 80, 120, 160];
        let t_at = |k: usize| k as f64 * ts;
        let mut pred = 0.0;
        for (i, &ki) in nodes.iter().enumerate() {
            let mut w = 1.0;
            for (j, &kj) in nodes.iter().enumerate() {
                if i != j {
                    w *= (t_at(240) - t_at(kj)) / (t_at(ki) - t_at(kj));
                }
            }
            pred += w * q[ki];
        }
        assert!(
            (pred - q[240]).abs() <= 1e-4 * q[240].abs(),
            "extrapolated {pred:e} vs {:e}",
            q[240]
        );
    }

    /// Eq. (24): for Omega(t) = sin(w t), the steady-state estimation error of Omega has amplitude
    /// |1 - (w0 / (jw + w0))^(n+1)|.
    #[test]
    fn error_transfer_is_eq_24() {
        let (gamma, w0, ts, w) = (15.0, 100.0, 1e-5, 20.0);
        let alpha = filter_alpha::<3>(gamma);
        let l = place_observer::<3, 4>(&alpha, w0);
        let eso = Eso::<f64, 4>::new(&alpha, &l, ts, Discretization::ZeroOrderHold);
        // z''' + alpha2 z'' + alpha1 z' + alpha0 z = Omega = sin(w t) with u_dot = 0 (eq. 15):
        // steady state z = Im(H e^(jwt)), H = 1/((jw)^3 + alpha2 (jw)^2 + alpha1 jw + alpha0).
        let jw = Complex::new(0.0, w);
        let h = Complex::new(1.0, 0.0)
            / (jw.powi(3) + jw.powi(2) * alpha[2] + jw * alpha[1] + alpha[0]);
        let zt = |t: f64| (h * Complex::new(0.0, w * t).exp()).im;
        let mut est = [0.0; 4];
        let mut peak: f64 = 0.0;
        let steps = (1.0 / ts) as usize;
        for k in 0..steps {
            let t = k as f64 * ts;
            if t > 0.5 {
                peak = peak.max(((w * t).sin() - est[3]).abs());
            }
            // z held at its mid-interval value: second-order accurate input
            eso.step(&mut est, zt(t + 0.5 * ts), 0.0);
        }
        let want = (Complex::new(1.0, 0.0) - (Complex::new(w0, 0.0) / (jw + w0)).powi(4)).norm();
        assert!(
            (peak - want).abs() < 2e-3 * want,
            "error amplitude {peak} vs eq. (24) {want}"
        );
    }
}

mod linear_loop {
    use super::*;

    /// Closed loop without dead-zone and with constant b: the simulator (RK4, 50 substeps) agrees
    /// with the exact sampled-data linear reference (matrix exponentials) to 1e-9 relative, for
    /// both discretisations and for the published and the placed gains.
    #[test]
    fn simulation_matches_exact_linear_reference() {
        let plant = linear_paper_plant();
        let b = plant.b_nominal();
        let r = Reference::paper();
        let ts = 1e-3;
        let steps = 3000;
        for disc in [Discretization::ZeroOrderHold, Discretization::ForwardEuler] {
            for observer in [
                Observer::Explicit(vec![400.0, 6.0e4, 4.0e6, 1.0e8]),
                Observer::Bandwidth(150.0),
            ] {
                let mut spec = paper_controller();
                spec.discretization = disc;
                spec.observer = observer.clone();
                let sim = run(&plant, &spec, &r, &settings(ts, steps as f64 * ts, 50));
                let sys = linear::sampled_loop(plant.a(), b, &spec, ts);
                let exact = linear::discrete_response(&sys, |k| r.value(k as f64 * ts), steps);
                let scale = exact.iter().fold(0.0f64, |m, y| m.max(y.abs()));
                let err = sim
                    .iter()
                    .zip(&exact)
                    .map(|(s, y)| (s.y - y).abs())
                    .fold(0.0, f64::max);
                assert!(
                    err <= 1e-9 * scale,
                    "{disc:?} {observer:?}: max error {err:e} vs scale {scale:e}"
                );
            }
        }
    }

    /// Both discretisations approach the continuous-time loop as Ts -> 0, at first order (the
    /// held command lags by Ts/2): halving Ts halves the error.
    #[test]
    fn discretisations_converge_to_continuous_loop_at_first_order() {
        let plant = linear_paper_plant();
        let b = plant.b_nominal();
        let step = 1e-3; // 1 mm set-point
        let r = Reference::Polynomial {
            coefficients: vec![step],
        };
        let horizon = 0.4;
        for disc in [Discretization::ZeroOrderHold, Discretization::ForwardEuler] {
            let mut spec = paper_controller();
            spec.discretization = disc;
            let cont = linear::continuous_loop(plant.a(), b, &spec);
            assert!(
                cont.a.complex_eigenvalues().iter().all(|e| e.re < 0.0),
                "continuous loop unstable"
            );
            let mut errors = Vec::new();
            for ts in [4e-4f64, 2e-4, 1e-4] {
                let steps = (horizon / ts).round() as usize;
                let sim = run(&plant, &spec, &r, &settings(ts, horizon, 20));
                let exact = linear::continuous_step_response(&cont, step, ts, steps);
                let err = sim
                    .iter()
                    .zip(&exact)
                    .map(|(s, y)| (s.y - y).abs())
                    .fold(0.0, f64::max);
                errors.push(err);
            }
            for w in errors.windows(2) {
                let ratio = w[0] / w[1];
                assert!(
                    (1.75..2.25).contains(&ratio),
                    "{disc:?}: errors {errors:?}, ratio {ratio} (first order is 2)"
                );
            }
            assert!(
                errors[0] < 0.02 * step,
                "{disc:?}: error at 0.4 ms {} too large",
                errors[0]
            );
        }
    }
}

mod saturation {
    use super::*;

    /// A 5 mm step reached in 20 ms asks for about 3.6 V; with |u| <= 1 V the command sits at the
    /// limit for about 0.75 s. Because u is integrated only as far as the limit lets it and filter
    /// and ESO are fed the applied rate, the recovery overshoots by less than 10 % of the step
    /// (measured 6.7 %; the unlimited loop itself overshoots 29 %) and |e| < 0.05 mm from 2 s on
    /// (measured 1.3e-5 m). An integrator left to wind up past the limit overshoots 75 % and is
    /// still off by 0.56 mm at 2.9 s.
    #[test]
    fn saturated_episode_recovers_without_overshoot() {
        let plant = linear_paper_plant();
        let mut spec = paper_controller();
        spec.limits = Limits::symmetric(1.0);
        let height = 5e-3;
        let r = Reference::SmoothStep {
            start: 0.1,
            duration: 0.02,
            height,
            offset: 0.0,
        };
        let sim = run(&plant, &spec, &r, &settings(1e-3, 3.0, 10));
        let saturated = sim.iter().filter(|s| s.u.abs() >= 1.0 - 1e-12).count();
        assert!(
            saturated > 500,
            "the episode must saturate (only {saturated} samples at the limit)"
        );
        assert!(sim.iter().all(|s| s.u.abs() <= 1.0 + 1e-12));
        let peak = sim.iter().map(|s| s.y).fold(f64::MIN, f64::max);
        assert!(
            peak <= 1.10 * height,
            "overshoot {:.2} %",
            100.0 * (peak / height - 1.0)
        );
        let late = sim
            .iter()
            .filter(|s| s.t >= 2.0)
            .map(|s| s.e.abs())
            .fold(0.0, f64::max);
        assert!(late < 5e-5, "not recovered: |e| = {late:e} after 2 s");
    }
}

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
            madrc::sim::SimError::Diverged { time, state, .. } => {
                assert!(time > 0.0 && time < 10.0);
                assert_eq!(state.len(), 3);
            }
            other => panic!("unexpected {other:?}"),
        }
    }
}

mod simulator {
    use super::*;
    use madrc::plant::{GainLaw, NthOrderPlant};
    use madrc::signal::Signal;

    /// The paper scenario under adaptive Dormand-Prince (rtol 1e-10) and under RK4 with 10
    /// substeps agree to 1e-9 m: RK4's step is small enough and the event-free ZOH interval
    /// handling of both is the same.
    #[test]
    fn dopri5_and_rk4_agree_on_the_paper_scenario() {
        let mut s = Scenario::paper();
        s.simulation.duration = 5.0;
        let rk4 = s.build().unwrap();
        s.simulation.integrator = madrc::scenario::IntegratorName::Dopri5;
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
    }
}

mod analysis {
    use super::*;
    use madrc::analysis::robust::{self, Interval, ParameterBox};
    use madrc_core::design::discretize;
    use madrc_core::linalg::Mat;

    /// The continuous closed loop discretised by exact ZOH (madrc-core's matrix exponential) has
    /// poles exp(Ts lambda) for every continuous pole lambda (nalgebra's eigenvalues).
    #[test]
    fn zoh_poles_are_exp_of_continuous_poles() {
        let plant = linear_paper_plant();
        let spec = paper_controller();
        let sys = linear::continuous_loop(plant.a(), plant.b_nominal(), &spec);
        let n = sys.a.nrows();
        let mut m = Mat::zeros(n);
        for i in 0..n {
            for j in 0..n {
                m.a[i][j] = sys.a[(i, j)];
            }
        }
        for ts in [1e-3, 5e-3] {
            let d = discretize(&m, &[[0.0; 2]; 16], 0, ts, Discretization::ZeroOrderHold);
            let phi = DMatrix::from_fn(n, n, |i, j| d.phi.a[i][j]);
            let zs = phi.complex_eigenvalues();
            for l in sys.a.complex_eigenvalues().iter() {
                let want = (l * ts).exp();
                let best = zs
                    .iter()
                    .map(|z| (z - want).norm())
                    .fold(f64::INFINITY, f64::min);
                // The loop keeps the filter's near-triple pole at -gamma, whose eigenvalues are
                // computed to about eps^(1/3); simple poles match to about 1e-9.
                assert!(
                    best < 1e-4,
                    "Ts={ts}: exp(Ts {l}) = {want} has no match ({best:e})"
                );
            }
            // Exact identity (Jacobi): det exp(A Ts) = exp(Ts trace A).
            let det = phi.determinant();
            let want = (ts * sys.a.trace()).exp();
            assert!((det / want - 1.0).abs() < 1e-10, "det {det:e} vs {want:e}");
        }
    }

    /// The box check agrees with the bisected stable range of b: for the nominal a, b in
    /// [50, 0.9 b_hi] is robustly stable and [50, 1.1 b_hi] is not, b_hi the sampled range's end.
    #[test]
    fn box_check_agrees_with_stable_b_range() {
        let plant = linear_paper_plant();
        let spec = paper_controller();
        let a = plant.a().to_vec();
        let (_, hi) = robust::stable_range(plant.b_nominal(), 1e-6, |b| {
            robust::sampled_margin(&a, b, &spec, 1e-3) < 1.0
        })
        .unwrap();
        // 279.9616 as reported (and confirmed by an independent review to six digits); the
        // spectral radius there is 1 within the bisection's 1e-6.
        assert!((hi - 279.9616).abs() < 1e-3, "b_hi = {hi}");
        let at = |b: f64| robust::sampled_margin(&a, b, &spec, 1e-3);
        assert!(
            at(hi) < 1.0 && at(hi * (1.0 + 2e-6)) >= 1.0,
            "{} {}",
            at(hi),
            at(hi * 1.000002)
        );
        let bx = |top: f64| ParameterBox {
            a: a.iter().map(|&x| Interval::point(x)).collect(),
            b: Interval {
                lo: 50.0,
                hi: top,
                distribution: Default::default(),
            },
        };
        assert!(robust::robust_check(&bx(0.9 * hi), &spec, 1e-3, 9).stable_sampled);
        let r = robust::robust_check(&bx(1.1 * hi), &spec, 1e-3, 9);
        assert!(!r.stable_sampled);
        assert!(
            (r.worst_sampled_point.b - 1.1 * hi).abs() < 1e-9,
            "worst at the upper end of b"
        );
    }

    /// The analysis report of the paper scenario: the facts the closing note quotes.
    #[test]
    fn paper_report() {
        let s = Scenario::paper_uncertain();
        let m = s.build().unwrap();
        let (r, _) = madrc::report::analyze(&s, &m);
        assert!(r.stable_continuous && r.stable_sampled);
        assert_eq!(r.observer_poles.len(), 4);
        // The published L do not put the observer poles at -100.
        assert!(r.observer_poles.iter().any(|p| (p[0] + 100.0).abs() > 1.0));
        // Eq. (56) as printed misses u by orders of magnitude; rescaled by 1/b it is close.
        let e = r.eq56.unwrap();
        assert!(e.rms_diff_as_written > 10.0 * e.rms_u && e.rms_diff_rescaled < 0.5 * e.rms_u);
        let rb = r.robust.unwrap();
        assert!(
            !rb.full_loop.stable_sampled,
            "b up to 200 with a1, a2 at -20 % is beyond the published design"
        );
    }
}

mod montecarlo {
    use super::*;
    use madrc::montecarlo::{self, Envelope, Sampler};
    use std::sync::atomic::AtomicBool;

    fn short_uncertain() -> (Scenario, madrc::scenario::Model) {
        let mut s = Scenario::paper_uncertain();
        s.simulation.duration = 2.0;
        let u = s.uncertainty.as_mut().unwrap();
        u.dead_zone_left = Some(madrc::analysis::robust::Interval {
            lo: -0.08,
            hi: -0.02,
            distribution: Default::default(),
        });
        u.noise_std = Some(madrc::analysis::robust::Interval {
            lo: 0.0,
            hi: 1e-6,
            distribution: madrc::analysis::robust::Distribution::Normal,
        });
        let m = s.build().unwrap();
        (s, m)
    }

    /// The result for a seed is identical with 1 and 2 threads (runs, metrics and envelope).
    #[test]
    fn result_does_not_depend_on_thread_count() {
        let (s, m) = short_uncertain();
        let go = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| montecarlo::run(&s, &m, 37, 11, 16, &AtomicBool::new(false), |_| {}))
        };
        let (a, b) = (go(1), go(2));
        assert_eq!(a.runs, b.runs);
        assert_eq!(a.envelope, b.envelope);
        assert_eq!(a.runs.len(), 37);
        assert!(a.runs.windows(2).all(|w| w[0].index + 1 == w[1].index));
        // and differs with the seed
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let c =
            pool.install(|| montecarlo::run(&s, &m, 37, 12, 16, &AtomicBool::new(false), |_| {}));
        assert_ne!(a.runs[0].draw, c.runs[0].draw);
    }

    /// Lock-step lanes give bit-identical results to one-by-one simulation.
    #[test]
    fn lanes_equal_single_runs() {
        let (s, m) = short_uncertain();
        let sampler = Sampler::new(&s, &m, 5);
        let ctrl = AnyMadrc::<f64>::build(&m.controller, m.settings.ts).unwrap();
        let idx: Vec<usize> = (0..montecarlo::LANES + 3).collect();
        let mut env = Envelope::new_for_test(vec![0.0, 1.0]);
        let group = sampler.run_group(&idx[..montecarlo::LANES], &ctrl, &mut env, 1000);
        for r in &group {
            let single = sampler.run(r.index, &ctrl, &mut env, 1000);
            assert_eq!(&single, r);
        }
        // A short tail group (padding lanes are dropped).
        let tail = sampler.run_group(&idx[montecarlo::LANES..], &ctrl, &mut env, 1000);
        assert_eq!(tail.len(), 3);
        assert_eq!(
            tail[2],
            sampler.run(idx[montecarlo::LANES + 2], &ctrl, &mut env, 1000)
        );
    }

    /// Draws stay in their intervals; log-uniform draws are uniform in log; normal draws centre.
    #[test]
    fn draws_follow_their_distributions() {
        let (s, m) = short_uncertain();
        let sampler = Sampler::new(&s, &m, 3);
        let draws: Vec<_> = (0..4000).map(|i| sampler.draw(i)).collect();
        assert!(draws.iter().all(|d| (50.0..=200.0).contains(&d.b)));
        let below_100 = draws.iter().filter(|d| d.b < 100.0).count() as f64 / 4000.0;
        assert!(
            (below_100 - 0.5).abs() < 0.03,
            "log-uniform median should be 100: {below_100}"
        );
        let a1 = m.plant.a()[1];
        assert!(draws
            .iter()
            .all(|d| d.a[1] >= 0.8 * a1 - 1e-9 && d.a[1] <= 1.2 * a1 + 1e-9));
        let mean_noise = draws.iter().map(|d| d.noise_std).sum::<f64>() / 4000.0;
        assert!((mean_noise - 0.5e-6).abs() < 0.02e-6, "{mean_noise}");
        assert!(draws.iter().all(|d| (0.0..=1e-6).contains(&d.noise_std)));
        let dz = draws
            .iter()
            .map(|d| d.dead_zone.unwrap().left)
            .fold(0.0f64, f64::min);
        assert!((-0.08..-0.07).contains(&dz));
    }

    fn iv(lo: f64, hi: f64) -> madrc::analysis::robust::Interval {
        madrc::analysis::robust::Interval {
            lo,
            hi,
            distribution: Default::default(),
        }
    }

    /// The paper scenario with its physical parameters uncertain instead of a and b.
    fn physical_uncertain() -> (Scenario, madrc::scenario::Model) {
        let mut s = Scenario::paper();
        s.simulation.duration = 1.0;
        let nominal = madrc::plant::EhaPhysical::default();
        s.uncertainty = Some(madrc::scenario::UncertaintySection {
            eha: Some(madrc::scenario::EhaUncertainty {
                bulk_modulus: Some(iv(5.0e8, 9.0e8)),
                mass: Some(iv(200.0, 300.0)),
                supply_pressure: Some(iv(5.0e6, 9.0e6)),
                valve_gain: Some(iv(0.8 * nominal.valve_gain, 1.2 * nominal.valve_gain)),
                ..Default::default()
            }),
            initial_state: Some(vec![iv(-1e-3, 1e-3), iv(0.0, 1e-3), iv(0.0, 0.0)]),
            ..Default::default()
        });
        let m = s.build().unwrap();
        (s, m)
    }

    /// `[uncertainty.eha]` draws the physical set; a, b and the simulated plant follow from it
    /// (the valve-flow right-hand side is that of the drawn set, not the nominal one rescaled).
    #[test]
    fn physical_draws_define_the_plant() {
        let (s, m) = physical_uncertain();
        let sampler = Sampler::new(&s, &m, 2);
        let nominal = madrc::plant::EhaPhysical::default();
        for i in 0..200 {
            let d = sampler.draw(i);
            let p = d.eha.expect("physical set drawn");
            assert!((5.0e8..=9.0e8).contains(&p.bulk_modulus));
            assert!((200.0..=300.0).contains(&p.mass));
            assert!((5.0e6..=9.0e6).contains(&p.supply_pressure));
            // Parameters without an interval stay nominal.
            assert_eq!(
                (p.volume, p.area, p.damper),
                (nominal.volume, nominal.area, nominal.damper)
            );
            assert_eq!(d.a, p.coefficients().to_vec());
            assert_eq!(d.b, p.gain_at_rest());
            let want =
                madrc::plant::NthOrderPlant::eha(p).with_dead_zone(madrc::plant::DeadZone::paper());
            use madrc::plant::Plant;
            assert_eq!(sampler.plant(&d).valve_flow_rhs(), want.valve_flow_rhs());
            assert!((-1e-3..=1e-3).contains(&d.x0[0]) && (0.0..=1e-3).contains(&d.x0[1]));
            assert_eq!(d.x0[2], 0.0);
        }
    }

    /// With physical intervals the analysis box is the exact hull of a and b: mass alone in
    /// [200, 300] kg lowers every a_i and b as it grows, so the box ends are the two end masses.
    /// Every draw of the wider box lies inside its hull.
    #[test]
    fn physical_box_is_the_hull_of_a_and_b() {
        let mut s = Scenario::paper();
        s.uncertainty = Some(madrc::scenario::UncertaintySection {
            eha: Some(madrc::scenario::EhaUncertainty {
                mass: Some(iv(200.0, 300.0)),
                ..Default::default()
            }),
            ..Default::default()
        });
        let m = s.build().unwrap();
        let bx = m.parameter_box(s.uncertainty.as_ref());
        let with_mass = |mass| madrc::plant::EhaPhysical {
            mass,
            ..Default::default()
        };
        let (light, heavy) = (with_mass(200.0), with_mass(300.0));
        for i in 0..3 {
            assert_eq!(bx.a[i].lo, heavy.coefficients()[i]);
            assert_eq!(bx.a[i].hi, light.coefficients()[i]);
        }
        assert_eq!(
            (bx.b.lo, bx.b.hi),
            (heavy.gain_at_rest(), light.gain_at_rest())
        );
        let (s, m) = physical_uncertain();
        let bx = m.parameter_box(s.uncertainty.as_ref());
        let sampler = Sampler::new(&s, &m, 4);
        for i in 0..500 {
            let d = sampler.draw(i);
            for (k, a) in d.a.iter().enumerate() {
                assert!(
                    bx.a[k].lo <= *a && *a <= bx.a[k].hi,
                    "a{k} = {a} outside {:?}",
                    bx.a[k]
                );
            }
            assert!(bx.b.lo <= d.b && d.b <= bx.b.hi);
        }
    }

    /// The physical points for robust analysis: g^k sets (g = 11 for k = 4 and 20 000 points at
    /// most), all inside the hull box, the all-low corner first, the all-high corner last.
    #[test]
    fn physical_points_cover_the_physical_box() {
        let (s, m) = physical_uncertain();
        let u = s.uncertainty.as_ref();
        let pts = m.physical_points(u, 20_000).unwrap();
        assert_eq!(pts.len(), 11usize.pow(4));
        let bx = m.parameter_box(u);
        for p in &pts {
            for k in 0..3 {
                assert!(bx.a[k].lo <= p.a[k] && p.a[k] <= bx.a[k].hi);
            }
            assert!(bx.b.lo <= p.b && p.b <= bx.b.hi);
        }
        let nominal = madrc::plant::EhaPhysical::default();
        let corner = |f: fn(&madrc::analysis::robust::Interval) -> f64| {
            let e = u.unwrap().eha.as_ref().unwrap();
            e.apply(&nominal, |_, iv| f(iv))
        };
        let lo = corner(|iv| iv.lo);
        let hi = corner(|iv| iv.hi);
        assert_eq!(pts[0].a, lo.coefficients().to_vec());
        assert_eq!(pts[0].b, lo.gain_at_rest());
        assert_eq!(pts.last().unwrap().a, hi.coefficients().to_vec());
        // An empty [uncertainty.eha] is the nominal set alone.
        let mut empty = s.clone();
        empty.uncertainty.as_mut().unwrap().eha = Some(Default::default());
        let em = empty.build().unwrap();
        let one = em
            .physical_points(empty.uncertainty.as_ref(), 20_000)
            .unwrap();
        assert_eq!(one.len(), 1);
        assert_eq!(one[0].a, nominal.coefficients().to_vec());
        // Without [uncertainty.eha] there are none.
        let plain = Scenario::paper_uncertain();
        let pm = plain.build().unwrap();
        assert!(pm
            .physical_points(plain.uncertainty.as_ref(), 100)
            .is_none());
    }

    /// Lanes equal single runs with a drawn physical set and a drawn initial state too.
    #[test]
    fn lanes_equal_single_runs_with_physical_draws() {
        let (s, m) = physical_uncertain();
        let sampler = Sampler::new(&s, &m, 8);
        let ctrl = AnyMadrc::<f64>::build(&m.controller, m.settings.ts).unwrap();
        let idx: Vec<usize> = (0..montecarlo::LANES).collect();
        let mut env = Envelope::new_for_test(vec![0.0, 0.5]);
        for r in sampler.run_group(&idx, &ctrl, &mut env, 500) {
            assert_eq!(r, sampler.run(r.index, &ctrl, &mut env, 500));
        }
    }

    /// Dead-zone slopes: nominal non-symmetric slopes survive when they are certain, and each
    /// side draws alone when asked.
    #[test]
    fn dead_zone_slopes_per_side() {
        let mut s = Scenario::paper();
        s.plant.dead_zone = Some(madrc::plant::DeadZone {
            left: -0.1,
            right: 0.05,
            slope_left: 2.0,
            slope_right: 0.5,
        });
        s.uncertainty = Some(madrc::scenario::UncertaintySection {
            dead_zone_left: Some(iv(-0.2, -0.1)),
            ..Default::default()
        });
        let m = s.build().unwrap();
        let dz = Sampler::new(&s, &m, 1).draw(0).dead_zone.unwrap();
        assert_eq!((dz.slope_left, dz.slope_right), (2.0, 0.5));
        s.uncertainty.as_mut().unwrap().dead_zone_slope_right = Some(iv(0.9, 1.1));
        let m = s.build().unwrap();
        let sampler = Sampler::new(&s, &m, 1);
        for i in 0..50 {
            let dz = sampler.draw(i).dead_zone.unwrap();
            assert_eq!(dz.slope_left, 2.0);
            assert!((0.9..=1.1).contains(&dz.slope_right));
        }
    }

    /// Contradictory or impossible uncertainty is refused, naming the field.
    #[test]
    fn uncertainty_conflicts_are_refused() {
        let field_of = |s: &Scenario| match s.build() {
            Err(e) => e.field,
            Ok(_) => panic!("expected a field error"),
        };
        let (base, _) = physical_uncertain();
        let mut s = base.clone();
        s.uncertainty.as_mut().unwrap().b = Some(iv(50.0, 200.0));
        assert_eq!(field_of(&s), "uncertainty.eha");
        let mut s = base.clone();
        s.uncertainty.as_mut().unwrap().eha.as_mut().unwrap().mass = Some(iv(0.0, 300.0));
        assert_eq!(field_of(&s), "uncertainty.eha.mass.lo");
        let mut s = base.clone();
        s.uncertainty.as_mut().unwrap().initial_position = Some(iv(0.0, 1e-3));
        assert_eq!(field_of(&s), "uncertainty.initial_position");
        let mut s = base.clone();
        s.uncertainty.as_mut().unwrap().initial_state = Some(vec![iv(0.0, 1e-3)]);
        assert_eq!(field_of(&s), "uncertainty.initial_state");
        let mut s = base;
        s.plant.eha = None;
        s.plant.a = Some(vec![28.0, 16838.0, 93.73]);
        s.plant.b = Some(99.9);
        s.plant.b_law = Some(madrc::scenario::GainLawName::Constant);
        assert_eq!(field_of(&s), "uncertainty.eha");
    }
}

mod pyadrc_cross_check {
    use madrc_core::baseline::{LadrcConfig, LadrcState};
    use madrc_core::Limits;
    use serde_json::Value;

    fn run<const N: usize, const M: usize>(c: &Value) -> (Vec<f64>, Vec<f64>) {
        let f = |k: &str| c[k].as_f64().unwrap();
        let ts = f("ts");
        let lim = |k: &str| {
            c[k].as_array()
                .map(|a| (a[0].as_f64().unwrap(), a[1].as_f64().unwrap()))
        };
        let mut limits = Limits::default();
        if let Some((lo, hi)) = lim("m_lim") {
            limits.u_min = lo;
            limits.u_max = hi;
        }
        if let Some((_, hi)) = lim("r_lim") {
            // pyadrc limits the increment per sample; madrc's rate_max is per second.
            limits.rate_max = hi / ts;
        }
        let cfg = LadrcConfig {
            b0: f("b0"),
            w_c: f("w_cl"),
            w_o: f("k_eso") * f("w_cl"),
            feedforward: false,
            limits,
        };
        let d = cfg.try_build::<f64, N, M>(ts).unwrap();
        let mat = |k: &str| -> Vec<Vec<f64>> {
            c[k].as_array()
                .unwrap()
                .iter()
                .map(|r| {
                    r.as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.as_f64().unwrap())
                        .collect()
                })
                .collect()
        };
        let vecf = |k: &str| -> Vec<f64> {
            c[k].as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        let (phi, gam, cc, r) = (mat("phi"), vecf("gamma"), vecf("c"), vecf("r"));
        let n = gam.len();
        let mut x = vec![0.0; n];
        let mut s = LadrcState::<f64, M>::default();
        let (mut ys, mut us) = (Vec::new(), Vec::new());
        for &rk in &r {
            let y: f64 = cc.iter().zip(&x).map(|(a, b)| a * b).sum();
            let u = d.step(&mut s, y, &[rk]).u;
            ys.push(y);
            us.push(u);
            x = (0..n)
                .map(|i| (0..n).map(|j| phi[i][j] * x[j]).sum::<f64>() + gam[i] * u)
                .collect();
        }
        (ys, us)
    }

    /// madrc-core's LADRC reproduces pyadrc 0.6.1's StateSpace (orders 1 and 2, with and without
    /// rate and magnitude limits) to 1e-9 relative; the reference was produced by
    /// tools/pyadrc_reference.py.
    #[test]
    fn ladrc_matches_pyadrc() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/pyadrc_reference.json"
        ))
        .unwrap();
        let data: Value = serde_json::from_str(&text).unwrap();
        let cases = data["cases"].as_array().unwrap();
        assert_eq!(cases.len(), 4);
        for (i, c) in cases.iter().enumerate() {
            let (ys, us) = match c["order"].as_u64().unwrap() {
                1 => run::<1, 2>(c),
                2 => run::<2, 3>(c),
                o => panic!("order {o}"),
            };
            for (name, got, want) in [("y", &ys, &c["y"]), ("u", &us, &c["u"])] {
                let want: Vec<f64> = want
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect();
                let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let err = got
                    .iter()
                    .zip(&want)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(
                    err <= 1e-9 * scale,
                    "case {i}: {name} differs by {err:e} (scale {scale:e})"
                );
            }
        }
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
    ) -> Result<(f64, f64), madrc::sim::SimError> {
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
        let (mut during, mut late) = (0.0f64, 0.0f64);
        m.run(|x| {
            if x.t >= t0 && x.t < t1 {
                during = during.max(x.e.abs());
            }
            if x.t >= 15.0 {
                late = late.max(x.e.abs());
            }
        })?;
        Ok((during, late))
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
            Err(madrc::sim::SimError::Diverged { time, state, .. }) => {
                assert!(time > 5.0 && time < 20.0, "diverged at {time}");
                assert_eq!(state.len(), 3);
            }
            other => panic!("expected a divergence, got {other:?}"),
        }
    }

    /// A 1 mm sensor bias from 5 s: the loop tracks the biased measurement, so the true error
    /// settles at the bias (measured 1.06e-3 m over the last 5 s) and never runs away.
    #[test]
    fn sensor_bias() {
        let v = run(
            FaultsSection {
                sensor_bias: 1e-3,
                sensor_bias_time: 5.0,
                ..Default::default()
            },
            5.0,
            20.0,
        );
        assert!((v.1 - 1e-3).abs() < 1.5e-4 && v.0 < 1.5e-3, "{v:?}");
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

mod properties {
    use madrc::scenario::{DiscretizationName, IntegratorName, Scenario};
    use proptest::prelude::*;

    fn any_number() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => -1e3..1e3f64,
            1 => Just(0.0),
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(-1e-12),
            1 => 1e-6..1e6f64,
        ]
    }

    /// A scenario perturbed in many fields at once, some values wild.
    fn scenario() -> impl Strategy<Value = Scenario> {
        (
            (
                any_number(),
                any_number(),
                prop::option::of(1e-3..2e3f64),
                1usize..4,
            ),
            (1e-4..5e-3f64, 1usize..30, any::<bool>(), any::<bool>()),
            (any_number(), any_number(), 0.0..1e-4f64, any::<u64>()),
            (prop::collection::vec(-2e4..2e4f64, 1..4), -50.0..400.0f64),
        )
            .prop_map(
                |(
                    (gamma, k0, w0, _),
                    (ts, substeps, euler, dopri),
                    (dl, dr, noise, seed),
                    (a, b),
                )| {
                    let mut s = Scenario::paper();
                    s.controller.gamma = gamma;
                    s.controller.k0 = k0;
                    if let Some(w) = w0 {
                        s.controller.w0 = Some(w);
                        s.controller.observer_gains = None;
                    }
                    if euler {
                        s.controller.discretization = DiscretizationName::Euler;
                    }
                    s.simulation.ts = ts;
                    s.simulation.duration = 200.0 * ts;
                    s.simulation.substeps = substeps;
                    if dopri {
                        s.simulation.integrator = IntegratorName::Dopri5;
                        s.simulation.rtol = 1e-6;
                        s.simulation.atol = 1e-9;
                    }
                    if let Some(dz) = s.plant.dead_zone.as_mut() {
                        dz.left = dl.clamp(-1.0, 1.0);
                        dz.right = dr.clamp(-1.0, 1.0);
                    }
                    s.measurement.noise_std = noise;
                    s.measurement.seed = seed;
                    if a.len() != 3 {
                        // a plant of another order, given by a and b
                        s.plant.order = a.len();
                        s.plant.a = Some(a.clone());
                        s.plant.b = Some(b);
                        s.plant.eha = None;
                        s.plant.b_law = None;
                        s.plant.initial_state = None;
                        s.controller.observer_gains = None;
                        s.controller.w0 = Some(w0.unwrap_or(100.0));
                    }
                    s
                },
            )
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        /// Any scenario the validator accepts simulates without panicking (it may diverge, with
        /// a typed error); any it refuses names a field of a known section.
        #[test]
        fn accepted_scenarios_simulate_refused_ones_name_a_field(s in scenario()) {
            match s.build() {
                Ok(m) => {
                    let _ = m.run(|_| {});
                    // and the accepted scenario round-trips through TOML
                    let back = Scenario::from_toml(&s.to_toml(), "round trip").unwrap();
                    prop_assert!(back.build().is_ok());
                }
                Err(e) => {
                    let sections = ["plant", "controller", "reference", "simulation", "measurement", "uncertainty", "faults"];
                    prop_assert!(sections.iter().any(|p| e.field.starts_with(p)), "field {:?}", e.field);
                    prop_assert!(!e.allowed.is_empty());
                }
            }
        }

        /// Each invalidating mutation of the paper scenario is refused naming exactly that field.
        #[test]
        fn each_invalid_mutation_names_its_field(which in 0usize..8, v in prop_oneof![Just(f64::NAN), Just(-1.0), Just(0.0), Just(f64::NEG_INFINITY)]) {
            let mut s = Scenario::paper();
            let field = match which {
                0 => { s.controller.gamma = v; "controller.gamma" }
                1 => { s.controller.k0 = v; "controller.k0" }
                2 => { s.simulation.ts = v; "simulation.ts" }
                3 => { s.simulation.duration = v; "simulation.duration" }
                4 => { s.simulation.divergence_bound = v; "simulation.divergence_bound" }
                5 => { s.plant.eha.as_mut().unwrap().mass = v; "plant.eha.mass" }
                6 => { s.controller.observer_gains = None; s.controller.w0 = Some(v); "controller.w0" }
                _ => { s.plant.dead_zone.as_mut().unwrap().slope_left = v; "plant.dead_zone.slope_left" }
            };
            let e = s.build().unwrap_err();
            prop_assert_eq!(e.field, field);
        }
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

mod reference_validation {
    use madrc::reference::Reference;
    use madrc::scenario::Scenario;

    /// A bad reference is refused naming its field.
    #[test]
    fn bad_references_name_their_field() {
        let cases = [
            (
                Reference::Paper {
                    amplitude: f64::NAN,
                    w1: 0.2,
                    w2: 0.5,
                },
                "reference.amplitude",
            ),
            (
                Reference::SmoothStep {
                    start: 0.0,
                    duration: 0.0,
                    height: 1.0,
                    offset: 0.0,
                },
                "reference.duration",
            ),
            (
                Reference::Polynomial {
                    coefficients: vec![],
                },
                "reference.coefficients",
            ),
            (
                Reference::Polynomial {
                    coefficients: vec![1.0, f64::INFINITY],
                },
                "reference.coefficients[1]",
            ),
        ];
        for (r, field) in cases {
            let mut s = Scenario::paper();
            s.reference = r;
            assert_eq!(s.build().unwrap_err().field, field);
        }
    }
}

mod comparison {
    use madrc::compare;
    use madrc::scenario::Scenario;

    /// The comparison runs the scenario's own controller (its row equals a plain run), and the
    /// Ziegler-Nichols gains follow from the exact ultimate point of the EHA:
    /// Ku = (a1 a2 - a0) / b, wu = sqrt(a1), Kp = 0.6 Ku, Ti = pi / wu, Td = pi / (4 wu).
    #[test]
    fn rows_and_tuning_are_consistent() {
        let mut s = Scenario::paper();
        s.simulation.duration = 2.0;
        let m = s.build().unwrap();
        let rows = compare::compare(&m);
        assert_eq!(rows.len(), 7);
        let own = m.run(|_| {}).unwrap().metrics;
        assert_eq!(rows[0].metrics.unwrap(), own);
        let a = m.plant.a();
        let b = m.plant.b_nominal();
        let ku = (a[1] * a[2] - a[0]) / b;
        let wu = a[1].sqrt();
        let pid = compare::pid_config(&m).unwrap();
        assert!((pid.kp - 0.6 * ku).abs() < 1e-6 * ku);
        let ti = std::f64::consts::PI / wu;
        let td = std::f64::consts::PI / (4.0 * wu);
        assert!((pid.ki - pid.kp / ti).abs() < 1e-6 * pid.ki);
        assert!((pid.kd - pid.kp * td).abs() < 1e-6 * pid.kd);
        let l = compare::ladrc_config(&m, 2.0);
        assert_eq!((l.b0, l.w_c, l.w_o), (2.0 * b, 15.0, 150.0));
    }
}
