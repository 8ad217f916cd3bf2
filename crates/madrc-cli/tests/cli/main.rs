//! The `madrc` executable as users run it: outputs, round trips, exit codes and messages, one file
//! per area; the helpers every area shares.

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

mod codegen;
mod commands;
mod identify;
mod studies;
mod valve;

pub fn madrc(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_madrc"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the madrc binary runs")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

pub fn paper_toml_with(edit: impl Fn(&str) -> String) -> String {
    edit(&madrc::scenario::Scenario::paper().to_toml())
}

pub const GAINS: &str = "observer_gains = [400.0, 60000.0, 4000000.0, 100000000.0]";

pub fn short_uncertain(dir: &Path) -> String {
    let text = madrc::scenario::Scenario::paper_uncertain()
        .to_toml()
        .replace("duration = 60.0", "duration = 2.0");
    fs::write(dir.join("u.toml"), text).unwrap();
    "u.toml".into()
}

/// `text` with its `[simulation] tolerance` line set to `value` [m], the position accuracy
/// alone (`relative_tolerance = 0`).
pub fn with_tolerance(text: &str, value: &str) -> String {
    let out: String = text
        .lines()
        .map(|l| {
            if l.starts_with("tolerance =") {
                format!("tolerance = {value}\nrelative_tolerance = 0.0\n")
            } else if l.starts_with("relative_tolerance =") {
                String::new()
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    assert_ne!(out, text, "a tolerance line to replace");
    out
}

/// The shipped valve-cylinder scenario, shortened to `seconds`, written into `dir`.
pub fn short_valve(dir: &Path, seconds: f64) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/valve-cylinder.toml");
    let text = fs::read_to_string(p)
        .unwrap()
        .replace("duration = 60.0", &format!("duration = {seconds:?}"));
    let f = dir.join("valve.toml");
    fs::write(&f, text).unwrap();
    f.display().to_string()
}
