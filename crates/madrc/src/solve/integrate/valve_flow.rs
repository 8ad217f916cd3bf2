//! RK4 for the valve-flow EHA of eq. (1), arranged for a short critical path, with its constants
//! prepared once per plant and step length rather than at every interval.
//!
//! `Y' = (y', y'', g(Y))`, `g = kv r - a . Y`, `r = sqrt(max(Ps - pp . Y, 0))`, `kv = k v` and
//! `pp = sgn(v) pl`. For this chain of integrators the RK4 stage states are linear in the step's
//! start `Y` and the earlier stages' `g_i` (`h2 = h/2`):
//!
//! ```text
//! stage 2: (Y0 + h2 Y1,            Y1 + h2 Y2,          Y2 + h2 g1)
//! stage 3: (Y0 + h2 Y1 + h2^2 Y2,  Y1 + h2 Y2 + h2^2 g1, Y2 + h2 g2)
//! stage 4: (Y0 + h Y1 + h h2 Y2 + h h2^2 g1,  Y1 + h Y2 + h h2 g2,  Y2 + h g3)
//! Y' = (Y0 + h Y1 + h^2/2 Y2 + h^3/12 (g1 + g2),  Y1 + h Y2 + h^2/6 (g1 + g2 + g3),
//!       Y2 + h/6 (g1 + 2 g2 + 2 g3 + g4))
//! ```
//!
//! so each stage's pressure drop `q_j` and `lin_j = a . Y_j` are dot products with `Y`, formed at
//! once, plus earlier stages' terms; only the previous stage's root enters last, through one
//! multiply and one add (written naively, eight dependent operations lie between two roots). The
//! weights of those dot products depend on the plant, the step and the sign of the held command
//! only, so [`ValveFlowRk4`] computes them once for both signs; what the command's size scales is
//! multiplied in per interval, one multiply from the command. For one plant the sign is a branch,
//! so that the first root of an interval need not wait for the controller.

use crate::model::plant::ValveFlowRhs;

/// One value per lane.
pub(crate) type Lanes<const L: usize> = [f64; L];

/// `sqrt(max(q, 0))`, with the comparison beside the root rather than in front of it.
#[inline(always)]
pub(super) fn root(q: f64) -> f64 {
    let r = q.sqrt();
    if q > 0.0 {
        r
    } else {
        0.0
    }
}

/// The constants that depend on the sign of the held command (through `pp = sgn(v) pl`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Signed<const L: usize> {
    /// Weights of `Y` in stages 1-4's `pp . Y_j`, as `[stage][component]`.
    wp: [[Lanes<L>; 3]; 4],
    /// How the previous stage's lin enters q: `pp2 h/2` and `pp2 h`.
    pl2: Lanes<L>,
    pl1: Lanes<L>,
    /// Earlier stages' g in q: `pp1 h2^2` (g1 into stage 3), `pp0 h h2^2` (g1 into 4),
    /// `pp1 h h2` (g2 into 4).
    pg13: Lanes<L>,
    pg14: Lanes<L>,
    pg24: Lanes<L>,
}

/// The constants that do not, and those that scale with the command (per volt).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Common<const L: usize> {
    ps: Lanes<L>,
    k: Lanes<L>,
    /// Weights of `Y` in stages 1-4's `a . Y_j`.
    wa: [[Lanes<L>; 3]; 4],
    al2: Lanes<L>,
    al1: Lanes<L>,
    ag13: Lanes<L>,
    ag14: Lanes<L>,
    ag24: Lanes<L>,
    /// `pl2 s k` for s = h/2, h, h/6: the previous root into q, per volt of |v|.
    pk: [Lanes<L>; 3],
    /// `a2 s k` for the same s: the previous root into lin, per volt of v.
    ak: [Lanes<L>; 3],
    /// `h/6 k`: the last root into Y2', per volt of v.
    hk: Lanes<L>,
}

