//! Real polynomials in ascending coefficients (`c[i]` multiplies `s^i`): products, roots,
//! evaluation and the Routh-Hurwitz test.

use nalgebra::{Complex, DMatrix};

/// Coefficients of `(s + w)^k`, ascending.
pub fn binomial(w: f64, k: usize) -> Vec<f64> {
    let mut c = vec![0.0; k + 1];
    madrc_core::linalg::binomial_poly(w, k, &mut c);
    c
}

/// Product of two polynomials.
pub fn mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut c = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            c[i + j] += x * y;
        }
    }
    c
}

/// Sum of two polynomials.
pub fn add(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut c = vec![0.0; a.len().max(b.len())];
    for (i, x) in a.iter().enumerate() {
        c[i] += x;
    }
    for (i, x) in b.iter().enumerate() {
        c[i] += x;
    }
    c
}

/// Roots, as eigenvalues of the companion matrix (leading coefficient must be non-zero).
pub fn roots(c: &[f64]) -> Vec<Complex<f64>> {
    let n = c.len() - 1;
    if n == 0 {
        return Vec::new();
    }
    let lead = c[n];
    let m = DMatrix::from_fn(n, n, |i, j| {
        if i == 0 {
            -c[n - 1 - j] / lead
        } else if j + 1 == i {
            1.0
        } else {
            0.0
        }
    });
    // Balanced, as MATLAB's roots; a non-finite coefficient gives NaN roots.
    crate::base::spectrum::eigenvalues(&m)
        .unwrap_or_else(|| vec![Complex::new(f64::NAN, f64::NAN); n])
}

/// Routh-Hurwitz: true when every root has a strictly negative real part. A zero in the first
/// column (a root on or symmetric about the imaginary axis) counts as not strictly stable.
pub fn is_hurwitz(c: &[f64]) -> bool {
    let n = c.len() - 1;
    if n == 0 {
        return true;
    }
    // Leading coefficient first; all coefficients must share its sign.
    let desc: Vec<f64> = c.iter().rev().map(|x| x / c[n]).collect();
    if desc.iter().any(|&x| x <= 0.0) {
        return false;
    }
    let mut r0: Vec<f64> = desc.iter().step_by(2).copied().collect();
    let mut r1: Vec<f64> = desc.iter().skip(1).step_by(2).copied().collect();
    for _ in 0..n {
        if r1.is_empty() {
            break;
        }
        if r1[0] <= 0.0 || r0[0] <= 0.0 {
            return false;
        }
        let mut next = Vec::with_capacity(r0.len());
        for i in 0..r0.len().saturating_sub(1) {
            let a = r0.get(i + 1).copied().unwrap_or(0.0);
            let b = r1.get(i + 1).copied().unwrap_or(0.0);
            next.push(a - r0[0] / r1[0] * b);
        }
        while next.last() == Some(&0.0) && next.len() > 1 {
            next.pop();
        }
        r0 = r1;
        r1 = next;
        if r1.len() == 1 && r1[0] == 0.0 {
            return false;
        }
    }
    r0.first().is_some_and(|&x| x > 0.0) && r1.first().is_none_or(|&x| x > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// s^3 + 3 s^2 + 2 s + K is Hurwitz exactly for 0 < K < 6 (Routh: 3 * 2 > K).
    #[test]
    fn routh_on_textbook_cubic() {
        for &(k, want) in &[
            (0.5, true),
            (5.99, true),
            (6.01, false),
            (-1.0, false),
            (6.0, false),
        ] {
            assert_eq!(is_hurwitz(&[k, 2.0, 3.0, 1.0]), want, "K = {k}");
        }
        // (s + 1)^6 is stable; s^2 + 1 is not strictly.
        assert!(is_hurwitz(&binomial(1.0, 6)));
        assert!(!is_hurwitz(&[1.0, 0.0, 1.0]));
    }

    /// Roots of (s + 1)(s + 2)(s - 3) and a product check.
    #[test]
    fn roots_of_known_cubic() {
        let p = mul(&mul(&[1.0, 1.0], &[2.0, 1.0]), &[-3.0, 1.0]);
        let r = roots(&p);
        let mut re: Vec<f64> = r.iter().map(|z| z.re).collect();
        re.sort_by(f64::total_cmp);
        for (a, b) in re.iter().zip([-2.0, -1.0, 3.0]) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    /// The Routh test and the roots agree on random polynomials.
    #[test]
    fn routh_agrees_with_roots() {
        let mut x = 0.123_f64;
        for _ in 0..500 {
            let c: Vec<f64> = (0..6)
                .map(|i| {
                    x = (x * 9301.0 + 49297.0) % 233280.0 / 233280.0;
                    if i == 5 {
                        1.0
                    } else {
                        0.2 + 4.0 * x
                    }
                })
                .collect();
            let by_roots = roots(&c).iter().all(|z| z.re < -1e-9);
            let margin = roots(&c)
                .iter()
                .map(|z| z.re.abs())
                .fold(f64::INFINITY, f64::min);
            if margin > 1e-6 {
                assert_eq!(is_hurwitz(&c), by_roots, "{c:?}");
            }
        }
    }
}
