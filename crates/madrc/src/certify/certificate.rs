//! The certificate file: the problem, the bisection tree with each leaf's partition, and the
//! winding partition at the centre; [`check`] re-verifies it without any search.

use super::interval::Iv;
use super::search::{centre, Node, Outcome, Verdict};
use super::{check_partition, winding, ControllerMatrices, Loop, Params, Partition, PlantPolys};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The format tag of this file layout.
pub const FORMAT: &str = "madrc-certificate/1";

/// One node of the tree, in preorder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TreeNode {
    /// Coordinate `dim` split at `at`; the lower half's subtree follows, then the upper half's.
    Split {
        /// The coordinate.
        dim: usize,
        /// The split value.
        at: f64,
    },
    /// A proven sub-box: the breakpoints in t of chart 0 and chart 1.
    Leaf(Partition),
    /// An undecided sub-box.
    Open,
}

/// A plant with its spectral radius.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlantRecord {
    /// The box's coordinates.
    pub point: Vec<f64>,
    /// `a0 .. a(n-1)` [1/s^(n-i)].
    pub a: Vec<f64>,
    /// b [m/(s^n V)].
    pub b: f64,
    /// The spectral radius of the sampled loop there (floats).
    pub spectral_radius: f64,
}

/// The certificate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Certificate {
    /// [`FORMAT`].
    pub format: String,
    /// `"certified"`, `"counterexample"` or `"undecided"`.
    pub verdict: String,
    /// What the claim is, in words.
    pub claim: String,
    /// Sample time Ts [s].
    pub ts: f64,
    /// The proven radius: every pole in |z| < rho over the proven part of the box.
    pub rho: f64,
    /// The controller family and its gains, as designed (informational; the proof uses
    /// `controller`).
    pub design: serde_json::Value,
    /// The controller's discrete map.
    pub controller: ControllerMatrices,
    /// What the coordinates are.
    pub params: Params,
    /// The coordinates' names and units.
    pub names: Vec<[String; 2]>,
    /// The box, `[lo, hi]` per coordinate.
    pub bounds: Vec<[f64; 2]>,
    /// The partition proving that all zeros lie inside at the box's centre.
    pub winding: Option<Partition>,
    /// The bisection tree in preorder.
    pub tree: Vec<TreeNode>,
    /// The plant of largest radius the float search found.
    pub worst_found: PlantRecord,
    /// The destabilising plant, for a counterexample.
    pub counterexample: Option<PlantRecord>,
    /// Sub-boxes examined by the search.
    pub boxes: usize,
}

fn record(params: &Params, p: &[f64], r: f64) -> PlantRecord {
    let (a, b) = params.plant_at(p);
    PlantRecord {
        point: p.to_vec(),
        a,
        b,
        spectral_radius: r,
    }
}

impl Certificate {
    /// The certificate of `outcome`.
    pub fn new(
        outcome: &Outcome,
        ctrl: &ControllerMatrices,
        params: &Params,
        bounds: &[[f64; 2]],
        ts: f64,
        design: serde_json::Value,
    ) -> Certificate {
        let tree = outcome
            .nodes
            .iter()
            .map(|n| match n {
                Node::Split { dim, at } => TreeNode::Split { dim: *dim, at: *at },
                Node::Leaf(p) => TreeNode::Leaf(p.clone()),
                Node::Open => TreeNode::Open,
            })
            .collect();
        Certificate {
            format: FORMAT.into(),
            verdict: outcome.verdict.name().into(),
            claim: "every pole of the sampled loop (the controller's map, the plant of eq. 1 \
                    held by a zero-order hold at ts) lies in |z| < rho for every plant of the \
                    proven sub-boxes"
                .into(),
            ts,
            rho: outcome.rho,
            design,
            controller: ctrl.clone(),
            params: params.clone(),
            names: params.names().into_iter().map(|(a, b)| [a, b]).collect(),
            bounds: bounds.to_vec(),
            winding: outcome.winding.clone(),
            tree,
            worst_found: record(params, &outcome.worst.0, outcome.worst.1),
            counterexample: outcome
                .counterexample
                .as_ref()
                .map(|(p, r)| record(params, p, *r)),
            boxes: outcome.boxes,
        }
    }
}

/// What [`check`] verified.
#[derive(Clone, Debug, PartialEq)]
pub struct Checked {
    /// The verdict re-established.
    pub verdict: Verdict,
    /// Leaves verified.
    pub leaves: usize,
    /// The fraction of the box's volume they cover.
    pub fraction: f64,
}