/// Classic RK4 steps of one length for `L` valve-flow plants side by side, constants prepared.
/// Lanes share no arithmetic: lane `l` gives, bit for bit, what a one-lane `ValveFlowRk4` of its
/// plant gives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ValveFlowRk4<const L: usize> {
    rhs: [ValveFlowRhs; L],
    /// `[h, h/6, h^2/2, h^3/12, h^2/6]` for the step h [s, s, s^2, s^3, s^2].
    hs: [f64; 5],
    substeps: usize,
    /// For a negative (or zero) and for a positive command.
    signed: [Signed<L>; 2],
    common: Common<L>,
}

impl<const L: usize> ValveFlowRk4<L> {
    /// `substeps` steps of `h` [s] for the plants `rhs`.
    pub(crate) fn new(rhs: [ValveFlowRhs; L], h: f64, substeps: usize) -> Self {
        let (h2, h6) = (0.5 * h, h / 6.0);
        let (hh2, hh22) = (h * h2, h * h2 * h2);
        // Weights of Y in the stage states' dot products with c = pp and c = a: stage 2
        // (c0, c0 h2 + c1, c1 h2 + c2), stage 3 (c0, c0 h2 + c1, c0 h2^2 + c1 h2 + c2), stage 4
        // (c0, c0 h + c1, c0 h h2 + c1 h + c2).
        let weights = |c: [Lanes<L>; 3]| -> [[Lanes<L>; 3]; 4] {
            let w1: Lanes<L> = each!(|l| c[0][l] * h2 + c[1][l]);
            [
                c,
                [c[0], w1, each!(|l| c[1][l] * h2 + c[2][l])],
                [c[0], w1, each!(|l| w1[l] * h2 + c[2][l])],
                [
                    c[0],
                    each!(|l| c[0][l] * h + c[1][l]),
                    each!(|l| c[0][l] * hh2 + c[1][l] * h + c[2][l]),
                ],
            ]
        };
        let signed = |sign: f64| {
            let p: [Lanes<L>; 3] = [0, 1, 2].map(|i| each!(|l| sign * rhs[l].pl[i]));
            Signed {
                wp: weights(p),
                pl2: each!(|l| p[2][l] * h2),
                pl1: each!(|l| p[2][l] * h),
                pg13: each!(|l| p[1][l] * h2 * h2),
                pg14: each!(|l| p[0][l] * hh22),
                pg24: each!(|l| p[1][l] * hh2),
            }
        };
        let a: [Lanes<L>; 3] = [0, 1, 2].map(|i| each!(|l| rhs[l].a[i]));
        let common = Common {
            ps: each!(|l| rhs[l].ps),
            k: each!(|l| rhs[l].k),
            wa: weights(a),
            al2: each!(|l| a[2][l] * h2),
            al1: each!(|l| a[2][l] * h),
            ag13: each!(|l| a[1][l] * h2 * h2),
            ag14: each!(|l| a[0][l] * hh22),
            ag24: each!(|l| a[1][l] * hh2),
            pk: [h2, h, h6].map(|s| each!(|l| rhs[l].pl[2] * s * rhs[l].k)),
            ak: [h2, h, h6].map(|s| each!(|l| a[2][l] * s * rhs[l].k)),
            hk: each!(|l| h6 * rhs[l].k),
        };
        ValveFlowRk4 {
            rhs,
            hs: [h, h6, hh2, h * hh2 / 6.0, h * h / 6.0],
            substeps,
            signed: [signed(-1.0), signed(1.0)],
            common,
        }
    }

    /// True when this was prepared for these plants (compared when `check_rhs`) and substeps.
    #[inline(always)]
    fn fits(&self, rhs: &[ValveFlowRhs; L], substeps: usize, check_rhs: bool) -> bool {
        // The derived comparison: a field added to the right-hand side is compared too.
        self.substeps == substeps && (!check_rhs || self.rhs == *rhs)
    }

