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

/// Compiles `sources` (with `extra` flags) into `exe` and runs it on `input`, returning what it
/// wrote to `out`.
fn compile_and_run(
    dir: &Path,
    sources: &[&Path],
    extra: &[&str],
    exe: &Path,
    input: &Path,
    out: &Path,
) -> Vec<u8> {
    compile(dir, sources, extra, exe);
    let st = Command::new(exe).arg(input).arg(out).status().unwrap();
    assert!(st.success(), "{}", exe.display());
    fs::read(out).unwrap()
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
        let bytes = compile_and_run(
            &gen,
            &[&gen.join("madrc_ctrl.c"), &gen.join("main.c")],
            extra,
            &d.join(format!("run64_{k}")),
            &d.join("input.bin"),
            &d.join(format!("u64_{k}.bin")),
        );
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
    let bytes = compile_and_run(
        &gen32,
        &[&gen32.join("ctl32.c"), &gen32.join("main.c")],
        &[],
        &d.join("run32"),
        &d.join("input.bin"),
        &d.join("u32.bin"),
    );
    let model = madrc::scenario::Scenario::from_toml(&text, "p.toml")
        .unwrap()
        .build()
        .unwrap();
    let ctrl =
        madrc::control::controller::AnyMadrc::<f32>::build(&model.controller, model.settings.ts)
            .unwrap();
    let mut s = ctrl.new_state();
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
    let o = madrc(&["codegen", "missing.toml", "--out", "g"], d);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("missing.toml"), "{}", stderr(&o));
    assert!(!d.join("g").join("madrc_ctrl.c").exists());
}

/// A main that reads samples of `1 + m` doubles (y, then r = [y*, y*', ..]) from argv[1], calls
/// `call` (an expression of `s`, `p`) on each and writes u in the controller's precision.
fn main_ref_c(prefix: &str, real: &str, m: usize, call: &str) -> String {
    format!(
        "#include <stdio.h>\n#include \"{prefix}.h\"\n\
         int main(int argc, char **argv)\n{{\n\
         \x20   FILE *in, *out;\n    double p[{w}];\n    {real} r[{m}];\n    {prefix}_state_t s;\n    int i;\n\
         \x20   if (argc != 3) return 2;\n\
         \x20   in = fopen(argv[1], \"rb\");\n    out = fopen(argv[2], \"wb\");\n\
         \x20   if (!in || !out) return 2;\n\
         \x20   {prefix}_init(&s);\n\
         \x20   while (fread(p, sizeof p[0], {w}, in) == {w}) {{\n\
         \x20       {real} u;\n\
         \x20       for (i = 0; i < {m}; i++) r[i] = ({real})p[1 + i];\n\
         \x20       u = {call};\n\
         \x20       fwrite(&u, sizeof u, 1, out);\n\
         \x20   }}\n\
         \x20   (void)r;\n    fclose(in);\n    fclose(out);\n    return 0;\n}}\n",
        w = m + 1,
    )
}

/// The paper scenario (10 s, |u_dot| <= 300 V/s) with `controller` for its [controller] section.
fn paper_with_controller(controller: &str) -> String {
    paper_toml_with(|t| {
        let t = t.replace("duration = 60.0", "duration = 10.0");
        let i = t.find("[controller]").unwrap();
        let j = i + t[i..].find("\n[").unwrap();
        format!("{}[controller]\n{controller}\n{}", &t[..i], &t[j + 1..])
    })
}

