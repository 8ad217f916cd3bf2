//! Baselines: LADRC against pyadrc's reference, the comparison rows.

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

mod comparison {
    use madrc::scenario::Scenario;
    use madrc::study::compare;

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

/// An order-8 LADRC (the largest order) runs in the simulator: it reads the reference's eighth
/// derivative, the last slot of the simulator's reference buffer.
#[test]
fn ladrc_of_the_largest_order_runs() {
    use madrc::control::controller::AnyLadrc;
    use madrc::model::plant::{GainLaw, NthOrderPlant};
    use madrc_core::baseline::LadrcConfig;
    // An order-8 discrete model is observable to working precision only with a long Ts
    // (ts^8 / 8! against 1): 0.5 s.
    let plant = NthOrderPlant::new(&[0.0; 8], GainLaw::Constant(1.0));
    let cfg = LadrcConfig {
        b0: 1.0,
        w_c: 0.1,
        w_o: 0.3,
        feedforward: true,
        limits: madrc_core::Limits::default(),
    };
    let c = AnyLadrc::build(8, &cfg, 0.5).unwrap();
    let r = madrc::model::reference::Reference::Sine {
        amplitude: 0.01,
        frequency: 0.01,
        phase: 0.0,
        offset: 0.0,
    };
    let o = madrc::solve::sim::simulate(
        &plant,
        &c,
        &r,
        &crate::settings(0.5, 2.0, 4),
        &[0.0; 8],
        |_| {},
    );
    assert!(o.is_ok(), "{o:?}");
}

/// LADRC's sign: with b -> -b and b0 -> -b0 the loop is the mirror image (u -> -u, y unchanged),
/// sample for sample, to rounding; with b0 of the wrong sign it diverges.
#[test]
fn ladrc_sign_mirror() {
    use madrc::control::controller::AnyLadrc;
    use madrc::model::plant::{GainLaw, NthOrderPlant};
    use madrc_core::baseline::LadrcConfig;
    let r = madrc::model::reference::Reference::Sine {
        amplitude: 0.01,
        frequency: 2.0,
        phase: 0.0,
        offset: 0.0,
    };
    let s = crate::settings(1e-3, 2.0, 2);
    let run = |b: f64, b0: f64| {
        let plant = NthOrderPlant::new(&[5.0, 3.0], GainLaw::Constant(b));
        let cfg = LadrcConfig {
            b0,
            w_c: 20.0,
            w_o: 80.0,
            feedforward: true,
            limits: madrc_core::Limits::default(),
        };
        let c = AnyLadrc::build(2, &cfg, 1e-3).unwrap();
        let mut out = Vec::new();
        let res =
            madrc::solve::sim::simulate(&plant, &c, &r, &s, &[0.0; 8], |x| out.push((x.y, x.u)));
        (res, out)
    };
    let (ok_pos, pos) = run(40.0, 40.0);
    let (ok_neg, neg) = run(-40.0, -40.0);
    assert!(ok_pos.is_ok() && ok_neg.is_ok());
    for ((y1, u1), (y2, u2)) in pos.iter().zip(&neg) {
        assert!((y1 - y2).abs() <= 1e-12 && (u1 + u2).abs() <= 1e-9 * (1.0 + u1.abs()));
    }
    let (wrong, _) = run(-40.0, 40.0);
    assert!(wrong.is_err(), "b0 of the wrong sign must not track");
}

/// The rms error of a simulated run is sqrt(mean(e^2)) over its samples, recomputed from the
/// trajectory the simulator reports (independent of the metrics accumulator).
#[test]
fn rms_error_is_that_of_the_trajectory() {
    let plant = madrc::study::models::linear_paper_plant();
    let spec = madrc::study::models::paper_controller();
    let s = crate::settings(1e-3, 3.0, 4);
    let r = madrc::model::reference::Reference::Paper {
        amplitude: 0.005,
        w1: 0.2,
        w2: 0.5,
    };
    let c = madrc::control::controller::AnyMadrc::<f64>::build(&spec, s.ts).unwrap();
    let mut es = Vec::new();
    let o = madrc::solve::sim::simulate(&plant, &c, &r, &s, &[0.0; 8], |x| es.push(x.e)).unwrap();
    let rms = (es.iter().map(|e| e * e).sum::<f64>() / es.len() as f64).sqrt();
    assert_eq!(es.len(), 3000);
    assert!(
        (o.metrics.rms_error - rms).abs() <= 1e-12 * rms,
        "{} vs {rms}",
        o.metrics.rms_error
    );
    let max = es.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    assert_eq!(o.metrics.max_abs_error, max);
}
