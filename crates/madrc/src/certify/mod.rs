//! Robust stability of the sampled loop proven over a whole box of plants (`madrc certify`).
//!
//! The loop is the one [`crate::solve::sim`] runs: the controller's exact discrete linear map (its float
//! coefficients, read by [`crate::control::linear::identify`]) and the plant of eq. (1) with constant b held
//! by a zero-order hold at Ts. With the controller `u = K(z) y` and the plant `G = N_p / D_p`, the
//! closed loop's characteristic polynomial is `chi = D_p D_k - N_p N_k` (a Schur complement and
//! the matrix determinant lemma), of degree n + m. In the delta operator `gamma = (z - 1)/Ts`
//! (see [`zoh`]), the loop's poles lie in `|z| < rho` for every plant of a connected box when
//!
//! 1. for every plant of the box, `chi` has no zero on the circle `|1 + Ts gamma| = rho`
//!    (zero exclusion, [`leaf_partition`]: interval enclosures of `chi` over sub-boxes of the
//!    plant box and arcs of the circle, none holding 0), and
//! 2. at one plant of the box all n + m zeros lie inside (the argument principle, [`winding`]).
//!
//! By continuity of the zeros in the plant parameters no zero can leave the disk without crossing
//! the circle. The circle is parametrised rationally, `z = rho ((1 - t^2) + 2 i t)/(1 + t^2)`,
//! t in [0, 1] for angles [0, pi/2] and its mirror `-conj(z)` for [pi/2, pi] (the coefficients are
//! real, so the lower half mirrors the upper), so no sine or cosine enters the proof.

pub mod certificate;
pub mod continuous;
pub mod exact;
pub mod interval;
mod search;
pub mod sensitivity;
pub mod zoh;

pub use search::{certify, certify_until, worst_plant, Node, Options, Outcome, Verdict};

use crate::control::controller::Controller;
use exact::{enclose, rational, transfer};
use interval::{horner, Cx, Iv};
use nalgebra::DMatrix;
use num_rational::BigRational;
use serde::{Deserialize, Serialize};

/// A controller's discrete linear map at Ts: `x(k+1) = A x(k) + B y(k)`, `u(k) = C x(k) + D y(k)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerMatrices {
    /// A, m x m, row-major.
    pub a: Vec<Vec<f64>>,
    /// B, m.
    pub b: Vec<f64>,
    /// C, m.
    pub c: Vec<f64>,
    /// D.
    pub d: f64,
}

impl ControllerMatrices {
    /// The map of `ctrl` (below its limits), exactly as its step applies it.
    pub fn of<C: Controller>(ctrl: &C) -> ControllerMatrices {
        let (a, b, c, d) = crate::control::linear::identify(ctrl);
        let m = a.nrows();
        ControllerMatrices {
            a: (0..m)
                .map(|i| (0..m).map(|j| a[(i, j)]).collect())
                .collect(),
            b: b.iter().copied().collect(),
            c: c.iter().copied().collect(),
            d,
        }
    }

    /// The state dimension m.
    pub fn order(&self) -> usize {
        self.b.len()
    }

    /// True when the shapes agree and every entry is finite.
    pub fn is_valid(&self) -> bool {
        let m = self.b.len();
        self.a.len() == m
            && self.c.len() == m
            && self
                .a
                .iter()
                .all(|r| r.len() == m && r.iter().all(|x| x.is_finite()))
            && self.b.iter().chain(&self.c).all(|x| x.is_finite())
            && self.d.is_finite()
    }
}

/// What the box's coordinates are.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Params {
    /// `a0 .. a(n-1)` then b (eq. 1).
    Plant {
        /// The plant order n.
        order: usize,
    },
    /// Physical EHA parameters (`[uncertainty.eha]`): the coordinates are the fields named, the
    /// others stay at `nominal` (the nine values of [`crate::model::plant::EhaPhysical::FIELDS`], SI);
    /// a and b(0, v) follow from the project's EHA model.
    Eha {
        /// The nine nominal values, in the order of `EhaPhysical::FIELDS`.
        nominal: Vec<f64>,
        /// The field names of the box's coordinates.
        fields: Vec<String>,
    },
}

impl Params {
    /// The coordinates' names and SI units.
    pub fn names(&self) -> Vec<(String, String)> {
        match self {
            Params::Plant { order } => (0..*order)
                .map(|i| (format!("a{i}"), crate::model::plant::a_unit(*order, i)))
                .chain([("b".to_string(), crate::model::plant::b_unit(*order))])
                .collect(),
            Params::Eha { fields, .. } => fields
                .iter()
                .map(|f| {
                    let unit = crate::model::plant::EhaPhysical::unit(f).unwrap_or("");
                    (f.clone(), unit.to_string())
                })
                .collect(),
        }
    }

