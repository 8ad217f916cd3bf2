//! An exponential integrator for the valve-flow EHA of eq. (1): exact for the linear part with
//! the held command, second order in the valve-flow root.
//!
//! `Y' = A Y + e3 g(Y)`, `A` the companion matrix of `a` (eq. 1), `g = kv r`,
//! `r = sqrt(max(Ps - sgn(v) pl . Y, 0))` and `kv = k v` (see [`ValveFlowRhs`]). Over a step of
//! `h` with `v` held, the variation of constants gives
//! `Y(h) = E Y + int_0^h e^(A (h - s)) e3 g(Y(s)) ds`, `E = e^(A h)`. The scheme is Cox and
//! Matthews' ETD2RK (J. Comput. Phys. 176, 2002, eq. 22): with `p1 = h phi1(A h) e3` and
//! `p2 = h phi2(A h) e3`,
//!
//! ```text
//! g0 = g(Y),   a = E Y + p1 g0,   ga = g(a),   Y' = E Y + (p1 - p2) g0 + p2 ga.
//! ```
//!
//! Where the root does not change over the step (a constant gain, the dead-zone) this is the
//! exact zero-order-hold solution; otherwise its error is of order `h^3` per step in how the
//! root varies, which on the EHA is slow: the load pressure is a small share of Ps. It takes two
//! square roots a step, where RK4 takes four, and each waits on the one before through one
//! multiply and one add.
//!
//! `E`, `p1` and `p2` come from one matrix exponential (Van Loan's block form):
//! `exp([[A, e3, 0], [0, 0, 1], [0, 0, 0]] h) = [[E, p1, h p2], [0, 1, h], [0, 0, 1]]`.

use super::valve_flow::{root, Lanes, Prepared};
use crate::model::plant::ValveFlowRhs;
use madrc_core::linalg::{expm, Mat};

/// ETD2RK steps of one length for `L` valve-flow plants side by side, constants prepared. Lanes
/// share no arithmetic: lane `l` gives, bit for bit, what a one-lane kernel of its plant gives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ValveFlowEtd<const L: usize> {
    rhs: [ValveFlowRhs; L],
    substeps: usize,
    ps: Lanes<L>,
    k: Lanes<L>,
    /// `pl` [Pa/m, Pa s/m, Pa s^2/m]: `P_L = pl . Y`.
    pl: [Lanes<L>; 3],
    /// `pl E`, so that `P_L(E Y) = pe . Y`.
    pe: [Lanes<L>; 3],
    /// `pl . p1`: how `g0` moves the stage's load pressure.
    pp1: Lanes<L>,
    /// `E`, by row.
    e: [[Lanes<L>; 3]; 3],
    /// `p1 - p2` and `p2`: the weights of `g0` and `ga` in `Y'`.
    w0: [Lanes<L>; 3],
    w1: [Lanes<L>; 3],
}

/// `E = e^(A h)`, `p1` and `p2` for the companion matrix of `a` (eq. 1) and the step `h` [s].
fn exponentials(a: &[f64; 3], h: f64) -> ([[f64; 3]; 3], [f64; 3], [f64; 3]) {
    let mut m = Mat::zeros(5);
    m.a[0][1] = h;
    m.a[1][2] = h;
    for (j, aj) in a.iter().enumerate() {
        m.a[2][j] = -aj * h;
    }
    m.a[2][3] = h;
    m.a[3][4] = h;
    let x = expm(&m);
    let e = std::array::from_fn(|i| std::array::from_fn(|j| x.a[i][j]));
    let p1 = std::array::from_fn(|i| x.a[i][3]);
    let p2 = std::array::from_fn(|i| x.a[i][4] / h);
    (e, p1, p2)
}

impl<const L: usize> Prepared<L> for ValveFlowEtd<L> {
    const ORDER: i32 = 2;
    const EVALS: u64 = 2;
    const NAME: &'static str = "etd2rk";

