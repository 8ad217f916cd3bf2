//! The closed loop as an exact linear system, for a plant with constant b and no dead-zone.
//!
//! Continuous time, state `X = [Y (n), sigma_u (n), zeta_hat (n+1), u]`, input y*:
//!
//! ```text
//! Y' = A_p Y + b e_n u                       (eq. 1 / eq. 3 with g = 0)
//! u' = u_dot = -zeta_hat(n+1)                (eq. 21)
//! sigma_u' = A_f sigma_u + e_n u_dot         (eq. 9)
//! zeta_hat' = (A_m - L C) zeta_hat + B_zeta u_dot + L z,  z = beta (y - y*) + u_f   (eq. 7, 18)
//! ```
//!
//! Sampled data, exactly as [`crate::solve::sim::simulate`] runs it: at sample k the law uses the current
//! estimate, the held command becomes `u(k) = u(k-1) + Ts u_dot(k)`, the plant advances by its exact
//! zero-order-hold map (matrix exponential) and the filter and ESO by the controller's
//! discretisation. All matrices here are built from the continuous model with nalgebra's own
//! matrix exponential, independently of `madrc-core`'s discretisation.

use crate::control::controller::{ControllerSpec, Observer};
use madrc_core::design::{filter_alpha, place_observer};
use madrc_core::Discretization;
use nalgebra::{DMatrix, DVector};

/// A linear system `x' = A x + B r` (or `x(k+1) = A x(k) + B r(k)`), output `y = C x`.
#[derive(Clone, Debug)]
pub struct LinearSystem {
    /// State matrix.
    pub a: DMatrix<f64>,
    /// Input vector (the reference y*).
    pub b: DVector<f64>,
    /// Output row selecting y.
    pub c: DVector<f64>,
}

/// Filter and ESO coefficients of a run-time spec: `(alpha, L)`.
pub fn coefficients(spec: &ControllerSpec) -> (Vec<f64>, Vec<f64>) {
    macro_rules! by_order {
        ($($n:literal $m:literal),*) => {
            match spec.order {
                $($n => {
                    let alpha = filter_alpha::<$n>(spec.gamma);
                    let l = match &spec.observer {
                        Observer::Bandwidth(w0) => place_observer::<$n, $m>(&alpha, *w0).to_vec(),
                        Observer::Explicit(l) => l.clone(),
                    };
                    (alpha.to_vec(), l)
                })*
                _ => (Vec::new(), Vec::new()),
            }
        };
    }
    by_order!(1 2, 2 3, 3 4, 4 5, 5 6, 6 7, 7 8, 8 9)
}

/// The companion matrix of `s^k + c(k-1) s^(k-1) + .. + c0` (ones above the diagonal, `-c` in
/// the last row), as in eq. (1) and eq. (9).
pub fn companion(coef: &[f64]) -> DMatrix<f64> {
    let k = coef.len();
    let mut m = DMatrix::zeros(k, k);
    for i in 0..k - 1 {
        m[(i, i + 1)] = 1.0;
    }
    for (j, c) in coef.iter().enumerate() {
        m[(k - 1, j)] = -c;
    }
    m
}

struct Blocks {
    n: usize,
    ap: DMatrix<f64>,
    bp: DVector<f64>,
    af: DMatrix<f64>,
    bf: DVector<f64>,
    ao: DMatrix<f64>,
    bou: DVector<f64>,
    boz: DVector<f64>,
    beta: f64,
}

fn blocks(a: &[f64], b: f64, spec: &ControllerSpec) -> Blocks {
    let n = a.len();
    let (alpha, l) = coefficients(spec);
    let ap = companion(a);
    let mut bp = DVector::zeros(n);
    bp[n - 1] = b;
    let af = companion(&alpha);
    let mut bf = DVector::zeros(n);
    bf[n - 1] = 1.0;
    // A_m of eq. (17), then A_m - L C.
    let mut ao = DMatrix::zeros(n + 1, n + 1);
    for i in 0..n {
        ao[(i, i + 1)] = 1.0;
    }
    for (j, al) in alpha.iter().enumerate() {
        ao[(n - 1, j)] -= al;
    }
    for (i, li) in l.iter().enumerate() {
        ao[(i, 0)] -= li;
    }
    let mut bou = DVector::zeros(n + 1);
    bou[n - 1] = 1.0;
    let boz = DVector::from_vec(l);
    Blocks {
        n,
        ap,
        bp,
        af,
        bf,
        ao,
        bou,
        boz,
        beta: spec.k0 * spec.b_sign,
    }
}

