//! The integrators against exact solutions, against each other and against their own schedules.

use super::*;
use crate::model::plant::{EhaPhysical, GainLaw, NthOrderPlant};

/// A kernel that counts how often it is prepared.
struct Counted(usize);
thread_local!(static PREPARED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) });
impl Prepared<1> for Counted {
    const ORDER: i32 = 2;
    const EVALS: u64 = 2;
    const NAME: &'static str = "counted";
    fn new(_: [crate::model::plant::ValveFlowRhs; 1], _: f64, substeps: usize) -> Self {
        PREPARED.with(|c| c.set(c.get() + 1));
        Counted(substeps)
    }
    fn fits(&self, _: &[crate::model::plant::ValveFlowRhs; 1], substeps: usize, _: bool) -> bool {
        self.0 == substeps
    }
    fn run(&self, _: &mut [[f64; 3]; 1], _: valve_flow::Lanes<1>) {}
}

/// Lanes at different substeps and their checks at twice as many, interval after
/// interval, prepare each count once (with one slot for the interval and one for the check,
/// every interval rebuilt them); a new span prepares again.
#[test]
fn the_cache_keeps_every_substep_count_in_use() {
    let plant = NthOrderPlant::eha(EhaPhysical::default());
    let rhs = [plant.valve_flow_rhs().expect("valve-flow form")];
    let mut cache = ValveFlowCache::<Counted>::default();
    for _ in 0..100 {
        for n in [1, 4, 2, 8, 4096, 8192, 10] {
            assert_eq!(cache.get(&rhs, 1e-3, n, false).0, n);
        }
    }
    assert_eq!(PREPARED.with(|c| c.get()), 7);
    cache.get(&rhs, 2e-3, 1, false);
    assert_eq!(PREPARED.with(|c| c.get()), 8);
}

/// Drives [`ToleranceControl`] over `intervals` intervals at `tol` [m], where a checked
/// interval with `n` substeps has the error estimate `est(k) / 16^log2(n)` (RK4's fourth
/// order). Returns the substeps of each interval and the final statistics.
fn drive(intervals: u64, tol: f64, est: impl Fn(u64) -> f64) -> (Vec<usize>, Stats) {
    let mut c = ToleranceControl::new();
    let mut stats = Stats::default();
    let mut used = Vec::new();
    for k in 0..intervals {
        loop {
            if !c.due(k) {
                break;
            }
            let e = est(k) / 16f64.powi(c.n.trailing_zeros() as i32);
            // The estimate is |coarse - fine| 16/15.
            let check = Check {
                apart: e * 15.0 / 16.0,
                scale: 5e-3,
            };
            if !c.decide(&mut stats, Scheme::RK4, k, check, tol, intervals) {
                break;
            }
            // Finer: the interval is integrated again with twice the substeps, and that
            // is checked too (as the simulators do when the doubled run is the new coarse).
            if c.n >= MAX_SUBSTEPS {
                break;
            }
        }
        used.push(c.n);
    }
    (used, stats)
}

/// An estimate that more substeps do not lower (rounding) above the budget: each doubling
/// is undone at the next check and held for CHECK_EVERY intervals, so the substeps stay at
/// one or two (they went to MAX_SUBSTEPS), and the estimate says the tolerance was missed.
#[test]
fn a_doubling_that_does_not_pay_is_undone() {
    let (intervals, tol) = (2000, 1e-12);
    let mut c = ToleranceControl::new();
    let mut stats = Stats::default();
    let mut most = 0;
    for k in 0..intervals {
        while c.due(k) {
            let check = Check {
                apart: 1e-14,
                scale: 5e-3,
            };
            if !c.decide(&mut stats, Scheme::RK4, k, check, tol, intervals) {
                break;
            }
        }
        most = most.max(c.n);
    }
    assert!(most <= 2, "{most}");
    assert_eq!(stats.tolerance_met(), Some(false));
    assert!(stats.error_estimate > 1e-11, "{stats:?}");
}

