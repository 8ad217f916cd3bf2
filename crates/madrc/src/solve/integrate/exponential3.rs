//! A third-order exponential integrator for the valve-flow EHA of eq. (1): exact for the linear
//! part with the held command, third order in the valve-flow root.
//!
//! The split of [`super::ValveFlowEtd`]: `Y' = A Y + e3 g(Y)`, `g = kv r`,
//! `r = sqrt(max(Ps - sgn(v) pl . Y, 0))`. The scheme is Cox and Matthews' ETD3RK (J. Comput.
//! Phys. 176, 2002, eq. 23-25): with `E = e^(A h)`, `E2 = e^(A h/2)`, `q = (h/2) phi1(A h/2) e3`
//! and the `phi_k` at `A h`,
//!
//! ```text
//! g0 = g(Y),  a = E2 Y + q g0,  ga = g(a),  b = E Y + h phi1 e3 (2 ga - g0),  gb = g(b),
//! Y' = E Y + f0 g0 + fa ga + fb gb,
//! f0 = h (phi1 - 3 phi2 + 4 phi3) e3,  fa = 4 h (phi2 - 2 phi3) e3,  fb = h (4 phi3 - phi2) e3.
//! ```
//!
//! `g` sees a stage only through its load pressure `pl . a = (pl E2) . Y + (pl . q) g0`, a dot
//! product with `Y` formed at once and one multiply and add from the stage before: three square
//! roots a step (ETD2RK takes two, RK4 four), each waiting on the one before. Where the root
//! does not change over the step (the dead-zone) this is the exact zero-order-hold solution.
//!
//! The constants come from two matrix exponentials (Van Loan's block form): at `h`,
//! `exp([[A, e3, 0, 0, 0], [0, 0, 1, 0, 0], .., [0, 0, 0, 0, 0]] h)` (7 x 7), whose columns 3 to 5
//! hold `h phi1 e3`, `h^2 phi2 e3` and `h^3 phi3 e3` (column 6, `h^4 phi4 e3`, is not used); and
//! at `h/2` the 5 x 5 block, of which `phi1` is used.

use super::exponential::{load, store, SignedSteps};
use super::valve_flow::{root, Lanes, Prepared};
use crate::model::plant::ValveFlowRhs;
use madrc_core::linalg::{expm, Mat};

/// ETD3RK steps of one length for `L` valve-flow plants side by side, constants prepared. Lanes
/// share no arithmetic: lane `l` gives, bit for bit, what a one-lane kernel of its plant gives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ValveFlowEtd3<const L: usize> {
    rhs: [ValveFlowRhs; L],
    substeps: usize,
    ps: Lanes<L>,
    k: Lanes<L>,
    /// `pl` [Pa/m, Pa s/m, Pa s^2/m]: `P_L = pl . Y`.
    pl: [Lanes<L>; 3],
    /// `pl E2` and `pl E`: the load pressures of `E2 Y` and `E Y` are `pe2 . Y` and `pe . Y`.
    pe2: [Lanes<L>; 3],
    pe: [Lanes<L>; 3],
    /// `pl . q`: how `g0` moves stage a's load pressure.
    pq: Lanes<L>,
    /// `pl . (h phi1 e3)`: how `2 ga - g0` moves stage b's.
    pp1: Lanes<L>,
    /// `E`, by row.
    e: [[Lanes<L>; 3]; 3],
    /// `f0`, `fa` and `fb`: the weights of `g0`, `ga` and `gb` in `Y'`, by component.
    w: [[Lanes<L>; 3]; 3],
}

/// `E = e^(A h)` and `[h phi1 e3, h phi2 e3, h phi3 e3]` for the companion matrix of `a`
/// (eq. 1) and the step `h` [s]; with `k < 3` only the first `k` integrals (the rest zero).
/// The block carries `k + 1` integrals of `e3` (`4 + k` rows), the last unused: the tested
/// constants are those of this block.
fn phi_columns(a: &[f64; 3], h: f64, k: usize) -> ([[f64; 3]; 3], [[f64; 3]; 3]) {
    let mut m = Mat::zeros(4 + k);
    m.a[0][1] = h;
    m.a[1][2] = h;
    for (j, aj) in a.iter().enumerate() {
        m.a[2][j] = -aj * h;
    }
    for i in 2..3 + k {
        m.a[i][i + 1] = h;
    }
    let x = expm(&m);
    let e = std::array::from_fn(|i| std::array::from_fn(|j| x.a[i][j]));
    // Column 3 + j holds h^(j+1) phi_(j+1) e3.
    let p = std::array::from_fn(|j| {
        std::array::from_fn(|i| {
            if j < k {
                x.a[i][3 + j] / h.powi(j as i32)
            } else {
                0.0
            }
        })
    });
    (e, p)
}

impl<const L: usize> Prepared<L> for ValveFlowEtd3<L> {
    const ORDER: i32 = 3;
    const EVALS: u64 = 3;
    const NAME: &'static str = "etd3rk";

