//! The plant's sampled transfer function in the delta operator, enclosed over a box of plants.
//!
//! Plant (eq. 1): `y^(n) + a(n-1) y^(n-1) + .. + a0 y = b u`, held over each sample (ZOH at Ts).
//! With `Phi = exp(A Ts) = I + Ts A Psi` and `Psi = sum_k (A Ts)^k / (k+1)!`, the delta form
//! `gamma = (z - 1)/Ts` has `A_d = A Psi` and `B_d = Psi B`, so
//! `G(gamma) = b Q(gamma) / D(gamma)` with `D = det(gamma I - A_d)` and
//! `Q = c adj(gamma I - A_d) Psi e_n`. The delta form keeps the coefficients well scaled when the
//! poles crowd near z = 1 at fast sampling, where the z-coefficients would cancel.
//!
//! `Psi` is enclosed by its Taylor polynomial of `K` terms evaluated by Horner's rule in interval
//! arithmetic plus a remainder bound `||X||^K / (K+1)! / (1 - ||X||/(K+2))` on every entry
//! (infinity norm, `X = A Ts`), after scaling the companion matrix by a power-of-two similarity
//! (exact) so that `||X||` is small, and with squaring `Psi(2X) = Psi(X) (I + X Psi(X)/2)` when it
//! is not.

use super::interval::Iv;

/// A square interval matrix, row-major.
pub type IMat = Vec<Vec<Iv>>;

fn zeros(n: usize) -> IMat {
    vec![vec![Iv::ZERO; n]; n]
}

fn identity(n: usize) -> IMat {
    let mut m = zeros(n);
    for i in 0..n {
        m[i][i] = Iv::ONE;
    }
    m
}

fn mul(a: &IMat, b: &IMat) -> IMat {
    let n = a.len();
    let mut c = zeros(n);
    for i in 0..n {
        for k in 0..n {
            let aik = a[i][k];
            if aik == Iv::ZERO {
                continue;
            }
            for j in 0..n {
                c[i][j] = c[i][j] + aik * b[k][j];
            }
        }
    }
    c
}

fn norm_inf(a: &IMat) -> f64 {
    a.iter()
        .map(|row| row.iter().fold(0.0f64, |s, x| (s + x.mag()).next_up()))
        .fold(0.0, f64::max)
}

/// `Psi(X) = sum_k X^k/(k+1)!` enclosed.
fn psi(x: &IMat) -> IMat {
    let n = x.len();
    // Halve until ||X|| <= 1/2 (exact: powers of two), then square back.
    let mut s = 0u32;
    let mut y = x.clone();
    while norm_inf(&y) > 0.5 && s < 60 {
        y = y
            .iter()
            .map(|r| r.iter().map(|v| v.scale(0.5)).collect())
            .collect();
        s += 1;
    }
    let ny = norm_inf(&y);
    const K: usize = 18;
    // Horner: H = I; H = I + Y H/(j+1), j = K-1 .. 1.
    let mut h = identity(n);
    for j in (1..K).rev() {
        let d = Iv::point((j + 1) as f64);
        let yh = mul(&y, &h);
        h = identity(n);
        for i in 0..n {
            for k in 0..n {
                h[i][k] = h[i][k] + yh[i][k].div(&d);
            }
        }
    }
    // Remainder of the terms k >= K: ||Y||^K/(K+1)! sum_j (||Y||/(K+2))^j.
    let mut r = 1.0f64;
    for _ in 0..K {
        r = (r * ny).next_up();
    }
    let mut fact = 1.0f64;
    for k in 2..=(K + 1) {
        fact = (fact * k as f64).next_down();
    }
    let tail = (1.0 - ny / (K as f64 + 2.0)).next_down();
    let rem = ((r / fact).next_up() / tail).next_up();
    for row in h.iter_mut() {
        for v in row.iter_mut() {
            *v = v.widen(rem);
        }
    }
    // Squaring: Psi(2Y) = Psi(Y) + Psi(Y) Y Psi(Y) / 2.
    for _ in 0..s {
        let yp = mul(&y, &h);
        let hyp = mul(&h, &yp);
        for i in 0..n {
            for k in 0..n {
                h[i][k] = h[i][k] + hyp[i][k].scale(0.5);
            }
        }
        y = y
            .iter()
            .map(|r| r.iter().map(|v| v.scale(2.0)).collect())
            .collect();
    }
    h
}

/// Faddeev-LeVerrier in interval arithmetic: `det(g I - A)` (monic, `n + 1` coefficients) and the
/// matrices `M_k` with `adj(g I - A) = sum_k M_k g^(n-k)`, k = 1..n.
fn faddeev(a: &IMat) -> (Vec<Iv>, Vec<IMat>) {
    let n = a.len();
    let mut den = vec![Iv::ZERO; n + 1];
    den[n] = Iv::ONE;
    let mut mk = identity(n);
    let mut ms = Vec::with_capacity(n);
    for k in 1..=n {
        ms.push(mk.clone());
        let am = mul(a, &mk);
        let mut tr = Iv::ZERO;
        for i in 0..n {
            tr = tr + am[i][i];
        }
        let ck = -tr.div(&Iv::point(k as f64));
        den[n - k] = ck;
        mk = am;
        for i in 0..n {
            mk[i][i] = mk[i][i] + ck;
        }
    }
    (den, ms)
}

