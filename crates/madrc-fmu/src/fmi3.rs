//! The FMI 3.0 co-simulation functions, written for this project from the standard's
//! `fmi3FunctionTypes.h` (types and signatures below). The same [`Instance`] as FMI 2.0 runs
//! behind them; value reference 0 is the independent variable `time`, and reference `i + 1` is
//! the instance's variable `i` ([`crate::xml::vr3`]). Every function the standard
//! defines is exported, so that a master that looks them all up at load time finds them; those
//! this FMU does not provide (model exchange, scheduled execution, clocks, event mode, FMU
//! state, derivatives, variables of other types than Float64) return `fmi3Error` with a logged
//! message, or `fmi3OK` when asked for nothing.
//!
//! Safety contract of every function taking an `fmi3Instance` (FMI 3.0, section 2.2): the
//! instance is null or a pointer `fmi3InstantiateCoSimulation` returned and `fmi3FreeInstance`
//! has not freed, and array arguments hold the number of elements passed beside them.

use crate::guard::{self, text, Logs, ERROR, OK};
use crate::instance::Instance;
use std::ffi::{c_char, c_int, c_void, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

type Inst = *mut c_void;
type Status = c_int;
type Vr = u32;

/// `fmi3LogMessageCallback`: (environment, status, category, message); the message is plain
/// text (no format).
type LogMessage = Option<unsafe extern "C" fn(*mut c_void, Status, *const c_char, *const c_char)>;

struct Fmu3 {
    inst: Instance,
    log_message: LogMessage,
    env: *mut c_void,
    logging: bool,
}

impl Logs for Fmu3 {
    fn log(&self, status: Status, category: &str, msg: &str) {
        if status == OK && !self.logging {
            return;
        }
        if let Some(log) = self.log_message {
            let cat = CString::new(category).unwrap_or_default();
            let msg = CString::new(msg.replace('\0', " ")).unwrap_or_default();
            // SAFETY: the master's callback with NUL-terminated strings (FMI 3.0 contract).
            unsafe { log(self.env, status, cat.as_ptr(), msg.as_ptr()) };
        }
    }
}

/// Runs `f` on the instance behind `c` (see [`guard::with`]).
///
/// # Safety
/// The module's contract.
unsafe fn with(c: Inst, f: impl FnOnce(&mut Fmu3) -> Status) -> Status {
    // SAFETY: the module's contract.
    unsafe { guard::with::<Fmu3>(c, f) }
}

/// The instance's variable of FMI 3.0 value reference `vr`, or `None` for `time`.
fn index(vr: Vr) -> Option<u32> {
    vr.checked_sub(1)
}

/// Logs `msg` with the callback of an instantiate call, before an instance exists.
fn early_log(log: LogMessage, env: *mut c_void, msg: &str) {
    if let Some(log) = log {
        let msg = CString::new(msg.replace('\0', " ")).unwrap_or_default();
        // SAFETY: the master's callback (FMI 3.0 contract).
        unsafe { log(env, ERROR, c"logStatusError".as_ptr(), msg.as_ptr()) };
    }
}

/// `fmi3GetVersion`.
#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// `fmi3InstantiateCoSimulation`: reads `kind`, `guid` (the instantiation token) and
/// `scenario.toml` from `resourcePath` (a directory path). Event mode, early return and
/// intermediate variables are refused.
///
/// # Safety
/// Strings are null or NUL-terminated; callbacks are null or valid (FMI contract).
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: *const c_char,
    token: *const c_char,
    resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    early_return_allowed: bool,
    _required_intermediate: *const Vr,
    n_required_intermediate: usize,
    env: *mut c_void,
    log_message: LogMessage,
    _intermediate_update: *mut c_void,
) -> Inst {
    let made = catch_unwind(AssertUnwindSafe(|| {
        if event_mode_used {
            return Err(
                "eventModeUsed = true: this FMU has no event mode (hasEventMode=\"false\")"
                    .to_string(),
            );
        }
        if early_return_allowed || n_required_intermediate > 0 {
            return Err("early return and intermediate variables: not provided (providesIntermediateUpdate=\"false\")".to_string());
        }
        let dir = text(resource_path);
        if dir.is_empty() {
            return Err("resourcePath: NULL; this FMU reads its scenario from resources/".into());
        }
        let (kind, toml) = guard::read_resources_in(
            std::path::Path::new(&dir),
            &text(token),
            "instantiationToken",
        )?;
        let inst = Instance::new(kind, &toml)?;
        Ok(Box::new(Fmu3 {
            inst,
            log_message,
            env,
            logging: logging_on,
        }))
    }));
    let name = text(instance_name);
    match made {
        Ok(Ok(b)) => Box::into_raw(b).cast(),
        Ok(Err(e)) => {
            early_log(
                log_message,
                env,
                &format!("{name}: fmi3InstantiateCoSimulation: {e}"),
            );
            std::ptr::null_mut()
        }
        Err(_) => {
            early_log(
                log_message,
                env,
                &format!("{name}: fmi3InstantiateCoSimulation: internal error in madrc (a panic, caught)"),
            );
            std::ptr::null_mut()
        }
    }
}

