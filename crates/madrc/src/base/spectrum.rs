//! Eigenvalues of loop matrices, computed as MATLAB's `eig` does for a nonsymmetric matrix, and how
//! far each can be trusted.
//!
//! The loop matrices of high-gain designs mix entries from 1e-3 to 1e16 (observer gains `w0^(n+1)`
//! times K0). The QR algorithm is backward stable in the *norm* of the matrix, so without scaling an
//! eigenvalue of size 10 can be lost in an error of size `1e-16 * 1e16`. [`balance`] first applies a
//! diagonal similarity by powers of two (exact in floating point) that makes every row and column of
//! comparable norm, as LAPACK's `dgebal` (job 'S') does; nalgebra offers no balancing, so the
//! loop matrices use madrc-core's `linalg::balance_by`, the one statement of the iteration, which
//! also balances the core's fixed-size matrices when a controller is built.
//! [`Spectrum::uncertainty`] then estimates each eigenvalue's error by solving a perturbed
//! problem: the balanced matrix plus random perturbations of the size of the solver's backward
//! error. This captures both ill-conditioned simple eigenvalues and multiple ones (whose error grows
//! like `eps^(1/m)`), where a first-order condition number would say "infinite".

use nalgebra::{Complex, DMatrix};
use rand::{Rng, SeedableRng};

/// A dynamic matrix for madrc-core's balancing (the one statement of Parlett-Reinsch).
struct Dynamic<'a>(&'a mut DMatrix<f64>);

impl madrc_core::linalg::Balanceable for Dynamic<'_> {
    fn dim(&self) -> usize {
        self.0.nrows()
    }
    fn at(&self, i: usize, j: usize) -> f64 {
        self.0[(i, j)]
    }
    fn scale(&mut self, i: usize, f: f64) {
        let n = self.0.nrows();
        for j in 0..n {
            self.0[(i, j)] /= f;
            self.0[(j, i)] *= f;
        }
    }
}

/// QR iterations at most (nalgebra's default is unbounded: a NaN would spin forever).
const MAX_QR_ITERATIONS: usize = 10_000;

/// Balances `a`: returns `(D^-1 a D, d)` with `D = diag(d)`, `d` powers of two.
pub fn balance(a: &DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>) {
    let n = a.nrows();
    let mut b = a.clone();
    let mut d = vec![1.0; n];
    if b.iter().any(|x| !x.is_finite()) {
        return (b, d);
    }
    madrc_core::linalg::balance_by(&mut Dynamic(&mut b), &mut d);
    (b, d)
}

/// Eigenvalues of `a` after balancing, sorted by decreasing real part then imaginary part; `None`
/// when `a` has a non-finite entry or the QR iteration does not converge.
pub fn eigenvalues(a: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let (b, _) = balance(a);
    raw_eigenvalues(&b)
}

fn raw_eigenvalues(b: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    if b.nrows() == 0 {
        return Some(Vec::new());
    }
    if b.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let schur = nalgebra::linalg::Schur::try_new(b.clone(), f64::EPSILON, MAX_QR_ITERATIONS)?;
    let mut e: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    if e.iter().any(|z| !z.re.is_finite() || !z.im.is_finite()) {
        return None;
    }
    sort(&mut e);
    Some(e)
}

/// Sorts by decreasing real part, then decreasing imaginary part.
pub fn sort(e: &mut [Complex<f64>]) {
    e.sort_by(|x, y| y.re.total_cmp(&x.re).then(y.im.total_cmp(&x.im)));
}

/// Eigenvalues with an error estimate each.
#[derive(Clone, Debug, PartialEq)]
pub struct Spectrum {
    /// Eigenvalues, sorted by decreasing real part.
    pub values: Vec<Complex<f64>>,
    /// Estimated absolute error of each eigenvalue (same unit as the eigenvalue): the largest
    /// change under two random perturbations of the balanced matrix of relative size
    /// `PERTURBATION` (a few times the QR algorithm's backward error), times ten.
    pub uncertainty: Vec<f64>,
}

/// Relative size of the perturbations that probe each eigenvalue's sensitivity.
pub const PERTURBATION: f64 = 8.0 * f64::EPSILON;

/// Eigenvalues of `a` (balanced) with their error estimates; `None` as for [`eigenvalues`].
pub fn spectrum(a: &DMatrix<f64>) -> Option<Spectrum> {
    let (b, _) = balance(a);
    let values = raw_eigenvalues(&b)?;
    let n = b.nrows();
    let norm = b.norm();
    let mut uncertainty = vec![0.0f64; values.len()];
    // Fixed seed: the same matrix always gets the same estimate.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
    for _ in 0..2 {
        let g = DMatrix::<f64>::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        let gn = g.norm().max(f64::MIN_POSITIVE);
        let p = &b + g * (PERTURBATION * norm / gn);
        let Some(pv) = raw_eigenvalues(&p) else {
            uncertainty.iter_mut().for_each(|u| *u = f64::INFINITY);
            break;
        };
        // Match each eigenvalue to its nearest unused perturbed one.
        let mut used = vec![false; pv.len()];
        for (k, z) in values.iter().enumerate() {
            let (mut best, mut dist) = (usize::MAX, f64::INFINITY);
            for (j, w) in pv.iter().enumerate() {
                let d = (z - w).norm();
                if !used[j] && d < dist {
                    (best, dist) = (j, d);
                }
            }
            if best != usize::MAX {
                used[best] = true;
            }
            uncertainty[k] = uncertainty[k].max(10.0 * dist);
        }
    }
    Some(Spectrum {
        values,
        uncertainty,
    })
}

/// `exp(a)`, computed on the balanced matrix: `exp(a) = D exp(D^-1 a D) D^-1` (exact scaling by
/// powers of two), which keeps the Padé approximant's norm, and so its squarings, small.
pub fn expm(a: &DMatrix<f64>) -> DMatrix<f64> {
    let (b, d) = balance(a);
    let mut e = b.exp();
    let n = a.nrows();
    for i in 0..n {
        for j in 0..n {
            e[(i, j)] *= d[i] / d[j];
        }
    }
    e
}
