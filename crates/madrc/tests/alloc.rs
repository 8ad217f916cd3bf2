//! No allocation inside the simulation loop: a counting global allocator sees zero allocations
//! while the paper scenario runs (the design, plant and buffers are built before).

use madrc::control::controller::AnyMadrc;
use madrc::scenario::Scenario;
use madrc::solve::sim::simulate;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    // Per thread: the test harness allocates on its own threads meanwhile.
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    ALLOCS.with(|c| c.set(c.get() + 1));
}

// SAFETY: delegates every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from `System.alloc` with layout `l`.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// 60 000 samples, 600 000 RK4 steps, zero allocations; the metrics are real (non-zero).
#[test]
fn simulation_loop_does_not_allocate() {
    let model = Scenario::paper().build().unwrap();
    let ctrl = AnyMadrc::<f64>::build(&model.controller, model.settings.ts).unwrap();
    let mut sum = 0.0;
    let before = ALLOCS.with(Cell::get);
    let out = simulate(
        &model.plant,
        &ctrl,
        &model.reference,
        &model.settings,
        &model.x0,
        |s| sum += s.e.abs(),
    )
    .unwrap();
    let after = ALLOCS.with(Cell::get);
    assert_eq!(after - before, 0, "allocations inside the simulation");
    assert_eq!(out.metrics.steps, 60_000);
    assert!(sum > 0.0 && out.metrics.rms_error > 0.0);
    // The counter works: a growing vector on this thread is seen.
    let v: Vec<u64> = (0..1000).collect();
    assert!(ALLOCS.with(Cell::get) > after && v.len() == 1000);
}
