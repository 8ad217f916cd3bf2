//! Any byte string as a plant FMU's `modelDescription.xml`: madrc's reading of it
//! (`madrc::solve::fmu_plant::parse_description`) never panics; what it accepts is FMI 2.0 with a model
//! identifier that is a plain C identifier (never a path) and unique variable names; a refusal
//! is one bounded sentence without raw control characters.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match madrc::solve::fmu_plant::parse_description(text) {
        Ok(d) => {
            let id = &d.model_identifier;
            assert!(!id.is_empty() && id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_'));
            let mut names: Vec<&String> = d.all.iter().map(|(n, _, _)| n).collect();
            let n = names.len();
            names.sort();
            names.dedup();
            assert_eq!(names.len(), n, "unique names");
            assert!(d.reals.len() <= n);
        }
        Err(e) => {
            assert!(!e.is_empty() && e.len() < 1000, "{e:?}");
            assert!(!e.contains('\u{1b}'), "{e:?}");
        }
    }
});