    /// `substeps` steps from `x` with the valve inputs `v` [V] held.
    #[inline]
    pub(crate) fn run(&self, x: &mut [[f64; 3]; L], v: Lanes<L>) {
        if L == 1 {
            // A branch, not a select: the interval's first root can start before v is known.
            // In the dead-zone (v = 0) the root is multiplied by zero wherever it enters, so any
            // finite value gives the same result; 0 spares the square root and its latency.
            if v[0] > 0.0 {
                self.kernel::<false>(&self.signed[1], x, v);
            } else if v[0] < 0.0 {
                self.kernel::<false>(&self.signed[0], x, v);
            } else {
                self.kernel::<true>(&self.signed[0], x, v);
            }
        } else {
            self.run_lanes(x, v);
        }
    }

    /// [`Self::run`] for several lanes, always inlined so that a caller compiled for wider
    /// vectors (`integrate::valve_flow_lanes`) compiles it for them too.
    #[inline(always)]
    pub(crate) fn run_lanes(&self, x: &mut [[f64; 3]; L], v: Lanes<L>) {
        // Side by side the lanes' roots share vector instructions and are always taken. The
        // negative command's constants are the positive one's negated (every one is linear
        // in pp = sgn(v) pl, and rounding is symmetric), so a multiply by the sign gives,
        // bit for bit, what the one-lane branch reads.
        let pos = &self.signed[1];
        let sign: Lanes<L> = each!(|l| if v[l] > 0.0 { 1.0 } else { -1.0 });
        let signed = |w: &Lanes<L>| -> Lanes<L> { each!(|l| sign[l] * w[l]) };
        // Written out weight by weight: as `pos.wp.map(..)` or a loop over the array the compiler
        // forms the whole array before the kernel reads it (docs/BENCHMARKS.md, "Why the
        // kernels are written as they are").
        let s = Signed {
            wp: [
                [
                    signed(&pos.wp[0][0]),
                    signed(&pos.wp[0][1]),
                    signed(&pos.wp[0][2]),
                ],
                [
                    signed(&pos.wp[1][0]),
                    signed(&pos.wp[1][1]),
                    signed(&pos.wp[1][2]),
                ],
                [
                    signed(&pos.wp[2][0]),
                    signed(&pos.wp[2][1]),
                    signed(&pos.wp[2][2]),
                ],
                [
                    signed(&pos.wp[3][0]),
                    signed(&pos.wp[3][1]),
                    signed(&pos.wp[3][2]),
                ],
            ],
            pl2: signed(&pos.pl2),
            pl1: signed(&pos.pl1),
            pg13: signed(&pos.pg13),
            pg14: signed(&pos.pg14),
            pg24: signed(&pos.pg24),
        };
        self.kernel::<false>(&s, x, v);
    }

