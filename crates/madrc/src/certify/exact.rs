//! The characteristic polynomial and the transfer numerator of a matrix of floats, exactly.
//!
//! Every float is a rational number; Faddeev and LeVerrier's recursion over `BigRational` gives
//! `det(s I - A)` and `adj(s I - A)` with no rounding at all, and each coefficient is then enclosed
//! by the two floats next to it ([`enclose`], checked by exact comparison). Used for the
//! controller, whose matrices are fixed floats, so the proof has no error there.

use super::interval::Iv;
use num_bigint::BigInt;
use num_rational::BigRational;
use num_traits::{ToPrimitive, Zero};

/// An exact rational from a finite float.
pub fn rational(x: f64) -> BigRational {
    BigRational::from_float(x).unwrap_or_else(BigRational::zero)
}

/// The tightest float interval holding the rational `r`.
pub fn enclose(r: &BigRational) -> Iv {
    let f = r.to_f64().unwrap_or(f64::NAN);
    if !f.is_finite() {
        return Iv::new(f64::NEG_INFINITY, f64::INFINITY);
    }
    let mut lo = f;
    while rational(lo) > *r {
        lo = lo.next_down();
    }
    let mut hi = f;
    while rational(hi) < *r {
        hi = hi.next_up();
    }
    Iv::new(lo, hi)
}

type Mat = Vec<Vec<BigRational>>;

fn matmul(a: &Mat, b: &Mat) -> Mat {
    let n = a.len();
    (0..n)
        .map(|i| {
            (0..n)
                .map(|j| {
                    let mut s = BigRational::zero();
                    for k in 0..n {
                        if !a[i][k].is_zero() && !b[k][j].is_zero() {
                            s += &a[i][k] * &b[k][j];
                        }
                    }
                    s
                })
                .collect()
        })
        .collect()
}

/// `det(s I - A)` (coefficients `d[0] .. d[m]`, `d[m] = 1`) and the numerator
/// `c adj(s I - A) b + dd det(s I - A)` (coefficients `0 ..= m`) of `c (sI - A)^-1 b + dd`, all
/// exact.
pub fn transfer(
    a: &[Vec<BigRational>],
    b: &[BigRational],
    c: &[BigRational],
    dd: &BigRational,
) -> (Vec<BigRational>, Vec<BigRational>) {
    let m = a.len();
    let a: Mat = a.to_vec();
    let mut den = vec![BigRational::zero(); m + 1];
    den[m] = BigRational::from_integer(BigInt::from(1));
    let mut num = vec![BigRational::zero(); m + 1];
    // M_1 = I; c_(m-k) = -tr(A M_k)/k; M_(k+1) = A M_k + c_(m-k) I;
    // adj(sI - A) = sum_k M_k s^(m-k).
    let mut mk: Mat = (0..m)
        .map(|i| {
            (0..m)
                .map(|j| {
                    if i == j {
                        BigRational::from_integer(BigInt::from(1))
                    } else {
                        BigRational::zero()
                    }
                })
                .collect()
        })
        .collect();
    for k in 1..=m {
        // c M_k b: the coefficient of s^(m-k) in c adj b.
        let mut cb = BigRational::zero();
        for i in 0..m {
            if c[i].is_zero() {
                continue;
            }
            for j in 0..m {
                if !b[j].is_zero() && !mk[i][j].is_zero() {
                    cb += &c[i] * &mk[i][j] * &b[j];
                }
            }
        }
        num[m - k] += cb;
        let am = matmul(&a, &mk);
        let mut tr = BigRational::zero();
        for i in 0..m {
            tr += &am[i][i];
        }
        let ck = -tr / BigRational::from_integer(BigInt::from(k as u64));
        den[m - k] = ck.clone();
        mk = am;
        for i in 0..m {
            mk[i][i] += &ck;
        }
    }
    for i in 0..=m {
        num[i] += dd * &den[i];
    }
    (den, num)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(x: f64) -> BigRational {
        rational(x)
    }

    /// A = [[0, 1], [-2, -3]], b = [0, 1], c = [1, 0]: det(sI - A) = s^2 + 3 s + 2 and
    /// c adj b = 1; with dd = 0.5 the numerator is 0.5 s^2 + 1.5 s + 2.
    #[test]
    fn a_companion_matrix_gives_its_polynomial() {
        let a = vec![vec![r(0.0), r(1.0)], vec![r(-2.0), r(-3.0)]];
        let (den, num) = transfer(&a, &[r(0.0), r(1.0)], &[r(1.0), r(0.0)], &r(0.5));
        assert_eq!(den, vec![r(2.0), r(3.0), r(1.0)]);
        assert_eq!(num, vec![r(2.0), r(1.5), r(0.5)]);
    }

    /// 1/3 is no float: its enclosure is the two floats on either side; 0.25 is one.
    #[test]
    fn enclosures_are_the_neighbouring_floats() {
        let third = BigRational::new(BigInt::from(1), BigInt::from(3));
        let e = enclose(&third);
        assert_eq!(e.hi, e.lo.next_up());
        assert!(rational(e.lo) < third && rational(e.hi) > third);
        let q = enclose(&r(0.25));
        assert_eq!((q.lo, q.hi), (0.25, 0.25));
    }
}
