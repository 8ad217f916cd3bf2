//! What the FMI 2.0 and 3.0 functions share: the panic guard around an instance, the error
//! status with its logged message, and the reading of the FMU's resources.

use crate::description::Kind;
use std::ffi::{c_char, c_int, c_void, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

/// `fmi2OK` / `fmi3OK`.
pub(crate) const OK: c_int = 0;
/// `fmi2Error` / `fmi3Error`.
pub(crate) const ERROR: c_int = 3;
/// `fmi2Fatal` / `fmi3Fatal`.
pub(crate) const FATAL: c_int = 4;

/// An instance behind an FMI pointer that logs through its master.
pub(crate) trait Logs {
    /// Logs `msg` with `status` (OK messages only when logging is on).
    fn log(&self, status: c_int, category: &str, msg: &str);

    /// `r` as a status, an error logged as `what: message`.
    fn result(&self, what: &str, r: Result<(), String>) -> c_int {
        match r {
            Ok(()) => OK,
            Err(e) => {
                self.log(ERROR, "logStatusError", &format!("{what}: {e}"));
                ERROR
            }
        }
    }
}

/// Runs `f` on the instance behind `c`; a null instance is an error, a panic fatal (logged).
///
/// # Safety
/// `c` is null or a pointer to a live `T` that the instantiate function of the same FMI
/// version returned (`Box::into_raw`) and that has not been freed: the FMI contract of every
/// function taking an instance.
pub(crate) unsafe fn with<T: Logs>(c: *mut c_void, f: impl FnOnce(&mut T) -> c_int) -> c_int {
    if c.is_null() {
        return ERROR;
    }
    // SAFETY: see the function's contract.
    let fmu = unsafe { &mut *c.cast::<T>() };
    match catch_unwind(AssertUnwindSafe(|| f(fmu))) {
        Ok(s) => s,
        Err(_) => {
            fmu.log(
                FATAL,
                "logStatusFatal",
                "internal error in madrc (a panic, caught)",
            );
            FATAL
        }
    }
}

/// The FMU's kind and scenario from its resources folder `dir`, checking that `token` (the
/// GUID or instantiation token, named `field`) is this FMU's.
pub(crate) fn read_resources_in(
    dir: &Path,
    token: &str,
    field: &str,
) -> Result<(Kind, String), String> {
    let read = |f: &str| {
        std::fs::read_to_string(dir.join(f))
            .map_err(|e| format!("{}: cannot read: {e}", dir.join(f).display()))
    };
    let kind_text = read("kind")?;
    let kind = Kind::parse(&kind_text).ok_or_else(|| {
        format!(
            "resources/kind = `{}`: allowed controller or plant",
            kind_text.trim()
        )
    })?;
    let want = read("guid")?;
    if want.trim() != token {
        return Err(format!(
            "{field} `{token}` is not this FMU's `{}` (a modelDescription.xml of another FMU?)",
            want.trim()
        ));
    }
    Ok((kind, read("scenario.toml")?))
}

/// An FMI string argument as text (empty for null).
pub(crate) fn text(p: *const c_char) -> String {
    if p.is_null() {
        return String::new();
    }
    // SAFETY: FMI strings are null or NUL-terminated (the FMI contract).
    unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
}