    /// The plant order n.
    pub fn order(&self) -> usize {
        match self {
            Params::Plant { order } => *order,
            Params::Eha { .. } => 3,
        }
    }

    fn index(name: &str) -> Option<usize> {
        crate::model::plant::EhaPhysical::FIELDS
            .iter()
            .position(|f| f.0 == name)
    }

    /// Checks the description: an order in 1..=8, nine nominal values, known distinct fields.
    pub fn validate(&self, dims: usize) -> Result<(), String> {
        match self {
            Params::Plant { order } => {
                if !(1..=8).contains(order) {
                    return Err(format!("order {order}: allowed 1 to 8"));
                }
                if dims != order + 1 {
                    return Err(format!(
                        "{dims} intervals for a plant of order {order}: allowed {}",
                        order + 1
                    ));
                }
            }
            Params::Eha { nominal, fields } => {
                if nominal.len() != 9 || !nominal.iter().all(|x| x.is_finite() && *x >= 0.0) {
                    return Err("nominal: allowed nine finite values >= 0".into());
                }
                for (k, f) in fields.iter().enumerate() {
                    if Self::index(f).is_none() || fields[..k].contains(f) {
                        return Err(format!(
                            "field `{f}`: allowed distinct names of [plant.eha]"
                        ));
                    }
                }
                if dims != fields.len() {
                    return Err(format!("{dims} intervals for {} fields", fields.len()));
                }
            }
        }
        Ok(())
    }

    /// The plant `(a, b)` enclosed over the box `p`.
    pub fn plant_of(&self, p: &[Iv]) -> (Vec<Iv>, Iv) {
        match self {
            Params::Plant { order } => (p[..*order].to_vec(), p[*order]),
            Params::Eha { nominal, fields } => {
                let mut v: Vec<Iv> = nominal.iter().map(|&x| Iv::point(x)).collect();
                for (f, iv) in fields.iter().zip(p) {
                    if let Some(i) = Self::index(f) {
                        v[i] = *iv;
                    }
                }
                eha_plant(&v)
            }
        }
    }

    /// The plant `(a, b)` at the point `p` (floats, for the search).
    pub fn plant_at(&self, p: &[f64]) -> (Vec<f64>, f64) {
        match self {
            Params::Plant { order } => (p[..*order].to_vec(), p[*order]),
            Params::Eha { nominal, fields } => {
                let mut e = crate::model::plant::EhaPhysical::default();
                for (k, f) in crate::model::plant::EhaPhysical::FIELDS.iter().enumerate() {
                    if let Some(slot) = e.field_mut(f.0) {
                        *slot = nominal[k];
                    }
                }
                for (f, x) in fields.iter().zip(p) {
                    if let Some(slot) = e.field_mut(f) {
                        *slot = *x;
                    }
                }
                (e.coefficients().to_vec(), e.gain_at_rest())
            }
        }
    }
}

/// The EHA model's a (eq. 1) and b(0, v) over intervals of the nine physical parameters, in the
/// order of `EhaPhysical::FIELDS` (the formulas of [`crate::model::plant::EhaPhysical::coefficients`] and
/// `gain_at_rest`).
fn eha_plant(v: &[Iv]) -> (Vec<Iv>, Iv) {
    let (be, vt, ctl, m, k, c, area, ps, kv) =
        (v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]);
    let g = be.scale(4.0).div(&vt);
    let a0 = (g * ctl * k).div(&m);
    let a1 = k.div(&m) + (g * (area.sqr() + ctl * c)).div(&m);
    let a2 = c.div(&m) + g * ctl;
    let b = (g * area * kv).div(&m) * ps.sqrt();
    (vec![a0, a1, a2], b)
}

/// Everything of the loop that does not depend on the plant: the controller's delta-form
/// polynomials `D_k` and `N_k` (`K = N_k / D_k`), enclosed from exact rationals.
#[derive(Clone, Debug)]
pub struct Loop {
    /// Plant order n.
    pub n: usize,
    /// Controller order m.
    pub m: usize,
    /// Sample time Ts [s].
    pub ts: f64,
    den_k: Vec<Iv>,
    num_k: Vec<Iv>,
    inv_ts: Iv,
}

