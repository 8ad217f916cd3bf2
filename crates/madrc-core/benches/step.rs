//! One controller step: the modified ADRC for n = 1..6 in f32 and f64, and the ESO alone.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use madrc_core::{Discretization, Eso, Limits, MadrcConfig, MadrcState, ObserverGains};
use num_traits::Float;

fn config<const N: usize, const M: usize>() -> MadrcConfig<N, M> {
    MadrcConfig {
        gamma: 5.0 * N as f64,
        k0: 2.7,
        b_sign: 1.0,
        observer: ObserverGains::Bandwidth { w0: 100.0 },
        limits: Limits::symmetric(10.0),
        discretization: Discretization::ZeroOrderHold,
    }
}

fn bench_order<T: Float + 'static, const N: usize, const M: usize>(c: &mut Criterion, label: &str) {
    let d = config::<N, M>().try_build::<T>(1e-3).unwrap();
    let mut s = MadrcState::<T, N, M>::default();
    // A measurement that keeps moving, as in a loop (a constant one drives the controller to its
    // limit, where the states decay).
    let ys: [T; 8] = core::array::from_fn(|k| T::from(1e-4 * k as f64).unwrap());
    let r = T::zero();
    let mut k = 0usize;
    c.bench_function(&format!("madrc_step/{label}/n={N}"), |b| {
        b.iter(|| {
            k = (k + 1) & 7;
            black_box(d.step(black_box(&mut s), black_box(ys[k]), black_box(r)))
        })
    });
}

fn steps(c: &mut Criterion) {
    bench_order::<f64, 1, 2>(c, "f64");
    bench_order::<f64, 2, 3>(c, "f64");
    bench_order::<f64, 3, 4>(c, "f64");
    bench_order::<f64, 4, 5>(c, "f64");
    bench_order::<f64, 5, 6>(c, "f64");
    bench_order::<f64, 6, 7>(c, "f64");
    bench_order::<f32, 1, 2>(c, "f32");
    bench_order::<f32, 2, 3>(c, "f32");
    bench_order::<f32, 3, 4>(c, "f32");
    bench_order::<f32, 4, 5>(c, "f32");
    bench_order::<f32, 5, 6>(c, "f32");
    bench_order::<f32, 6, 7>(c, "f32");
}

/// 1000 steps of the paper's order (n = 3, f64) in one loop, the state held by the loop as the
/// simulation holds it (the single-call bench above passes it through memory every call), and
/// the floor of that loop: the operations between one step's `Omega_hat` and the next step's,
/// alone (law (21), the magnitude clamp, the applied rate, the ESO's last add and its subnormal
/// flush), each waiting for the one before. Criterion's time / 1000 is the time per step.
fn step_loop(c: &mut Criterion) {
    let d = config::<3, 4>().try_build::<f64>(1e-3).unwrap();
    let ys: [f64; 8] = core::array::from_fn(|k| 1e-4 * k as f64);
    c.bench_function("madrc_step_loop/f64/n=3/1000_steps", |b| {
        b.iter(|| {
            let mut s = MadrcState::<f64, 3, 4>::default();
            let mut acc = 0.0;
            for k in 0..1000 {
                acc += d.step(&mut s, black_box(ys[k & 7]), 0.0).u;
            }
            black_box((acc, s))
        })
    });
    // The ESO of the same design closed by law (21) alone: its matrix-vector recurrence (each
    // state a multiply and five adds in order, then the subnormal flush, waiting on the previous
    // step's states), without the filter Q0, the limits or the output. A step cannot be faster.
    let eso = *d.eso();
    c.bench_function("madrc_step_eso_floor/f64/n=3/1000_steps", |b| {
        b.iter(|| {
            let mut zeta = [0.0f64; 4];
            for k in 0..1000 {
                let u_dot = -zeta[3];
                eso.step(&mut zeta, black_box(ys[k & 7]), u_dot);
            }
            black_box(zeta)
        })
    });
    c.bench_function("madrc_step_chain_floor/f64/1000_steps", |b| {
        let (ts, umin, umax, g, w) = black_box((1e-3f64, -10.0f64, 10.0f64, 0.3f64, 0.999f64));
        b.iter(|| {
            let (mut omega, mut u) = (black_box(0.5f64), 0.0f64);
            for _ in 0..1000 {
                let u_dot_law = -omega;
                let u_free = u + ts * u_dot_law;
                let clamped = u_free.max(umin).min(umax);
                let u_dot = if clamped == u_free {
                    u_dot_law
                } else {
                    (clamped - u) / ts
                };
                u = clamped;
                // The ESO's state part is formed before u_dot is known; only this add waits.
                let next = w * omega + g * u_dot;
                omega = if next.abs() < f64::MIN_POSITIVE {
                    0.0
                } else {
                    next
                };
            }
            black_box((omega, u))
        })
    });
}

fn eso(c: &mut Criterion) {
    let alpha = madrc_core::design::filter_alpha::<3>(15.0);
    let l = [400.0, 6.0e4, 4.0e6, 1.0e8];
    let e = Eso::<f64, 4>::new(&alpha, &l, 1e-3, Discretization::ZeroOrderHold);
    let mut z = [0.0; 4];
    c.bench_function("eso_step/f64/n=3", |b| {
        b.iter(|| e.step(black_box(&mut z), black_box(1e-3), black_box(0.1)))
    });
}

fn ladrc(c: &mut Criterion) {
    use madrc_core::baseline::{LadrcConfig, LadrcState};
    let d = LadrcConfig {
        b0: 10.0,
        w_c: 20.0,
        w_o: 100.0,
        feedforward: false,
        limits: Limits::default(),
    }
    .try_build::<f64, 2, 3>(1e-3)
    .unwrap();
    let mut s = LadrcState::<f64, 3>::default();
    let mut k = 0usize;
    c.bench_function("ladrc_step/f64/n=2", |b| {
        b.iter(|| {
            k = (k + 1) & 7;
            black_box(d.step(black_box(&mut s), black_box(1e-4 * k as f64), &[1.0]))
        })
    });
}

criterion_group!(benches, steps, step_loop, eso, ladrc);
criterion_main!(benches);
