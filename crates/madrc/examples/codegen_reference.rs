//! The reference a generated controller is checked against off the host (tools/test-codegen-qemu.sh):
//! runs a scenario (the paper's, or the TOML file given), and writes into OUT_DIR
//!
//! - `input.c`: the measurement sequence as `const float MADRC_INPUT[K][2]` (y [m], y_ref [m]),
//!   hexadecimal literals, for a firmware image with no file system;
//! - `input_f64.bin`: the same sequence as little-endian f64 pairs;
//! - `expected_f32.bin`: madrc-core's f32 step over that sequence, u [V] as little-endian f32;
//! - `simulated_f64.bin`: the simulation's u [V] (f64, little-endian), for the f32 accuracy.
//!
//! `codegen_reference [SCENARIO.toml] OUT_DIR [SAMPLES]` (SAMPLES: the first K samples, default all).

use madrc::control::controller::AnyMadrc;
use madrc::io::codegen::{hex_literal, Real};
use madrc::scenario::Scenario;
use std::fmt::Write;
use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("codegen_reference: {e}");
            ExitCode::from(2)
        }
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (scenario, rest) = match args.first() {
        Some(a) if a.ends_with(".toml") => {
            let text = std::fs::read_to_string(a).map_err(|e| format!("{a}: {e}"))?;
            (
                Scenario::from_toml(&text, a).map_err(|e| e.to_string())?,
                &args[1..],
            )
        }
        _ => (Scenario::paper(), &args[..]),
    };
    let out = PathBuf::from(
        rest.first()
            .ok_or("usage: codegen_reference [SCENARIO.toml] OUT_DIR [SAMPLES]")?,
    );
    let limit: usize = match rest.get(1) {
        Some(k) => k
            .parse()
            .map_err(|_| format!("SAMPLES `{k}`: allowed a positive integer"))?,
        None => usize::MAX,
    };
    let model = scenario.build().map_err(|e| e.to_string())?;
    let (mut input, mut u64s) = (Vec::new(), Vec::new());
    model
        .run(|s| {
            if u64s.len() < limit {
                input.push([s.y_meas, s.y_ref]);
                u64s.push(s.u);
            }
        })
        .map_err(|e| e.to_string())?;
    let ctrl =
        AnyMadrc::<f32>::build(&model.controller, model.settings.ts).map_err(|e| e.to_string())?;
    let mut state = ctrl.new_state();
    let mut expected = Vec::with_capacity(4 * input.len());
    let mut c = format!(
        "/* The measurement sequence of the reference run: y [m], y_ref [m] per sample. */\n\
         const unsigned madrc_input_len = {};\n\
         const float madrc_input[{}][2] = {{\n",
        input.len(),
        input.len()
    );
    for [y, r] in &input {
        let (y, r) = (*y as f32, *r as f32);
        expected.extend(ctrl.step(&mut state, y, r).u.to_le_bytes());
        let _ = writeln!(
            c,
            "    {{{}, {}}},",
            hex_literal(f64::from(y), Real::F32),
            hex_literal(f64::from(r), Real::F32)
        );
    }
    c += "};\n";
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let write = |name: &str, bytes: &[u8]| {
        let p = out.join(name);
        std::fs::write(&p, bytes).map_err(|e| format!("{}: {e}", p.display()))
    };
    write("input.c", c.as_bytes())?;
    write("expected_f32.bin", &expected)?;
    let pairs: Vec<u8> = input
        .iter()
        .flatten()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    write("input_f64.bin", &pairs)?;
    let f64s: Vec<u8> = u64s.iter().flat_map(|u| u.to_le_bytes()).collect();
    write("simulated_f64.bin", &f64s)
}
