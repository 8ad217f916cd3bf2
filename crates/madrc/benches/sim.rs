//! Plant integration, the whole paper scenario, and (Monte Carlo) throughput.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use madrc::scenario::Scenario;
use madrc::solve::integrate::{rk4_lanes, Integrator, Method};

fn plant_step(c: &mut Criterion) {
    let model = Scenario::paper().build().unwrap();
    let mut it = Integrator::new(Method::Rk4 { substeps: 1 });
    let mut x = [1e-3, 1e-3, 0.0];
    c.bench_function("plant_rk4_step/eha_valve_flow", |b| {
        b.iter(|| {
            it.advance(&model.plant, 0.0, 1e-4, black_box(&mut x), black_box(0.3))
                .unwrap();
            x = [1e-3, 1e-3, 0.0];
        })
    });
    // One 1 ms interval of 10 substeps, for one plant and for eight side by side (the Monte Carlo
    // lanes): the time per lane shows what interleaving buys.
    let p = &model.plant;
    let mut g = c.benchmark_group("plant_rk4_interval_10_substeps");
    let mut one = [[1e-3, 1e-3, 0.0]];
    g.bench_function("1_lane", |b| {
        b.iter(|| {
            rk4_lanes::<_, 3, 1>([p], 0.0, 1e-3, 10, black_box(&mut one), black_box([0.3]));
        })
    });
    let mut eight = [[1e-3, 1e-3, 0.0]; 8];
    let v: [f64; 8] = std::array::from_fn(|l| 0.1 + 0.05 * l as f64);
    g.bench_function("8_lanes", |b| {
        b.iter(|| {
            rk4_lanes::<_, 3, 8>([p; 8], 0.0, 1e-3, 10, black_box(&mut eight), black_box(v));
        })
    });
    g.finish();
}

/// What bounds the paper scenario from below: its critical path holds 600 000 steps x 4 stages of
/// `q = C - w r_prev; r = sqrt(max(q, 0))`, each waiting for the last, written as in the valve-flow
/// kernel, timed alone with nothing else to do.
fn latency_floor(c: &mut Criterion) {
    let mut g = c.benchmark_group("latency_floor");
    g.sample_size(20);
    g.bench_function("2.4M_stage_chain", |b| {
        b.iter(|| {
            let (cst, w) = (black_box(7.0e6), black_box(0.25));
            let mut r = 2600.0f64;
            for _ in 0..2_400_000 {
                let q = cst - w * r;
                let s = q.sqrt();
                r = if q > 0.0 { s } else { 0.0 };
            }
            black_box(r)
        })
    });
    // Any arrangement needs at least one operation between a stage's root and the next stage's
    // argument: one add here, values of the scenario's magnitude (the root's latency depends on
    // its operand).
    g.bench_function("2.4M_square_roots_one_add_apart", |b| {
        b.iter(|| {
            let cst = black_box(7.0e6f64);
            let mut r = 2600.0f64;
            for _ in 0..2_400_000 {
                r = (cst + r).sqrt();
            }
            black_box(r)
        })
    });
    g.finish();
}

fn paper_scenario(c: &mut Criterion) {
    // The paper scenario runs the exponential integrator (ETD2RK) at `tolerance = 3e-11` m by
    // default; the other rows name their integrator and tolerance (the fixed schemes none).
    let with = |integrator, tolerance: Option<f64>, substeps| {
        let mut s = Scenario::paper();
        s.simulation.integrator = integrator;
        s.simulation.tolerance = tolerance;
        s.simulation.substeps = substeps;
        s.build().unwrap()
    };
    use madrc::scenario::IntegratorName::{Exponential, Exponential3, Rk4};
    let rows = [
        ("60s_at_1ms_default", Scenario::paper().build().unwrap()),
        (
            "60s_at_1ms_exponential_1e-9",
            with(Exponential, Some(1e-9), 1),
        ),
        ("60s_at_1ms_exponential_x1", with(Exponential, None, 1)),
        (
            "60s_at_1ms_exponential3_1e-9",
            with(Exponential3, Some(1e-9), 1),
        ),
        ("60s_at_1ms_rk4_tolerance_1e-9", with(Rk4, Some(1e-9), 1)),
        ("60s_at_1ms_rk4x1", with(Rk4, None, 1)),
        ("60s_at_1ms_rk4x10", with(Rk4, None, 10)),
    ];
    let mut g = c.benchmark_group("paper_scenario");
    g.sample_size(20);
    for (name, model) in &rows {
        g.bench_function(*name, |b| {
            b.iter(|| black_box(model.run(|_| {}).unwrap().metrics.rms_error))
        });
    }
    g.finish();
}

fn montecarlo(c: &mut Criterion) {
    use std::sync::atomic::AtomicBool;
    let s = Scenario::paper_uncertain();
    let model = s.build().unwrap();
    let mut g = c.benchmark_group("montecarlo_paper_uncertain");
    g.sample_size(10);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        g.bench_function(format!("32_runs/{threads}_threads"), |b| {
            b.iter(|| {
                pool.install(|| {
                    let o = madrc::study::montecarlo::run(
                        &s,
                        &model,
                        32,
                        1,
                        32,
                        &AtomicBool::new(false),
                        |_| {},
                    );
                    black_box(o.runs.len())
                })
            })
        });
    }
    g.finish();
}

criterion_group!(
    benches,
    plant_step,
    latency_floor,
    paper_scenario,
    montecarlo
);
criterion_main!(benches);