    // The last step's carry into a next step (q, lin) is not read after the last step.
    #[allow(unused_assignments)]
    #[inline(always)]
    fn kernel<const SKIP: bool>(&self, s: &Signed<L>, x: &mut [[f64; 3]; L], v: Lanes<L>) {
        let c = &self.common;
        let [h, h6, hh2, m0g, m1g] = self.hs;
        let root = |q: f64| if SKIP { 0.0 } else { root(q) };
        // What the command scales: one multiply from v.
        let kv: Lanes<L> = each!(|l| c.k[l] * v[l]);
        let pk2: Lanes<L> = each!(|l| c.pk[0][l] * v[l].abs());
        let pk1: Lanes<L> = each!(|l| c.pk[1][l] * v[l].abs());
        let pk6: Lanes<L> = each!(|l| c.pk[2][l] * v[l].abs());
        let ak2: Lanes<L> = each!(|l| c.ak[0][l] * v[l]);
        let ak1: Lanes<L> = each!(|l| c.ak[1][l] * v[l]);
        let ak6: Lanes<L> = each!(|l| c.ak[2][l] * v[l]);
        let hk: Lanes<L> = each!(|l| c.hk[l] * v[l]);
        let (wp, wa) = (&s.wp, &c.wa);
        let mut y0: Lanes<L> = each!(|l| x[l][0]);
        let mut y1: Lanes<L> = each!(|l| x[l][1]);
        let mut y2: Lanes<L> = each!(|l| x[l][2]);
        // w . Y in lane l.
        macro_rules! dot {
            ($w:expr, $l:ident) => {
                $w[0][$l] * y0[$l] + ($w[1][$l] * y1[$l] + $w[2][$l] * y2[$l])
            };
        }
        let mut q: Lanes<L> = each!(|l| c.ps[l] - dot!(wp[0], l));
        let mut lin: Lanes<L> = each!(|l| dot!(wa[0], l));
        // One RK4 step, written once and expanded twice below.
        macro_rules! step {
            () => {{
                let r1: Lanes<L> = each!(|l| root(q[l]));
                let g1: Lanes<L> = each!(|l| kv[l] * r1[l] - lin[l]);
                // Stage 2.
                let q2: Lanes<L> =
                    each!(|l| ((c.ps[l] - dot!(wp[1], l)) + s.pl2[l] * lin[l]) - pk2[l] * r1[l]);
                let l2: Lanes<L> = each!(|l| (dot!(wa[1], l) - c.al2[l] * lin[l]) + ak2[l] * r1[l]);
                let r2: Lanes<L> = each!(|l| root(q2[l]));
                let g2: Lanes<L> = each!(|l| kv[l] * r2[l] - l2[l]);
                // Stage 3.
                let q3: Lanes<L> = each!(|l| ((c.ps[l] - dot!(wp[2], l) - s.pg13[l] * g1[l])
                    + s.pl2[l] * l2[l])
                    - pk2[l] * r2[l]);
                let l3: Lanes<L> = each!(|l| ((dot!(wa[2], l) + c.ag13[l] * g1[l])
                    - c.al2[l] * l2[l])
                    + ak2[l] * r2[l]);
                let r3: Lanes<L> = each!(|l| root(q3[l]));
                let g3: Lanes<L> = each!(|l| kv[l] * r3[l] - l3[l]);
                // Stage 4.
                let q4: Lanes<L> = each!(|l| ((c.ps[l]
                    - dot!(wp[3], l)
                    - (s.pg14[l] * g1[l] + s.pg24[l] * g2[l]))
                    + s.pl1[l] * l3[l])
                    - pk1[l] * r3[l]);
                let l4: Lanes<L> = each!(|l| ((dot!(wa[3], l)
                    + (c.ag14[l] * g1[l] + c.ag24[l] * g2[l]))
                    - c.al1[l] * l3[l])
                    + ak1[l] * r3[l]);
                let r4: Lanes<L> = each!(|l| root(q4[l]));
                // Y'; the last root enters Y2', and the next step's q and lin, last.
                let n0: Lanes<L> =
                    each!(|l| y0[l] + h * y1[l] + hh2 * y2[l] + m0g * (g1[l] + g2[l]));
                let n1: Lanes<L> = each!(|l| y1[l] + h * y2[l] + m1g * (g1[l] + g2[l] + g3[l]));
                let e2: Lanes<L> =
                    each!(|l| y2[l] + h6 * (g1[l] + 2.0 * g2[l] + 2.0 * g3[l] - l4[l]));
                (y0, y1, y2) = (n0, n1, e2);
                q = each!(|l| (c.ps[l] - dot!(wp[0], l)) - pk6[l] * r4[l]);
                lin = each!(|l| dot!(wa[0], l) + ak6[l] * r4[l]);
                y2 = each!(|l| e2[l] + hk[l] * r4[l]);
            }};
        }
        // One step is the usual case at a tolerance; written apart, its constants are read
        // where they are used rather than first copied out for a loop.
        if self.substeps == 1 {
            step!();
        } else {
            for _ in 0..self.substeps {
                step!();
            }
        }
        for l in 0..L {
            x[l] = [y0[l], y1[l], y2[l]];
        }
    }
}

