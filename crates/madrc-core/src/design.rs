//! Design formulas of the paper, evaluated in `f64` when a controller is built.
//!
//! - filter Q0 coefficients `alpha` from `(s + gamma)^n` (section 4.1, eq. 9-10);
//! - the ESO matrix `A_m` of eq. (17), including the row `[-alpha0 .. -alpha(n-1), 1]`;
//! - observer gains `L` with `det[sI - (A_m - L C)] = (s + w0)^(n+1)` (eq. 18), for `A_m` as written;
//! - exact zero-order-hold and forward-Euler discretisations of a linear system.

use crate::linalg::{binomial_poly, expm, Mat, DMAX};

/// Filter coefficients `alpha = [alpha0, .., alpha(n-1)]` with
/// `(s + gamma)^n = s^n + alpha(n-1) s^(n-1) + .. + alpha0` (eq. 10). `gamma` in rad/s.
pub fn filter_alpha<const N: usize>(gamma: f64) -> [f64; N] {
    let mut c = [0.0; DMAX];
    binomial_poly(gamma, N, &mut c);
    let mut alpha = [0.0; N];
    alpha.copy_from_slice(&c[..N]);
    alpha
}

/// The ESO system matrix `A_m` of eq. (17) for the filter coefficients `alpha` (dimension n+1):
/// ones on the super-diagonal, row n (1-based) equal to `[-alpha0, .., -alpha(n-1), 1]`, last row zero.
pub fn observer_matrix(alpha: &[f64]) -> Mat {
    let n = alpha.len();
    let mut a = Mat::zeros(n + 1);
    for i in 0..n {
        a.a[i][i + 1] = 1.0;
    }
    for (j, &al) in alpha.iter().enumerate() {
        a.a[n - 1][j] -= al;
    }
    a
}

/// Observer gains `L` placing every eigenvalue of `A_m - L C` at `-w0` (eq. 18), for `A_m` exactly
/// as eq. (17) writes it.
///
/// Ackermann's formula `L = phi(A_m) O^-1 e_(n+1)` with `phi(s) = (s + w0)^(n+1)`. The observability
/// matrix `O = [C; C A_m; ..; C A_m^n]` of eq. (17) is the identity except for its last row
/// `[-alpha, 1]`, so `O^-1 e_(n+1) = e_(n+1)` and `L` is the last column of `phi(A_m)`.
/// With `alpha = 0` this reduces to the binomial coefficients of `(s + w0)^(n+1)`.
pub fn place_observer<const N: usize, const M: usize>(alpha: &[f64; N], w0: f64) -> [f64; M] {
    let a = observer_matrix(alpha);
    let mut c = [0.0; DMAX];
    binomial_poly(w0, M, &mut c);
    // Horner: v = (..((A + c_n) A + c_(n-1)) ..) e_M, with the leading coefficient 1.
    let mut v = [0.0; DMAX];
    v[M - 1] = 1.0;
    for k in (0..M).rev() {
        let mut w = [0.0; DMAX];
        for i in 0..M {
            let mut s = 0.0;
            for j in 0..M {
                s += a.a[i][j] * v[j];
            }
            w[i] = s;
        }
        w[M - 1] += c[k];
        v = w;
    }
    let mut l = [0.0; M];
    l.copy_from_slice(&v[..M]);
    l
}

/// A discretised linear system `x(k+1) = phi x(k) + gam[:, j] w_j(k)` for inputs `w_j` held over the
/// sample.
#[derive(Clone, Copy, Debug)]
pub struct Discrete {
    /// State transition (dimension `n`).
    pub phi: Mat,
    /// Input matrix, `n x inputs` stored in the leading columns.
    pub gam: [[f64; 2]; DMAX],
}

/// How the controller's continuous-time filter and observer are turned into difference equations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Discretization {
    /// Exact zero-order hold: `phi = exp(A Ts)`, `gam = int_0^Ts exp(A s) ds B`, computed once
    /// from the matrix exponential of the block matrix `[[A, B], [0, 0]] Ts`.
    #[default]
    ZeroOrderHold,
    /// Forward Euler: `phi = I + Ts A`, `gam = Ts B`.
    ForwardEuler,
}