/// `fmi3InstantiateModelExchange`: not provided (co-simulation only); NULL.
#[no_mangle]
pub extern "C" fn fmi3InstantiateModelExchange(
    _instance_name: *const c_char,
    _token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    env: *mut c_void,
    log_message: LogMessage,
) -> Inst {
    early_log(
        log_message,
        env,
        "fmi3InstantiateModelExchange: this FMU supports co-simulation only",
    );
    std::ptr::null_mut()
}

/// `fmi3InstantiateScheduledExecution`: not provided (co-simulation only); NULL.
#[no_mangle]
pub extern "C" fn fmi3InstantiateScheduledExecution(
    _instance_name: *const c_char,
    _token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    env: *mut c_void,
    log_message: LogMessage,
    _clock_update: *mut c_void,
    _lock: *mut c_void,
    _unlock: *mut c_void,
) -> Inst {
    early_log(
        log_message,
        env,
        "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only",
    );
    std::ptr::null_mut()
}

/// `fmi3FreeInstance`.
///
/// # Safety
/// `c` is null or from `fmi3InstantiateCoSimulation`, not used afterwards.
#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(c: Inst) {
    if !c.is_null() {
        // SAFETY: c came from Box::into_raw in fmi3InstantiateCoSimulation.
        let _ = catch_unwind(AssertUnwindSafe(|| {
            drop(unsafe { Box::from_raw(c.cast::<Fmu3>()) })
        }));
    }
}

/// `fmi3SetDebugLogging`: on or off (categories are not filtered).
///
/// # Safety
/// The module's contract.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    c: Inst,
    on: bool,
    _n: usize,
    _categories: *const *const c_char,
) -> Status {
    with(c, |f| {
        f.logging = on;
        OK
    })
}

/// `fmi3EnterInitializationMode`: the start time, from which the sample instants are counted.
///
/// # Safety
/// The module's contract.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    c: Inst,
    _tolerance_defined: bool,
    _tolerance: f64,
    start: f64,
    _stop_defined: bool,
    _stop: f64,
) -> Status {
    with(c, |f| {
        let r = f
            .inst
            .setup_experiment(start)
            .and_then(|()| f.inst.enter_initialization());
        f.result("fmi3EnterInitializationMode", r)
    })
}

/// `fmi3ExitInitializationMode`: the controller is built from its parameters; step mode.
///
/// # Safety
/// The module's contract.
#[no_mangle]
pub unsafe extern "C" fn fmi3ExitInitializationMode(c: Inst) -> Status {
    with(c, |f| {
        let r = f.inst.exit_initialization();
        f.result("fmi3ExitInitializationMode", r)
    })
}

/// `fmi3Terminate`.
///
/// # Safety
/// The module's contract.
#[no_mangle]
pub unsafe extern "C" fn fmi3Terminate(c: Inst) -> Status {
    with(c, |f| {
        f.inst.terminate();
        OK
    })
}

/// `fmi3Reset`.
///
/// # Safety
/// The module's contract.
#[no_mangle]
pub unsafe extern "C" fn fmi3Reset(c: Inst) -> Status {
    with(c, |f| {
        f.inst.reset();
        OK
    })
}

/// The array arguments of a Float64 getter or setter: none NULL, and one value per value
/// reference (every variable is a scalar).
fn scalars(null: bool, nvr: usize, n_values: usize) -> Result<(), String> {
    if null || n_values != nvr {
        return Err(format!("{nvr} value references, {n_values} values, or a NULL array: allowed equal counts (every variable is a scalar)"));
    }
    Ok(())
}

/// `fmi3GetFloat64`: scalars only, so `nValues` equals `nValueReferences`.
///
/// # Safety
/// `vr` has `nvr` elements and `values` `n_values` (FMI contract).
#[no_mangle]
pub unsafe extern "C" fn fmi3GetFloat64(
    c: Inst,
    vr: *const Vr,
    nvr: usize,
    values: *mut f64,
    n_values: usize,
) -> Status {
    with(c, |f| {
        if nvr == 0 {
            return OK;
        }
        if let Err(e) = scalars(vr.is_null() || values.is_null(), nvr, n_values) {
            return f.result("fmi3GetFloat64", Err(e));
        }
        // SAFETY: the arrays have nvr elements (FMI contract, n_values == nvr checked).
        let (vrs, out) = unsafe {
            (
                std::slice::from_raw_parts(vr, nvr),
                std::slice::from_raw_parts_mut(values, nvr),
            )
        };
        for (r, o) in vrs.iter().zip(out.iter_mut()) {
            let v = match index(*r) {
                None => Ok(f.inst.time()),
                Some(i) => f.inst.get_real(i),
            };
            match v {
                Ok(v) => *o = v,
                Err(e) => return f.result("fmi3GetFloat64", Err(e)),
            }
        }
        OK
    })
}