impl Loop {
    /// The controller part of the loop at sample time `ts` [s].
    pub fn new(ctrl: &ControllerMatrices, n: usize, ts: f64) -> Loop {
        let m = ctrl.order();
        let rts = rational(ts);
        let one = rational(1.0);
        // A_d = (A - I)/Ts, B_d = B/Ts: the delta form of the controller.
        let a: Vec<Vec<BigRational>> = (0..m)
            .map(|i| {
                (0..m)
                    .map(|j| {
                        let mut x = rational(ctrl.a[i][j]);
                        if i == j {
                            x -= &one;
                        }
                        x / &rts
                    })
                    .collect()
            })
            .collect();
        let b: Vec<BigRational> = ctrl.b.iter().map(|&x| rational(x) / &rts).collect();
        let c: Vec<BigRational> = ctrl.c.iter().map(|&x| rational(x)).collect();
        let (den, num) = transfer(&a, &b, &c, &rational(ctrl.d));
        Loop {
            n,
            m,
            ts,
            den_k: den.iter().map(enclose).collect(),
            num_k: num.iter().map(enclose).collect(),
            inv_ts: Iv::ONE.div(&Iv::point(ts)),
        }
    }

    /// The degree n + m of the characteristic polynomial.
    pub fn degree(&self) -> usize {
        self.n + self.m
    }

    /// `chi(gamma)` over the plants whose delta polynomials are `plant`.
    pub fn chi(&self, plant: &PlantPolys, g: Cx) -> Cx {
        self.sensitivity(plant, g).1
    }

    /// `(D_p D_k, chi)` at gamma: the sensitivity `S = 1/(1 + L)` of the loop broken at the
    /// plant is their quotient.
    pub fn sensitivity(&self, plant: &PlantPolys, g: Cx) -> (Cx, Cx) {
        let (open, fed) = self.parts(plant, g);
        (open, open - fed.scale(plant.b))
    }

    /// `(D_p D_k, Q N_k)` at gamma: `chi = D_p D_k - b Q N_k`.
    pub fn parts(&self, plant: &PlantPolys, g: Cx) -> (Cx, Cx) {
        let dp = horner(&plant.d, g);
        let q = horner(&plant.q, g);
        let dk = horner(&self.den_k, g);
        let nk = horner(&self.num_k, g);
        (dp * dk, q * nk)
    }

    /// The arc of the circle `|z| = rho` over `t in [t0, t1]` of `chart` (0: angles 0 to pi/2,
    /// 1: pi to pi/2), as gamma = (z - 1)/Ts, enclosed.
    pub fn gamma(&self, chart: usize, t0: f64, t1: f64, rho: f64) -> Cx {
        let r = Iv::point(rho);
        let two_r = r.scale(2.0);
        let t = Iv::new(t0, t1);
        // Re(z - 1): 2 rho/(1 + t^2) - (rho + 1) (chart 0), (rho - 1) - 2 rho/(1 + t^2) (chart 1);
        // t enters once, so the range is exact up to rounding.
        let f = two_r.div(&(Iv::ONE + t.sqr()));
        let re = if chart == 0 {
            f - (r + Iv::ONE)
        } else {
            (r - Iv::ONE) - f
        };
        // Im(z): 2 rho t/(1 + t^2), increasing on [0, 1]: its ends bound it.
        let h = |x: f64| {
            let x = Iv::point(x);
            (two_r * x).div(&(Iv::ONE + x.sqr()))
        };
        let im = Iv::new(h(t0).lo, h(t1).hi);
        Cx::new(re * self.inv_ts, im * self.inv_ts)
    }
}

/// The plant's delta-form polynomials over a box: `G = b Q / D`.
#[derive(Clone, Debug)]
pub struct PlantPolys {
    /// `D`, monic, degree n.
    pub d: Vec<Iv>,
    /// `Q`, degree n - 1.
    pub q: Vec<Iv>,
    /// b.
    pub b: Iv,
}

impl PlantPolys {
    /// The enclosure over the box `p` of `params`.
    pub fn over(params: &Params, p: &[Iv], ts: f64) -> PlantPolys {
        let (a, b) = params.plant_of(p);
        let (d, q) = zoh::plant_delta(&a, ts);
        PlantPolys { d, q, b }
    }
}