/// The budget rule: one sharp interval among calm ones stays at one substep when the budget
/// holds it (a per-interval rule, est <= tol / intervals, would have doubled), while the same
/// estimate sustained doubles the substeps and keeps the sum within the tolerance.
#[test]
fn tolerance_budget_absorbs_a_burst_and_doubles_for_a_trend() {
    let (intervals, tol) = (2000, 1e-9);
    let calm = 1e-16;
    // 5e-12 > tol / intervals = 5e-13, but 64 times it fits in half the budget.
    let burst = 5e-12;
    // A burst as long as the longest gap, so that one check falls in it.
    let (used, stats) = drive(intervals, tol, |k| {
        if (1000..1000 + CHECK_EVERY).contains(&k) {
            burst
        } else {
            calm
        }
    });
    assert!(used.iter().all(|&n| n == 1), "a burst doubled the substeps");
    assert!(stats.error_estimate <= tol, "{}", stats.error_estimate);
    // Counted for the intervals up to the next check.
    let counted = burst * CHECK_EVERY as f64;
    assert!(stats.error_estimate >= counted, "{}", stats.error_estimate);
    let (used, stats) = drive(intervals, tol, |k| if k >= 1000 { burst } else { calm });
    assert!(used[..1000].iter().all(|&n| n == 1));
    assert!(
        used[1000..].iter().any(|&n| n >= 2),
        "a trend kept one substep"
    );
    assert!(stats.error_estimate <= tol, "{}", stats.error_estimate);
    // And halves again once the error is gone.
    let (used, _) = drive(intervals, tol, |k| {
        if (500..700).contains(&k) {
            1e-10
        } else {
            calm
        }
    });
    assert!(
        used[600] >= 2 && *used.last().unwrap() == 1,
        "{:?}",
        &used[590..610]
    );
}

/// x' = -2 x + 3 u has x(t) = 1.5 u + (x0 - 1.5 u) e^(-2t); both methods recover it, RK4 at
/// fourth order (halving h divides the error by about 16).
#[test]
fn first_order_plant_against_analytic_solution() {
    let p = NthOrderPlant::new(&[2.0], GainLaw::Constant(3.0));
    let exact = |t: f64| 1.5 + (0.2 - 1.5) * (-2.0 * t).exp();
    let run = |m: Method| {
        let mut it = Integrator::new(m);
        let mut x = [0.2];
        for k in 0..10 {
            it.advance(&p, k as f64 * 0.1, (k + 1) as f64 * 0.1, &mut x, 1.0)
                .unwrap();
        }
        (x[0] - exact(1.0)).abs()
    };
    let e1 = run(Method::Rk4 { substeps: 2 });
    let e2 = run(Method::Rk4 { substeps: 4 });
    assert!(e1 / e2 > 14.0 && e1 / e2 < 18.0, "order ratio {}", e1 / e2);
    let ed = run(Method::Dopri5 {
        rtol: 1e-10,
        atol: 1e-12,
    });
    assert!(ed < 1e-9, "dopri5 error {ed}");
}

/// An oscillator y'' = -w^2 y over many intervals: Dopri5 tracks cos(w t) within its tolerance
/// and stops on every sample instant.
#[test]
fn dopri5_oscillator() {
    let w = 30.0;
    let p = NthOrderPlant::new(&[w * w, 0.0], GainLaw::Constant(0.0));
    let mut it = Integrator::new(Method::Dopri5 {
        rtol: 1e-9,
        atol: 1e-12,
    });
    let mut x = [1.0, 0.0];
    let ts = 1e-3;
    for k in 0..2000 {
        it.advance(&p, k as f64 * ts, (k + 1) as f64 * ts, &mut x, 0.0)
            .unwrap();
    }
    assert!((x[0] - (w * 2.0f64).cos()).abs() < 1e-6, "{}", x[0]);
    assert!(it.stats.steps >= 2000);
}

