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

criterion_group!(benches, plant_step, paper_scenario);
criterion_main!(benches);