/// A sub-box `bx` split at the midpoint of its coordinate widest relative to the whole box (`full`
/// its widths): `(coordinate, split value, lower half, upper half)`; `None` when no coordinate
/// can be split (every one fixed, or the midpoint an end in floats). The split rule of every
/// branch and bound here.
pub(crate) fn bisect(bx: &[Iv], full: &[f64]) -> Option<(usize, f64, Vec<Iv>, Vec<Iv>)> {
    let d = (0..bx.len()).filter(|&i| full[i] > 0.0).max_by(|&i, &j| {
        ((bx[i].hi - bx[i].lo) / full[i]).total_cmp(&((bx[j].hi - bx[j].lo) / full[j]))
    })?;
    let m = bx[d].mid();
    if !(m > bx[d].lo && m < bx[d].hi) {
        return None;
    }
    let mut lo = bx.to_vec();
    lo[d] = Iv::new(bx[d].lo, m);
    let mut hi = bx.to_vec();
    hi[d] = Iv::new(m, bx[d].hi);
    Some((d, m, lo, hi))
}

/// Breakpoints `0 = t_0 < t_1 < .. < t_K = 1` of both charts.
pub type Partition = [Vec<f64>; 2];

/// Initial pieces per chart of [`cover`].
const PIECES: usize = 16;
/// Pieces per chart beyond which [`cover`] gives up.
const MAX_PIECES: usize = 4096;

/// Covers [0, 1] by pieces on each of which `f` excludes zero, bisecting those that do not; `None`
/// when a piece's midpoint alone already fails (the plants' spread, not the arc, holds zero) or
/// the pieces run out.
fn cover(f: impl Fn(f64, f64) -> Cx) -> Option<Vec<f64>> {
    cover_by(|t0, t1| f(t0, t1).excludes_zero())
}

/// Covers [0, 1] by pieces on each of which `ok` holds, bisecting those where it does not; `None`
/// when it fails at a piece's midpoint alone or the pieces run out.
pub(crate) fn cover_by(ok: impl Fn(f64, f64) -> bool) -> Option<Vec<f64>> {
    let mut out = vec![0.0];
    let mut stack: Vec<(f64, f64)> = (0..PIECES)
        .rev()
        .map(|k| (k as f64 / PIECES as f64, (k + 1) as f64 / PIECES as f64))
        .collect();
    while let Some((t0, t1)) = stack.pop() {
        if ok(t0, t1) {
            out.push(t1);
            if out.len() > MAX_PIECES {
                return None;
            }
            continue;
        }
        let tm = t0 + 0.5 * (t1 - t0);
        if !(tm > t0 && tm < t1 && ok(tm, tm)) {
            return None;
        }
        stack.push((tm, t1));
        stack.push((t0, tm));
    }
    Some(out)
}

/// A partition on which `chi` excludes zero on the circle `|z| = rho` for every plant of
/// `plant`, or `None`.
pub fn leaf_partition(lp: &Loop, plant: &PlantPolys, rho: f64) -> Option<Partition> {
    let c0 = cover(|t0, t1| lp.chi(plant, lp.gamma(0, t0, t1, rho)))?;
    let c1 = cover(|t0, t1| lp.chi(plant, lp.gamma(1, t0, t1, rho)))?;
    Some([c0, c1])
}

/// Re-checks a stored partition: it covers [0, 1] in increasing steps and `chi` excludes zero on
/// every piece; the error names the chart and the piece.
pub fn check_partition(
    lp: &Loop,
    plant: &PlantPolys,
    rho: f64,
    part: &Partition,
) -> Result<(), String> {
    for (chart, t) in part.iter().enumerate() {
        if t.len() < 2 || t[0] != 0.0 || t[t.len() - 1] != 1.0 {
            return Err(format!(
                "chart {chart}: the breakpoints must run from 0 to 1"
            ));
        }
        for (k, w) in t.windows(2).enumerate() {
            if w[0].partial_cmp(&w[1]) != Some(std::cmp::Ordering::Less) {
                return Err(format!(
                    "chart {chart}, piece {k}: breakpoints not increasing"
                ));
            }
            if !lp
                .chi(plant, lp.gamma(chart, w[0], w[1], rho))
                .excludes_zero()
            {
                return Err(format!(
                    "chart {chart}, piece {k} (t in [{}, {}]): the enclosure of chi holds 0",
                    w[0], w[1]
                ));
            }
        }
    }
    Ok(())
}

