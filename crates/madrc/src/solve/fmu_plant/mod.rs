//! A plant given as an FMI 2.0 co-simulation FMU (a model exported from Modelica, Simulink,
//! pythonfmu or madrc itself), loaded at run time and stepped once per sample interval with the
//! command held: a [`Stepper`] for [`crate::solve::sim::simulate_stepped`].
//!
//! An FMU is opened once per process (its binary `binaries/linux64/<modelIdentifier>.so` and its
//! `resources/` unpacked into a folder of its own, [`archive`], removed at exit, and the binary
//! loaded from there); every run instantiates it afresh. Runs of one FMU are serialised: FMI 2.0
//! does not promise that an FMU's instances may step on several threads at once.

pub mod archive;
mod callbacks;
pub mod description;
pub mod watchdog;

pub use description::{parse_description, Description};

use crate::model::plant::MAX_ORDER;
use crate::solve::integrate::Stats;
use crate::solve::sim::{SimError, Stepper};
use callbacks::{allocate, logger, release, status_name, Callbacks, Log};
use std::collections::HashMap;
use std::ffi::{c_char, c_int, c_uint, c_void, CString};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

/// `[plant.fmu]` as a built scenario holds it.
#[derive(Clone, Debug, PartialEq)]
pub struct FmuPlantSpec {
    /// The FMU file (absolute, or relative to the working directory).
    pub path: PathBuf,
    /// Name of the Real input that receives the command u [V].
    pub input: String,
    /// Name of the Real output that is the position y [m].
    pub output: String,
    /// Names of Real variables recorded as the plant state `[y, y', ..]` (may be empty).
    pub state: Vec<String>,
    /// Start values set before initialisation, by variable name.
    pub start: Vec<(String, f64)>,
    /// Wall-clock limit of one FMI call [s] ([`watchdog`]).
    pub step_timeout: f64,
}

/// Why an FMU cannot be used as a plant.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct FmuError {
    /// The FMU file.
    pub path: String,
    /// What is wrong.
    pub message: String,
}

type Component = *mut c_void;
type Status = c_int;

type Instantiate = unsafe extern "C" fn(
    *const c_char,
    c_int,
    *const c_char,
    *const c_char,
    *const Callbacks,
    c_int,
    c_int,
) -> Component;
type Free = unsafe extern "C" fn(Component);
type Setup = unsafe extern "C" fn(Component, c_int, f64, f64, c_int, f64) -> Status;
type Phase = unsafe extern "C" fn(Component) -> Status;
type SetReal = unsafe extern "C" fn(Component, *const c_uint, usize, *const f64) -> Status;
type GetReal = unsafe extern "C" fn(Component, *const c_uint, usize, *mut f64) -> Status;
type DoStep = unsafe extern "C" fn(Component, f64, f64, c_int) -> Status;

struct Functions {
    instantiate: Instantiate,
    free: Free,
    setup: Setup,
    enter_init: Phase,
    exit_init: Phase,
    terminate: Phase,
    set_real: SetReal,
    get_real: GetReal,
    do_step: DoStep,
}