    fn new(rhs: [ValveFlowRhs; L], h: f64, substeps: usize) -> Self {
        let full: [_; L] = each!(|l| phi_columns(&rhs[l].a, h, 3));
        let half: [_; L] = each!(|l| phi_columns(&rhs[l].a, h / 2.0, 1));
        let lane = |f: &dyn Fn(usize) -> f64| -> Lanes<L> { each!(|l| f(l)) };
        let pl_dot =
            |l: usize, v: [f64; 3]| rhs[l].pl[0] * v[0] + rhs[l].pl[1] * v[1] + rhs[l].pl[2] * v[2];
        let col = |m: &[[f64; 3]; 3], j: usize| [m[0][j], m[1][j], m[2][j]];
        let weights = |l: usize| -> [[f64; 3]; 3] {
            let [p1, p2, p3] = full[l].1;
            [
                std::array::from_fn(|i| p1[i] - 3.0 * p2[i] + 4.0 * p3[i]),
                std::array::from_fn(|i| 4.0 * (p2[i] - 2.0 * p3[i])),
                std::array::from_fn(|i| 4.0 * p3[i] - p2[i]),
            ]
        };
        let w: [[[f64; 3]; 3]; L] = each!(|l| weights(l));
        ValveFlowEtd3 {
            rhs,
            substeps,
            ps: lane(&|l| rhs[l].ps),
            k: lane(&|l| rhs[l].k),
            pl: [0, 1, 2].map(|i| lane(&|l| rhs[l].pl[i])),
            pe2: [0, 1, 2].map(|j| lane(&|l| pl_dot(l, col(&half[l].0, j)))),
            pe: [0, 1, 2].map(|j| lane(&|l| pl_dot(l, col(&full[l].0, j)))),
            pq: lane(&|l| pl_dot(l, half[l].1[0])),
            pp1: lane(&|l| pl_dot(l, full[l].1[0])),
            e: [0, 1, 2].map(|i| [0, 1, 2].map(|j| lane(&|l| full[l].0[i][j]))),
            w: [0, 1, 2].map(|s| [0, 1, 2].map(|i| lane(&|l| w[l][s][i]))),
        }
    }

    #[inline(always)]
    fn fits(&self, rhs: &[ValveFlowRhs; L], substeps: usize, check_rhs: bool) -> bool {
        self.substeps == substeps && (!check_rhs || self.rhs == *rhs)
    }

    #[inline(always)]
    fn run(&self, x: &mut [[f64; 3]; L], v: Lanes<L>) {
        self.run_signed(x, v);
    }
}

impl<const L: usize> SignedSteps<L> for ValveFlowEtd3<L> {
    #[inline(always)]
    fn kernel<const SKIP: bool>(&self, x: &mut [[f64; 3]; L], v: Lanes<L>, sign: Lanes<L>) {
        let root = |q: f64| if SKIP { 0.0 } else { root(q) };
        let (pl, pe2, pe, e, w) = (&self.pl, &self.pe2, &self.pe, &self.e, &self.w);
        // What the command scales, one multiply from v: each root enters through one multiply.
        let kv: Lanes<L> = each!(|l| self.k[l] * v[l]);
        let sq: Lanes<L> = each!(|l| (sign[l] * self.pq[l]) * kv[l]);
        let s1: Lanes<L> = each!(|l| (sign[l] * self.pp1[l]) * kv[l]);
        // Written out rather than as `map`s: not every map is inlined.
        macro_rules! scaled {
            ($s:expr) => {
                [
                    each!(|l| w[$s][0][l] * kv[l]),
                    each!(|l| w[$s][1][l] * kv[l]),
                    each!(|l| w[$s][2][l] * kv[l]),
                ]
            };
        }
        let kw: [[Lanes<L>; 3]; 3] = [scaled!(0), scaled!(1), scaled!(2)];
        let [mut y0, mut y1, mut y2] = load(x);
        // w . Y in lane l.
        macro_rules! dot {
            ($w:expr, $l:ident) => {
                $w[0][$l] * y0[$l] + ($w[1][$l] * y1[$l] + $w[2][$l] * y2[$l])
            };
        }
        macro_rules! step {
            () => {{
                let r0: Lanes<L> = each!(|l| root(self.ps[l] - sign[l] * dot!(pl, l)));
                let ra: Lanes<L> =
                    each!(|l| root((self.ps[l] - sign[l] * dot!(pe2, l)) - sq[l] * r0[l]));
                let rb: Lanes<L> = each!(|l| {
                    root(
                        ((self.ps[l] - sign[l] * dot!(pe, l)) + s1[l] * r0[l])
                            - 2.0 * s1[l] * ra[l],
                    )
                });
                macro_rules! next {
                    ($i:expr) => {
                        each!(
                            |l| ((dot!(e[$i], l) + kw[0][$i][l] * r0[l]) + kw[1][$i][l] * ra[l])
                                + kw[2][$i][l] * rb[l]
                        )
                    };
                }
                let (n0, n1, n2): (Lanes<L>, Lanes<L>, Lanes<L>) = (next!(0), next!(1), next!(2));
                (y0, y1, y2) = (n0, n1, n2);
            }};
        }
        if self.substeps == 1 {
            step!();
        } else {
            for _ in 0..self.substeps {
                step!();
            }
        }
        store(x, [y0, y1, y2]);
    }
}