/// The number of zeros of `chi` inside `|z| < rho` for a plant `plant` (a point, or any box on
/// which `part` excludes zero), by the argument principle over the half circle: each piece's
/// enclosure lies in an open half-plane, so the argument's change over the piece is the difference
/// of its end values taken in that half-plane; their sum over [0, pi] is pi times the count.
pub fn winding(lp: &Loop, plant: &PlantPolys, rho: f64, part: &Partition) -> Result<usize, String> {
    check_partition(lp, plant, rho, part)?;
    let (total, slack) = arg_sum(|ch, t0, t1| lp.chi(plant, lp.gamma(ch, t0, t1, rho)), part)?;
    let k = total / std::f64::consts::PI;
    let count = k.round();
    // The sum is pi times an integer; its error is below slack, so it is that integer when the
    // distance to it plus slack/pi stays under 1/2.
    let s = slack / std::f64::consts::PI;
    if s > 0.25 || (k - count).abs() + s >= 0.5 || count < 0.0 {
        return Err(format!(
            "the winding number is not determined (sum {k} pi, slack {slack})"
        ));
    }
    Ok(count as usize)
}

/// The change of the argument of `f` along the pieces of `part` (chart 0 with t rising, then
/// chart 1 with t falling), and a bound on its error: `(total, slack)` [rad]. Each piece's
/// enclosure lies in an open half-plane (it excludes 0), so the argument's change over the piece
/// is the difference of its end values taken in that half-plane; the ends' angular errors (below
/// 2 rad/mig each, rad the half diagonal of their enclosure) make the slack.
pub(crate) fn arg_sum(
    f: impl Fn(usize, f64, f64) -> Cx,
    part: &Partition,
) -> Result<(f64, f64), String> {
    let mut total = 0.0f64;
    let mut slack = 0.0f64;
    let mut pieces: Vec<(usize, f64, f64)> = Vec::new();
    for w in part[0].windows(2) {
        pieces.push((0, w[0], w[1]));
    }
    for w in part[1].windows(2).rev() {
        pieces.push((1, w[1], w[0]));
    }
    for (chart, ta, tb) in pieces {
        let (lo, hi) = (ta.min(tb), ta.max(tb));
        let r = f(chart, lo, hi);
        if !r.excludes_zero() {
            return Err(format!(
                "chart {chart}, t in [{lo}, {hi}]: the enclosure holds 0"
            ));
        }
        let ea = f(chart, ta, ta);
        let eb = f(chart, tb, tb);
        // The half-plane holding r, as the centre of its argument range.
        let centre = if r.re.lo > 0.0 {
            0.0
        } else if r.im.lo > 0.0 {
            std::f64::consts::FRAC_PI_2
        } else if r.re.hi < 0.0 {
            std::f64::consts::PI
        } else {
            -std::f64::consts::FRAC_PI_2
        };
        let arg = |e: &Cx| -> Result<f64, String> {
            if e.mig() <= 0.0 {
                return Err("an end of a piece encloses 0".into());
            }
            // An angle in (centre - pi, centre + pi].
            let mut a = e.im.mid().atan2(e.re.mid()) - centre;
            while a > std::f64::consts::PI {
                a -= 2.0 * std::f64::consts::PI;
            }
            while a <= -std::f64::consts::PI {
                a += 2.0 * std::f64::consts::PI;
            }
            Ok(a)
        };
        let err = |e: &Cx| 2.0 * (0.5 * e.re.width().hypot(e.im.width())) / e.mig() + 1e-14;
        total += arg(&eb)? - arg(&ea)?;
        slack += err(&ea) + err(&eb);
    }
    Ok((total, slack))
}

/// The spectral radius of the sampled loop at the plant `(a, b)` (floats, for the search):
/// `[[Phi + Gamma b D c, Gamma b C], [B c, A]]`, c selecting y.
pub fn radius_at(ctrl: &ControllerMatrices, a: &[f64], b: f64, ts: f64) -> f64 {
    let n = a.len();
    let m = ctrl.order();
    let mut aug = DMatrix::zeros(n + 1, n + 1);
    for i in 0..n - 1 {
        aug[(i, i + 1)] = ts;
    }
    for j in 0..n {
        aug[(n - 1, j)] = -a[j] * ts;
    }
    aug[(n - 1, n)] = ts;
    let e = crate::base::spectrum::expm(&aug);
    let mut mat = DMatrix::zeros(n + m, n + m);
    for i in 0..n {
        for j in 0..n {
            mat[(i, j)] = e[(i, j)];
        }
        let g = e[(i, n)] * b;
        mat[(i, 0)] += g * ctrl.d;
        for j in 0..m {
            mat[(i, n + j)] = g * ctrl.c[j];
        }
    }
    for i in 0..m {
        mat[(n + i, 0)] = ctrl.b[i];
        for j in 0..m {
            mat[(n + i, n + j)] = ctrl.a[i][j];
        }
    }
    crate::base::spectrum::eigenvalues(&mat).map_or(f64::INFINITY, |ev| {
        ev.iter().map(|z| z.norm()).fold(0.0, f64::max)
    })
}
