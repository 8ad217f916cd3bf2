//! Analysis: poles, stable ranges, robust checks and the analysis report.

use super::*;

mod loop_analysis {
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
        let (r, _) = madrc::io::report::analyze(&s, &m);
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