/// Index ranges of the loop state.
fn idx(n: usize) -> (usize, usize, usize, usize) {
    (0, n, 2 * n, 3 * n + 1)
}

/// The continuous-time closed loop of plant `a` (eq. 1 convention), constant `b`, and `spec`.
pub fn continuous_loop(a: &[f64], b: f64, spec: &ControllerSpec) -> LinearSystem {
    let k = blocks(a, b, spec);
    let n = k.n;
    let (ip, is, io, iu) = idx(n);
    let dim = 3 * n + 2;
    let mut m = DMatrix::zeros(dim, dim);
    let mut bin = DVector::zeros(dim);
    // u_dot = -zeta_hat(n+1) as a row over X
    let mut udot = DVector::zeros(dim);
    udot[io + n] = -1.0;
    m.view_mut((ip, ip), (n, n)).copy_from(&k.ap);
    for i in 0..n {
        m[(ip + i, iu)] += k.bp[i];
    }
    m.view_mut((is, is), (n, n)).copy_from(&k.af);
    m.view_mut((io, io), (n + 1, n + 1)).copy_from(&k.ao);
    for j in 0..dim {
        for i in 0..n {
            m[(is + i, j)] += k.bf[i] * udot[j];
        }
        for i in 0..=n {
            m[(io + i, j)] += k.bou[i] * udot[j];
        }
        m[(iu, j)] += udot[j];
    }
    // z = beta y - beta y* + u_f
    for i in 0..=n {
        m[(io + i, ip)] += k.boz[i] * k.beta;
        m[(io + i, is)] += k.boz[i];
        bin[io + i] -= k.boz[i] * k.beta;
    }
    let mut c = DVector::zeros(dim);
    c[ip] = 1.0;
    LinearSystem { a: m, b: bin, c }
}

/// Zero-order-hold map of `x' = A x + B w` at `ts` [s]: `(exp(A Ts), int_0^Ts exp(A s) ds B)`.
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, ts: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * ts));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * ts));
    let e = crate::base::spectrum::expm(&aug);
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

fn discretise(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    ts: f64,
    how: Discretization,
) -> (DMatrix<f64>, DMatrix<f64>) {
    match how {
        Discretization::ZeroOrderHold => zoh(a, b, ts),
        Discretization::ForwardEuler => (DMatrix::identity(a.nrows(), a.ncols()) + a * ts, b * ts),
    }
}

/// The sampled-data closed loop at sample time `ts`, state `[Y, sigma_u, zeta_hat, u_held]` at the
/// sample instants, input y*(k).
pub fn sampled_loop(a: &[f64], b: f64, spec: &ControllerSpec, ts: f64) -> LinearSystem {
    let k = blocks(a, b, spec);
    let n = k.n;
    let (ip, is, io, iu) = idx(n);
    let dim = 3 * n + 2;
    let (phi_p, gam_p) = zoh(
        &k.ap,
        &DMatrix::from_column_slice(n, 1, k.bp.as_slice()),
        ts,
    );
    let (phi_f, gam_f) = discretise(
        &k.af,
        &DMatrix::from_column_slice(n, 1, k.bf.as_slice()),
        ts,
        spec.discretization,
    );
    let mut bo = DMatrix::zeros(n + 1, 2);
    bo.set_column(0, &k.bou);
    bo.set_column(1, &k.boz);
    let (phi_o, gam_o) = discretise(&k.ao, &bo, ts, spec.discretization);

    // Row maps over X(k): u_dot(k), z(k), u(k) = u(k-1) + ts u_dot(k).
    let mut udot = DVector::zeros(dim);
    udot[io + n] = -1.0;
    let mut z = DVector::zeros(dim);
    z[ip] = k.beta;
    z[is] = 1.0;
    let z_r = -k.beta;
    let mut unew = udot.clone() * ts;
    unew[iu] += 1.0;

    let mut f = DMatrix::zeros(dim, dim);
    let mut g = DVector::zeros(dim);
    f.view_mut((ip, ip), (n, n)).copy_from(&phi_p);
    f.view_mut((is, is), (n, n)).copy_from(&phi_f);
    f.view_mut((io, io), (n + 1, n + 1)).copy_from(&phi_o);
    for j in 0..dim {
        for i in 0..n {
            f[(ip + i, j)] += gam_p[(i, 0)] * unew[j];
            f[(is + i, j)] += gam_f[(i, 0)] * udot[j];
        }
        for i in 0..=n {
            f[(io + i, j)] += gam_o[(i, 0)] * udot[j] + gam_o[(i, 1)] * z[j];
        }
        f[(iu, j)] = unew[j];
    }
    for i in 0..=n {
        g[io + i] = gam_o[(i, 1)] * z_r;
    }
    let mut c = DVector::zeros(dim);
    c[ip] = 1.0;
    LinearSystem { a: f, b: g, c }
}