/// An opened FMU: the extracted folder (removed at exit), the loaded library, what its
/// description says.
struct Opened {
    dir: PathBuf,
    /// Marks `dir` as in use until the process ends ([`archive::sweep`]).
    _lock: std::fs::File,
    guid: CString,
    resources: CString,
    functions: Functions,
    /// Real variables by name: (value reference, causality).
    reals: HashMap<String, (u32, String)>,
    /// Every variable: name, value reference, type.
    all: Vec<(String, u32, &'static str)>,
    busy: Mutex<()>,
    /// Times its calls.
    watch: Arc<watchdog::Watch>,
    // Kept last: the library is unloaded after the function pointers above are dropped.
    _library: libloading::Library,
}

fn err(path: &Path, message: impl Into<String>) -> FmuError {
    FmuError {
        path: path.display().to_string(),
        message: message.into(),
    }
}

fn open(path: &Path) -> Result<Opened, FmuError> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => {
            return Err(err(
                path,
                "plant.fmu.path names a folder: allowed an .fmu file (a zip archive; an unpacked FMU is zipped again with its modelDescription.xml at the root)",
            ))
        }
        Ok(m) if !m.is_file() => {
            return Err(err(path, "plant.fmu.path is not a regular file: allowed an .fmu file (a zip archive)"))
        }
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(err(path, "plant.fmu.path: no such file"))
        }
        Err(e) => return Err(err(path, format!("plant.fmu.path: cannot read: {e}"))),
    }
    let file = std::fs::File::open(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    let mut zip = zip::ZipArchive::new(file)
        .map_err(|e| err(path, format!("not an FMU (a zip archive): {e}")))?;
    let xml = archive::description(&mut zip).map_err(|m| err(path, m))?;
    let d = parse_description(&xml).map_err(|m| err(path, m))?;
    let id = &d.model_identifier;
    let binary = format!("binaries/linux64/{id}.so");
    if zip.by_name(&binary).is_err() {
        let platforms: Vec<String> = (0..zip.len())
            .filter_map(|i| zip.name_for_index(i).map(description::clip))
            .filter(|n| {
                n.starts_with("binaries/") && n.ends_with('/') && n.matches('/').count() == 2
            })
            .take(10)
            .collect();
        return Err(err(
            path,
            format!(
                "{binary} is not in the FMU: no binary for this platform (linux64){}",
                if platforms.is_empty() {
                    String::new()
                } else {
                    format!("; it has {}", platforms.join(", "))
                }
            ),
        ));
    }
    let unpacked = archive::unpack(&mut zip, &binary).map_err(|m| err(path, m))?;
    let dir = unpacked.dir.clone();
    let loaded = load(path, unpacked, &binary, d);
    if loaded.is_err() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    loaded
}

/// Loads the extracted FMU's binary and its functions.
fn load(
    path: &Path,
    unpacked: archive::Unpacked,
    binary: &str,
    d: Description,
) -> Result<Opened, FmuError> {
    let dir = unpacked.dir;
    let so = dir.join(binary);
    // SAFETY: loading a shared library runs its initialisers; the FMU's binary is code the
    // user chose to run, as any FMI master does. It is loaded from the folder this process
    // created (mode 0700, a random name), written there by this process as a regular file.
    let library = unsafe { libloading::Library::new(&so) }
        .map_err(|e| err(path, format!("{binary}: cannot load: {e}")))?;
    macro_rules! sym {
        ($name:literal) => {
            // SAFETY: the symbol has the FMI 2.0 signature of its name (the standard's
            // fmi2FunctionTypes.h); the pointer is used only while `library` is loaded.
            *unsafe { library.get(concat!($name, "\0").as_bytes()) }
                .map_err(|e| err(path, format!("{binary}: no function {}: {e}", $name)))?
        };
    }
    let functions = Functions {
        instantiate: sym!("fmi2Instantiate"),
        free: sym!("fmi2FreeInstance"),
        setup: sym!("fmi2SetupExperiment"),
        enter_init: sym!("fmi2EnterInitializationMode"),
        exit_init: sym!("fmi2ExitInitializationMode"),
        terminate: sym!("fmi2Terminate"),
        set_real: sym!("fmi2SetReal"),
        get_real: sym!("fmi2GetReal"),
        do_step: sym!("fmi2DoStep"),
    };
    let resources = format!("file://{}", dir.join("resources").display());
    Ok(Opened {
        dir,
        _lock: unpacked.lock,
        guid: CString::new(d.guid).map_err(|_| err(path, "a GUID with a NUL byte"))?,
        resources: CString::new(resources).map_err(|_| err(path, "a path with a NUL byte"))?,
        functions,
        reals: d.reals,
        all: d.all,
        busy: Mutex::new(()),
        watch: watchdog::Watch::new(path.display().to_string()),
        _library: library,
    })
}

/// Every FMU this process opened, by path.
static OPEN: OnceLock<Mutex<HashMap<PathBuf, Arc<Opened>>>> = OnceLock::new();

extern "C" {
    fn atexit(f: extern "C" fn()) -> c_int;
}

