//! The C interface from C: the committed header is cbindgen's current output, and a C99 program
//! built with `gcc -std=c99 -Wall -Wextra -Werror` and linked to the static library drives the
//! paper scenario's measurement sequence to the same u, bit for bit, as the Rust controller.

use std::path::{Path, PathBuf};
use std::process::Command;

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Builds the static library (cargo builds only the rlib for tests) in a target directory of
/// its own, so as not to wait on the lock of the one running this test; returns its path.
fn static_library() -> PathBuf {
    let target = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ffi-staticlib");
    let out = Command::new(env!("CARGO"))
        .args([
            "build",
            "--quiet",
            "-p",
            "madrc-ffi",
            "--lib",
            "--target-dir",
        ])
        .arg(&target)
        .current_dir(crate_dir())
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "cargo build -p madrc-ffi failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    target.join("debug").join("libmadrc_ffi.a")
}

#[test]
fn header_is_current() {
    let generated = std::fs::read_to_string(concat!(env!("OUT_DIR"), "/madrc.h"))
        .expect("build.rs wrote the header");
    let committed_path = crate_dir().join("include/madrc.h");
    if std::env::var_os("MADRC_BLESS").is_some() {
        std::fs::write(&committed_path, &generated).expect("include/madrc.h is writable");
    }
    let committed = std::fs::read_to_string(&committed_path).unwrap_or_default();
    assert!(
        committed == generated,
        "crates/madrc-ffi/include/madrc.h is stale: regenerate it with \
         MADRC_BLESS=1 cargo test -p madrc-ffi --test c_interface"
    );
}

fn write_doubles(path: &Path, v: &[f64]) {
    let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    std::fs::write(path, bytes).expect("temporary file is writable");
}

fn read_doubles(path: &Path) -> Vec<f64> {
    std::fs::read(path)
        .expect("the C program wrote its output")
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect()
}

#[test]
fn c_program_reproduces_the_rust_controller_bit_for_bit() {
    // The paper scenario as `madrc simulate` runs it: the measurement and reference sequences
    // fed to the controller, and the commands it gave.
    let scenario = madrc::scenario::Scenario::paper();
    let model = scenario.build().expect("the paper scenario is valid");
    let (mut input, mut u_rust) = (Vec::new(), Vec::new());
    model
        .run(|s| {
            input.extend([s.y_meas, s.y_ref]);
            u_rust.push(s.u);
        })
        .expect("the paper scenario runs");
    assert_eq!(u_rust.len(), 60_000);

    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("c_interface");
    std::fs::create_dir_all(&dir).expect("temporary directory");
    let exe = dir.join("paper_loop");
    let lib = static_library();
    let gcc = Command::new("gcc")
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-I"])
        .arg(crate_dir().join("include"))
        .arg(crate_dir().join("examples/paper_loop.c"))
        .arg("-o")
        .arg(&exe)
        .arg(&lib)
        .args(["-lpthread", "-ldl", "-lm"])
        .output()
        .expect("gcc runs");
    assert!(
        gcc.status.success(),
        "gcc failed:\n{}",
        String::from_utf8_lossy(&gcc.stderr)
    );
    let (fin, fout) = (dir.join("in.bin"), dir.join("out.bin"));
    write_doubles(&fin, &input);
    let run = Command::new(&exe)
        .arg(&fin)
        .arg(&fout)
        .output()
        .expect("runs");
    assert!(
        run.status.success(),
        "paper_loop failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(String::from_utf8_lossy(&run.stdout).starts_with("60000 samples"));
    let u_c = read_doubles(&fout);
    assert_eq!(u_c.len(), u_rust.len());
    for (k, (a, b)) in u_c.iter().zip(&u_rust).enumerate() {
        assert_eq!(a.to_bits(), b.to_bits(), "sample {k}: C {a} vs Rust {b}");
    }
}
