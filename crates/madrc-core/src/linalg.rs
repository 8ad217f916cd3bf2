//! Small dense matrices of runtime size (at most [`DMAX`]) in `f64`, used only while a
//! controller is designed and discretised (never inside `step`).
//!
//! Written by hand rather than taken from a linear-algebra crate because the core is
//! `no_std` without allocation and needs only a product, a 1-norm and a matrix exponential.

/// Largest matrix dimension handled by the design helpers.
pub const DMAX: usize = 16;

/// A square matrix of dimension `n <= DMAX`, stored row-major in a fixed array.
#[derive(Clone, Copy, Debug)]
pub struct Mat {
    /// Dimension.
    pub n: usize,
    /// Entries; only the leading `n x n` block is meaningful.
    pub a: [[f64; DMAX]; DMAX],
}

impl Mat {
    /// The `n x n` zero matrix.
    pub fn zeros(n: usize) -> Self {
        debug_assert!(n <= DMAX);
        Mat {
            n,
            a: [[0.0; DMAX]; DMAX],
        }
    }

    /// The `n x n` identity.
    pub fn identity(n: usize) -> Self {
        let mut m = Self::zeros(n);
        for i in 0..n {
            m.a[i][i] = 1.0;
        }
        m
    }

    /// Matrix product `self * o`.
    pub fn mul(&self, o: &Mat) -> Mat {
        let n = self.n;
        let mut r = Mat::zeros(n);
        for i in 0..n {
            for k in 0..n {
                let x = self.a[i][k];
                if x != 0.0 {
                    for j in 0..n {
                        r.a[i][j] += x * o.a[k][j];
                    }
                }
            }
        }
        r
    }

    /// Every entry multiplied by `s`.
    pub fn scaled(&self, s: f64) -> Mat {
        let mut r = *self;
        for i in 0..self.n {
            for j in 0..self.n {
                r.a[i][j] *= s;
            }
        }
        r
    }

    /// Induced 1-norm (largest absolute column sum).
    pub fn norm1(&self) -> f64 {
        let mut best = 0.0;
        for j in 0..self.n {
            let mut s = 0.0;
            for i in 0..self.n {
                s += abs(self.a[i][j]);
            }
            if s > best {
                best = s;
            }
        }
        best
    }
}

fn abs(x: f64) -> f64 {
    if x < 0.0 {
        -x
    } else {
        x
    }
}

/// Diagonal balancing by powers of two (the Parlett-Reinsch iteration, as in LAPACK `gebal`
/// without permutations): returns `d` with `B = D^-1 A D` having comparable row and column norms.
/// Exact in floating point, since only powers of two are applied.
fn balance(a: &mut Mat) -> [f64; DMAX] {
    let n = a.n;
    let mut d = [1.0; DMAX];
    for _sweep in 0..64 {
        let mut done = true;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += abs(a.a[j][i]);
                    r += abs(a.a[i][j]);
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            // A non-finite norm would never settle (inf / 4 = inf): leave such a row alone; the
            // caller's finiteness check refuses the result.
            if !s.is_finite() {
                continue;
            }
            let mut f = 1.0;
            let mut g = r / 2.0;
            while c < g && f < 1e150 {
                f *= 2.0;
                c *= 4.0;
            }
            g = r * 2.0;
            while c > g && f > 1e-150 {
                f /= 2.0;
                c /= 4.0;
            }
            if (c + r) / f < 0.95 * s {
                done = false;
                d[i] *= f;
                for j in 0..n {
                    a.a[i][j] /= f;
                    a.a[j][i] *= f;
                }
            }
        }
        if done {
            break;
        }
    }
    d
}