/// A kernel for the valve-flow EHA of eq. (1), its constants prepared for `L` plants, one step
/// length and a number of substeps: RK4 ([`ValveFlowRk4`]) or the exponential integrator
/// (`integrate/exponential.rs`).
pub(crate) trait Prepared<const L: usize>: Sized {
    /// Order of the global error in the step length (4 for RK4, 3 for ETD3RK, 2 for ETD2RK).
    const ORDER: i32;
    /// Right-hand-side (square root) evaluations a step.
    const EVALS: u64;
    /// Its name in `Stats::kernel`.
    const NAME: &'static str;
    /// `substeps` steps of `h` [s] for the plants `rhs`.
    fn new(rhs: [ValveFlowRhs; L], h: f64, substeps: usize) -> Self;
    /// True when this was prepared for these plants (compared when `check_rhs`) and substeps.
    fn fits(&self, rhs: &[ValveFlowRhs; L], substeps: usize, check_rhs: bool) -> bool;
    /// The substeps from `x` with the valve inputs `v` [V] held; always inlined, so that a caller
    /// compiled for wider vectors compiles it for them too.
    fn run(&self, x: &mut [[f64; 3]; L], v: Lanes<L>);
}

impl<const L: usize> Prepared<L> for ValveFlowRk4<L> {
    const ORDER: i32 = 4;
    const EVALS: u64 = 4;
    const NAME: &'static str = "rk4";
    #[inline]
    fn new(rhs: [ValveFlowRhs; L], h: f64, substeps: usize) -> Self {
        ValveFlowRk4::new(rhs, h, substeps)
    }
    #[inline(always)]
    fn fits(&self, rhs: &[ValveFlowRhs; L], substeps: usize, check_rhs: bool) -> bool {
        ValveFlowRk4::fits(self, rhs, substeps, check_rhs)
    }
    #[inline(always)]
    fn run(&self, x: &mut [[f64; 3]; L], v: Lanes<L>) {
        if L == 1 {
            ValveFlowRk4::run(self, x, v)
        } else {
            self.run_lanes(x, v)
        }
    }
}

/// Slots of a [`ValveFlowCache`]: one for each power of two of substeps up to twice
/// `MAX_SUBSTEPS` (a check's), and one for any other count.
const SLOTS: usize = 15;

/// Prepared steps, one for each substep count in use, rebuilt only when the plants, the interval
/// or that count change. The Monte Carlo lanes of one group may each run another count, and a
/// check runs twice as many: with one slot for the interval and one for its check, two lanes at
/// different counts rebuilt their constants (a matrix exponential) every interval. The step is `span / substeps` with the span of
/// the first interval seen (a later interval whose rounded length differs by rounding only keeps
/// it), so every interval of a run takes the same steps.
#[derive(Clone, Debug)]
pub(crate) struct ValveFlowCache<K> {
    span: f64,
    slots: [Option<K>; SLOTS],
}

impl<K> Default for ValveFlowCache<K> {
    fn default() -> Self {
        ValveFlowCache {
            span: 0.0,
            slots: std::array::from_fn(|_| None),
        }
    }
}

impl<K> ValveFlowCache<K> {
    /// The prepared steps for `substeps` over an interval of `span` [s]. With `check_rhs` false
    /// the caller's plants do not change (`rhs` is that of every earlier call on this cache),
    /// and only the span and the substeps are compared.
    #[inline(always)]
    pub(crate) fn get<const L: usize>(
        &mut self,
        rhs: &[ValveFlowRhs; L],
        span: f64,
        substeps: usize,
        check_rhs: bool,
    ) -> &K
    where
        K: Prepared<L>,
    {
        let same_span = (span - self.span).abs() <= 1e-9 * span;
        let slot = if substeps.is_power_of_two() {
            (substeps.trailing_zeros() as usize).min(SLOTS - 1)
        } else {
            SLOTS - 1
        };
        let s = &mut self.slots[slot];
        match s {
            Some(p) if same_span && p.fits(rhs, substeps, check_rhs) => {}
            _ => {
                if !same_span {
                    self.span = span;
                    self.slots = std::array::from_fn(|_| None);
                }
                let h = self.span / substeps as f64;
                self.slots[slot] = Some(K::new(*rhs, h, substeps));
            }
        }
        self.slots[slot].as_ref().expect("filled just above")
    }
}
