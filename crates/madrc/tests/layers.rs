//! Structure: imports between the modules of `crates/madrc/src` run one way (the layer table in
//! `lib.rs`): a module refers only to modules of strictly lower layers. Comments are ignored.

use std::collections::BTreeSet;
use std::fs;
use std::path::Path;

const LAYERS: &[&[&str]] = &[
    &[
        "numeric",
        "human",
        "signal",
        "reference",
        "spectrum",
        "uncertainty",
    ],
    &["plant", "metrics"],
    &["integrate", "controller", "valve_cylinder"],
    &["sim", "family"],
    &["fmu_plant", "stiff"],
    &["linear"],
    &["analysis"],
    &["certify"],
    &["scenario", "plot"],
    &[
        "models",
        "montecarlo",
        "sweep",
        "compare",
        "report",
        "family_report",
        "certification",
        "output",
    ],
    &["tune"],
    &["artifacts", "design"],
];

fn layer(m: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&m))
}

/// The `crate::NAME` references of a file or directory, outside comments.
fn uses(path: &Path) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let files: Vec<_> = if path.is_dir() {
        fs::read_dir(path)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect()
    } else {
        vec![path.to_path_buf()]
    };
    for f in files {
        for line in fs::read_to_string(&f).unwrap().lines() {
            let code = line.split("//").next().unwrap_or("");
            let mut rest = code;
            while let Some(i) = rest.find("crate::") {
                rest = &rest[i + 7..];
                let name: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                out.insert(name);
            }
        }
    }
    out
}

#[test]
fn imports_run_one_way() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut seen = 0;
    for entry in fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        if name == "lib" {
            continue;
        }
        let own = layer(&name).unwrap_or_else(|| panic!("module `{name}` is in no layer"));
        for used in uses(&path) {
            if used == name {
                continue;
            }
            let l = layer(&used).unwrap_or_else(|| panic!("`{name}` uses unknown `{used}`"));
            assert!(
                l < own,
                "`{name}` (layer {own}) uses `{used}` (layer {l}): imports must run down"
            );
        }
        seen += 1;
    }
    assert!(seen >= 20, "{seen} modules");
}