/// `fmi3SetFloat64`: scalars only.
///
/// # Safety
/// `vr` has `nvr` elements and `values` `n_values` (FMI contract).
#[no_mangle]
pub unsafe extern "C" fn fmi3SetFloat64(
    c: Inst,
    vr: *const Vr,
    nvr: usize,
    values: *const f64,
    n_values: usize,
) -> Status {
    with(c, |f| {
        if nvr == 0 {
            return OK;
        }
        if let Err(e) = scalars(vr.is_null() || values.is_null(), nvr, n_values) {
            return f.result("fmi3SetFloat64", Err(e));
        }
        // SAFETY: the arrays have nvr elements (FMI contract, n_values == nvr checked).
        let (vrs, vals) = unsafe {
            (
                std::slice::from_raw_parts(vr, nvr),
                std::slice::from_raw_parts(values, nvr),
            )
        };
        for (r, v) in vrs.iter().zip(vals) {
            let r = match index(*r) {
                None => Err(
                    "`time` (value reference 0) is the independent variable: it cannot be set"
                        .into(),
                ),
                Some(i) => f.inst.set_real(i, *v),
            };
            if let Err(e) = r {
                return f.result("fmi3SetFloat64", Err(e));
            }
        }
        OK
    })
}

/// `fmi3DoStep` from `t` over any `h >= 0`: no events, no early return.
///
/// # Safety
/// The module's contract; the four result pointers are valid (FMI contract).
#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    c: Inst,
    t: f64,
    h: f64,
    _no_set_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> Status {
    with(c, |f| {
        let r = f.inst.do_step(t, h);
        let ok = r.is_ok();
        // SAFETY: each pointer is null or valid for a write (FMI contract).
        unsafe {
            for p in [event_handling_needed, early_return] {
                if !p.is_null() {
                    *p = false;
                }
            }
            if !terminate_simulation.is_null() {
                *terminate_simulation = !ok;
            }
            if !last_successful_time.is_null() {
                *last_successful_time = if ok { t + h } else { t };
            }
        }
        f.result("fmi3DoStep", r)
    })
}

/// `fmi3EnterStepMode`: a co-simulation without event mode is in step mode after
/// initialisation; nothing to do.
///
/// # Safety
/// The module's contract.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterStepMode(c: Inst) -> Status {
    with(c, |_| OK)
}

/// The status of a function this FMU does not provide: `fmi3OK` when `n` (what it is asked
/// for) is 0, else `fmi3Error` with a logged message.
///
/// # Safety
/// The module's contract.
unsafe fn not_provided(c: Inst, what: &str, n: usize, why: &str) -> Status {
    with(c, |f| {
        if n == 0 {
            return OK;
        }
        f.result(what, Err(why.into()))
    })
}

const ONLY_FLOAT64: &str = "this FMU has Float64 variables only";
const NOT_PROVIDED: &str = "not provided by this FMU (its modelDescription.xml says which capabilities it has: co-simulation without event mode, clocks, FMU state or derivatives)";

/// Getters and setters of the types this FMU has no variables of (arrays of `n` elements).
macro_rules! no_variables {
    ($($name:ident($($arg:ident: $ty:ty),*);)*) => {$(
        #[doc = concat!("`", stringify!($name), "`: ", "this FMU has Float64 variables only.")]
        ///
        /// # Safety
        /// The module's contract.
        #[no_mangle]
        pub unsafe extern "C" fn $name(c: Inst, _vr: *const Vr, nvr: usize $(, $arg: $ty)*) -> Status {
            $(let _ = $arg;)*
            unsafe { not_provided(c, stringify!($name), nvr, ONLY_FLOAT64) }
        }
    )*};
}