/// Removes the folders the opened FMUs were extracted to (their libraries stay loaded: statics
/// are never dropped). Registered with libc's `atexit` when the first FMU is opened; a host
/// that leaves by other means (the Python interpreter) calls it itself.
pub fn remove_extracted() {
    if let Some(map) = OPEN.get() {
        if let Ok(m) = map.try_lock() {
            for o in m.values() {
                let _ = std::fs::remove_dir_all(&o.dir);
            }
        }
    }
}

extern "C" fn remove_extracted_at_exit() {
    watchdog::name_at_exit();
    remove_extracted();
}

fn opened(path: &Path) -> Result<Arc<Opened>, FmuError> {
    static CLEANUP: std::sync::Once = std::sync::Once::new();
    // SAFETY: libc's atexit with a function that takes and returns nothing and does not panic
    // (it only removes folders, ignoring errors).
    CLEANUP.call_once(|| unsafe {
        atexit(remove_extracted_at_exit);
    });
    let map = OPEN.get_or_init(Default::default);
    let key = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    let mut m = map.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(o) = m.get(&key) {
        return Ok(o.clone());
    }
    let o = Arc::new(open(path)?);
    m.insert(key, o.clone());
    Ok(o)
}

/// The value references a spec names: input, output, state, start values.
struct Refs {
    input: u32,
    output: u32,
    state: Vec<u32>,
    start: Vec<(u32, f64)>,
}

impl FmuPlantSpec {
    /// Opens the FMU and checks that its variables exist: the input, the output and the state
    /// as Real inputs / outputs / any, the start values as Real parameters or inputs.
    pub fn check(&self) -> Result<(), FmuError> {
        let o = opened(&self.path)?;
        self.refs(&o).map(|_| ())
    }

    fn refs(&self, o: &Opened) -> Result<Refs, FmuError> {
        let list = |want: &[&str]| {
            let mut v: Vec<&String> = o
                .reals
                .iter()
                .filter(|(_, (_, c))| want.contains(&c.as_str()))
                .map(|(n, _)| n)
                .collect();
            v.sort();
            v.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", ")
        };
        let find = |field: &str, name: &str, want: &[&str]| -> Result<u32, FmuError> {
            match o.reals.get(name) {
                Some((vr, c)) if want.is_empty() || want.contains(&c.as_str()) => Ok(*vr),
                Some((_, c)) => Err(err(
                    &self.path,
                    format!("plant.fmu.{field} = \"{name}\": a {c} variable; allowed a Real {} ({})", want.join(" or "), list(want)),
                )),
                None => Err(err(
                    &self.path,
                    format!(
                        "plant.fmu.{field} = \"{name}\": no such Real variable in the FMU (its Real {}s: {})",
                        if want.is_empty() { "variable" } else { want[0] },
                        list(if want.is_empty() { &["input", "output", "parameter", "local"] } else { want })
                    ),
                )),
            }
        };
        // A variable madrc writes must not be an alias (FMI 2.0: the same value reference and
        // type) of another: setting u would set that one too.
        let alone = |field: &str, name: &str, vr: u32| -> Result<(), FmuError> {
            match o.all.iter().find(|(n, r, t)| *r == vr && *t == "Real" && n != name) {
                Some((other, _, _)) => Err(err(
                    &self.path,
                    format!(
                        "plant.fmu.{field} = \"{}\": its valueReference {vr} is also that of \"{}\"; allowed a variable madrc can set alone",
                        description::clip(name),
                        description::clip(other)
                    ),
                )),
                None => Ok(()),
            }
        };
        let input = find("input", &self.input, &["input"])?;
        alone("input", &self.input, input)?;
        let output = find("output", &self.output, &["output"])?;
        let state = self
            .state
            .iter()
            .map(|s| find("state", s, &[]))
            .collect::<Result<Vec<_>, _>>()?;
        let start = self
            .start
            .iter()
            .map(|(n, v)| {
                let field = format!("start.{n}");
                let vr = find(&field, n, &["parameter", "input"])?;
                alone(&field, n, vr)?;
                Ok((vr, *v))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Refs {
            input,
            output,
            state,
            start,
        })
    }