/// Re-verifies `cert`: the tree tiles the box, every leaf's partition excludes zero, the winding
/// number at the centre is n + m (certified); or the counterexample has a zero outside the unit
/// circle. The error names what failed.
pub fn check(cert: &Certificate) -> Result<Checked, String> {
    if cert.format != FORMAT {
        return Err(format!("format `{}`: allowed `{FORMAT}`", cert.format));
    }
    cert.params
        .validate(cert.bounds.len())
        .map_err(|e| format!("params: {e}"))?;
    if !cert.controller.is_valid() {
        return Err("controller: the matrices are not square or not finite".into());
    }
    if !(cert.ts.is_finite() && cert.ts > 0.0) {
        return Err(format!("ts {}: allowed > 0", cert.ts));
    }
    if !(cert.rho > 0.0 && cert.rho <= 1.0) {
        return Err(format!("rho {}: allowed in (0, 1]", cert.rho));
    }
    for (k, b) in cert.bounds.iter().enumerate() {
        if !(b[0].is_finite() && b[1].is_finite() && b[0] <= b[1]) {
            return Err(format!(
                "bounds[{k}] [{}, {}]: allowed finite lo <= hi",
                b[0], b[1]
            ));
        }
    }
    let lp = Loop::new(&cert.controller, cert.params.order(), cert.ts);
    match cert.verdict.as_str() {
        "counterexample" => {
            let c = cert
                .counterexample
                .as_ref()
                .ok_or("verdict counterexample without a counterexample")?;
            if c.point.len() != cert.bounds.len()
                || c.point
                    .iter()
                    .zip(&cert.bounds)
                    .any(|(x, b)| !(b[0] <= *x && *x <= b[1]))
            {
                return Err("counterexample: the point is not in the box".into());
            }
            let point: Vec<Iv> = c.point.iter().map(|&x| Iv::point(x)).collect();
            let pp = PlantPolys::over(&cert.params, &point, cert.ts);
            match super::leaf_partition(&lp, &pp, 1.0) {
                Some(part) => {
                    let inside = winding(&lp, &pp, 1.0, &part)?;
                    if inside >= lp.degree() {
                        return Err(format!(
                            "counterexample: all {} poles lie inside the unit circle",
                            lp.degree()
                        ));
                    }
                }
                None => {
                    return Err(
                        "counterexample: a pole lies on the unit circle within the enclosures \
                         (not proven outside)"
                            .into(),
                    )
                }
            }
            Ok(Checked {
                verdict: Verdict::Counterexample,
                leaves: 0,
                fraction: 0.0,
            })
        }
        "certified" | "undecided" => {
            let certified = cert.verdict == "certified";
            let part = cert.winding.as_ref().ok_or("winding: missing")?;
            let root: Vec<Iv> = cert.bounds.iter().map(|b| Iv::new(b[0], b[1])).collect();
            let c: Vec<Iv> = centre(&root).iter().map(|&x| Iv::point(x)).collect();
            let pc = PlantPolys::over(&cert.params, &c, cert.ts);
            let count = winding(&lp, &pc, cert.rho, part).map_err(|e| format!("winding: {e}"))?;
            if count != lp.degree() {
                return Err(format!(
                    "winding: {count} of the {} poles inside at the centre",
                    lp.degree()
                ));
            }
            // Walk the tree, collecting the leaves with their boxes.
            let full: Vec<f64> = cert.bounds.iter().map(|b| b[1] - b[0]).collect();
            let mut stack = vec![root];
            let mut leaves: Vec<(usize, Vec<Iv>, &Partition)> = Vec::new();
            let mut open = 0usize;
            for (k, node) in cert.tree.iter().enumerate() {
                let bx = stack
                    .pop()
                    .ok_or_else(|| format!("tree[{k}]: more nodes than sub-boxes"))?;
                match node {
                    TreeNode::Split { dim, at } => {
                        if *dim >= bx.len() || !(bx[*dim].lo < *at && *at < bx[*dim].hi) {
                            return Err(format!("tree[{k}]: split {dim} at {at} outside its box"));
                        }
                        let mut lo = bx.clone();
                        lo[*dim] = Iv::new(bx[*dim].lo, *at);
                        let mut hi = bx;
                        hi[*dim] = Iv::new(*at, hi[*dim].hi);
                        stack.push(hi);
                        stack.push(lo);
                    }
                    TreeNode::Leaf(p) => leaves.push((k, bx, p)),
                    TreeNode::Open => open += 1,
                }
            }
            if !stack.is_empty() {
                return Err(format!("tree: {} sub-boxes without a node", stack.len()));
            }
            if certified && open > 0 {
                return Err(format!(
                    "tree: {open} undecided sub-boxes in a certified tree"
                ));
            }
            let fails: Vec<String> = leaves
                .par_iter()
                .filter_map(|(k, bx, p)| {
                    let plant = PlantPolys::over(&cert.params, bx, cert.ts);
                    check_partition(&lp, &plant, cert.rho, p)
                        .err()
                        .map(|e| format!("tree[{k}]: {e}"))
                })
                .collect();
            if let Some(e) = fails.first() {
                return Err(e.clone());
            }
            let fraction: f64 = leaves
                .iter()
                .map(|(_, bx, _)| {
                    bx.iter()
                        .zip(&full)
                        .filter(|(_, w)| **w > 0.0)
                        .map(|(x, w)| (x.hi - x.lo) / w)
                        .product::<f64>()
                })
                .sum();
            Ok(Checked {
                verdict: if certified {
                    Verdict::Certified
                } else {
                    Verdict::Undecided
                },
                leaves: leaves.len(),
                fraction,
            })
        }
        v => Err(format!(
            "verdict `{v}`: allowed certified, counterexample or undecided"
        )),
    }
}
