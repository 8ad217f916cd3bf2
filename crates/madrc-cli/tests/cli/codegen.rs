//! `madrc codegen`: the generated C compiles warning-free as strict C99 and gives madrc's u bit
//! for bit: in double against `madrc simulate`'s trajectory, in float against madrc-core's f32
//! step, over the paper scenario's measurement sequence; refusals name the field.

use crate::*;
use std::fs;
use std::path::Path;
use std::process::Command;

/// The C compiler of the host (the one Rust links with); the test needs it.
fn cc() -> String {
    std::env::var("CC").unwrap_or_else(|_| "cc".into())
}

fn compile(dir: &Path, sources: &[&Path], extra: &[&str], exe: &Path) {
    let o = Command::new(cc())
        .args([
            "-std=c99",
            "-O2",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
        ])
        .args(extra)
        .arg("-I")
        .arg(dir)
        .args(sources)
        .arg("-o")
        .arg(exe)
        .arg("-lm")
        .output()
        .expect("a C compiler (cc) runs");
    assert!(
        o.status.success(),
        "{} {extra:?}: {}",
        cc(),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A main that feeds (y, y_ref) pairs of doubles from argv[1] to the controller and writes each u
/// to argv[2] in the controller's precision.
fn main_c(prefix: &str, real: &str) -> String {
    format!(
        "#include <stdio.h>\n#include \"{prefix}.h\"\n\
         int main(int argc, char **argv)\n{{\n\
         \x20   FILE *in, *out;\n    double p[2];\n    {prefix}_state_t s;\n\
         \x20   if (argc != 3) return 2;\n\
         \x20   in = fopen(argv[1], \"rb\");\n    out = fopen(argv[2], \"wb\");\n\
         \x20   if (!in || !out) return 2;\n\
         \x20   {prefix}_init(&s);\n\
         \x20   while (fread(p, sizeof p[0], 2, in) == 2) {{\n\
         \x20       {real} u = {prefix}_step(&s, ({real})p[0], ({real})p[1]);\n\
         \x20       fwrite(&u, sizeof u, 1, out);\n\
         \x20   }}\n\
         \x20   fclose(in);\n    fclose(out);\n    return 0;\n}}\n"
    )
}

#[test]
fn generated_c_gives_madrcs_u_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let text = paper_toml_with(|t| t.replace("duration = 60.0", "duration = 10.0"));
    fs::write(d.join("p.toml"), &text).unwrap();
    let o = madrc(&["simulate", "p.toml", "--out", "sim"], d);
    assert!(o.status.success(), "{}", stderr(&o));
    // The measurement sequence and madrc's u, from the trajectory (shortest round-trip digits).
    let csv = fs::read_to_string(d.join("sim/trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (iy, ir, iu) = (col("y_meas [m]"), col("y_ref [m]"), col("u [V]"));
    let rows: Vec<[f64; 3]> = lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [f[iy], f[ir], f[iu]]
        })
        .collect();
    assert_eq!(rows.len(), 10_000);
    let input: Vec<u8> = rows
        .iter()
        .flat_map(|r| r[0].to_le_bytes().into_iter().chain(r[1].to_le_bytes()))
        .collect();
    fs::write(d.join("input.bin"), input).unwrap();

    // f64 against the simulation, with and without an explicit -ffp-contract=off.
    let o = madrc(&["codegen", "p.toml", "--out", "gen"], d);
    assert!(o.status.success(), "{}", stderr(&o));
    let gen = d.join("gen");
    let src = fs::read_to_string(gen.join("madrc_ctrl.c")).unwrap();
    assert!(
        src.contains("p.toml") && src.contains("gamma = 15 rad/s"),
        "{src}"
    );
    assert!(!src.contains("malloc(") && !src.contains("<stdio.h>") && !src.contains("<stdlib.h>"));
    fs::write(gen.join("main.c"), main_c("madrc_ctrl", "double")).unwrap();
    for (k, extra) in [&[][..], &["-ffp-contract=off"][..]].iter().enumerate() {
        let exe = d.join(format!("run64_{k}"));
        compile(
            &gen,
            &[&gen.join("madrc_ctrl.c"), &gen.join("main.c")],
            extra,
            &exe,
        );
        let out = d.join(format!("u64_{k}.bin"));
        let st = Command::new(&exe)
            .arg(d.join("input.bin"))
            .arg(&out)
            .status()
            .unwrap();
        assert!(st.success());
        let bytes = fs::read(&out).unwrap();
        assert_eq!(bytes.len(), 8 * rows.len());
        for (i, (c, r)) in bytes.chunks(8).zip(&rows).enumerate() {
            let u = f64::from_le_bytes(c.try_into().unwrap());
            assert_eq!(
                u.to_bits(),
                r[2].to_bits(),
                "sample {i} {extra:?}: C {u:e}, madrc {:e}",
                r[2]
            );
        }
    }

    // f32 against madrc-core's f32 step on the same sequence.
    let o = madrc(
        &[
            "codegen",
            "p.toml",
            "--out",
            "gen32",
            "--precision",
            "f32",
            "--prefix",
            "ctl32",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let gen32 = d.join("gen32");
    fs::write(gen32.join("main.c"), main_c("ctl32", "float")).unwrap();
    let exe = d.join("run32");
    compile(
        &gen32,
        &[&gen32.join("ctl32.c"), &gen32.join("main.c")],
        &[],
        &exe,
    );
    let st = Command::new(&exe)
        .arg(d.join("input.bin"))
        .arg(d.join("u32.bin"))
        .status()
        .unwrap();
    assert!(st.success());
    let model = madrc::scenario::Scenario::from_toml(&text, "p.toml")
        .unwrap()
        .build()
        .unwrap();
    let ctrl =
        madrc::control::controller::AnyMadrc::<f32>::build(&model.controller, model.settings.ts)
            .unwrap();
    let mut s = ctrl.new_state();
    let bytes = fs::read(d.join("u32.bin")).unwrap();
    let mut max_vs_f64 = 0.0f64;
    for (i, (c, r)) in bytes.chunks(4).zip(&rows).enumerate() {
        let u = f32::from_le_bytes(c.try_into().unwrap());
        let want = ctrl.step(&mut s, r[0] as f32, r[1] as f32).u;
        assert_eq!(
            u.to_bits(),
            want.to_bits(),
            "sample {i}: C {u:e}, madrc-core {want:e}"
        );
        max_vs_f64 = max_vs_f64.max((f64::from(u) - r[2]).abs());
    }
    // Single precision stays close to double on this sequence (its design rounded to f32).
    assert!(max_vs_f64 < 1e-2, "f32 against f64: {max_vs_f64:e} V");
}

#[test]
fn codegen_refusals_name_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let o = madrc(&["codegen", "--out", "g", "--precision", "f16"], d);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--precision `f16`: allowed f64 or f32"),
        "{}",
        stderr(&o)
    );
    let o = madrc(&["codegen", "--out", "g", "--prefix", "9lives"], d);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--prefix `9lives`"), "{}", stderr(&o));
    let pid = paper_toml_with(|t| {
        let i = t.find("[controller]").unwrap();
        let j = i + t[i..].find("\n[").unwrap();
        format!(
            "{}[controller]\nfamily = \"pid\"\nkp = 100.0\nki = 10.0\nkd = 1.0\nu_max = 10.0\n{}",
            &t[..i],
            &t[j + 1..]
        )
    });
    fs::write(d.join("pid.toml"), pid).unwrap();
    let o = madrc(&["codegen", "pid.toml", "--out", "g"], d);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("controller.family = \"pid\""),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("g").join("madrc_ctrl.c").exists());
}
