//! The exponential integrators (ETD2RK, ETD3RK) against exact solutions and RK4.

use super::*;
use crate::model::plant::{EhaPhysical, NthOrderPlant};

/// `n` intervals of 1 ms of `method` from `x0` with `v` held.
fn run(p: &NthOrderPlant, method: Method, x0: [f64; 3], v: f64, n: usize) -> [f64; 3] {
    let mut it = Integrator::new(method);
    let mut x = x0;
    for k in 0..n {
        let t = k as f64 * 1e-3;
        it.advance(p, t, t + 1e-3, &mut x, v).unwrap();
    }
    x
}

/// In the dead-zone (the held input 0) the valve-flow EHA is linear, and one exponential
/// step is its exact solution `e^(A h) Y`: against the eigen-decomposition-free reference
/// of `spectrum::expm` (Pade, not the Taylor series the kernel's constants come from) over
/// 200 intervals, to 1e-12 of the state's scale, where RK4 x 1 is off by far more.
#[test]
fn exact_for_the_linear_part() {
    let p = NthOrderPlant::eha(EhaPhysical::default());
    let a = p.a();
    let x0 = [0.004, -0.01, 0.3];
    let mut m = nalgebra::DMatrix::<f64>::zeros(3, 3);
    m[(0, 1)] = 1.0;
    m[(1, 2)] = 1.0;
    for j in 0..3 {
        m[(2, j)] = -a[j];
    }
    let e = crate::base::spectrum::expm(&(m * 0.2));
    let want = e * nalgebra::DVector::from_column_slice(&x0);
    let rk4 = run(&p, Method::Rk4 { substeps: 1 }, x0, 0.0, 200);
    let scale = x0.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for method in [Method::Etd2 { substeps: 1 }, Method::Etd3 { substeps: 1 }] {
        let got = run(&p, method, x0, 0.0, 200);
        let (mut d, mut d_rk4) = (0.0f64, 0.0f64);
        for i in 0..3 {
            d = d.max((got[i] - want[i]).abs());
            d_rk4 = d_rk4.max((rk4[i] - want[i]).abs());
        }
        assert!(d <= 1e-12 * scale, "{method:?}: {d:e}");
        assert!(d_rk4 > 100.0 * d, "{method:?}: RK4 {d_rk4:e} against {d:e}");
    }
}

/// With the valve open the root varies over a step and the scheme is second order: against
/// RK4 x 64 on 50 intervals, doubling the substeps divides the error by about 4 (a wrong
/// weight `p1`, `p2` or stage drops it to first order or worse), for both signs of the
/// input, and the kernel counts two evaluations a step.
#[test]
fn second_order_with_the_valve_open() {
    let p = NthOrderPlant::eha(EhaPhysical::default()).with_b(180.0);
    for v in [2.0, -3.0] {
        let x0 = [0.001, 0.02, -0.5];
        let want = run(&p, Method::Rk4 { substeps: 64 }, x0, v, 50);
        let err = |n: usize| {
            let got = run(&p, Method::Etd2 { substeps: n }, x0, v, 50);
            (0..3)
                .map(|i| (got[i] - want[i]).abs() / want[i].abs().max(1e-6))
                .fold(0.0, f64::max)
        };
        let (e1, e2, e4) = (err(1), err(2), err(4));
        for r in [e1 / e2, e2 / e4] {
            assert!(
                (3.5..4.5).contains(&r),
                "v {v}: ratios {} {}",
                e1 / e2,
                e2 / e4
            );
        }
    }
    let mut it = Integrator::new(Method::Etd2 { substeps: 3 });
    let mut x = [0.0; 3];
    it.advance(&p, 0.0, 1e-3, &mut x, 1.0).unwrap();
    assert_eq!((it.stats.steps, it.stats.rhs_evals), (3, 6));
    assert_eq!(it.stats.kernel, "etd2rk");
}

