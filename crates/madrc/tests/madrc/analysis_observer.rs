//! Analysis: the real observer's G(s) and M(s) (eq. 23 from A_m - L C) beside eq. (24)-(25).

use madrc::analysis::paper;
use madrc::io::report;
use madrc_core::design::{filter_alpha, place_observer};
use nalgebra::Complex;

fn formula_g(w0: f64, n: usize, w: f64) -> Complex<f64> {
    Complex::new(1.0, 0.0) - (Complex::new(w0, 0.0) / Complex::new(w0, w)).powi(n as i32 + 1)
}

/// Without the alpha row in A_m (alpha = 0) and gains placed at -w0, the real G is eq. (24)'s
/// formula exactly (to rounding), at every frequency.
#[test]
fn real_g_is_the_formula_without_alpha() {
    let w0 = 100.0;
    let alpha = [0.0; 3];
    let l = place_observer::<3, 4>(&alpha, w0);
    let ws = paper::logspace(0.1, 1e4, 50);
    for p in paper::observer_g_response(&alpha, &l, &ws) {
        let g = Complex::from_polar(p.magnitude, p.phase_deg.to_radians());
        let f = formula_g(w0, 3, p.w);
        assert!((g - f).norm() < 1e-12, "w = {}: {g} vs {f}", p.w);
    }
    assert!(report::observer_response(w0, &alpha, &l).formula_holds);
}

/// G(0) = 0 and G(j inf) = 1 (the estimate follows a constant disturbance, never a fast one),
/// for the published gains and for placed ones with the alpha row.
#[test]
fn real_g_limits() {
    let alpha = filter_alpha::<3>(15.0);
    for l in [
        vec![400.0, 6e4, 4e6, 1e8],
        place_observer::<3, 4>(&alpha, 750.0).to_vec(),
    ] {
        let g = paper::observer_g_response(&alpha, &l, &[1e-6, 1e9]);
        assert!(g[0].magnitude < 1e-6, "{:?}", g[0]);
        assert!((g[1].magnitude - 1.0).abs() < 1e-6, "{:?}", g[1]);
    }
}

/// n = 1 by hand, with the alpha row: A_m - L C = [[-a0 - L1, 1], [-L2, 0]], so
/// G(s) = s e2' (sI - A)^-1 e2 = s (s + a0 + L1) / (s^2 + (a0 + L1) s + L2).
#[test]
fn real_g_of_order_one_by_hand() {
    let (a0, l1, l2) = (15.0, 185.0, 1.0e4);
    for w in [0.3, 7.0, 100.0, 2500.0] {
        let s = Complex::new(0.0, w);
        let want = s * (s + a0 + l1) / (s * s + (a0 + l1) * s + l2);
        let got = paper::observer_g(&[a0], &[l1, l2], w);
        assert!(
            (got - want).norm() < 1e-12 * want.norm().max(1e-3),
            "w = {w}: {got} vs {want}"
        );
    }
}

/// The published gains: the real G differs from the formula (w0 = L1/4 = 100 rad/s) by about
/// 0.25 near 10 rad/s, and the report says so.
#[test]
fn published_gains_differ_from_the_formula() {
    let alpha = filter_alpha::<3>(15.0);
    let l = [400.0, 6e4, 4e6, 1e8];
    let r = report::observer_response(100.0, &alpha, &l);
    assert!(!r.formula_holds);
    assert!(
        (0.2..0.3).contains(&r.max_magnitude_difference_g),
        "|G| difference {}",
        r.max_magnitude_difference_g
    );
    assert!(r.max_abs_difference >= r.max_magnitude_difference_g);
    assert!(
        (3.0..30.0).contains(&r.frequency_of_max_difference),
        "at {} rad/s",
        r.frequency_of_max_difference
    );
}
