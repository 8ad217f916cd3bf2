//! Controller: the filter Q0, the ESO and its gain placement, the exact linear loop, the limits.

use super::*;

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