/// The plant's delta-form polynomials over the box `a` (a0 .. a(n-1)) at sample time `ts`:
/// `(D, Q)` with `G(gamma) = b Q(gamma) / D(gamma)`; `D` monic of degree n, `Q` of degree n - 1.
pub fn plant_delta(a: &[Iv], ts: f64) -> (Vec<Iv>, Vec<Iv>) {
    let n = a.len();
    // Similarity T = diag(1, w, .., w^(n-1)), w a power of two near the root scale:
    // A~ = T^-1 A T has w above the diagonal and -a_j w^(j-n+1) in the last row.
    let scale = (0..n)
        .map(|j| a[j].mag().max(1e-300).powf(1.0 / (n - j) as f64))
        .fold(1.0f64, f64::max);
    let w = 2f64.powi(scale.log2().round().clamp(-500.0, 500.0) as i32);
    let mut at = zeros(n);
    for i in 0..n.saturating_sub(1) {
        at[i][i + 1] = Iv::point(w);
    }
    for j in 0..n {
        at[n - 1][j] = -a[j].scale(w.powi(j as i32 - (n as i32 - 1)));
    }
    let tsi = Iv::point(ts);
    let x: IMat = at
        .iter()
        .map(|r| r.iter().map(|v| *v * tsi).collect())
        .collect();
    let p = psi(&x);
    let ad = mul(&at, &p);
    let (den, ms) = faddeev(&ad);
    // Q coefficient of g^(n-k): e_1 M_k Psi e_n w^-(n-1).
    let wn = Iv::point(w.powi(-(n as i32 - 1)));
    let mut q = vec![Iv::ZERO; n];
    for (k, m) in ms.iter().enumerate() {
        let mut s = Iv::ZERO;
        for j in 0..n {
            s = s + m[0][j] * p[j][n - 1];
        }
        q[n - 1 - k] = s * wn;
    }
    (den, q)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// First order, y' + a0 y = b u: Phi = e^(-a0 Ts), so D(g) = g + (1 - e^(-a0 Ts))/Ts and
    /// Q = (1 - e^(-a0 Ts))/(a0 Ts) exactly; the enclosures hold them and are tight.
    #[test]
    fn a_first_order_plant_has_its_closed_form() {
        let (a0, ts): (f64, f64) = (20.0, 1e-3);
        let (d, q) = plant_delta(&[Iv::point(a0)], ts);
        // 1 - e^(-a0 Ts) by expm1 (to an ulp); the enclosures are a few ulps wide.
        let one_minus_e: f64 = -(-a0 * ts).exp_m1();
        assert!(
            d[0].widen(1e-13).contains(one_minus_e / ts) && d[0].width() < 1e-11,
            "{d:?}"
        );
        let q0 = one_minus_e / (a0 * ts);
        assert!(
            q[0].widen(1e-15).contains(q0) && q[0].width() < 1e-13,
            "{q:?}"
        );
        // And not a loose enclosure that holds anything: 1e-9 off is outside.
        assert!(!d[0].contains(one_minus_e / ts + 1e-9));
        assert_eq!(d[1], Iv::ONE);
    }

    /// A double integrator y'' = b u: Phi = [[1, Ts], [0, 1]], Gamma = [Ts^2/2, Ts], so
    /// G(z) = Ts^2 (z + 1) / (2 (z - 1)^2) and in delta form D = g^2, Q = (Ts g + 2)/2
    /// (the scaling and squaring path: Ts = 3 makes ||A Ts|| > 1/2).
    #[test]
    fn a_double_integrator_has_its_closed_form() {
        for ts in [1e-3, 3.0] {
            let (d, q) = plant_delta(&[Iv::ZERO, Iv::ZERO], ts);
            assert!(d[0].contains(0.0) && d[1].contains(0.0) && d[0].mag() < 1e-12);
            assert!(q[1].contains(ts / 2.0) && q[0].contains(1.0), "{q:?}");
            assert!(q[0].width() < 1e-12 && q[1].width() < 1e-12);
        }
    }

    /// An interval of a0 encloses the plants at its ends.
    #[test]
    fn an_interval_holds_its_ends() {
        let ts = 1e-3;
        let (d, _) = plant_delta(&[Iv::new(10.0, 30.0)], ts);
        for a0 in [10.0, 30.0, 17.0] {
            let e = (-a0 * ts).exp();
            assert!(d[0].contains((1.0 - e) / ts));
        }
    }
}
