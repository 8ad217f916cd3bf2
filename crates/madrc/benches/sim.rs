//! Plant integration, the whole paper scenario, and (Monte Carlo) throughput.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use madrc::integrate::{Integrator, Method};
use madrc::scenario::Scenario;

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
}

fn paper_scenario(c: &mut Criterion) {
    let model = Scenario::paper().build().unwrap();
    let mut g = c.benchmark_group("paper_scenario");
    g.sample_size(20);
    g.bench_function("60s_at_1ms_rk4x10", |b| {
        b.iter(|| black_box(model.run(|_| {}).unwrap().metrics.rms_error))
    });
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
                    let o = madrc::montecarlo::run(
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

criterion_group!(benches, plant_step, paper_scenario, montecarlo);
criterion_main!(benches);
