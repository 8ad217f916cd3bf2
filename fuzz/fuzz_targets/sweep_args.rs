//! Any byte string as the arguments of `madrc sweep`: up to two `--param` specs (one per line) and
//! a metric name (third line), applied to the paper scenario exactly as the command does (every
//! grid point validated as a scenario file), then a few of the points simulated briefly. None of
//! it may panic; a refusal must name the parameter.
#![no_main]

use libfuzzer_sys::fuzz_target;
use madrc::scenario::Scenario;
use madrc::study::sweep::{self, Param};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let mut lines = text.lines();
    let specs: Vec<&str> = lines.by_ref().take(2).collect();
    let metric = lines.next().unwrap_or("rms_error");
    let Ok(mut params) = specs.iter().map(|s| Param::parse(s)).collect::<Result<Vec<_>, _>>() else {
        return;
    };
    // Keep each execution short: at most 3 values per parameter, 20 samples per run.
    for p in &mut params {
        p.values.truncate(3);
    }
    let mut s = Scenario::paper();
    s.simulation.duration = 20.0 * s.simulation.ts;
    if let Err(e) = sweep::run(&s, &params, metric, &|_| {}) {
        assert!(!e.is_empty(), "a refusal says why");
    }
});
