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

/// A square matrix that [`balance_by`] can balance: read an entry, scale a row and a column.
pub trait Balanceable {
    /// Dimension.
    fn dim(&self) -> usize;
    /// Entry `(i, j)`.
    fn at(&self, i: usize, j: usize) -> f64;
    /// Divides row `i` by `f` and multiplies column `i` by `f` (`B = D^-1 A D` at `d_i = f`).
    fn scale(&mut self, i: usize, f: f64);
}

/// Diagonal balancing by powers of two (the Parlett-Reinsch iteration with radix 2, EISPACK
/// `balanc` and LAPACK `gebal` without permutations): multiplies `d[i]` by the scalings applied, so
/// that `B = D^-1 A D` has comparable row and column norms, in at most 64 sweeps. Exact in floating
/// point, since only powers of two are applied. The one statement of the iteration: the core's
/// fixed-size matrices and the library's dynamic ones both use it.
pub fn balance_by<M: Balanceable>(a: &mut M, d: &mut [f64]) {
    let n = a.dim();
    for _sweep in 0..64 {
        let mut done = true;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += abs(a.at(j, i));
                    r += abs(a.at(i, j));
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
            // The power of two f that brings the scaled column norm c f within a factor of two
            // of the row norm r / f.
            let mut f = 1.0;
            let mut g = r / 2.0;
            while c < g && f < 1e150 {
                f *= 2.0;
                c *= 4.0;
            }
            g = r * 2.0;
            while c >= g && f > 1e-150 {
                f /= 2.0;
                c /= 4.0;
            }
            if (c + r) / f < 0.95 * s {
                done = false;
                d[i] *= f;
                a.scale(i, f);
            }
        }
        if done {
            break;
        }
    }
}

impl Balanceable for Mat {
    fn dim(&self) -> usize {
        self.n
    }
    fn at(&self, i: usize, j: usize) -> f64 {
        self.a[i][j]
    }
    fn scale(&mut self, i: usize, f: f64) {
        for j in 0..self.n {
            self.a[i][j] /= f;
            self.a[j][i] *= f;
        }
    }
}

