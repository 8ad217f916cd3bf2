//! `L` plants integrated side by side over the sample intervals of a run, with fixed substeps or
//! to a tolerance per lane: each lane chooses its substeps with its own [`ToleranceControl`],
//! exactly as the scalar [`super::Integrator`] does, and lanes with equal substeps share one
//! lock-step call. The simulation's lanes only call [`Lanes::advance`].

use super::{
    rk4_lanes, Check, ErrorScale, Method, Prepared, Scheme, Stats, ToleranceControl,
    ValveFlowCache, ValveFlowEtd, ValveFlowEtd3, ValveFlowRk4,
};
use crate::model::plant::{Plant, ValveFlowRhs};

/// The valve-flow kernel a lane group runs (RK4 also for plants of another form).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kernel {
    Rk4,
    Etd2,
    Etd3,
}

/// The integration state of `L` lanes over one run of the same plants.
pub(crate) struct Lanes<const L: usize> {
    kernel: Kernel,
    /// The tolerance [m], its relative part [-] and the run's intervals, or `None` for fixed
    /// substeps.
    tolerance: Option<([f64; 2], u64)>,
    /// Each lane's tracking error so far, for the relative part.
    errors: [ErrorScale; L],
    vf: Option<[ValveFlowRhs; L]>,
    scheme: Scheme,
    stats: [Stats; L],
    subs: [usize; L],
    controls: [ToleranceControl; L],
    /// The first interval any lane checks (the tolerance's work is skipped until then).
    next_check: u64,
    rk4: ValveFlowCache<ValveFlowRk4<L>>,
    etd2: ValveFlowCache<ValveFlowEtd<L>>,
    etd3: ValveFlowCache<ValveFlowEtd3<L>>,
}

impl<const L: usize> Lanes<L> {
    /// Lanes for `method` over `plants` (the same at every call); `None` for a method the lanes
    /// do not run.
    pub(crate) fn new<P: Plant + ?Sized, const N: usize>(
        method: Method,
        plants: [&P; L],
    ) -> Option<Self> {
        let (fixed, tolerance, kernel) = match method {
            Method::Rk4 { substeps } => (substeps, None, Kernel::Rk4),
            Method::Etd2 { substeps } => (substeps, None, Kernel::Etd2),
            Method::Etd3 { substeps } => (substeps, None, Kernel::Etd3),
            Method::Rk4Tolerance {
                tolerance,
                relative,
                intervals,
            } => (1, Some(([tolerance, relative], intervals)), Kernel::Rk4),
            Method::Etd2Tolerance {
                tolerance,
                relative,
                intervals,
            } => (1, Some(([tolerance, relative], intervals)), Kernel::Etd2),
            Method::Etd3Tolerance {
                tolerance,
                relative,
                intervals,
            } => (1, Some(([tolerance, relative], intervals)), Kernel::Etd3),
            _ => return None,
        };
        let vf = valve_flow_rhs::<P, N, L>(plants);
        // The scheme that runs: the valve-flow kernels' own, RK4 for plants of another form.
        let scheme = match (&vf, kernel) {
            (Some(_), Kernel::Etd2) => Scheme::of::<ValveFlowEtd<L>, L>(),
            (Some(_), Kernel::Etd3) => Scheme::of::<ValveFlowEtd3<L>, L>(),
            _ => Scheme::RK4,
        };
        Some(Lanes {
            kernel,
            tolerance,
            errors: [ErrorScale::default(); L],
            vf,
            scheme,
            stats: [Stats::default(); L],
            subs: [fixed; L],
            controls: [ToleranceControl::new(); L],
            next_check: 0,
            rk4: ValveFlowCache::default(),
            etd2: ValveFlowCache::default(),
            etd3: ValveFlowCache::default(),
        })
    }

    /// Takes every lane's tracking error e = y - r [m] of a sample (the scalar
    /// [`super::Integrator::observe`] per lane).
    #[inline(always)]
    pub(crate) fn observe(&mut self, e: &[f64; L]) {
        for (s, e) in self.errors.iter_mut().zip(e) {
            s.push(*e);
        }
    }

    /// Lane `l`'s work so far.
    pub(crate) fn stats(&self, l: usize) -> Stats {
        self.stats[l]
    }

    /// `n` substeps from `x` over `[t, t1]`, the constants from the kernel's cache.
    #[inline(always)]
    fn run<P: Plant + ?Sized, const N: usize>(
        &mut self,
        plants: [&P; L],
        n: usize,
        x: &mut [[f64; N]; L],
        v: [f64; L],
        t: f64,
        t1: f64,
    ) {
        let vf = self.vf.as_ref();
        match self.kernel {
            Kernel::Etd2 => lanes_cached(&mut self.etd2, plants, vf, t, t1, n, x, v),
            Kernel::Etd3 => lanes_cached(&mut self.etd3, plants, vf, t, t1, n, x, v),
            Kernel::Rk4 => lanes_cached(&mut self.rk4, plants, vf, t, t1, n, x, v),
        }
    }