no_variables! {
    fmi3GetFloat32(v: *mut f32, n: usize);
    fmi3GetInt8(v: *mut i8, n: usize);
    fmi3GetUInt8(v: *mut u8, n: usize);
    fmi3GetInt16(v: *mut i16, n: usize);
    fmi3GetUInt16(v: *mut u16, n: usize);
    fmi3GetInt32(v: *mut i32, n: usize);
    fmi3GetUInt32(v: *mut u32, n: usize);
    fmi3GetInt64(v: *mut i64, n: usize);
    fmi3GetUInt64(v: *mut u64, n: usize);
    fmi3GetBoolean(v: *mut bool, n: usize);
    fmi3GetString(v: *mut *const c_char, n: usize);
    fmi3GetBinary(sizes: *mut usize, v: *mut *const u8, n: usize);
    fmi3GetClock(v: *mut bool);
    fmi3SetFloat32(v: *const f32, n: usize);
    fmi3SetInt8(v: *const i8, n: usize);
    fmi3SetUInt8(v: *const u8, n: usize);
    fmi3SetInt16(v: *const i16, n: usize);
    fmi3SetUInt16(v: *const u16, n: usize);
    fmi3SetInt32(v: *const i32, n: usize);
    fmi3SetUInt32(v: *const u32, n: usize);
    fmi3SetInt64(v: *const i64, n: usize);
    fmi3SetUInt64(v: *const u64, n: usize);
    fmi3SetBoolean(v: *const bool, n: usize);
    fmi3SetString(v: *const *const c_char, n: usize);
    fmi3SetBinary(sizes: *const usize, v: *const *const u8, n: usize);
    fmi3SetClock(v: *const bool);
    fmi3GetIntervalDecimal(v: *mut f64, q: *mut c_int);
    fmi3GetIntervalFraction(counters: *mut u64, resolutions: *mut u64, q: *mut c_int);
    fmi3GetShiftDecimal(v: *mut f64);
    fmi3GetShiftFraction(counters: *mut u64, resolutions: *mut u64);
    fmi3SetIntervalDecimal(v: *const f64);
    fmi3SetIntervalFraction(counters: *const u64, resolutions: *const u64);
    fmi3SetShiftDecimal(v: *const f64);
    fmi3SetShiftFraction(counters: *const u64, resolutions: *const u64);
}

/// Functions of capabilities this FMU does not have: always `fmi3Error`, logged.
macro_rules! not_provided {
    ($($name:ident($($arg:ident: $ty:ty),*);)*) => {$(
        #[doc = concat!("`", stringify!($name), "`: not provided by this FMU.")]
        ///
        /// # Safety
        /// The module's contract.
        #[no_mangle]
        pub unsafe extern "C" fn $name(c: Inst $(, $arg: $ty)*) -> Status {
            $(let _ = $arg;)*
            unsafe { not_provided(c, stringify!($name), 1, NOT_PROVIDED) }
        }
    )*};
}

not_provided! {
    fmi3EnterEventMode();
    fmi3GetNumberOfVariableDependencies(vr: Vr, n: *mut usize);
    fmi3GetVariableDependencies(vr: Vr, element: *mut usize, independents: *mut Vr, element_independents: *mut usize, kinds: *mut c_int, n: usize);
    fmi3GetFMUState(state: *mut *mut c_void);
    fmi3SetFMUState(state: *mut c_void);
    fmi3FreeFMUState(state: *mut *mut c_void);
    fmi3SerializedFMUStateSize(state: *mut c_void, size: *mut usize);
    fmi3SerializeFMUState(state: *mut c_void, bytes: *mut u8, size: usize);
    fmi3DeserializeFMUState(bytes: *const u8, size: usize, state: *mut *mut c_void);
    fmi3GetDirectionalDerivative(unknowns: *const Vr, n_unknowns: usize, knowns: *const Vr, n_knowns: usize, seed: *const f64, n_seed: usize, sensitivity: *mut f64, n_sensitivity: usize);
    fmi3GetAdjointDerivative(unknowns: *const Vr, n_unknowns: usize, knowns: *const Vr, n_knowns: usize, seed: *const f64, n_seed: usize, sensitivity: *mut f64, n_sensitivity: usize);
    fmi3EnterConfigurationMode();
    fmi3ExitConfigurationMode();
    fmi3EvaluateDiscreteStates();
    fmi3UpdateDiscreteStates(update: *mut bool, terminate: *mut bool, nominals: *mut bool, values: *mut bool, next_defined: *mut bool, next: *mut f64);
    fmi3EnterContinuousTimeMode();
    fmi3CompletedIntegratorStep(no_set_prior: bool, enter_event: *mut bool, terminate: *mut bool);
    fmi3SetTime(t: f64);
    fmi3SetContinuousStates(x: *const f64, n: usize);
    fmi3GetContinuousStateDerivatives(dx: *mut f64, n: usize);
    fmi3GetEventIndicators(z: *mut f64, n: usize);
    fmi3GetContinuousStates(x: *mut f64, n: usize);
    fmi3GetNominalsOfContinuousStates(x: *mut f64, n: usize);
    fmi3GetNumberOfEventIndicators(n: *mut usize);
    fmi3GetNumberOfContinuousStates(n: *mut usize);
    fmi3GetOutputDerivatives(vr: *const Vr, nvr: usize, orders: *const i32, values: *mut f64, n: usize);
    fmi3ActivateModelPartition(clock: Vr, t: f64);
}