/// Discretise `x' = A x + B w` (with at most two inputs, the columns of `b`) at sample time `ts` [s].
pub fn discretize(
    a: &Mat,
    b: &[[f64; 2]; DMAX],
    inputs: usize,
    ts: f64,
    how: Discretization,
) -> Discrete {
    let n = a.n;
    let mut out = Discrete {
        phi: Mat::zeros(n),
        gam: [[0.0; 2]; DMAX],
    };
    match how {
        Discretization::ForwardEuler => {
            out.phi = Mat::identity(n);
            for i in 0..n {
                for j in 0..n {
                    out.phi.a[i][j] += ts * a.a[i][j];
                }
                for k in 0..inputs {
                    out.gam[i][k] = ts * b[i][k];
                }
            }
        }
        Discretization::ZeroOrderHold => {
            let mut aug = Mat::zeros(n + inputs);
            for i in 0..n {
                for j in 0..n {
                    aug.a[i][j] = a.a[i][j] * ts;
                }
                for k in 0..inputs {
                    aug.a[i][n + k] = b[i][k] * ts;
                }
            }
            let e = expm(&aug);
            for i in 0..n {
                for j in 0..n {
                    out.phi.a[i][j] = e.a[i][j];
                }
                for k in 0..inputs {
                    out.gam[i][k] = e.a[i][n + k];
                }
            }
        }
    }
    out
}

/// The filter Q0 of eq. (9) in companion form, state `sigma_u = [u_f, .., u_f^(n-1)]` (eq. 11),
/// input `u_dot`: returns `(A_f, B_f)`.
pub fn filter_matrices(alpha: &[f64]) -> (Mat, [[f64; 2]; DMAX]) {
    let n = alpha.len();
    let mut a = Mat::zeros(n);
    for i in 0..n - 1 {
        a.a[i][i + 1] = 1.0;
    }
    for (j, &al) in alpha.iter().enumerate() {
        a.a[n - 1][j] = -al;
    }
    let mut b = [[0.0; 2]; DMAX];
    b[n - 1][0] = 1.0;
    (a, b)
}

