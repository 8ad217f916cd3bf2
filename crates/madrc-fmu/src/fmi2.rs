//! The FMI 2.0 co-simulation functions, written for this project from the standard's
//! `fmi2Functions.h` and `fmi2FunctionTypes.h` (types and signatures below). Each function
//! checks its pointers, translates to [`Instance`] and catches panics (a panic is `fmi2Fatal`).
//!
//! Safety contract of every function taking an `fmi2Component` (FMI 2.0, section 2.1): the
//! component is null or a pointer `fmi2Instantiate` returned and `fmi2FreeInstance` has not
//! freed, and array arguments hold the number of elements passed beside them.

use crate::guard::{text, Logs};
use crate::instance::Instance;
use std::ffi::{c_char, c_int, c_uint, c_void, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

type Component = *mut c_void;
type Status = c_int;
use crate::guard::{ERROR, OK};
const CO_SIMULATION: c_int = 1;

/// `fmi2CallbackLogger`: (environment, instance name, status, category, format, ...).
type Logger = Option<
    unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...),
>;

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    logger: Logger,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, Status)>,
    component_environment: *mut c_void,
}

/// A message as a printf format with no conversions: masters format the logger's message.
fn printf_safe(msg: &str) -> CString {
    CString::new(msg.replace('\0', " ").replace('%', "%%")).unwrap_or_default()
}

struct Fmu {
    inst: Instance,
    name: CString,
    logger: Logger,
    env: *mut c_void,
    logging: bool,
}

impl crate::guard::Logs for Fmu {
    fn log(&self, status: Status, category: &str, msg: &str) {
        if status == OK && !self.logging {
            return;
        }
        if let Some(logger) = self.logger {
            let cat = CString::new(category).unwrap_or_default();
            let text = printf_safe(msg);
            // SAFETY: the master's logger, called with NUL-terminated strings and a message
            // with no conversion specifications (every % doubled), so no variadic argument.
            unsafe {
                logger(
                    self.env,
                    self.name.as_ptr(),
                    status,
                    cat.as_ptr(),
                    text.as_ptr(),
                )
            };
        }
    }
}

/// Runs `f` on the instance behind `c`; a null instance is `fmi2Error`, a panic `fmi2Fatal`.
///
/// # Safety
/// `c` is null or a live component (the module's contract).
unsafe fn with(c: Component, f: impl FnOnce(&mut Fmu) -> Status) -> Status {
    // SAFETY: the module's contract.
    unsafe { crate::guard::with::<Fmu>(c, f) }
}

/// A path from an `fmuResourceLocation` URI (`file:///p`, `file://localhost/p`, `file:/p`),
/// percent-decoded.
fn resource_path(uri: &str) -> Option<std::path::PathBuf> {
    let rest = uri.strip_prefix("file:")?;
    let rest = if let Some(r) = rest.strip_prefix("//") {
        let slash = r.find('/')?;
        let host = &r[..slash];
        if !(host.is_empty() || host == "localhost") {
            return None;
        }
        &r[slash..]
    } else {
        rest
    };
    // Percent-decoding by hand: a dozen lines for one URI, no crate needed.
    let bytes = rest.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    Some(std::path::PathBuf::from(String::from_utf8(out).ok()?))
}

fn read_resources(uri: &str, guid: &str) -> Result<(crate::description::Kind, String), String> {
    let dir = resource_path(uri)
        .ok_or_else(|| format!("fmuResourceLocation `{uri}`: allowed a file: URI on this host"))?;
    crate::guard::read_resources_in(&dir, guid, "fmuGUID")
}

/// Logs through `functions` before an instance exists.
fn early_log(functions: *const CallbackFunctions, name: *const c_char, msg: &str) {
    if functions.is_null() {
        return;
    }
    // SAFETY: a non-null callbacks pointer is valid for the call (FMI contract).
    let f = unsafe { &*functions };
    if let Some(logger) = f.logger {
        let text = printf_safe(msg);
        let name = if name.is_null() {
            c"madrc".as_ptr()
        } else {
            name
        };
        // SAFETY: as in Fmu::log.
        unsafe {
            logger(
                f.component_environment,
                name,
                ERROR,
                c"logStatusError".as_ptr(),
                text.as_ptr(),
            )
        };
    }
}

/// `fmi2GetTypesPlatform`.
#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// `fmi2GetVersion`.
#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// `fmi2Instantiate`: reads `resources/kind`, `resources/guid` and `resources/scenario.toml`.
///
/// # Safety
/// Strings are null or NUL-terminated; `functions` is null or valid (FMI contract).
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    fmu_guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> Component {
    let made = catch_unwind(AssertUnwindSafe(|| {
        if fmu_type != CO_SIMULATION {
            return Err("fmuType: this FMU supports co-simulation (fmi2CoSimulation) only, not model exchange".to_string());
        }
        let (kind, toml) = read_resources(&text(resource_location), &text(fmu_guid))?;
        let inst = Instance::new(kind, &toml)?;
        let (logger, env) = if functions.is_null() {
            (None, std::ptr::null_mut())
        } else {
            // SAFETY: non-null and valid (FMI contract); the fields are copied.
            let f = unsafe { &*functions };
            (f.logger, f.component_environment)
        };
        Ok(Box::new(Fmu {
            inst,
            name: CString::new(text(instance_name)).unwrap_or_default(),
            logger,
            env,
            logging: logging_on != 0,
        }))
    }));
    match made {
        Ok(Ok(b)) => Box::into_raw(b).cast(),
        Ok(Err(e)) => {
            early_log(functions, instance_name, &format!("fmi2Instantiate: {e}"));
            std::ptr::null_mut()
        }
        Err(_) => {
            early_log(
                functions,
                instance_name,
                "fmi2Instantiate: internal error in madrc (a panic, caught)",
            );
            std::ptr::null_mut()
        }
    }
}