    /// Interval `k`, `[t, t1]`, of every lane from `x` with the valve inputs `v` [V] held.
    #[inline(always)]
    pub(crate) fn advance<P: Plant + ?Sized, const N: usize>(
        &mut self,
        plants: [&P; L],
        k: u64,
        t: f64,
        t1: f64,
        x: &mut [[f64; N]; L],
        v: [f64; L],
    ) {
        let start = *x;
        let scheme = self.scheme;
        if self.subs.iter().all(|&n| n == self.subs[0]) {
            // The usual case: one call over all lanes, in place.
            let n = self.subs[0];
            self.run(plants, n, x, v, t, t1);
            for st in self.stats.iter_mut() {
                st.count(scheme, n);
            }
        } else {
            // Each distinct substep count once over all lanes; a lane keeps its own's result.
            let mut done_n = [0usize; L];
            for l in 0..L {
                let n = self.subs[l];
                if done_n.contains(&n) {
                    continue;
                }
                done_n[l] = n;
                let mut y = start;
                self.run(plants, n, &mut y, v, t, t1);
                for j in 0..L {
                    if self.subs[j] == n {
                        x[j] = y[j];
                        self.stats[j].count(scheme, n);
                    }
                }
            }
        }
        let Some(([tol, relative], intervals)) = self.tolerance else {
            return;
        };
        for (c, v) in self.controls.iter_mut().zip(v) {
            c.input(v);
        }
        if k < self.next_check && !self.controls.iter().any(|c| c.due(k)) {
            return;
        }
        // The lanes due for a check, each distinct substep count once over all lanes.
        let mut done_n = [0usize; L];
        for l in 0..L {
            let n = self.subs[l];
            if !self.controls[l].due(k) || done_n.contains(&n) {
                continue;
            }
            done_n[l] = n;
            let mut y = start;
            self.run(plants, 2 * n, &mut y, v, t, t1);
            for j in 0..L {
                if self.subs[j] == n
                    && self.controls[j].due(k)
                    && self.controls[j].decide(
                        &mut self.stats[j],
                        scheme,
                        k,
                        Check {
                            apart: plants[j].error_ahead(&x[j], &y[j], t1 - t),
                            scale: plants[j].error_ahead(&y[j], &[0.0; N], t1 - t),
                        },
                        self.errors[j].tolerance(tol, relative),
                        intervals,
                    )
                {
                    x[j] = y[j];
                }
            }
        }
        for j in 0..L {
            self.subs[j] = self.controls[j].n;
            self.stats[j].substeps = self.subs[j];
        }
        self.next_check = self
            .controls
            .iter()
            .map(|c| c.next())
            .min()
            .unwrap_or(u64::MAX);
    }
}

/// Runs prepared valve-flow steps on states held in `N`-long buffers (`N` = 3).
///
/// Compiled twice, for x86-64-v2 and for AVX, and the processor's choice taken at run time
/// (the `multiversion` crate: the feature test is cached, the call is a branch). There is no FMA in either
/// version and Rust does not contract a multiply and an add, so both give the same bits.
#[multiversion::multiversion(targets("x86_64+avx+avx2"))]
pub(super) fn valve_flow_lanes<K: Prepared<L>, const N: usize, const L: usize>(
    k: &K,
    x: &mut [[f64; N]; L],
    v: [f64; L],
) {
    let mut y = [[0.0; 3]; L];
    for l in 0..L {
        y[l].copy_from_slice(&x[l][..3]);
    }
    k.run(&mut y, v);
    for l in 0..L {
        x[l][..3].copy_from_slice(&y[l]);
    }
}

/// `substeps` steps over `[t0, t1]` for `L` plants: the valve-flow kernel `K` with its constants
/// kept in `cache` between calls (its step `span / substeps` as described there) when `vf`, the
/// [`valve_flow_rhs`] of `plants` (the same at every call on `cache`), is given; [`rk4_lanes`]
/// otherwise.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn lanes_cached<K: Prepared<L>, P: Plant + ?Sized, const N: usize, const L: usize>(
    cache: &mut ValveFlowCache<K>,
    plants: [&P; L],
    vf: Option<&[crate::model::plant::ValveFlowRhs; L]>,
    t0: f64,
    t1: f64,
    substeps: usize,
    x: &mut [[f64; N]; L],
    v: [f64; L],
) {
    if let Some(rhs) = vf {
        valve_flow_lanes(cache.get(rhs, t1 - t0, substeps, false), x, v);
        return;
    }
    rk4_lanes(plants, t0, t1, substeps, x, v);
}

/// Every lane's valve-flow form, when every lane's plant has one (state length 3).
#[inline]
pub(crate) fn valve_flow_rhs<P: Plant + ?Sized, const N: usize, const L: usize>(
    plants: [&P; L],
) -> Option<[crate::model::plant::ValveFlowRhs; L]> {
    if N != 3 {
        return None;
    }
    let mut rhs = [None; L];
    for l in 0..L {
        rhs[l] = plants[l].valve_flow_rhs();
    }
    rhs.iter()
        .all(Option::is_some)
        .then(|| rhs.map(|r| r.expect("checked just above")))
}
