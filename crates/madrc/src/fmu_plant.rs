//! A plant given as an FMI 2.0 co-simulation FMU (a model exported from Modelica, Simulink,
//! pythonfmu or madrc itself), loaded at run time and stepped once per sample interval with the
//! command held: a [`Stepper`] for [`crate::sim::simulate_stepped`].
//!
//! An FMU is opened once per process (its archive extracted to a temporary folder, removed at
//! exit of the last user, and its binary `binaries/linux64/<modelIdentifier>.so` loaded); every
//! run instantiates it afresh. Runs of one FMU are serialised: FMI 2.0 does not promise that an
//! FMU's instances may step on several threads at once.

use crate::integrate::Stats;
use crate::plant::MAX_ORDER;
use crate::sim::{SimError, Stepper};
use std::collections::HashMap;
use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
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

/// `fmi2CallbackFunctions`.
#[repr(C)]
struct Callbacks {
    logger: unsafe extern "C" fn(
        *mut c_void,
        *const c_char,
        Status,
        *const c_char,
        *const c_char,
        *const c_char,
    ),
    allocate: unsafe extern "C" fn(usize, usize) -> *mut c_void,
    free: unsafe extern "C" fn(*mut c_void),
    step_finished: *const c_void,
    env: *mut c_void,
}

extern "C" {
    fn calloc(n: usize, size: usize) -> *mut c_void;
    fn free(p: *mut c_void);
}

/// The logger: the FMI type is C-variadic (`fmt, ...`), which Rust cannot define on stable. On
/// x86-64 System V (the only platform whose binaries are loaded: `linux64`) variadic arguments
/// travel in the same registers as fixed ones, so the first one is read as a sixth parameter,
/// and only when the message is exactly "%s" (then the caller passed it). Messages go to the
/// run's log, shown in the error of a failed step.
unsafe extern "C" fn logger(
    env: *mut c_void,
    _name: *const c_char,
    status: Status,
    _category: *const c_char,
    message: *const c_char,
    first_arg: *const c_char,
) {
    if env.is_null() || message.is_null() {
        return;
    }
    // SAFETY: message is NUL-terminated (FMI contract).
    let mut text = unsafe { CStr::from_ptr(message) }
        .to_string_lossy()
        .into_owned();
    if text == "%s" && !first_arg.is_null() {
        // SAFETY: with a "%s" format the caller passed one string argument.
        text = unsafe { CStr::from_ptr(first_arg) }
            .to_string_lossy()
            .into_owned();
    }
    // SAFETY: env is the run's Log, alive for the instance's life (see Instance).
    let log = unsafe { &*(env as *const Log) };
    if let Ok(mut v) = log.0.lock() {
        if v.len() < 100 {
            v.push(format!("[{}] {text}", status_name(status)));
        }
    }
}

unsafe extern "C" fn allocate(n: usize, size: usize) -> *mut c_void {
    // SAFETY: libc's calloc.
    unsafe { calloc(n, size) }
}

unsafe extern "C" fn release(p: *mut c_void) {
    // SAFETY: libc's free of a pointer from allocate.
    unsafe { free(p) }
}

struct Log(Mutex<Vec<String>>);