/// `fmi2FreeInstance`.
///
/// # Safety
/// `c` is null or from `fmi2Instantiate`, not used afterwards.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Component) {
    if !c.is_null() {
        // SAFETY: c came from Box::into_raw in fmi2Instantiate.
        let _ = catch_unwind(AssertUnwindSafe(|| {
            drop(unsafe { Box::from_raw(c.cast::<Fmu>()) })
        }));
    }
}

/// `fmi2SetDebugLogging`: on or off (categories are not filtered).
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: Component,
    on: c_int,
    _n: usize,
    _cats: *const *const c_char,
) -> Status {
    with(c, |f| {
        f.logging = on != 0;
        OK
    })
}

/// `fmi2SetupExperiment`: the start time, from which the sample instants are counted (the FMU
/// has no tolerance or stop time of its own).
#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: Component,
    _tol_defined: c_int,
    _tol: f64,
    start: f64,
    _stop_defined: c_int,
    _stop: f64,
) -> Status {
    with(c, |f| {
        let r = f.inst.setup_experiment(start);
        f.result("fmi2SetupExperiment", r)
    })
}

/// `fmi2EnterInitializationMode`.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Component) -> Status {
    with(c, |f| {
        let r = f.inst.enter_initialization();
        f.result("fmi2EnterInitializationMode", r)
    })
}

/// `fmi2ExitInitializationMode`: builds the controller from the parameters.
#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Component) -> Status {
    with(c, |f| {
        let r = f.inst.exit_initialization();
        f.result("fmi2ExitInitializationMode", r)
    })
}

/// `fmi2Terminate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: Component) -> Status {
    with(c, |f| {
        f.inst.terminate();
        OK
    })
}

/// `fmi2Reset`: back to the start values.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: Component) -> Status {
    with(c, |f| {
        f.inst.reset();
        OK
    })
}

/// `fmi2GetReal`.
///
/// # Safety
/// `vr` and `value` point to `n` elements (FMI contract).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: Component,
    vr: *const c_uint,
    n: usize,
    value: *mut f64,
) -> Status {
    with(c, |f| {
        if n == 0 {
            return OK;
        }
        if vr.is_null() || value.is_null() {
            return f.result("fmi2GetReal", Err("a NULL array".into()));
        }
        // SAFETY: both arrays have n elements (FMI contract).
        let (vrs, out) = unsafe {
            (
                std::slice::from_raw_parts(vr, n),
                std::slice::from_raw_parts_mut(value, n),
            )
        };
        for (r, o) in vrs.iter().zip(out.iter_mut()) {
            match f.inst.get_real(*r) {
                Ok(v) => *o = v,
                Err(e) => return f.result("fmi2GetReal", Err(e)),
            }
        }
        OK
    })
}

/// `fmi2SetReal`.
///
/// # Safety
/// `vr` and `value` point to `n` elements (FMI contract).
#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: Component,
    vr: *const c_uint,
    n: usize,
    value: *const f64,
) -> Status {
    with(c, |f| {
        if n == 0 {
            return OK;
        }
        if vr.is_null() || value.is_null() {
            return f.result("fmi2SetReal", Err("a NULL array".into()));
        }
        // SAFETY: both arrays have n elements (FMI contract).
        let (vrs, vals) = unsafe {
            (
                std::slice::from_raw_parts(vr, n),
                std::slice::from_raw_parts(value, n),
            )
        };
        for (r, v) in vrs.iter().zip(vals) {
            if let Err(e) = f.inst.set_real(*r, *v) {
                return f.result("fmi2SetReal", Err(e));
            }
        }
        OK
    })
}

unsafe fn no_such(c: Component, what: &str, n: usize) -> Status {
    with(c, |f| {
        if n == 0 {
            return OK;
        }
        f.result(what, Err("this FMU has Real variables only".into()))
    })
}

/// `fmi2GetInteger`: no Integer variables.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: Component,
    _vr: *const c_uint,
    n: usize,
    _v: *mut c_int,
) -> Status {
    no_such(c, "fmi2GetInteger", n)
}

/// `fmi2SetInteger`: no Integer variables.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: Component,
    _vr: *const c_uint,
    n: usize,
    _v: *const c_int,
) -> Status {
    no_such(c, "fmi2SetInteger", n)
}

