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

/// cbindgen's header of src/lib.rs (as configured by cbindgen.toml) is the committed one.
#[test]
fn header_is_current() {
    let dir = crate_dir();
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml"))
        .expect("crates/madrc-ffi/cbindgen.toml is valid");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(&dir)
        .with_config(config)
        .generate()
        .expect("cbindgen generates the header")
        .write(&mut generated);
    let generated = String::from_utf8(generated).expect("the header is UTF-8");
    let committed_path = dir.join("include/madrc.h");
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

/// `madrc codegen`'s C and the C ABI, side by side in one C program over the paper scenario's
/// measurement sequence with a few measurements lost (NaN: both coast on the observer): the same
/// u, bit for bit, at every sample.
#[test]
fn generated_c_equals_the_c_abi_bit_for_bit() {
    let model = madrc::scenario::Scenario::paper()
        .build()
        .expect("the paper scenario is valid");
    let mut input = Vec::new();
    model
        .run(|s| input.extend([s.y_meas, s.y_ref]))
        .expect("the paper scenario runs");
    for k in [1_000usize, 1_001, 25_000, 40_000] {
        input[2 * k] = f64::NAN;
    }
    let code = madrc::io::codegen::generate(&model, madrc::io::codegen::Real::F64, "gen", "paper")
        .expect("the paper controller generates");
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("codegen_vs_abi");
    std::fs::create_dir_all(&dir).expect("temporary directory");
    std::fs::write(dir.join("gen.h"), code.header).expect("writable");
    std::fs::write(dir.join("gen.c"), code.source).expect("writable");
    let main = r#"#include <math.h>
#include <stdio.h>
#include <string.h>
#include "gen.h"
#include "madrc.h"
int main(int argc, char **argv) {
    const double gains[4] = {400.0, 6.0e4, 4.0e6, 1.0e8};
    MadrcConfig cfg = madrc_config_default();
    MadrcController *c = NULL;
    gen_state_t g;
    double p[2];
    long k = 0;
    FILE *in;
    if (argc != 2 || !(in = fopen(argv[1], "rb"))) return 2;
    cfg.order = 3; cfg.gamma = 15.0; cfg.k0 = 2.7; cfg.b_sign = 1.0; cfg.w0 = 0.0;
    memcpy(cfg.observer_gains, gains, sizeof gains);
    cfg.ts = 1e-3; cfg.u_min = -10.0; cfg.u_max = 10.0; cfg.rate_max = INFINITY;
    if (madrc_controller_new(&cfg, &c) != MADRC_STATUS_OK) return 1;
    gen_init(&g);
    while (fread(p, sizeof p[0], 2, in) == 2) {
        MadrcOutput o;
        double u = gen_step(&g, p[0], p[1]);
        if (madrc_controller_step(c, p[0], p[1], &o) != MADRC_STATUS_OK) return 1;
        if (memcmp(&u, &o.u, sizeof u) != 0) {
            printf("sample %ld: generated %.17g, C ABI %.17g\n", k, u, o.u);
            return 1;
        }
        k++;
    }
    printf("%ld samples alike\n", k);
    return madrc_controller_free(c) == MADRC_STATUS_OK ? 0 : 1;
}
"#;
    std::fs::write(dir.join("main.c"), main).expect("writable");
    let exe = dir.join("side_by_side");
    let gcc = Command::new("gcc")
        .args([
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-O2",
            "-I",
        ])
        .arg(crate_dir().join("include"))
        .arg("-I")
        .arg(&dir)
        .arg(dir.join("main.c"))
        .arg(dir.join("gen.c"))
        .arg("-o")
        .arg(&exe)
        .arg(static_library())
        .args(["-lpthread", "-ldl", "-lm"])
        .output()
        .expect("gcc runs");
    assert!(
        gcc.status.success(),
        "gcc failed:\n{}",
        String::from_utf8_lossy(&gcc.stderr)
    );
    let fin = dir.join("in.bin");
    write_doubles(&fin, &input);
    let run = Command::new(&exe).arg(&fin).output().expect("runs");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stdout)
    );
    assert_eq!(
        String::from_utf8_lossy(&run.stdout),
        "60000 samples alike\n"
    );
}