/// Dormand-Prince over one long interval, where it picks its own steps: the oscillator
/// y'' = -9 y over 2 s to 1e-8 in at most 500 accepted steps (319 measured) (fifth order: h ~ tol^(1/5); a
/// wrong tableau entry drops the order, and its embedded error estimate, built on the same
/// stages, does not notice: the error or the step count does), and a time-dependent
/// y' = -y + cos(t) (the nodes c_i matter only there) to its closed form. RK4's work is counted
/// exactly: 4 evaluations per substep.
#[test]
fn dopri5_order_nodes_and_work() {
    let p = NthOrderPlant::new(&[9.0, 0.0], GainLaw::Constant(0.0));
    let mut it = Integrator::new(Method::Dopri5 {
        rtol: 1e-11,
        atol: 1e-13,
    });
    let mut x = [1.0, 0.0];
    it.advance(&p, 0.0, 2.0, &mut x, 0.0).unwrap();
    assert!(
        (x[0] - 6.0f64.cos()).abs() < 1e-8,
        "{}",
        x[0] - 6.0f64.cos()
    );
    assert!((x[1] + 3.0 * 6.0f64.sin()).abs() < 3e-8);
    assert!(it.stats.steps <= 500, "{} steps", it.stats.steps);
    assert!(it.stats.rhs_evals >= 6 * it.stats.steps);
    // y' = -y + cos t from 0: y(t) = (cos t + sin t) / 2 - e^(-t) / 2.
    let g = NthOrderPlant::new(&[1.0], GainLaw::Constant(0.0)).with_disturbance(vec![
        crate::model::signal::Signal::Sine {
            amplitude: 1.0,
            frequency: 1.0,
            phase: std::f64::consts::FRAC_PI_2,
        },
    ]);
    let mut it = Integrator::new(Method::Dopri5 {
        rtol: 1e-11,
        atol: 1e-13,
    });
    let mut y = [0.0];
    it.advance(&g, 0.0, 3.0, &mut y, 0.0).unwrap();
    let exact = (3.0f64.cos() + 3.0f64.sin()) / 2.0 - (-3.0f64).exp() / 2.0;
    assert!((y[0] - exact).abs() < 1e-9, "{}", y[0] - exact);
    // 138 measured; a wrong node c_2 keeps the error small at 1 539 steps.
    assert!(it.stats.steps <= 300, "{} steps", it.stats.steps);
    let mut it = Integrator::new(Method::Rk4 { substeps: 7 });
    let mut x = [1.0, 0.0];
    for k in 0..5 {
        it.advance(&p, k as f64, (k + 1) as f64, &mut x, 0.0)
            .unwrap();
    }
    assert_eq!(
        (it.stats.steps, it.stats.rhs_evals, it.stats.rejected),
        (35, 140, 0)
    );
}

/// The valve-flow EHA with its form hidden, so that the generic kernel integrates it.
struct Generic<'a>(&'a NthOrderPlant);

impl Plant for Generic<'_> {
    fn dim(&self) -> usize {
        self.0.dim()
    }
    fn deriv(&self, t: f64, x: &[f64], v: f64, dx: &mut [f64]) {
        self.0.deriv(t, x, v, dx)
    }
}

/// Plants, states and held inputs for the kernel comparisons: both signs of the valve input,
/// zero (the dead-zone), and a load pressure above the supply pressure (the drop clamped at 0).
fn valve_flow_cases() -> (Vec<NthOrderPlant>, Vec<[f64; 3]>, Vec<f64>) {
    let nominal = NthOrderPlant::eha(EhaPhysical::default());
    let plants = vec![
        nominal.clone(),
        nominal.with_b(180.0).with_a(&[20.0, 14000.0, 110.0]),
        nominal.with_b(55.0).with_a(&[33.0, 19000.0, 80.0]),
    ];
    // y'' = 40 m/s^2 gives P_L = m y''/A = 1.3e7 Pa > Ps.
    let states = vec![
        [0.0, 0.0, 0.0],
        [0.01, -0.02, 0.5],
        [-0.003, 0.01, -2.0],
        [0.0, 0.0, 40.0],
    ];
    let inputs = vec![0.4, -0.7, 0.0, 3.0, -1e-3];
    (plants, states, inputs)
}