/// The observer error dynamics `A_m - L C` of eq. (20) with its inputs `[B_zeta, L]` (eq. 18):
/// input 0 is `u_dot`, input 1 is the measured `z`.
pub fn observer_matrices(alpha: &[f64], l: &[f64]) -> (Mat, [[f64; 2]; DMAX]) {
    let n = alpha.len();
    let mut a = observer_matrix(alpha);
    let mut b = [[0.0; 2]; DMAX];
    for (i, &li) in l.iter().enumerate() {
        a.a[i][0] -= li;
        b[i][1] = li;
    }
    b[n - 1][0] = 1.0;
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// n = 1, by hand: A_m - L C = [[-alpha0 - L1, 1], [-L2, 0]] has polynomial
    /// s^2 + (gamma + L1) s + L2, so (s + w0)^2 needs L1 = 2 w0 - gamma, L2 = w0^2.
    #[test]
    fn first_order_gains_by_hand() {
        let alpha = filter_alpha::<1>(15.0);
        assert_eq!(alpha, [15.0]);
        let l = place_observer::<1, 2>(&alpha, 100.0);
        assert!((l[0] - 185.0).abs() < 1e-12);
        assert!((l[1] - 1.0e4).abs() < 1e-9);
    }

    /// Without the alpha row, the gains are the binomial coefficients of (s + w0)^(n+1): the paper's
    /// published L = (400, 6e4, 4e6, 1e8) for w0 = 100.
    #[test]
    fn zero_alpha_gives_binomial_gains() {
        let l = place_observer::<3, 4>(&[0.0; 3], 100.0);
        let want = [400.0, 6.0e4, 4.0e6, 1.0e8];
        for (a, b) in l.iter().zip(want) {
            assert!((a - b).abs() <= 1e-12 * b);
        }
    }

    /// Both discretisations of x' = A x + B w by hand, A = [[-a, 1], [0, -c]] with two inputs
    /// B = [[1, 0], [0, 2]]: Euler is I + T A, T B; the zero-order hold is exp(A T) and its
    /// integral, in closed form for this triangular A.
    #[test]
    fn discretisations_by_hand() {
        let (a, c, t) = (2.0f64, 5.0f64, 0.1f64);
        let mut m = Mat::zeros(2);
        m.a[0][0] = -a;
        m.a[0][1] = 1.0;
        m.a[1][1] = -c;
        let mut b = [[0.0; 2]; DMAX];
        b[0][0] = 1.0;
        b[1][1] = 2.0;
        let e = discretize(&m, &b, 2, t, Discretization::ForwardEuler);
        let want_phi = [[1.0 - a * t, t], [0.0, 1.0 - c * t]];
        let want_gam = [[t, 0.0], [0.0, 2.0 * t]];
        for i in 0..2 {
            for j in 0..2 {
                assert!((e.phi.a[i][j] - want_phi[i][j]).abs() < 1e-15);
                assert!((e.gam[i][j] - want_gam[i][j]).abs() < 1e-15);
            }
        }
        let z = discretize(&m, &b, 2, t, Discretization::ZeroOrderHold);
        let (ea, ec) = ((-a * t).exp(), (-c * t).exp());
        let e12 = (ea - ec) / (c - a);
        // Gamma = int_0^T exp(A s) ds B.
        let g11 = (1.0 - ea) / a;
        let i12 = ((1.0 - ea) / a - (1.0 - ec) / c) / (c - a);
        let g22 = 2.0 * (1.0 - ec) / c;
        let want_phi = [[ea, e12], [0.0, ec]];
        let want_gam = [[g11, 2.0 * i12], [0.0, g22]];
        for i in 0..2 {
            for j in 0..2 {
                assert!((z.phi.a[i][j] - want_phi[i][j]).abs() < 1e-14, "phi {i}{j}");
                assert!((z.gam[i][j] - want_gam[i][j]).abs() < 1e-14, "gam {i}{j}");
            }
        }
        // One input only: the same Phi and the first column.
        let one = discretize(&m, &b, 1, t, Discretization::ZeroOrderHold);
        for i in 0..2 {
            for j in 0..2 {
                assert!((one.phi.a[i][j] - want_phi[i][j]).abs() < 1e-14);
            }
            assert!((one.gam[i][0] - want_gam[i][0]).abs() < 1e-14);
        }
    }

    /// The filter and observer matrices by hand for n = 2: A_f = [[0, 1], [-a0, -a1]], B_f = e2;
    /// A_m - L C = [[-L1, 1, 0], [-a0 - L2, -a1, 1], [-L3, 0, 0]], inputs [e2, L].
    #[test]
    fn filter_and_observer_matrices_by_hand() {
        let alpha = [6.0, 5.0];
        let (af, bf) = filter_matrices(&alpha);
        assert_eq!(af.a[0][..2], [0.0, 1.0]);
        assert_eq!(af.a[1][..2], [-6.0, -5.0]);
        assert_eq!((bf[0][0], bf[1][0]), (0.0, 1.0));
        let l = [10.0, 20.0, 30.0];
        let (ao, bo) = observer_matrices(&alpha, &l);
        let want = [[-10.0, 1.0, 0.0], [-26.0, -5.0, 1.0], [-30.0, 0.0, 0.0]];
        for i in 0..3 {
            assert_eq!(ao.a[i][..3], want[i], "row {i}");
            assert_eq!(bo[i][1], l[i]);
        }
        assert_eq!((bo[0][0], bo[1][0], bo[2][0]), (0.0, 1.0, 0.0));
    }

    /// (s + 15)^3 = s^3 + 45 s^2 + 675 s + 3375: the paper's filter.
    #[test]
    fn paper_filter_coefficients() {
        assert_eq!(filter_alpha::<3>(15.0), [3375.0, 675.0, 45.0]);
    }
}