    /// This spec with `extra` start values (overriding those of the same name).
    pub fn with_starts(&self, extra: &[(String, f64)]) -> FmuPlantSpec {
        let mut s = self.clone();
        for (name, v) in extra {
            match s.start.iter_mut().find(|(n, _)| n == name) {
                Some(e) => e.1 = *v,
                None => s.start.push((name.clone(), *v)),
            }
        }
        s
    }

    /// Runs `f` on a fresh instance, initialised with the start values set; runs of one FMU
    /// take turns (one instance of it at a time in the process).
    pub fn with_instance<R>(&self, f: impl FnOnce(&mut Instance) -> R) -> Result<R, FmuError> {
        let o = opened(&self.path)?;
        let _turn = o.busy.lock().unwrap_or_else(|e| e.into_inner());
        let mut inst = self.instantiate(&o)?;
        Ok(f(&mut inst))
    }

    fn instantiate(&self, o: &Arc<Opened>) -> Result<Instance, FmuError> {
        let Refs {
            input,
            output,
            state,
            start,
        } = self.refs(o)?;
        let log = Box::new(Log(Mutex::new(Vec::new())));
        let callbacks = Box::new(Callbacks {
            logger,
            allocate,
            free: release,
            step_finished: std::ptr::null(),
            env: (&*log as *const Log).cast_mut().cast(),
        });
        let f = &o.functions;
        // SAFETY: FMI 2.0 fmi2Instantiate with NUL-terminated strings and callbacks that live
        // as long as the instance (boxed in it).
        let watch = &o.watch;
        let limit = self.step_timeout;
        watch.enter(watchdog::Call::Instantiate, 0.0, limit);
        let c = unsafe {
            (f.instantiate)(
                c"madrc-plant".as_ptr(),
                1, // fmi2CoSimulation
                o.guid.as_ptr(),
                o.resources.as_ptr(),
                &*callbacks,
                0,
                // Logging on: the messages are kept (the first 100) for the error of a failed
                // step.
                1,
            )
        };
        watch.leave();
        let mut inst = Instance {
            c,
            input,
            output,
            state,
            y: 0.0,
            x: [0.0; MAX_ORDER],
            steps: 0,
            timeout: limit,
            _callbacks: callbacks,
            log,
            opened: o.clone(),
        };
        if c.is_null() {
            return Err(err(
                &self.path,
                format!("fmi2Instantiate failed{}", inst.messages()),
            ));
        }
        let call = |inst: &Instance, what: &str, s: Status| -> Result<(), FmuError> {
            if s > 1 {
                Err(err(
                    &self.path,
                    format!("{what} returned {}{}", status_name(s), inst.messages()),
                ))
            } else {
                Ok(())
            }
        };
        watch.enter(watchdog::Call::Initialise, 0.0, limit);
        let _left = Leave(watch);
        // SAFETY: c is a live instance of this library; arrays have the lengths passed.
        unsafe {
            call(
                &inst,
                "fmi2SetupExperiment",
                (f.setup)(c, 0, 0.0, 0.0, 0, 0.0),
            )?;
            for (vr, v) in &start {
                call(
                    &inst,
                    "fmi2SetReal (start values)",
                    (f.set_real)(c, vr, 1, v),
                )?;
            }
            call(&inst, "fmi2EnterInitializationMode", (f.enter_init)(c))?;
            call(&inst, "fmi2ExitInitializationMode", (f.exit_init)(c))?;
        }
        inst.read()
            .map_err(|m| err(&self.path, format!("fmi2GetReal after initialisation: {m}")))?;
        Ok(inst)
    }
}

/// A live FMU instance: the plant of one run.
pub struct Instance {
    c: Component,
    input: u32,
    output: u32,
    state: Vec<u32>,
    y: f64,
    x: [f64; MAX_ORDER],
    steps: u64,
    /// `[plant.fmu] step_timeout` [s].
    timeout: f64,
    _callbacks: Box<Callbacks>,
    log: Box<Log>,
    opened: Arc<Opened>,
}