/// Matrix exponential `exp(A)` by balancing, scaling and squaring, and a Taylor series.
///
/// The Taylor series is summed until a term no longer changes the sum in `f64` (at most 40
/// terms) after scaling to `||A / 2^s||_1 <= 1/2`, which bounds the truncation error far below
/// machine precision; balancing keeps companion matrices with widely spread coefficients
/// (such as an ESO with `w0^(n+1)` in one corner) well conditioned for the squarings.
pub fn expm(a: &Mat) -> Mat {
    let n = a.n;
    let mut b = *a;
    let d = balance(&mut b);
    let mut s = 0u32;
    let mut norm = b.norm1();
    while norm > 0.5 && s < 1000 {
        norm /= 2.0;
        s += 1;
    }
    let mut scale = 1.0;
    for _ in 0..s {
        scale /= 2.0;
    }
    let b = b.scaled(scale);
    let mut sum = Mat::identity(n);
    let mut term = Mat::identity(n);
    for k in 1..40 {
        term = term.mul(&b).scaled(1.0 / k as f64);
        let mut changed = false;
        for i in 0..n {
            for j in 0..n {
                let old = sum.a[i][j];
                sum.a[i][j] += term.a[i][j];
                if sum.a[i][j] != old {
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    for _ in 0..s {
        sum = sum.mul(&sum);
    }
    for i in 0..n {
        for j in 0..n {
            sum.a[i][j] *= d[i] / d[j];
        }
    }
    sum
}

/// Solves `A x = b` by Gaussian elimination with partial pivoting; `None` if `A` is singular to
/// working precision.
pub fn solve(a: &Mat, b: &[f64]) -> Option<[f64; DMAX]> {
    let n = a.n;
    let mut m = *a;
    let mut x = [0.0; DMAX];
    x[..n].copy_from_slice(&b[..n]);
    let scale = m.norm1().max(f64::MIN_POSITIVE);
    for c in 0..n {
        let mut p = c;
        for r in c + 1..n {
            if abs(m.a[r][c]) > abs(m.a[p][c]) {
                p = r;
            }
        }
        if abs(m.a[p][c]) <= 1e-14 * scale {
            return None;
        }
        m.a.swap(c, p);
        x.swap(c, p);
        for r in c + 1..n {
            let f = m.a[r][c] / m.a[c][c];
            for k in c..n {
                m.a[r][k] -= f * m.a[c][k];
            }
            x[r] -= f * x[c];
        }
    }
    for c in (0..n).rev() {
        let mut s = x[c];
        for k in c + 1..n {
            s -= m.a[c][k] * x[k];
        }
        x[c] = s / m.a[c][c];
    }
    Some(x)
}

/// Coefficients of `(s + w)^k` in ascending powers: `out[i]` multiplies `s^i`, `i = 0..=k`.
pub fn binomial_poly(w: f64, k: usize, out: &mut [f64]) {
    out[..=k].iter_mut().for_each(|c| *c = 0.0);
    out[0] = 1.0;
    for deg in 1..=k {
        // multiply the degree-(deg-1) polynomial by (s + w)
        for i in (0..=deg).rev() {
            let lower = if i > 0 { out[i - 1] } else { 0.0 };
            out[i] = out[i] * w + lower;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (s + 2)^3 = s^3 + 6 s^2 + 12 s + 8.
    #[test]
    fn binomial_poly_matches_hand_expansion() {
        let mut c = [0.0; 4];
        binomial_poly(2.0, 3, &mut c);
        assert_eq!(c, [8.0, 12.0, 6.0, 1.0]);
    }

    /// A 3 x 3 system with a known solution, needing a row swap.
    #[test]
    fn solve_known_system() {
        let mut a = Mat::zeros(3);
        a.a[0] = [
            0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        ];
        a.a[1][0] = 1.0;
        a.a[1][2] = 3.0;
        a.a[2][0] = 4.0;
        a.a[2][1] = 1.0;
        // x = (1, 2, 3): b = (2*2 + 3, 1 + 9, 4 + 2)
        let x = solve(&a, &[7.0, 10.0, 6.0]).unwrap();
        for (g, w) in x.iter().zip([1.0, 2.0, 3.0]) {
            assert!((g - w).abs() < 1e-14);
        }
        assert!(solve(&Mat::zeros(2), &[1.0, 1.0]).is_none());
    }

    /// exp of a nilpotent Jordan block is the truncated series, exp of a diagonal is exp.
    #[test]
    fn expm_of_known_matrices() {
        let mut j = Mat::zeros(3);
        j.a[0][1] = 1.0;
        j.a[1][2] = 1.0;
        let e = expm(&j.scaled(2.0));
        assert!((e.a[0][1] - 2.0).abs() < 1e-15);
        assert!((e.a[0][2] - 2.0).abs() < 1e-15);
        assert!((e.a[0][0] - 1.0).abs() < 1e-15);
        let mut d = Mat::zeros(2);
        d.a[0][0] = -3.0;
        d.a[1][1] = 0.5;
        let e = expm(&d);
        assert!((e.a[0][0] - (-3.0f64).exp()).abs() < 1e-14);
        assert!((e.a[1][1] - 0.5f64.exp()).abs() < 1e-14);
        // rotation generator: exp([[0, -w], [w, 0]]) = [[cos, -sin], [sin, cos]]
        let mut r = Mat::zeros(2);
        r.a[0][1] = -7.0;
        r.a[1][0] = 7.0;
        let e = expm(&r);
        assert!((e.a[0][0] - 7.0f64.cos()).abs() < 1e-13);
        assert!((e.a[1][0] - 7.0f64.sin()).abs() < 1e-13);
    }
}