/// Generates `family`'s C in f64 and f32 for `text`, runs both over the scenario's measurement
/// and reference sequence, and checks f64 against the simulation's u and f32 against `core32`
/// (madrc-core's f32 step of the same design, given y, r), bit for bit.
fn check_generated_family(
    text: &str,
    ladrc: bool,
    core32: &mut dyn FnMut(f32, &[f32]) -> f32,
) -> f64 {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    fs::write(d.join("c.toml"), text).unwrap();
    let model = madrc::scenario::Scenario::from_toml(text, "c.toml")
        .unwrap()
        .build()
        .unwrap();
    let m = if ladrc { model.controller.order + 1 } else { 1 };
    let ts = model.settings.ts;
    let mut sampler = madrc::model::reference::Sampler::new(&model.reference, ts);
    let (mut input, mut rows, mut u_sim) = (Vec::new(), Vec::new(), Vec::new());
    let mut k = 0u64;
    model
        .run(|s| {
            let mut r = vec![0.0; m];
            sampler.derivatives(k, k as f64 * ts, &mut r);
            assert_eq!(r[0].to_bits(), s.y_ref.to_bits());
            k += 1;
            input.extend(std::iter::once(s.y_meas).chain(r.iter().copied()));
            rows.push((s.y_meas, r));
            u_sim.push(s.u);
        })
        .unwrap();
    let bytes: Vec<u8> = input.iter().flat_map(|x| x.to_le_bytes()).collect();
    fs::write(d.join("input.bin"), bytes).unwrap();
    let run = |real: &str, prec: &str| -> Vec<u8> {
        let gen = d.join(format!("gen_{real}"));
        let o = madrc(
            &[
                "codegen",
                "c.toml",
                "--out",
                gen.to_str().unwrap(),
                "--precision",
                prec,
                "--prefix",
                "ctl",
            ],
            d,
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let call = if ladrc {
            "ctl_step_ref(&s, (REAL)p[0], r)"
        } else {
            "ctl_step(&s, (REAL)p[0], (REAL)p[1])"
        }
        .replace("REAL", real);
        fs::write(gen.join("main.c"), main_ref_c("ctl", real, m, &call)).unwrap();
        let mut outs = Vec::new();
        for (k, extra) in [&[][..], &["-ffp-contract=off"][..]].iter().enumerate() {
            outs.push(compile_and_run(
                &gen,
                &[&gen.join("ctl.c"), &gen.join("main.c")],
                extra,
                &d.join(format!("run_{real}_{k}")),
                &d.join("input.bin"),
                &d.join(format!("u_{real}_{k}.bin")),
            ));
        }
        assert_eq!(outs[0], outs[1], "{real}: -ffp-contract=off changes u");
        outs.swap_remove(0)
    };
    let b64 = run("double", "f64");
    assert_eq!(b64.len(), 8 * u_sim.len());
    for (i, (c, want)) in b64.chunks(8).zip(&u_sim).enumerate() {
        let u = f64::from_le_bytes(c.try_into().unwrap());
        assert_eq!(
            u.to_bits(),
            want.to_bits(),
            "f64 sample {i}: C {u:e}, madrc {want:e}"
        );
    }
    let b32 = run("float", "f32");
    let mut dev = 0.0f64;
    for (i, (c, (y, r))) in b32.chunks(4).zip(&rows).enumerate() {
        let u = f32::from_le_bytes(c.try_into().unwrap());
        let r32: Vec<f32> = r.iter().map(|x| *x as f32).collect();
        let want = core32(*y as f32, &r32);
        assert_eq!(
            u.to_bits(),
            want.to_bits(),
            "f32 sample {i}: C {u:e}, madrc-core {want:e}"
        );
        dev = dev.max((f64::from(u) - u_sim[i]).abs());
    }
    dev
}

#[test]
fn generated_ladrc_and_pid_give_madrcs_u_bit_for_bit() {
    let paper = madrc::scenario::Scenario::paper().build().unwrap();
    let b0 = paper.plant.b_nominal();
    // LADRC with feed-forward, under a rate limit that acts at the start.
    let text = paper_with_controller(&format!(
        "family = \"ladrc\"\nwc = 20.0\nwo = 150.0\nb0 = {b0:e}\nu_max = 10.0\nrate_max = 300.0"
    ));
    let model = madrc::scenario::Scenario::from_toml(&text, "c.toml")
        .unwrap()
        .build()
        .unwrap();
    let cfg = model
        .design
        .as_ref()
        .unwrap()
        .ladrc_config_for(b0, model.controller.limits);
    let d = cfg.try_build::<f32, 3, 4>(model.settings.ts).unwrap();
    let mut s = madrc::core::baseline::LadrcState::<f32, 4>::default();
    let mut limited = 0;
    let dev = check_generated_family(&text, true, &mut |y, r| {
        let o = d.step(&mut s, y, r);
        limited += usize::from(o.limited);
        o.u
    });
    assert!(limited > 0, "the rate limit acts");
    assert!(dev < 0.05, "LADRC f32 against f64: {dev:e} V");

    // PID (filtered derivative on the measurement, back-calculation), saturating at the start.
    let text =
        paper_with_controller("family = \"pid\"\nkp = 400.0\nki = 2000.0\nkd = 2.0\nu_max = 10.0");
    let model = madrc::scenario::Scenario::from_toml(&text, "c.toml")
        .unwrap()
        .build()
        .unwrap();
    let cfg = model
        .design
        .as_ref()
        .unwrap()
        .pid_config_for(model.controller.limits);
    let p = cfg.try_build::<f32>(model.settings.ts).unwrap();
    let mut s = madrc::core::baseline::PidState::<f32>::default();
    let dev = check_generated_family(&text, false, &mut |y, r| p.step(&mut s, y, r[0]).u);
    assert!(dev < 0.05, "PID f32 against f64: {dev:e} V");
}

/// The modified ADRC of every order madrc runs (1 to 8): the generated C, double and float,
/// fed a measurement sequence that saturates the command at times, gives madrc-core's u bit for
/// bit (`AnyMadrc` of the scenario's spec, stepped in Rust over the same sequence).
#[test]
fn generated_madrc_of_every_order_matches_madrc_core() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    for n in [1usize, 2, 4, 6, 8] {
        let a = vec!["0.0"; n].join(", ");
        let text = format!(
            "[plant]\norder = {n}\na = [{a}]\nb = 100.0\nb_law = \"constant\"\n\n\
             [controller]\ngamma = 15.0\nk0 = 2.7\nb_sign = 1.0\nw0 = 60.0\nu_max = 0.1\nrate_max = 20.0\n\n\
             [reference]\nkind = \"paper\"\namplitude = 0.005\nw1 = 0.2\nw2 = 0.5\n\n\
             [simulation]\nts = 0.001\nduration = 1.0\n"
        );
        fs::write(d.join("o.toml"), &text).unwrap();
        let model = madrc::scenario::Scenario::from_toml(&text, "o.toml")
            .unwrap()
            .build()
            .unwrap();
        // y: a sweep of 1 cm, the reference zero; a lost sample at k = 700.
        let ys: Vec<f64> = (0..3000)
            .map(|k| {
                if k == 700 {
                    f64::NAN
                } else {
                    1e-2 * (1e-5 * (k * k) as f64).sin()
                }
            })
            .collect();
        let input: Vec<u8> = ys
            .iter()
            .flat_map(|y| y.to_le_bytes().into_iter().chain(0f64.to_le_bytes()))
            .collect();
        fs::write(d.join("in.bin"), input).unwrap();
        for (real, prec, width) in [("double", "f64", 8usize), ("float", "f32", 4)] {
            let gen = d.join(format!("g{n}{prec}"));
            let o = madrc(
                &[
                    "codegen",
                    "o.toml",
                    "--out",
                    gen.to_str().unwrap(),
                    "--precision",
                    prec,
                    "--prefix",
                    "ctl",
                ],
                d,
            );
            assert!(o.status.success(), "{}", stderr(&o));
            fs::write(gen.join("main.c"), main_c("ctl", real)).unwrap();
            let bytes = compile_and_run(
                &gen,
                &[&gen.join("ctl.c"), &gen.join("main.c")],
                &[],
                &gen.join("run"),
                &d.join("in.bin"),
                &gen.join("u.bin"),
            );
            assert_eq!(bytes.len(), width * ys.len());
            let mut saturated = 0;
            if width == 8 {
                let c = madrc::control::controller::AnyMadrc::<f64>::build(&model.controller, 1e-3)
                    .unwrap();
                let mut s = c.new_state();
                for (k, (b, y)) in bytes.chunks(8).zip(&ys).enumerate() {
                    let rep = c.step(&mut s, *y, 0.0);
                    let want = rep.u;
                    let got = f64::from_le_bytes(b.try_into().unwrap());
                    assert_eq!(
                        got.to_bits(),
                        want.to_bits(),
                        "n = {n}, f64, sample {k}: {got} vs {want}"
                    );
                    saturated += usize::from(rep.limited);
                }
                assert!(saturated > 0, "n = {n}: a limit acts");
            } else {
                let c = madrc::control::controller::AnyMadrc::<f32>::build(&model.controller, 1e-3)
                    .unwrap();
                let mut s = c.new_state();
                for (k, (b, y)) in bytes.chunks(4).zip(&ys).enumerate() {
                    let want = c.step(&mut s, *y as f32, 0.0).u;
                    let got = f32::from_le_bytes(b.try_into().unwrap());
                    assert_eq!(
                        got.to_bits(),
                        want.to_bits(),
                        "n = {n}, f32, sample {k}: {got} vs {want}"
                    );
                }
            }
        }
    }
}