/// The sampled-data loop of [`sampled_loop`] broken at the plant input: `x(k+1) = A x(k) + B u_in(k)`
/// with the plant driven by `u_in` instead of the controller's u(k), and `u(k) = C x(k)` the
/// controller's command. Closing `u_in = u` gives back [`sampled_loop`]'s matrix `A + B C`; the
/// loop gain (negative feedback) is `L(z) = -C (zI - A)^-1 B`.
pub fn sampled_loop_broken(
    a: &[f64],
    b: f64,
    spec: &ControllerSpec,
    ts: f64,
) -> (DMatrix<f64>, DVector<f64>, DVector<f64>) {
    let closed = sampled_loop(a, b, spec, ts);
    let k = blocks(a, b, spec);
    let n = k.n;
    let (ip, _, io, iu) = idx(n);
    let (_, gam_p) = zoh(
        &k.ap,
        &DMatrix::from_column_slice(n, 1, k.bp.as_slice()),
        ts,
    );
    let dim = 3 * n + 2;
    // u(k) = u(k-1) + ts u_dot(k), u_dot = -zeta_hat(n+1).
    let mut c = DVector::zeros(dim);
    c[iu] = 1.0;
    c[io + n] = -ts;
    let mut bl = DVector::zeros(dim);
    for i in 0..n {
        bl[ip + i] = gam_p[(i, 0)];
    }
    let al = &closed.a - &bl * c.transpose();
    (al, bl, c)
}

/// The continuous loop of [`continuous_loop`] broken at the plant input: the plant driven by
/// `u_in`, the output the controller's u. `L(s) = -C (sI - A)^-1 B`.
pub fn continuous_loop_broken(
    a: &[f64],
    b: f64,
    spec: &ControllerSpec,
) -> (DMatrix<f64>, DVector<f64>, DVector<f64>) {
    let closed = continuous_loop(a, b, spec);
    let n = a.len();
    let (ip, _, _, iu) = idx(n);
    let dim = 3 * n + 2;
    let mut al = closed.a;
    al[(ip + n - 1, iu)] -= b;
    let mut bl = DVector::zeros(dim);
    bl[ip + n - 1] = b;
    let mut c = DVector::zeros(dim);
    c[iu] = 1.0;
    (al, bl, c)
}

/// The probe of [`identify`]: 2^-30.
const PROBE: f64 = 1.0 / 1073741824.0;

/// A discrete controller's linear map at sample time, identified exactly from its step function
/// (it is linear below its limits): `x(k+1) = A x(k) + B y(k)`, `u(k) = C x(k) + D y(k)`, with the
/// reference at zero. Probed with inputs of 2^-30 (about 9.3e-10), far below any limit: a power of
/// two scales every product exactly, so each entry is the float coefficient the step applies
/// (what [`crate::certify`] proves things about), not a finite-difference estimate.
pub fn identify<C: crate::control::controller::Controller>(
    ctrl: &C,
) -> (DMatrix<f64>, DVector<f64>, DVector<f64>, f64) {
    let h = PROBE;
    let zero_state = ctrl.state_vector(&ctrl.new_state());
    let dim = zero_state.len();
    let r = vec![0.0; ctrl.reference_order() + 1];
    let probe = |x0: &[f64], y: f64| {
        let mut s = ctrl.new_state();
        ctrl.set_state_vector(&mut s, x0);
        let u = ctrl.step(&mut s, y, &r).u;
        (ctrl.state_vector(&s), u)
    };
    let mut a = DMatrix::zeros(dim, dim);
    let mut c = DVector::zeros(dim);
    for j in 0..dim {
        let mut x0 = vec![0.0; dim];
        x0[j] = h;
        let (x1, u) = probe(&x0, 0.0);
        for i in 0..dim {
            a[(i, j)] = x1[i] / h;
        }
        c[j] = u / h;
    }
    let (x1, u) = probe(&vec![0.0; dim], h);
    let b = DVector::from_iterator(dim, x1.iter().map(|x| x / h));
    (a, b, c, u / h)
}