/// Ends a watched call when dropped (also on an early return).
struct Leave<'a>(&'a watchdog::Watch);

impl Drop for Leave<'_> {
    fn drop(&mut self) {
        self.0.leave();
    }
}

// SAFETY: the instance is used by one thread at a time (it is not Sync), and FMI 2.0 allows an
// instance to be called from another thread than the one that created it as long as calls are
// not concurrent.
unsafe impl Send for Instance {}

impl Instance {
    fn messages(&self) -> String {
        let v = self.log.0.lock().map(|v| v.clone()).unwrap_or_default();
        if v.is_empty() {
            String::new()
        } else {
            let more = v.len().saturating_sub(3);
            let shown = v[..v.len().min(3)].join(" | ");
            if more > 0 {
                format!("; the FMU logged: {shown} (and {more} more lines)")
            } else {
                format!("; the FMU logged: {shown}")
            }
        }
    }

    fn read(&mut self) -> Result<(), String> {
        let f = &self.opened.functions;
        let mut y = 0.0;
        // SAFETY: live instance; one value reference, one value.
        let s = unsafe { (f.get_real)(self.c, &self.output, 1, &mut y) };
        if s > 1 {
            return Err(format!("{}{}", status_name(s), self.messages()));
        }
        self.y = y;
        let n = self.state.len().min(MAX_ORDER);
        if n > 0 {
            // SAFETY: live instance; n value references and n values.
            let s = unsafe { (f.get_real)(self.c, self.state.as_ptr(), n, self.x.as_mut_ptr()) };
            if s > 1 {
                return Err(format!("{}{}", status_name(s), self.messages()));
            }
        }
        Ok(())
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if !self.c.is_null() {
            let f = &self.opened.functions;
            self.opened
                .watch
                .enter(watchdog::Call::Free, f64::NAN, self.timeout);
            let _left = Leave(&self.opened.watch);
            // SAFETY: c is live and not used after these calls.
            unsafe {
                (f.terminate)(self.c);
                (f.free)(self.c);
            }
        }
    }
}

impl Stepper for Instance {
    fn dim(&self) -> usize {
        self.state.len().min(MAX_ORDER)
    }
    fn output(&self) -> f64 {
        self.y
    }
    fn state(&self) -> [f64; MAX_ORDER] {
        let mut x = self.x;
        if self.state.is_empty() {
            x[0] = self.y;
        }
        x
    }
    fn advance(&mut self, t0: f64, t1: f64, u: f64) -> Result<(), SimError> {
        let f = &self.opened.functions;
        let fail = |this: &Self, what: String| SimError::PlantFailed {
            time: t0,
            reason: format!("the plant FMU {what}{}", this.messages()),
        };
        let watch = self.opened.watch.clone();
        watch.enter(watchdog::Call::DoStep, t0, self.timeout);
        let _left = Leave(&watch);
        // SAFETY: live instance; one value reference, one value.
        let s = unsafe { (f.set_real)(self.c, &self.input, 1, &u) };
        if s > 1 {
            return Err(fail(
                self,
                format!("refused the input u = {u} V ({})", status_name(s)),
            ));
        }
        // SAFETY: live instance.
        let s = unsafe { (f.do_step)(self.c, t0, t1 - t0, 1) };
        if s > 1 {
            return Err(fail(
                self,
                format!("returned {} from fmi2DoStep at t = {t0} s", status_name(s)),
            ));
        }
        self.steps += 1;
        self.read()
            .map_err(|m| fail(self, format!("fmi2GetReal at t = {t1} s: {m}")))
    }
    fn check(&self, t1: f64, bound: f64) -> Option<SimError> {
        if self.y.is_finite() && self.y.abs() <= bound {
            return None;
        }
        Some(SimError::Diverged {
            time: t1,
            reason: format!(
                "the plant FMU's output y = {:e} m is not finite or exceeds divergence_bound = {bound:e} m",
                self.y
            ),
            state: self.state()[..self.dim().max(1)].to_vec(),
        })
    }
    fn stats(&self) -> Stats {
        Stats {
            steps: self.steps,
            ..Stats::default()
        }
    }
}