/// `fmi2GetBoolean`: no Boolean variables.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: Component,
    _vr: *const c_uint,
    n: usize,
    _v: *mut c_int,
) -> Status {
    no_such(c, "fmi2GetBoolean", n)
}

/// `fmi2SetBoolean`: no Boolean variables.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: Component,
    _vr: *const c_uint,
    n: usize,
    _v: *const c_int,
) -> Status {
    no_such(c, "fmi2SetBoolean", n)
}

/// `fmi2GetString`: no String variables.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: Component,
    _vr: *const c_uint,
    n: usize,
    _v: *mut *const c_char,
) -> Status {
    no_such(c, "fmi2GetString", n)
}

/// `fmi2SetString`: no String variables.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: Component,
    _vr: *const c_uint,
    n: usize,
    _v: *const *const c_char,
) -> Status {
    no_such(c, "fmi2SetString", n)
}

unsafe fn unsupported(c: Component, what: &str) -> Status {
    with(c, |f| {
        f.result(what, Err("not supported by this FMU (canGetAndSetFMUstate, providesDirectionalDerivative and input derivatives are false)".into()))
    })
}

/// `fmi2GetFMUstate`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: Component, _s: *mut *mut c_void) -> Status {
    unsupported(c, "fmi2GetFMUstate")
}

/// `fmi2SetFMUstate`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: Component, _s: *mut c_void) -> Status {
    unsupported(c, "fmi2SetFMUstate")
}

/// `fmi2FreeFMUstate`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: Component, _s: *mut *mut c_void) -> Status {
    unsupported(c, "fmi2FreeFMUstate")
}

/// `fmi2SerializedFMUstateSize`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: Component,
    _s: *mut c_void,
    _n: *mut usize,
) -> Status {
    unsupported(c, "fmi2SerializedFMUstateSize")
}

/// `fmi2SerializeFMUstate`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: Component,
    _s: *mut c_void,
    _b: *mut c_char,
    _n: usize,
) -> Status {
    unsupported(c, "fmi2SerializeFMUstate")
}

/// `fmi2DeSerializeFMUstate`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: Component,
    _b: *const c_char,
    _n: usize,
    _s: *mut *mut c_void,
) -> Status {
    unsupported(c, "fmi2DeSerializeFMUstate")
}

/// `fmi2GetDirectionalDerivative`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: Component,
    _a: *const c_uint,
    _na: usize,
    _b: *const c_uint,
    _nb: usize,
    _dv: *const f64,
    _df: *mut f64,
) -> Status {
    unsupported(c, "fmi2GetDirectionalDerivative")
}

/// `fmi2SetRealInputDerivatives`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: Component,
    _vr: *const c_uint,
    _n: usize,
    _o: *const c_int,
    _v: *const f64,
) -> Status {
    unsupported(c, "fmi2SetRealInputDerivatives")
}

/// `fmi2GetRealOutputDerivatives`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: Component,
    _vr: *const c_uint,
    _n: usize,
    _o: *const c_int,
    _v: *mut f64,
) -> Status {
    unsupported(c, "fmi2GetRealOutputDerivatives")
}

/// `fmi2DoStep`: from `t` over any `h >= 0` (see the crate's timing).
#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(c: Component, t: f64, h: f64, _no_set_prior: c_int) -> Status {
    with(c, |f| {
        let r = f.inst.do_step(t, h);
        f.result("fmi2DoStep", r)
    })
}

/// `fmi2CancelStep`: steps are synchronous; nothing to cancel.
#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: Component) -> Status {
    unsupported(c, "fmi2CancelStep")
}

/// `fmi2GetStatus`: steps are synchronous; no status to ask for.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: Component, _k: c_int, _v: *mut Status) -> Status {
    unsupported(c, "fmi2GetStatus")
}

/// `fmi2GetRealStatus`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: Component, _k: c_int, _v: *mut f64) -> Status {
    unsupported(c, "fmi2GetRealStatus")
}

/// `fmi2GetIntegerStatus`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(c: Component, _k: c_int, _v: *mut c_int) -> Status {
    unsupported(c, "fmi2GetIntegerStatus")
}

/// `fmi2GetBooleanStatus`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: Component, _k: c_int, _v: *mut c_int) -> Status {
    unsupported(c, "fmi2GetBooleanStatus")
}

/// `fmi2GetStringStatus`: not supported.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: Component,
    _k: c_int,
    _v: *mut *const c_char,
) -> Status {
    unsupported(c, "fmi2GetStringStatus")
}

#[cfg(test)]
mod tests {
    use super::resource_path;

    #[test]
    fn resource_uris() {
        assert_eq!(
            resource_path("file:///tmp/a%20b/resources")
                .unwrap()
                .to_str(),
            Some("/tmp/a b/resources")
        );
        assert_eq!(
            resource_path("file://localhost/x").unwrap().to_str(),
            Some("/x")
        );
        assert_eq!(resource_path("file:/y/z").unwrap().to_str(), Some("/y/z"));
        assert!(resource_path("http://host/x").is_none());
        assert!(resource_path("file://otherhost/x").is_none());
        assert!(resource_path("file:///bad%zz").is_none());
    }
}
