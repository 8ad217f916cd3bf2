//! `madrc::certify` on the paper's box.

use madrc::certification;
use madrc::certify::{certificate, Options, Verdict};
use madrc::scenario::Scenario;
use std::path::Path;

fn scenario_with(controller: &str) -> (Scenario, madrc::scenario::Model) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper-uncertain.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let start = text.find("[controller]").unwrap();
    let end = start + text[start..].find("\n\n").unwrap();
    let text = format!(
        "{}[controller]\n{controller}\n{}",
        &text[..start],
        &text[end..]
    );
    let dir = std::env::temp_dir().join(format!("madrc-certify-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join(format!("s{}.toml", controller.len()));
    std::fs::write(&f, text).unwrap();
    Scenario::load(&f).map_err(|e| e.to_string()).unwrap()
}

#[test]
fn experiment() {
    for c in [
        "gamma = 84.1\nk0 = 0.412\nb_sign = 1.0\nw0 = 600.0\nu_max = 10.0\nu_min = -10.0",
        "gamma = 83.5\nk0 = 0.523\nb_sign = 1.0\nw0 = 639.0\nu_max = 10.0\nu_min = -10.0",
    ] {
        let (s, m) = scenario_with(c);
        let p = certification::problem(&s, &m).unwrap();
        let t = std::time::Instant::now();
        let (o, cert) = certification::certify(&p, &Options::default()).unwrap();
        eprintln!(
            "{:?} rho {} worst {:?} boxes {} ce {:?} in {:?}",
            o.verdict,
            o.rho,
            o.worst,
            o.boxes,
            o.counterexample,
            t.elapsed()
        );
        let t = std::time::Instant::now();
        if o.verdict != Verdict::Counterexample {
            eprintln!("check {:?} in {:?}", certificate::check(&cert), t.elapsed());
        }
    }
}