/// ETD3RK is third order with the valve open: against RK4 x 256 on 50 intervals, doubling
/// the substeps divides the error by about 8 (a wrong weight or stage, a `phi` at the wrong
/// step, drops it to second order or worse), for both signs of the input; one step is ten
/// times closer than ETD2RK's; the kernel counts three evaluations a step.
#[test]
fn third_order_with_the_valve_open() {
    let p = NthOrderPlant::eha(EhaPhysical::default()).with_b(180.0);
    for v in [2.0, -3.0] {
        let x0 = [0.001, 0.02, -0.5];
        let want = run(&p, Method::Rk4 { substeps: 256 }, x0, v, 50);
        let err = |method: Method| {
            let got = run(&p, method, x0, v, 50);
            (0..3)
                .map(|i| (got[i] - want[i]).abs() / want[i].abs().max(1e-6))
                .fold(0.0, f64::max)
        };
        let e = |n: usize| err(Method::Etd3 { substeps: n });
        let (e1, e2, e4) = (e(1), e(2), e(4));
        for r in [e1 / e2, e2 / e4] {
            assert!(
                (7.0..9.0).contains(&r),
                "v {v}: ratios {} {} ({e1:e} {e2:e} {e4:e})",
                e1 / e2,
                e2 / e4
            );
        }
        let etd2 = err(Method::Etd2 { substeps: 1 });
        assert!(etd2 > 10.0 * e1, "v {v}: ETD2RK {etd2:e}, ETD3RK {e1:e}");
    }
    let mut it = Integrator::new(Method::Etd3 { substeps: 3 });
    let mut x = [0.0; 3];
    it.advance(&p, 0.0, 1e-3, &mut x, 1.0).unwrap();
    assert_eq!((it.stats.steps, it.stats.rhs_evals), (3, 9));
    assert_eq!(it.stats.kernel, "etd3rk");
}

/// Lanes are independent: eight different plants, states and inputs side by side give, lane
/// for lane, the single-plant results bit for bit (the lanes' sign is a multiply, the one
/// lane's a branch).
#[test]
fn lanes_equal_single_runs() {
    let nominal = NthOrderPlant::eha(EhaPhysical::default());
    let plants = [
        nominal.clone(),
        nominal.with_b(180.0).with_a(&[20.0, 14000.0, 110.0]),
        nominal.with_b(55.0).with_a(&[33.0, 19000.0, 80.0]),
    ];
    // y'' = 40 m/s^2 gives a load pressure above the supply pressure (the drop clamped).
    let states = [
        [0.0, 0.0, 0.0],
        [0.01, -0.02, 0.5],
        [-0.003, 0.01, -2.0],
        [0.0, 0.0, 40.0],
    ];
    let inputs = [0.4, -0.7, 0.0, 3.0, -1e-3];
    let rhs: [_; 8] =
        std::array::from_fn(|l| plants[l % 3].valve_flow_rhs().expect("the valve-flow form"));
    let x0: [[f64; 3]; 8] = std::array::from_fn(|l| states[l % 4]);
    let v: [f64; 8] = std::array::from_fn(|l| inputs[l % 5]);
    for substeps in [1, 3] {
        let h = 1e-3 / substeps as f64;
        let (etd2, etd3) = (
            ValveFlowEtd::<8>::new(rhs, h, substeps),
            ValveFlowEtd3::<8>::new(rhs, h, substeps),
        );
        let (mut x2, mut x3) = (x0, x0);
        let mut single2: [[[f64; 3]; 1]; 8] = std::array::from_fn(|l| [x0[l]]);
        let mut single3 = single2;
        for _ in 0..20 {
            etd2.run(&mut x2, v);
            etd3.run(&mut x3, v);
            for l in 0..8 {
                ValveFlowEtd::<1>::new([rhs[l]], h, substeps).run(&mut single2[l], [v[l]]);
                ValveFlowEtd3::<1>::new([rhs[l]], h, substeps).run(&mut single3[l], [v[l]]);
            }
        }
        for l in 0..8 {
            assert_eq!(x2[l], single2[l][0], "ETD2RK lane {l}, {substeps} substeps");
            assert_eq!(x3[l], single3[l][0], "ETD3RK lane {l}, {substeps} substeps");
        }
    }
}