/// `Integrator::advance` takes a plant per call: after intervals of one valve-flow plant, an
/// interval of another is that of a fresh integrator for it, bit for bit (the prepared
/// kernel is not reused for plants whose constants differ).
#[test]
fn advance_prepares_again_for_another_plant() {
    let (plants, _, _) = valve_flow_cases();
    let x0 = [0.01, -0.02, 0.5];
    let mut it = Integrator::new(Method::Rk4 { substeps: 2 });
    let mut x = x0;
    for k in 0..3 {
        let t = k as f64 * 1e-3;
        it.advance(&plants[0], t, t + 1e-3, &mut x, 0.4).unwrap();
    }
    let mut other = x;
    it.advance(&plants[1], 3e-3, 4e-3, &mut other, 0.4).unwrap();
    let mut fresh = x;
    Integrator::new(Method::Rk4 { substeps: 2 })
        .advance(&plants[1], 3e-3, 4e-3, &mut fresh, 0.4)
        .unwrap();
    assert_eq!(other, fresh);
    let mut same = x;
    Integrator::new(Method::Rk4 { substeps: 2 })
        .advance(&plants[0], 3e-3, 4e-3, &mut same, 0.4)
        .unwrap();
    assert_ne!(other, same, "the two plants differ over one interval");
}

/// The valve-flow kernel is the same RK4 as the generic one: over 50 intervals of 1 ms with
/// 10 substeps, every case agrees to 1e-12 of the state's scale (a wrong coefficient anywhere
/// in the rearranged stages shows at 1e-6 or more).
#[test]
fn valve_flow_kernel_matches_generic_rk4() {
    let (plants, states, inputs) = valve_flow_cases();
    for p in &plants {
        assert!(p.valve_flow_rhs().is_some());
        for x0 in &states {
            for &v in &inputs {
                let (mut fast, mut slow) = ([*x0], [*x0]);
                let mut scale = [1e-12f64; 3];
                for k in 0..50 {
                    let (t0, t1) = (k as f64 * 1e-3, (k + 1) as f64 * 1e-3);
                    rk4_lanes::<_, 3, 1>([p], t0, t1, 10, &mut fast, [v]);
                    rk4_lanes::<_, 3, 1>([&Generic(p)], t0, t1, 10, &mut slow, [v]);
                    for i in 0..3 {
                        scale[i] = scale[i].max(slow[0][i].abs());
                    }
                }
                for i in 0..3 {
                    let d = (fast[0][i] - slow[0][i]).abs();
                    assert!(
                        d <= 1e-12 * scale[i],
                        "x0 {x0:?}, v {v}: component {i} differs by {d:e} \
                         (scale {:e})",
                        scale[i]
                    );
                }
            }
        }
    }
}

/// Lanes are independent: eight different plants, states and inputs side by side give, lane
/// for lane, the single-plant results bit for bit.
#[test]
fn valve_flow_lanes_equal_single_runs() {
    let (plants, states, inputs) = valve_flow_cases();
    let ps: [&NthOrderPlant; 8] = std::array::from_fn(|l| &plants[l % plants.len()]);
    let x0: [[f64; 3]; 8] = std::array::from_fn(|l| states[l % states.len()]);
    let v: [f64; 8] = std::array::from_fn(|l| inputs[l % inputs.len()]);
    let mut lanes = x0;
    let mut single: [[[f64; 3]; 1]; 8] = std::array::from_fn(|l| [x0[l]]);
    for k in 0..20 {
        let (t0, t1) = (k as f64 * 1e-3, (k + 1) as f64 * 1e-3);
        rk4_lanes::<_, 3, 8>(ps, t0, t1, 10, &mut lanes, v);
        for l in 0..8 {
            rk4_lanes::<_, 3, 1>([ps[l]], t0, t1, 10, &mut single[l], [v[l]]);
        }
    }
    for l in 0..8 {
        assert_eq!(lanes[l], single[l][0], "lane {l}");
    }
}