/// [`identify`] with the reference as a second input: `x(k+1) = A x(k) + B [y(k), y*(k)]`,
/// `u(k) = C x(k) + D [y(k), y*(k)]`; `B` is `dim x 2`, `D` is `1 x 2`. Higher reference
/// derivatives (feed-forward of other controllers) are held at zero.
pub fn identify_with_reference<C: crate::control::controller::Controller>(
    ctrl: &C,
) -> (DMatrix<f64>, DMatrix<f64>, DVector<f64>, [f64; 2]) {
    let (a, by, c, dy) = identify(ctrl);
    let h = PROBE;
    let dim = by.len();
    let mut s = ctrl.new_state();
    let mut r = vec![0.0; ctrl.reference_order() + 1];
    r[0] = h;
    let u = ctrl.step(&mut s, 0.0, &r).u;
    let x1 = ctrl.state_vector(&s);
    let mut b = DMatrix::zeros(dim, 2);
    for i in 0..dim {
        b[(i, 0)] = by[i];
        b[(i, 1)] = x1[i] / h;
    }
    (a, b, c, [dy, u / h])
}

/// The loop of any controller ([`identify`]) with the plant `a`, b (exact ZOH at `ts`), broken at
/// the plant input: `(A, B, C)` with `L(z) = -C (zI - A)^-1 B` (the controller's feedthrough D
/// enters C through y = x_p[0]).
pub fn controller_loop_broken<Ctl: crate::control::controller::Controller>(
    a: &[f64],
    b: f64,
    ctrl: &Ctl,
    ts: f64,
) -> (DMatrix<f64>, DVector<f64>, DVector<f64>) {
    let n = a.len();
    let ap = companion(a);
    let mut bp = DMatrix::zeros(n, 1);
    bp[(n - 1, 0)] = b;
    let (phi, gam) = zoh(&ap, &bp, ts);
    let (ac, bc, cc, dc) = identify(ctrl);
    let m = ac.nrows();
    let mut al = DMatrix::zeros(n + m, n + m);
    al.view_mut((0, 0), (n, n)).copy_from(&phi);
    al.view_mut((n, n), (m, m)).copy_from(&ac);
    // y = x_p[0] drives the controller.
    for i in 0..m {
        al[(n + i, 0)] = bc[i];
    }
    let mut bl = DVector::zeros(n + m);
    for i in 0..n {
        bl[i] = gam[(i, 0)];
    }
    let mut cl = DVector::zeros(n + m);
    cl[0] = dc;
    for j in 0..m {
        cl[n + j] = cc[j];
    }
    (al, bl, cl)
}

/// Exact response of a continuous system `x' = A x + B r` to a constant `r` from `x(0) = 0`, at
/// times `t_k = k dt`, `k = 0..count`: the output `C x(t_k)`.
pub fn continuous_step_response(sys: &LinearSystem, r: f64, dt: f64, count: usize) -> Vec<f64> {
    let n = sys.a.nrows();
    let (phi, gam) = zoh(
        &sys.a,
        &DMatrix::from_column_slice(n, 1, sys.b.as_slice()),
        dt,
    );
    let mut x = DVector::zeros(n);
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        out.push(sys.c.dot(&x));
        x = &phi * &x + gam.column(0) * r;
    }
    out
}

/// Output sequence of a discrete system driven by `r(k)` from `x(0) = 0`.
pub fn discrete_response(sys: &LinearSystem, r: impl Fn(usize) -> f64, count: usize) -> Vec<f64> {
    let mut x = DVector::zeros(sys.a.nrows());
    let mut out = Vec::with_capacity(count);
    for k in 0..count {
        out.push(sys.c.dot(&x));
        x = &sys.a * &x + &sys.b * r(k);
    }
    out
}
