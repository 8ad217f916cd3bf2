//! Hostile and broken plant FMUs, generated here: a small FMI 2.0 co-simulation plant in C
//! (y' = u), compiled with the system's C compiler in one of several behaviours and zipped with
//! whatever archive layout a test needs. Each test fails on a madrc that unpacks into a
//! predictable folder, follows links, unpacks without bounds, accepts ambiguous descriptions,
//! waits for ever on a step, leaves folders behind, or passes an FMU's log to the terminal raw.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The plant: u (vr 0, input), y (vr 1, output); `MODE` picks a misbehaviour in fmi2DoStep.
const PLANT_C: &str = r#"
#include <stdlib.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>
typedef void (*logger_t)(void *, const char *, int, const char *, const char *, ...);
typedef struct { logger_t logger; void *allocate; void *free; void *step_finished; void *env; } callbacks_t;
typedef struct { double u, y; callbacks_t cb; int steps; } plant_t;
void *fmi2Instantiate(const char *name, int type, const char *guid, const char *resources,
                      const callbacks_t *cb, int visible, int logging) {
    const char *report = getenv("HOSTILE_REPORT");
    if (report) { FILE *f = fopen(report, "w"); if (f) { fputs(resources, f); fclose(f); } }
    plant_t *p = calloc(1, sizeof *p); p->cb = *cb; return p;
}
void fmi2FreeInstance(void *c) { free(c); }
int fmi2SetupExperiment(void *c, int a, double b, double d, int e, double f) { return 0; }
int fmi2EnterInitializationMode(void *c) { return 0; }
int fmi2ExitInitializationMode(void *c) { return 0; }
int fmi2Terminate(void *c) { return 0; }
int fmi2SetReal(void *c, const unsigned *vr, size_t n, const double *v) {
    plant_t *p = c; for (size_t i = 0; i < n; i++) if (vr[i] == 0) p->u = v[i]; return 0;
}
int fmi2GetReal(void *c, const unsigned *vr, size_t n, double *v) {
    plant_t *p = c; for (size_t i = 0; i < n; i++) v[i] = vr[i] == 1 ? p->y : p->u; return 0;
}
int fmi2DoStep(void *c, double t, double h, int last) {
    plant_t *p = c;
    p->steps++;
#if MODE == 1
    if (p->steps == 5) for (;;) sleep(1);
#elif MODE == 2
    if (p->steps == 5) exit(3);
#elif MODE == 3
    if (p->steps == 5) abort();
#elif MODE == 4
    if (p->steps == 5) {
        p->cb.logger(p->cb.env, "plant", 3, "logStatusError", "value=%g at %d in %s\x1b[2J", 1.5, 7, "doStep");
        static char big[1 << 20];
        memset(big, 'x', sizeof big - 1);
        p->cb.logger(p->cb.env, "plant", 3, "logStatusError", "%s", big);
        return 3;
    }
#endif
    p->y += 1e-3 * p->u * h;
    return 0;
}
"#;

fn description(id: &str, vars: &str) -> String {
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="hostile" guid="{{hostile}}">
<CoSimulation modelIdentifier="{id}" canHandleVariableCommunicationStepSize="true"/>
<ModelVariables>{vars}</ModelVariables>
<ModelStructure/>
</fmiModelDescription>"#
    )
}

const VARS: &str = r#"<ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
<ScalarVariable name="y" valueReference="1" causality="output" variability="continuous"><Real/></ScalarVariable>"#;

fn compile(dir: &Path, mode: u32) -> Vec<u8> {
    let c = dir.join(format!("plant{mode}.c"));
    let so = dir.join(format!("plant{mode}.so"));
    std::fs::write(&c, PLANT_C).unwrap();
    let st = Command::new("cc")
        .args(["-shared", "-fPIC", "-O1", &format!("-DMODE={mode}"), "-o"])
        .arg(&so)
        .arg(&c)
        .status()
        .expect("a C compiler (cc)");
    assert!(st.success());
    std::fs::read(so).unwrap()
}