fn status_name(s: Status) -> &'static str {
    match s {
        0 => "fmi2OK",
        1 => "fmi2Warning",
        2 => "fmi2Discard",
        3 => "fmi2Error",
        4 => "fmi2Fatal",
        5 => "fmi2Pending",
        _ => "unknown status",
    }
}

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
    guid: CString,
    resources: CString,
    functions: Functions,
    /// Real variables by name: (value reference, causality).
    reals: HashMap<String, (u32, String)>,
    busy: Mutex<()>,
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
    let file = std::fs::File::open(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    let mut zip = zip::ZipArchive::new(file)
        .map_err(|e| err(path, format!("not an FMU (a zip archive): {e}")))?;
    let xml = {
        let mut f = zip.by_name("modelDescription.xml").map_err(|_| {
            err(
                path,
                "no modelDescription.xml at the archive's root: not an FMU",
            )
        })?;
        let mut s = String::new();
        std::io::Read::read_to_string(&mut f, &mut s)
            .map_err(|e| err(path, format!("modelDescription.xml: {e}")))?;
        s
    };
    let doc = roxmltree::Document::parse(&xml)
        .map_err(|e| err(path, format!("modelDescription.xml: {e}")))?;
    let root = doc.root_element();
    let version = root.attribute("fmiVersion").unwrap_or("");
    if version != "2.0" {
        return Err(err(
            path,
            format!("fmiVersion = \"{version}\": madrc imports FMI 2.0 co-simulation FMUs"),
        ));
    }
    let guid = root.attribute("guid").unwrap_or("").to_string();
    let cs = root
        .children()
        .find(|n| n.has_tag_name("CoSimulation"))
        .ok_or_else(|| {
            err(
                path,
                "no <CoSimulation> in modelDescription.xml: a model-exchange FMU; madrc imports co-simulation FMUs only",
            )
        })?;
    let id = cs
        .attribute("modelIdentifier")
        .ok_or_else(|| err(path, "<CoSimulation> without a modelIdentifier"))?
        .to_string();
    let mut reals = HashMap::new();
    if let Some(vars) = root.children().find(|n| n.has_tag_name("ModelVariables")) {
        for v in vars.children().filter(|n| n.has_tag_name("ScalarVariable")) {
            let is_real = v.children().any(|c| c.has_tag_name("Real"));
            if let (true, Some(name), Some(vr)) = (
                is_real,
                v.attribute("name"),
                v.attribute("valueReference")
                    .and_then(|r| r.parse::<u32>().ok()),
            ) {
                let causality = v.attribute("causality").unwrap_or("local").to_string();
                reals.insert(name.to_string(), (vr, causality));
            }
        }
    }
    let binary = format!("binaries/linux64/{id}.so");
    if zip.by_name(&binary).is_err() {
        let platforms: Vec<String> = (0..zip.len())
            .filter_map(|i| zip.name_for_index(i).map(str::to_string))
            .filter(|n| {
                n.starts_with("binaries/") && n.ends_with('/') && n.matches('/').count() == 2
            })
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
    static COUNTER: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "madrc-fmu-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    let loaded = zip
        .extract(&dir)
        .map_err(|e| err(path, format!("cannot extract to {}: {e}", dir.display())))
        .and_then(|()| load(path, dir.clone(), &binary, guid, reals));
    if loaded.is_err() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    loaded
}

/// Loads the extracted FMU's binary and its functions.
fn load(
    path: &Path,
    dir: PathBuf,
    binary: &str,
    guid: String,
    reals: HashMap<String, (u32, String)>,
) -> Result<Opened, FmuError> {
    let so = dir.join(binary);
    // SAFETY: loading a shared library runs its initialisers; the FMU's binary is code the
    // user chose to run, as any FMI master does.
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
        guid: CString::new(guid).map_err(|_| err(path, "a GUID with a NUL byte"))?,
        resources: CString::new(resources).map_err(|_| err(path, "a path with a NUL byte"))?,
        functions,
        reals,
        busy: Mutex::new(()),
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
        let input = find("input", &self.input, &["input"])?;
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
                find(&format!("start.{n}"), n, &["parameter", "input"]).map(|vr| (vr, *v))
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
        let mut inst = Instance {
            c,
            input,
            output,
            state,
            y: 0.0,
            x: [0.0; MAX_ORDER],
            steps: 0,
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
    _callbacks: Box<Callbacks>,
    log: Box<Log>,
    opened: Arc<Opened>,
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
            format!("; the FMU logged: {}", v.join(" | "))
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
        let fail = |this: &Self, what: String| SimError::Diverged {
            time: t0,
            reason: format!("the plant FMU {what}{}", this.messages()),
            state: this.state()[..this.dim().max(1)].to_vec(),
        };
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