/// [`balance_by`] of a [`Mat`]: returns `d` with `B = D^-1 A D`.
fn balance(a: &mut Mat) -> [f64; DMAX] {
    let mut d = [1.0; DMAX];
    balance_by(a, &mut d);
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

    fn mat(rows: &[&[f64]]) -> Mat {
        let mut m = Mat::zeros(rows.len());
        for (i, r) in rows.iter().enumerate() {
            m.a[i][..r.len()].copy_from_slice(r);
        }
        m
    }

    /// The induced 1-norm is the largest absolute column sum.
    #[test]
    fn norm1_by_hand() {
        assert_eq!(mat(&[&[1.0, -2.0], &[-3.0, 4.0]]).norm1(), 6.0);
        assert_eq!(mat(&[&[-5.0, 1.0], &[-3.0, 1.0]]).norm1(), 8.0);
        assert_eq!(Mat::zeros(3).norm1(), 0.0);
    }

    /// Balancing applies powers of two only (so `D B D^-1` gives back A exactly), brings a pair
    /// of off-diagonal entries 1e12 apart to within a factor of 4, and leaves a balanced matrix
    /// alone.
    #[test]
    fn balance_by_hand() {
        let a = mat(&[&[1.0, 1e6], &[1e-6, 2.0]]);
        let mut b = a;
        let d = balance(&mut b);
        for &di in &d[..2] {
            assert_eq!(di.log2().fract(), 0.0, "{di} is a power of two");
        }
        let ratio = b.a[0][1].abs() / b.a[1][0].abs();
        assert!((0.25..=4.0).contains(&ratio), "{:?}", b.a);
        for i in 0..2 {
            for j in 0..2 {
                assert_eq!(b.a[i][j] * d[i] / d[j], a.a[i][j]);
            }
        }
        assert_eq!((b.a[0][0], b.a[1][1]), (1.0, 2.0));
        let mut c = mat(&[&[1.0, 3.0], &[2.0, 4.0]]);
        let before = c;
        assert_eq!(&balance(&mut c)[..2], &[1.0, 1.0]);
        assert_eq!(c.a, before.a);
        // A row or a column of zeros off the diagonal: nothing to balance against.
        let mut z = mat(&[&[1.0, 1e9], &[0.0, 2.0]]);
        assert_eq!(&balance(&mut z)[..2], &[1.0, 1.0]);
    }

    /// exp of an upper-triangular 2 x 2 block in closed form,
    /// exp([[a, c], [0, d]]) = [[e^a, c (e^a - e^d) / (a - d)], [0, e^d]], with a norm of 60 (so
    /// scaling and squaring matter: the unscaled Taylor series of e^-60 cancels to garbage).
    /// A triangular block cannot be balanced (a zero column), and each of the s squarings after
    /// scaling by 2^-s costs about one rounding: the tolerance grows with ||A||_1 (2^11 eps for
    /// c = 1e3), the known price of scaling and squaring on a non-normal matrix.
    #[test]
    fn expm_closed_forms() {
        for (a, c, d, tol) in [
            (-1.0, 1e3, -3.0, 1e-11),
            (-30.0, 0.5, -29.0, 1e-13),
            (0.2, -4e-7, 1.5, 1e-14),
        ] {
            let e = expm(&mat(&[&[a, c], &[0.0, d]]));
            let (ea, ed) = (f64::exp(a), f64::exp(d));
            let off = c * (ea - ed) / (a - d);
            assert!(
                (e.a[0][0] - ea).abs() <= tol * ea,
                "{a}: {} vs {ea}",
                e.a[0][0]
            );
            assert!((e.a[1][1] - ed).abs() <= tol * ed);
            assert!(
                (e.a[0][1] - off).abs() <= tol * off.abs(),
                "{} vs {off}",
                e.a[0][1]
            );
            assert_eq!(e.a[1][0], 0.0);
        }
        // Full 2 x 2 matrices by e^m (cosh q I + sinh q / q (A - m I)), m = tr/2,
        // q^2 = m^2 - det: a dense one with no zero entry in any power, and one whose
        // off-diagonal entries are 1e12 apart (balancing brings it to norm 4; undoing the
        // balancing must put the 1e6 back).
        for (rows, tol) in [
            ([[0.1, 0.2], [0.3, 0.4]], 1e-15),
            ([[-1.0, 1e6], [1e-6, -3.0]], 1e-14),
        ] {
            let a = mat(&[&rows[0], &rows[1]]);
            let m = (rows[0][0] + rows[1][1]) / 2.0;
            let det = rows[0][0] * rows[1][1] - rows[0][1] * rows[1][0];
            let q = (m * m - det).sqrt();
            let e = expm(&a);
            for i in 0..2 {
                for j in 0..2 {
                    let id = if i == j { 1.0 } else { 0.0 };
                    let want = m.exp() * (q.cosh() * id + q.sinh() / q * (rows[i][j] - m * id));
                    assert!(
                        (e.a[i][j] - want).abs() <= tol * want.abs(),
                        "{rows:?} [{i}][{j}] {} vs {want}",
                        e.a[i][j]
                    );
                }
            }
        }
    }

    /// Singular is judged relative to the matrix's size: a pivot of 4e-12 is singular against a
    /// norm of 2e4 (relative 2e-16), not against a norm of 1e-4.
    #[test]
    fn solve_singularity_is_relative() {
        let big = mat(&[&[1e4, 1e4], &[1e4, 1e4 + 4e-12]]);
        assert!(solve(&big, &[1.0, 1.0]).is_none());
        let small = mat(&[&[1e-4, 0.0], &[0.0, 4e-12]]);
        let x = solve(&small, &[1.0, 1.0]).unwrap();
        assert!((x[1] - 2.5e11).abs() < 1e-3);
    }

    /// Balancing's defining property on an ESO error matrix `A_m - L C` with `L` the binomial
    /// gains of w0 = 1000 (entries from 1 to 1e12): afterwards every row's off-diagonal sum is
    /// within a factor of 8 of its column's (before: 1e12 apart), the result is a fixed point
    /// (balancing it again changes nothing), D B D^-1 gives back A exactly, and the 1-norm falls
    /// by more than 1e8.
    #[test]
    fn balance_equalises_an_eso_matrix() {
        let mut l = [0.0; 5];
        binomial_poly(1000.0, 4, &mut l);
        // (s + w0)^4 = s^4 + 4e3 s^3 + 6e6 s^2 + 4e9 s + 1e12: L = [4e3, 6e6, 4e9, 1e12].
        let gains = [l[3], l[2], l[1], l[0]];
        let mut a = Mat::zeros(4);
        for i in 0..4 {
            a.a[i][0] = -gains[i];
            if i + 1 < 4 {
                a.a[i][i + 1] = 1.0;
            }
        }
        let mut b = a;
        let d = balance(&mut b);
        let sums = |m: &Mat, i: usize| {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..4 {
                if j != i {
                    c += m.a[j][i].abs();
                    r += m.a[i][j].abs();
                }
            }
            (c, r)
        };
        let (c, r) = sums(&a, 0);
        assert!(
            c / r > 1e12,
            "the test matrix starts unbalanced: {c} vs {r}"
        );
        for i in 0..4 {
            let (c, r) = sums(&b, i);
            assert!((0.125..=8.0).contains(&(c / r)), "row {i}: {c} vs {r}");
            for j in 0..4 {
                assert_eq!(b.a[i][j] * d[i] / d[j], a.a[i][j]);
            }
        }
        let mut again = b;
        assert_eq!(&balance(&mut again)[..4], &[1.0; 4]);
        assert_eq!(again.a, b.a);
        assert!(
            b.norm1() < a.norm1() * 1e-8,
            "{} vs {}",
            b.norm1(),
            a.norm1()
        );
    }
}
