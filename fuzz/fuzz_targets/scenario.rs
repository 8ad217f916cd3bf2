//! Any byte string: parse as a scenario, validate, and when valid sample its uncertainty and
//! simulate a short stretch. None of it may panic; a valid scenario must also round-trip through `to_toml`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use madrc::scenario::Scenario;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(mut s) = Scenario::from_toml(text, "fuzz") else {
        return;
    };
    if let Ok(model) = s.build() {
        let again =
            Scenario::from_toml(&s.to_toml(), "round trip").expect("a valid scenario round-trips");
        assert!(
            again.build().is_ok(),
            "a valid scenario stays valid after a round trip"
        );
        // Keep each execution short: at most 200 samples and 20 substeps.
        s.simulation.duration = s.simulation.duration.min(200.0 * s.simulation.ts);
        s.simulation.substeps = s.simulation.substeps.min(20);
        // The uncertainty section: the analysis box, the physical sets and two Monte Carlo draws.
        if let Some(u) = &s.uncertainty {
            let _ = model.parameter_box(Some(u));
            let _ = model.physical_points(Some(u), 64);
            let sampler = madrc::study::montecarlo::Sampler::new(&s, &model, 1);
            for i in 0..2 {
                let _ = sampler.plant(&sampler.draw(i));
            }
        }
        drop(model);
        if let Ok(short) = s.build() {
            let _ = short.run(|_| {});
        }
    }
});