/// An entry of a generated archive.
enum Entry {
    File(&'static str, Vec<u8>),
    Link(&'static str, &'static str),
}

/// An archive at `path`: `xml` as its modelDescription.xml, then `entries`.
fn fmu(path: &Path, xml: String, entries: Vec<Entry>) {
    let entries =
        std::iter::once(Entry::File("modelDescription.xml", xml.into_bytes())).chain(entries);
    let f = std::fs::File::create(path).unwrap();
    let mut z = zip::ZipWriter::new(f);
    let opt = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .compression_level(Some(1))
        .large_file(true);
    for e in entries {
        match e {
            Entry::File(name, data) => {
                z.start_file(name, opt).unwrap();
                for chunk in data.chunks(1 << 20) {
                    z.write_all(chunk).unwrap();
                }
            }
            Entry::Link(name, target) => z.add_symlink(name, target, opt).unwrap(),
        }
    }
    z.finish().unwrap();
}

fn plant_fmu(dir: &Path, name: &str, mode: u32) -> PathBuf {
    let p = dir.join(name);
    fmu(
        &p,
        description("plant", VARS),
        vec![Entry::File("binaries/linux64/plant.so", compile(dir, mode))],
    );
    p
}

/// The paper scenario (0.1 s) on the plant FMU at `fmu`, with `extra` lines in `[plant.fmu]`.
fn scenario(dir: &Path, fmu: &Path, extra: &str) -> PathBuf {
    let shown = madrc(dir, &["scenario", "show", "paper"]);
    let text = String::from_utf8(shown.stdout)
        .unwrap()
        .replace("duration = 60.0", "duration = 0.1")
        .replace(
            "[plant.dead_zone]",
            &format!(
                "[plant.fmu]\npath = \"{}\"\n{extra}\n[plant.dead_zone]",
                fmu.display()
            ),
        );
    let p = dir.join(format!(
        "{}.toml",
        fmu.file_stem().unwrap().to_string_lossy()
    ));
    std::fs::write(&p, text).unwrap();
    p
}

/// madrc with TMPDIR = `dir/tmp` (so that the unpacked folders can be seen).
fn madrc(dir: &Path, args: &[&str]) -> Output {
    let tmp = dir.join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    Command::new(env!("CARGO_BIN_EXE_madrc"))
        .args(args)
        .env("TMPDIR", &tmp)
        .output()
        .unwrap()
}

fn simulate(dir: &Path, toml: &Path, out: &str) -> Output {
    madrc(
        dir,
        &[
            "simulate",
            toml.to_str().unwrap(),
            "--out",
            dir.join(out).to_str().unwrap(),
        ],
    )
}

/// A run of the paper scenario on the FMU `f` is refused as bad input (exit 2) with a message
/// holding every one of `want`.
fn refused(dir: &Path, f: &Path, extra: &str, want: &[&str]) {
    let o = simulate(dir, &scenario(dir, f, extra), "out");
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{}: {e}", f.display());
    for w in want {
        assert!(e.contains(w), "{}: no `{w}` in: {e}", f.display());
    }
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The folders madrc unpacked under `dir/tmp` that are still there.
fn left(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir.join("tmp"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("madrc-fmu-"))
        .collect()
}

#[test]
fn the_binary_is_loaded_from_a_private_folder_of_madrcs_own() {
    use std::os::unix::fs::PermissionsExt;
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let f = plant_fmu(dir, "good.fmu", 0);
    let s = scenario(dir, &f, "");
    let report = dir.join("resources.txt");
    let tmp = dir.join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_madrc"))
        .args([
            "simulate",
            s.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
        ])
        .env("TMPDIR", &tmp)
        .env("HOSTILE_REPORT", &report)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // The folder the FMU was given: under TMPDIR, not named after the process id, mode 0700,
    // removed at exit.
    let res = std::fs::read_to_string(&report).unwrap();
    let folder = Path::new(res.strip_prefix("file://").unwrap())
        .parent()
        .unwrap()
        .to_path_buf();
    assert_eq!(folder.parent().unwrap(), tmp.as_path(), "{res}");
    let name = folder.file_name().unwrap().to_string_lossy().into_owned();
    let pid_named = name
        .strip_prefix("madrc-fmu-")
        .is_some_and(|r| r.split('-').all(|p| p.chars().all(|c| c.is_ascii_digit())));
    assert!(!pid_named, "a predictable folder name: {name}");
    assert!(!folder.exists(), "the folder is removed at exit");
    // While in use it is 0700: seen on a run that hangs (the folder outlives the check).
    let h = plant_fmu(dir, "hang.fmu", 1);
    let s = scenario(dir, &h, "step_timeout = 2.0");
    let mut child = Command::new(env!("CARGO_BIN_EXE_madrc"))
        .args([
            "simulate",
            s.to_str().unwrap(),
            "--out",
            dir.join("out2").to_str().unwrap(),
        ])
        .env("TMPDIR", &tmp)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(800));
    let live = left(dir);
    assert_eq!(live.len(), 1, "{live:?}");
    let mode = std::fs::metadata(tmp.join(&live[0]))
        .unwrap()
        .permissions()
        .mode()
        & 0o777;
    assert_eq!(mode, 0o700, "{mode:o}");
    let _ = child.wait();
}

#[test]
fn links_in_the_archive_are_refused() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let so = compile(dir, 0);
    let f = dir.join("link.fmu");
    fmu(
        &f,
        description("plant", VARS),
        vec![
            Entry::File("binaries/linux64/real.so", so.clone()),
            Entry::Link("binaries/linux64/plant.so", "real.so"),
        ],
    );
    refused(dir, &f, "", &["symbolic link"]);
    let f = dir.join("rlink.fmu");
    fmu(
        &f,
        description("plant", VARS),
        vec![
            Entry::File("binaries/linux64/plant.so", so),
            Entry::Link("resources/passwd", "/etc/passwd"),
        ],
    );
    refused(dir, &f, "", &["resources/passwd", "symbolic link"]);
    assert!(left(dir).is_empty(), "{:?}", left(dir));
}

