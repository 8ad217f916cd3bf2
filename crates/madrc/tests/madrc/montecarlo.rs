//! Monte Carlo: sampling, reproducibility, lanes and envelopes.

use super::*;

mod runs {
    use super::*;
    use madrc::study::montecarlo::{self, Envelope, Sampler};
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
        let mut env = Envelope::over(vec![0.0, 1.0]);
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

    /// At a tolerance the lanes choose each run's substeps as its scalar run does: bit-identical
    /// results, also when the lanes' substeps differ (1e-13 m drives them apart).
    #[test]
    fn lanes_equal_single_runs_at_a_tolerance() {
        use madrc::scenario::IntegratorName;
        for integrator in [
            IntegratorName::Exponential3,
            IntegratorName::Exponential,
            IntegratorName::Rk4,
        ] {
            // A tolerance at which the lanes' substeps differ. ETD3RK's errors at 1 ms are
            // below rounding here, so it is run at 4 ms a sample.
            let (apart, ts) = match integrator {
                IntegratorName::Exponential3 => (2e-14, 4e-3),
                IntegratorName::Exponential => (5e-14, 1e-3),
                _ => (1e-13, 1e-3),
            };
            let at = |tol: f64| {
                let (mut s, _) = short_uncertain();
                s.simulation.integrator = integrator;
                s.simulation.tolerance = Some(tol);
                // The position tolerance alone: the relative part would let them agree.
                s.simulation.relative_tolerance = 0.0;
                s.simulation.ts = ts;
                let m = s.build().unwrap();
                (s, m)
            };
            for tol in [1e-9, 1e-13, apart] {
                let (s, m) = at(tol);
                let sampler = Sampler::new(&s, &m, 5);
                let ctrl = AnyMadrc::<f64>::build(&m.controller, m.settings.ts).unwrap();
                let idx: Vec<usize> = (0..montecarlo::LANES).collect();
                let mut env = Envelope::over(vec![0.0, 1.0]);
                let group = sampler.run_group(&idx, &ctrl, &mut env, 1000);
                for r in &group {
                    let single = sampler.run(r.index, &ctrl, &mut env, 1000);
                    assert_eq!(&single, r, "{integrator:?} {tol:e}");
                }
            }
            // At these tolerances the lanes' substeps do differ, so the sharing by substeps is
            // exercised.
            let (s, m) = at(apart);
            let sampler = Sampler::new(&s, &m, 5);
            let ctrl = AnyMadrc::<f64>::build(&m.controller, m.settings.ts).unwrap();
            let subs: std::collections::BTreeSet<usize> = (0..montecarlo::LANES)
                .map(|i| {
                    let d = sampler.draw(i);
                    let plant = sampler.plant(&d);
                    let mut st = m.settings;
                    st.measurement.noise_std = d.noise_std;
                    let o = madrc::solve::sim::simulate(
                        &plant,
                        &ctrl,
                        &m.reference,
                        &st,
                        &d.x0,
                        |_| {},
                    )
                    .unwrap();
                    let kernel = match integrator {
                        IntegratorName::Exponential3 => "etd3rk",
                        IntegratorName::Exponential => "etd2rk",
                        _ => "rk4",
                    };
                    assert_eq!(o.integrator.kernel, kernel);
                    o.integrator.substeps
                })
                .collect();
            assert!(subs.len() > 1, "{integrator:?}: {subs:?}");
        }
    }

    /// The paper's uncertain Monte Carlo at 1e-9 m against the same runs under RK4 x 10 (200 runs
    /// of 60 s): every metric within 1e-6 relative, the total variation of u too. It adds up
    /// 60 000 sample-to-sample increments, so it sees the high-frequency part of each interval's
    /// error that the position metrics average out: ETD3RK's is within 1.1e-8 (and the rest
    /// within 2.6e-10); ETD2RK's one step a sample gave 3.9e-5, RK4 x 1 2.3e-6 on other draws;
    /// RK4 x 10 itself is within 2.3e-10 of RK4 x 40.
    #[test]
    fn tolerance_runs_match_rk4_x10_runs() {
        // The built-in scenario runs ETD3RK at 1e-9 m by default; RK4 x 10 names RK4 and drops
        // the tolerance.
        let st = Scenario::paper_uncertain();
        assert_eq!(st.simulation.tolerance, Some(1e-9));
        assert_eq!(
            st.simulation.integrator,
            madrc::scenario::IntegratorName::Exponential3
        );
        let mut s10 = st.clone();
        s10.simulation.integrator = madrc::scenario::IntegratorName::Rk4;
        s10.simulation.tolerance = None;
        s10.simulation.substeps = 10;
        let (m10, mt) = (s10.build().unwrap(), st.build().unwrap());
        let stop = AtomicBool::new(false);
        let a = montecarlo::run(&s10, &m10, 200, 3, 64, &stop, |_| {});
        let b = montecarlo::run(&st, &mt, 200, 3, 64, &stop, |_| {});
        let rel = |u: f64, v: f64| (u - v).abs() / u.abs();
        let (mut worst, mut worst_tv) = (0.0f64, 0.0f64);
        for (x, y) in a.runs.iter().zip(&b.runs) {
            assert_eq!(x.draw, y.draw);
            let (p, q) = (x.metrics.unwrap(), y.metrics.unwrap());
            for (u, v) in [
                (p.rms_error, q.rms_error),
                (p.max_abs_error, q.max_abs_error),
                (p.rms_error_second_half, q.rms_error_second_half),
                (p.max_abs_u, q.max_abs_u),
                (p.iae, q.iae),
                (p.itae, q.itae),
            ] {
                worst = worst.max(rel(u, v));
            }
            worst_tv = worst_tv.max(rel(p.total_variation_u, q.total_variation_u));
        }
        assert!(worst <= 1e-6, "worst relative difference {worst:e}");
        assert!(worst_tv <= 1e-6, "total variation of u: {worst_tv:e}");
        assert!(worst > 0.0, "the two schemes differ somewhere");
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
        let nominal = madrc::model::plant::EhaPhysical::default();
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
        let nominal = madrc::model::plant::EhaPhysical::default();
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
            let want = madrc::model::plant::NthOrderPlant::eha(p)
                .with_dead_zone(madrc::model::plant::DeadZone::paper());
            use madrc::model::plant::Plant;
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
        let with_mass = |mass| madrc::model::plant::EhaPhysical {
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
        let nominal = madrc::model::plant::EhaPhysical::default();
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
        let mut env = Envelope::over(vec![0.0, 0.5]);
        for r in sampler.run_group(&idx, &ctrl, &mut env, 500) {
            assert_eq!(r, sampler.run(r.index, &ctrl, &mut env, 500));
        }
    }

    /// Dead-zone slopes: nominal non-symmetric slopes survive when they are certain, and each
    /// side draws alone when asked.
    #[test]
    fn dead_zone_slopes_per_side() {
        let mut s = Scenario::paper();
        s.plant.dead_zone = Some(madrc::model::plant::DeadZone {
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