    fn new(rhs: [ValveFlowRhs; L], h: f64, substeps: usize) -> Self {
        let parts: [_; L] = each!(|l| exponentials(&rhs[l].a, h));
        let pl: [Lanes<L>; 3] = [0, 1, 2].map(|i| each!(|l| rhs[l].pl[i]));
        let lane = |f: &dyn Fn(usize) -> f64| -> Lanes<L> { each!(|l| f(l)) };
        ValveFlowEtd {
            rhs,
            substeps,
            ps: lane(&|l| rhs[l].ps),
            k: lane(&|l| rhs[l].k),
            pl,
            pe: [0, 1, 2].map(|j| {
                lane(&|l| {
                    let e = &parts[l].0;
                    rhs[l].pl[0] * e[0][j] + rhs[l].pl[1] * e[1][j] + rhs[l].pl[2] * e[2][j]
                })
            }),
            pp1: lane(&|l| {
                let p1 = &parts[l].1;
                rhs[l].pl[0] * p1[0] + rhs[l].pl[1] * p1[1] + rhs[l].pl[2] * p1[2]
            }),
            e: [0, 1, 2].map(|i| [0, 1, 2].map(|j| lane(&|l| parts[l].0[i][j]))),
            w0: [0, 1, 2].map(|i| lane(&|l| parts[l].1[i] - parts[l].2[i])),
            w1: [0, 1, 2].map(|i| lane(&|l| parts[l].2[i])),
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

/// What ETD2RK and ETD3RK share around their steps: the held command's sign, and the lanes'
/// states passed by component.
pub(super) trait SignedSteps<const L: usize> {
    /// The steps, `sign` the sign of each lane's `v` (+1 for zero); with `SKIP` every root is
    /// zero (one lane in the dead-zone).
    fn kernel<const SKIP: bool>(&self, x: &mut [[f64; 3]; L], v: Lanes<L>, sign: Lanes<L>);

    /// The steps from `x` with `v` held. For one lane the sign is a branch, not a select: the
    /// interval's first root can start before v is known; in the dead-zone the roots are
    /// multiplied by zero, the exact linear step.
    #[inline(always)]
    fn run_signed(&self, x: &mut [[f64; 3]; L], v: Lanes<L>) {
        if L == 1 {
            if v[0] > 0.0 {
                self.kernel::<false>(x, v, [1.0; L]);
            } else if v[0] < 0.0 {
                self.kernel::<false>(x, v, [-1.0; L]);
            } else {
                self.kernel::<true>(x, v, [1.0; L]);
            }
        } else {
            let sign: Lanes<L> = each!(|l| if v[l] > 0.0 { 1.0 } else { -1.0 });
            self.kernel::<false>(x, v, sign);
        }
    }
}

/// The lanes' states by component. Stored straight from and into `x` (lane by lane), the
/// compiler pairs a lane's three components in its vectors instead of the lanes' values of one
/// component: for more than one lane they pass through memory (docs/BENCHMARKS.md, "Why the
/// kernels are written as they are").
#[inline(always)]
pub(super) fn load<const L: usize>(x: &[[f64; 3]; L]) -> [Lanes<L>; 3] {
    let by_component: [Lanes<L>; 3] = [0, 1, 2].map(|i| each!(|l| x[l][i]));
    if L > 1 {
        std::hint::black_box(by_component)
    } else {
        by_component
    }
}

/// [`load`]'s inverse.
#[inline(always)]
pub(super) fn store<const L: usize>(x: &mut [[f64; 3]; L], y: [Lanes<L>; 3]) {
    let by_component = if L > 1 { std::hint::black_box(y) } else { y };
    for l in 0..L {
        x[l] = [by_component[0][l], by_component[1][l], by_component[2][l]];
    }
}

impl<const L: usize> SignedSteps<L> for ValveFlowEtd<L> {
    #[inline(always)]
    fn kernel<const SKIP: bool>(&self, x: &mut [[f64; 3]; L], v: Lanes<L>, sign: Lanes<L>) {
        let root = |q: f64| if SKIP { 0.0 } else { root(q) };
        let (pl, pe, e) = (&self.pl, &self.pe, &self.e);
        // What the command scales, one multiply from v: each root enters through one multiply.
        let kv: Lanes<L> = each!(|l| self.k[l] * v[l]);
        let spp: Lanes<L> = each!(|l| (sign[l] * self.pp1[l]) * kv[l]);
        let kw0: [Lanes<L>; 3] = [
            each!(|l| self.w0[0][l] * kv[l]),
            each!(|l| self.w0[1][l] * kv[l]),
            each!(|l| self.w0[2][l] * kv[l]),
        ];
        let kw1: [Lanes<L>; 3] = [
            each!(|l| self.w1[0][l] * kv[l]),
            each!(|l| self.w1[1][l] * kv[l]),
            each!(|l| self.w1[2][l] * kv[l]),
        ];
        let [mut y0, mut y1, mut y2] = load(x);
        // w . Y in lane l.
        macro_rules! dot {
            ($w:expr, $l:ident) => {
                $w[0][$l] * y0[$l] + ($w[1][$l] * y1[$l] + $w[2][$l] * y2[$l])
            };
        }
        // Written out rather than as `map`s over the components: not every map is inlined.
        macro_rules! step {
            () => {{
                let r0: Lanes<L> = each!(|l| root(self.ps[l] - sign[l] * dot!(pl, l)));
                let ra: Lanes<L> =
                    each!(|l| root((self.ps[l] - sign[l] * dot!(pe, l)) - spp[l] * r0[l]));
                let n0: Lanes<L> =
                    each!(|l| (dot!(e[0], l) + kw0[0][l] * r0[l]) + kw1[0][l] * ra[l]);
                let n1: Lanes<L> =
                    each!(|l| (dot!(e[1], l) + kw0[1][l] * r0[l]) + kw1[1][l] * ra[l]);
                let n2: Lanes<L> =
                    each!(|l| (dot!(e[2], l) + kw0[2][l] * r0[l]) + kw1[2][l] * ra[l]);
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