#[test]
fn archives_past_the_limits_are_refused_naming_the_limit() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let so = compile(dir, 0);
    // 600 MiB of zeros in a resource: about 0.6 MB compressed.
    let f = dir.join("bomb.fmu");
    fmu(
        &f,
        description("plant", VARS),
        vec![
            Entry::File("binaries/linux64/plant.so", so.clone()),
            Entry::File("resources/zeros.bin", vec![0u8; 600 << 20]),
        ],
    );
    refused(dir, &f, "", &["resources/zeros.bin", "512 MiB"]);
    assert!(left(dir).is_empty(), "{:?}", left(dir));
    // A 70 MB description.
    let mut xml = description("plant", VARS);
    xml.push_str(&format!("<!--{}-->", " ".repeat(70 << 20)));
    let f = dir.join("bigxml.fmu");
    fmu(&f, xml, vec![Entry::File("binaries/linux64/plant.so", so)]);
    refused(dir, &f, "", &["modelDescription.xml", "64 MiB"]);
}

#[test]
fn ambiguous_descriptions_are_refused() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let so = compile(dir, 0);
    for (name, vars, want) in [
        (
            "dupname.fmu",
            format!("{VARS}<ScalarVariable name=\"y\" valueReference=\"2\" causality=\"local\"><Real/></ScalarVariable>"),
            "\"y\" declared twice",
        ),
        (
            "dupvr.fmu",
            VARS.replace("name=\"y\" valueReference=\"1\"", "name=\"y\" valueReference=\"0\""),
            "valueReference 0 is also that of",
        ),
    ] {
        let f = dir.join(name);
        fmu(
            &f,
            description("plant", &vars),
            vec![Entry::File("binaries/linux64/plant.so", so.clone())],
        );
        refused(dir, &f, "", &[want]);
    }
}

