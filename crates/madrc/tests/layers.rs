//! Structure: the folders of `crates/madrc/src` are the layers of `lib.rs`, and imports between
//! modules run one way: a module refers only to modules listed before it here (lower folders, and
//! earlier modules of its own folder). Comments are ignored.

use std::collections::BTreeSet;
use std::fs;
use std::path::Path;

/// Every module, bottom layer first; a folder's modules in an order its imports respect.
const LAYERS: &[(&str, &[&str])] = &[
    ("base", &["grid", "spectrum", "text"]),
    (
        "model",
        &[
            "signal",
            "reference",
            "uncertainty",
            "plant",
            "valve_cylinder",
        ],
    ),
    ("control", &["controller", "family", "linear", "played"]),
    (
        "solve",
        &["integrate", "metrics", "sim", "stiff", "fmu_plant"],
    ),
    ("analysis", &[]),
    ("certify", &[]),
    ("scenario", &[]),
    (
        "study",
        &[
            "models",
            "compare",
            "montecarlo",
            "sweep",
            "certification",
            "tune",
            "design",
            "identify",
        ],
    ),
    (
        "io",
        &[
            "plot",
            "output",
            "report",
            "family_report",
            "codegen",
            "artifacts",
        ],
    ),
];

/// Every module as `folder` (a folder that is one module) or `folder::module`, in layer order.
fn units() -> Vec<String> {
    LAYERS
        .iter()
        .flat_map(|(folder, modules)| {
            if modules.is_empty() {
                vec![folder.to_string()]
            } else {
                modules.iter().map(|m| format!("{folder}::{m}")).collect()
            }
        })
        .collect()
}

/// The rank of the module a path `a::b::...` names, if it names one.
fn rank(units: &[String], path: &[String]) -> Option<usize> {
    let two = path.iter().take(2).cloned().collect::<Vec<_>>().join("::");
    units
        .iter()
        .position(|u| *u == two)
        .or_else(|| units.iter().position(|u| Some(u) == path.first()))
}

/// The `crate::a::b` paths of a file, outside comments.
fn uses(file: &Path) -> BTreeSet<Vec<String>> {
    let mut out = BTreeSet::new();
    for line in fs::read_to_string(file).unwrap().lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + 7..];
            let path: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == ':')
                .collect();
            out.insert(
                path.split("::")
                    .filter(|s| !s.is_empty())
                    .map(str::to_string)
                    .collect(),
            );
        }
    }
    out
}

fn files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn imports_run_one_way() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let units = units();
    let mut all = Vec::new();
    files(&src, &mut all);
    let mut seen = BTreeSet::new();
    for file in &all {
        let rel: Vec<String> = file
            .strip_prefix(&src)
            .unwrap()
            .with_extension("")
            .iter()
            .map(|c| c.to_string_lossy().into_owned())
            .filter(|c| c != "mod")
            .collect();
        if rel == ["lib"] {
            continue;
        }
        let name = rel.join("::");
        if rel.len() == 1 && LAYERS.iter().any(|(f, m)| *f == rel[0] && !m.is_empty()) {
            assert!(
                uses(file).is_empty(),
                "`{name}/mod.rs` declares modules only"
            );
            continue;
        }
        let own = rank(&units, &rel).unwrap_or_else(|| panic!("`{name}` is in no layer"));
        seen.insert(own);
        for used in uses(file) {
            let l = rank(&units, &used)
                .unwrap_or_else(|| panic!("`{name}` uses unknown `crate::{}`", used.join("::")));
            assert!(
                l <= own,
                "`{name}` ({}) uses `{}`: imports must run down",
                units[own],
                units[l]
            );
        }
    }
    // A folder's own mod.rs holds only `pub mod` lines, so it has no rank of its own: every
    // module of the table exists.
    assert_eq!(
        seen.len(),
        units.len(),
        "modules in the table without a file"
    );
    assert!(units.len() >= 30, "{} modules", units.len());
}

/// The top level shows the layers: the folders of the table and `lib.rs`, nothing else.
#[test]
fn the_top_level_is_the_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut top: Vec<String> = fs::read_dir(&src)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    top.sort();
    let mut want: Vec<String> = LAYERS.iter().map(|(f, _)| f.to_string()).collect();
    want.push("lib.rs".into());
    want.sort();
    assert_eq!(top, want);
    assert!(top.len() <= 12);
}