#[test]
fn a_step_that_never_returns_ends_the_run_at_the_timeout() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let f = plant_fmu(dir, "hang.fmu", 1);
    let s = scenario(dir, &f, "step_timeout = 0.5");
    let t = std::time::Instant::now();
    let o = simulate(dir, &s, "out");
    let secs = t.elapsed().as_secs_f64();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("fmi2DoStep at t = 0.004 s") && e.contains("step_timeout = 0.5 s"),
        "{e}"
    );
    assert!(secs < 5.0, "{secs} s");
    assert!(left(dir).is_empty(), "{:?}", left(dir));
    assert!(!dir.join("out").exists() || std::fs::read_dir(dir.join("out")).unwrap().count() == 0);
    refused(dir, &f, "step_timeout = -1.0", &["plant.fmu.step_timeout"]);
}

#[test]
fn an_fmu_that_ends_the_process_is_named_and_its_folder_swept() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let f = plant_fmu(dir, "exit.fmu", 2);
    let o = simulate(dir, &scenario(dir, &f, ""), "out");
    assert_eq!(o.status.code(), Some(3));
    assert!(
        stderr(&o).contains("ended the process in fmi2DoStep at t = 0.004 s"),
        "{}",
        stderr(&o)
    );
    assert!(left(dir).is_empty(), "{:?}", left(dir));
    // abort(): no exit handler runs, the folder stays; the next madrc to open an FMU sweeps it.
    let f = plant_fmu(dir, "abort.fmu", 3);
    let o = simulate(dir, &scenario(dir, &f, ""), "out");
    assert_eq!(o.status.code(), None, "killed by SIGABRT");
    assert!(
        stderr(&o).contains("abort.fmu: the plant FMU ended the process with a fatal signal"),
        "{}",
        stderr(&o)
    );
    assert_eq!(left(dir).len(), 1);
    let g = plant_fmu(dir, "good.fmu", 0);
    let o = simulate(dir, &scenario(dir, &g, ""), "out");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(left(dir).is_empty(), "{:?}", left(dir));
}

#[test]
fn an_fmus_log_is_formatted_escaped_and_bounded() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let f = plant_fmu(dir, "log.fmu", 4);
    let o = simulate(dir, &scenario(dir, &f, ""), "out");
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("value=1.5 at 7 in doStep"), "{e}");
    assert!(!e.contains('\u{1b}') && e.contains("\\u{1b}"), "{e}");
    assert!(e.len() < 2000, "{} bytes of stderr", e.len());
    assert!(!e.contains("simulation diverged"), "{e}");
    let failure = std::fs::read_to_string(dir.join("out/failure.json")).unwrap_or_default();
    assert!(failure.len() < 4000, "{} bytes", failure.len());
}

#[test]
fn a_folder_as_the_fmu_path_is_named_as_such() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let folder = dir.join("unpacked.fmu");
    std::fs::create_dir_all(&folder).unwrap();
    refused(dir, &folder, "", &["names a folder"]);
}

#[test]
fn an_output_folder_holds_one_runs_files() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let good = scenario(dir, &plant_fmu(dir, "good.fmu", 0), "");
    let bad = scenario(dir, &plant_fmu(dir, "log.fmu", 4), "");
    let files = || {
        let mut v: Vec<String> = std::fs::read_dir(dir.join("out"))
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert!(simulate(dir, &good, "out").status.success());
    assert_eq!(
        files(),
        [
            "summary.json",
            "tracking.png",
            "tracking.svg",
            "trajectory.csv"
        ]
    );
    assert_eq!(simulate(dir, &bad, "out").status.code(), Some(1));
    assert_eq!(files(), ["failure.json", "trajectory.csv"]);
    assert!(simulate(dir, &good, "out").status.success());
    assert_eq!(
        files(),
        [
            "summary.json",
            "tracking.png",
            "tracking.svg",
            "trajectory.csv"
        ]
    );
}
