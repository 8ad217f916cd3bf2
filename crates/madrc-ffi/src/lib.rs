//! C interface of the modified ADRC (`madrc-core`): a plain configuration struct in, an opaque
//! controller out, stepped once per sample. The header `include/madrc.h` is generated from this
//! file by cbindgen (the test `header_is_current`; it fails when the committed header is stale).
//!
//! Two ways to hold a controller:
//! - on the heap: `madrc_controller_new` / `madrc_controller_free`;
//! - in memory the caller provides, with no heap at all (firmware without an allocator):
//!   `madrc_controller_size` and `madrc_controller_align` say how much and how aligned, and
//!   `madrc_controller_init` builds the controller there. Neither building nor stepping allocates.
//!
//! Every function returns a [`MadrcStatus`]; after an error, `madrc_last_error` gives the message
//! and `madrc_last_error_field` the offending field (thread-local, valid until the next call on
//! the same thread). No panic crosses the boundary: a panic is caught and returned as
//! [`MadrcStatus::Panic`]. Null, misaligned and foreign controller pointers are refused (a
//! controller carries a tag checked on every call).
//!
//! What is detected and what is undefined:
//! - a freed controller (`madrc_controller_free`, or its memory handed back) is refused with
//!   `MADRC_STATUS_BAD_HANDLE`, a second free included, for as long as its memory has not been
//!   given to something else: the tag is overwritten (a volatile write, which the compiler
//!   cannot drop) before the memory is released. Once the allocator reuses that memory, using the
//!   old pointer is undefined, as for any C object;
//! - a pointer to random memory that happens to carry the tag cannot be detected;
//! - a step whose command or estimate is not finite (a design that overflows or is unstable
//!   beyond the range of f64) returns `MADRC_STATUS_NON_FINITE`, and so does every step after it
//!   until `madrc_controller_reset`;
//! - **threads**: a controller is not shared between threads without a lock. Two threads
//!   stepping one controller, or one freeing it while another steps, is a data race and is not
//!   detected (undefined behaviour). Different controllers on different threads are
//!   independent; `madrc_last_error` is per thread.
//!
//! ```
//! use madrc_ffi::*;
//! let mut cfg = madrc_config_default();
//! cfg.order = 3;
//! cfg.gamma = 15.0;
//! cfg.k0 = 2.7;
//! cfg.w0 = 100.0;
//! cfg.ts = 1e-3;
//! let mut c: *mut MadrcController = std::ptr::null_mut();
//! // SAFETY: valid pointers to a config and to the handle.
//! assert_eq!(unsafe { madrc_controller_new(&cfg, &mut c) }, MadrcStatus::Ok);
//! let mut out = MadrcOutput::default();
//! // SAFETY: c came from madrc_controller_new; out is a valid MadrcOutput.
//! assert_eq!(unsafe { madrc_controller_step(c, 0.0, 1e-3, &mut out) }, MadrcStatus::Ok);
//! assert!(out.u.is_finite());
//! // SAFETY: c came from madrc_controller_new and is not used afterwards.
//! assert_eq!(unsafe { madrc_controller_free(c) }, MadrcStatus::Ok);
//! ```
#![warn(missing_docs)]
// Units are written in square brackets, as in `[V]` or `[m/s]`; they are not links.
#![allow(rustdoc::broken_intra_doc_links)]

use core::ffi::{c_char, c_void};
use madrc_core::any::{AnyMadrc, AnyMadrcState, ConfigSource};
use madrc_core::{DesignError, Discretization, Limits, MadrcConfig as CoreConfig, ObserverGains};
use std::cell::RefCell;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Highest plant order.
pub const MADRC_MAX_ORDER: u32 = 8;
/// `MadrcConfig::discretization`: exact zero-order hold (the default).
pub const MADRC_DISCRETIZATION_ZOH: u32 = 0;
/// `MadrcConfig::discretization`: forward Euler.
pub const MADRC_DISCRETIZATION_EULER: u32 = 1;

/// What a call did.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MadrcStatus {
    /// Success.
    Ok = 0,
    /// A required pointer was null.
    NullPointer = 1,
    /// The configuration was refused: `madrc_last_error_field` names the field.
    InvalidConfig = 2,
    /// The memory given to `madrc_controller_init` is smaller than `madrc_controller_size()`.
    BufferTooSmall = 3,
    /// The memory given to `madrc_controller_init` is not aligned to `madrc_controller_align()`.
    Misaligned = 4,
    /// A state buffer's length is not `madrc_controller_state_len`, or a value is not finite.
    BadLength = 5,
    /// The pointer is not a live controller (wrong tag: freed, foreign or misaligned memory).
    BadHandle = 6,
    /// A bug in madrc (a Rust panic, caught at the boundary).
    Panic = 7,
    /// A step produced a command or an estimate that is not finite: the design overflows or is
    /// unstable (`madrc_controller_reset` clears the state).
    NonFinite = 8,
}

/// The controller's configuration, SI units. Start from `madrc_config_default()`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MadrcConfig {
    /// Plant order n, 1 to `MADRC_MAX_ORDER`.
    pub order: u32,
    /// Filter pole gamma [rad/s] > 0 (eq. 10).
    pub gamma: f64,
    /// Output gain magnitude K0 > 0 (eq. 31).
    pub k0: f64,
    /// Sign of the control gain b: 1 or -1.
    pub b_sign: f64,
    /// ESO bandwidth [rad/s] > 0: all n + 1 observer poles at -w0 (eq. 18). 0: use
    /// `observer_gains` instead.
    pub w0: f64,
    /// ESO gains [L1, .., L(n+1)] (the first n + 1 entries), used when `w0` is 0.
    pub observer_gains: [f64; 9],
    /// Sample time Ts [s] > 0.
    pub ts: f64,
    /// Lowest command [V] (`-INFINITY`: none).
    pub u_min: f64,
    /// Highest command [V] (`INFINITY`: none).
    pub u_max: f64,
    /// Largest |u_dot| [V/s] (`INFINITY`: none).
    pub rate_max: f64,
    /// `MADRC_DISCRETIZATION_ZOH` or `MADRC_DISCRETIZATION_EULER`.
    pub discretization: u32,
}

/// What one sample computed (see `madrc_core::MadrcOutput`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MadrcOutput {
    /// Valve command to hold until the next sample [V].
    pub u: f64,
    /// Applied command rate [V/s].
    pub u_dot: f64,
    /// Rate of law (21) before the limits [V/s].
    pub u_dot_law: f64,
    /// Tracking error y - y_ref [m].
    pub e: f64,
    /// New output z (eq. 7) [V].
    pub z: f64,
    /// ESO estimate of z [V].
    pub z_hat: f64,
    /// Estimated total disturbance Omega_hat (eq. 14) [V/s^n].
    pub omega_hat: f64,
    /// 1 when a magnitude or rate limit was active.
    pub limited: i32,
    /// 0 when the measurement was not finite (the estimate then coasts).
    pub measurement_ok: i32,
}

const TAG_HEAP: u64 = 0x6d61_6472_6368_6561; // "madrchea"
const TAG_CALLER: u64 = 0x6d61_6472_6363_616c; // "madrccal"
const TAG_FREED: u64 = 0x6d61_6472_6366_7265; // "madrcfre"

/// The discretisation a C configuration names.
fn discretization(cfg: &MadrcConfig) -> Result<Discretization, DesignError> {
    match cfg.discretization {
        MADRC_DISCRETIZATION_ZOH => Ok(Discretization::ZeroOrderHold),
        MADRC_DISCRETIZATION_EULER => Ok(Discretization::ForwardEuler),
        d => Err(DesignError::OutOfRange {
            param: "discretization",
            value: d as f64,
            allowed: "0 (zero-order hold) or 1 (forward Euler)",
        }),
    }
}

/// A C configuration names its design at run-time order: `madrc_core::any` dispatches.
impl ConfigSource for MadrcConfig {
    type Error = DesignError;
    fn order(&self) -> usize {
        self.order as usize
    }
    fn config<const N: usize, const M: usize>(&self) -> Result<CoreConfig<N, M>, DesignError> {
        let observer = if self.w0 == 0.0 {
            let mut l = [0.0; M];
            l.copy_from_slice(&self.observer_gains[..M]);
            ObserverGains::Explicit(l)
        } else {
            ObserverGains::Bandwidth { w0: self.w0 }
        };
        Ok(CoreConfig::<N, M> {
            gamma: self.gamma,
            k0: self.k0,
            b_sign: self.b_sign,
            observer,
            limits: Limits {
                u_min: self.u_min,
                u_max: self.u_max,
                rate_max: self.rate_max,
            },
            discretization: discretization(self)?,
        })
    }
    fn unsupported_order(&self, order: usize) -> DesignError {
        DesignError::OutOfRange {
            param: "order",
            value: order as f64,
            allowed: "1 ..= 8",
        }
    }
}

/// The discretised design and its state, inline (the no-heap variant needs the whole controller
/// in one fixed block).
struct Inner {
    design: AnyMadrc<f64>,
    state: AnyMadrcState<f64>,
}

fn build(cfg: &MadrcConfig) -> Result<Inner, DesignError> {
    // The discretisation is named before the order, as the C header documents the checks.
    discretization(cfg)?;
    let design = AnyMadrc::<f64>::build(cfg, cfg.ts)?;
    let state = design.new_state();
    Ok(Inner { design, state })
}

impl Inner {
    #[inline]
    fn step(&mut self, y: f64, y_ref: f64) -> MadrcOutput {
        let o = self.design.step(&mut self.state, y, y_ref);
        MadrcOutput {
            u: o.u,
            u_dot: o.u_dot,
            u_dot_law: o.u_dot_law,
            e: o.e,
            z: o.z,
            z_hat: o.z_hat,
            omega_hat: o.omega_hat,
            limited: o.limited as i32,
            measurement_ok: o.measurement_ok as i32,
        }
    }

    fn reset(&mut self) {
        self.state = self.design.new_state();
    }

    fn order(&self) -> usize {
        self.design.order()
    }

    /// `[sigma (n), zeta_hat (n + 1), u]` into `buf` (of the right length).
    fn get_state(&self, buf: &mut [f64]) {
        self.state.write(buf, |x| x);
    }

    fn set_state(&mut self, buf: &[f64]) {
        self.state.read(buf, |x| x);
    }

    fn observer_gains(&self, buf: &mut [f64]) {
        buf.copy_from_slice(self.design.observer_gains());
    }
}

/// An opaque controller: the discretised design and its state.
pub struct MadrcController {
    tag: u64,
    inner: Inner,
}

// --- the thread's last error, in fixed buffers (no allocation) ------------------------------

struct Message {
    text: [u8; 512],
    field: [u8; 64],
}

thread_local! {
    static LAST: RefCell<Message> = const { RefCell::new(Message { text: [0; 512], field: [0; 64] }) };
}

/// Writes into a fixed buffer, truncating, always leaving room for the final NUL.
struct Fixed<'a> {
    buf: &'a mut [u8],
    len: usize,
}

impl core::fmt::Write for Fixed<'_> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let room = self.buf.len() - 1 - self.len;
        let take = s.len().min(room);
        self.buf[self.len..self.len + take].copy_from_slice(&s.as_bytes()[..take]);
        self.len += take;
        Ok(())
    }
}

fn set_error(field: &str, message: core::fmt::Arguments<'_>) {
    use core::fmt::Write;
    LAST.with(|m| {
        let mut m = m.borrow_mut();
        let mut w = Fixed {
            buf: &mut m.text,
            len: 0,
        };
        let _ = w.write_fmt(message);
        let n = w.len;
        m.text[n] = 0;
        let mut f = Fixed {
            buf: &mut m.field,
            len: 0,
        };
        let _ = f.write_str(field);
        let k = f.len;
        m.field[k] = 0;
    });
}

fn clear_error() {
    LAST.with(|m| {
        let mut m = m.borrow_mut();
        m.text[0] = 0;
        m.field[0] = 0;
    });
}

fn fail(status: MadrcStatus, field: &str, message: core::fmt::Arguments<'_>) -> MadrcStatus {
    set_error(field, message);
    status
}

/// Runs `f`, turning a panic into [`MadrcStatus::Panic`].
fn guard(f: impl FnOnce() -> MadrcStatus) -> MadrcStatus {
    clear_error();
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(s) => s,
        Err(_) => fail(
            MadrcStatus::Panic,
            "",
            format_args!("internal error in madrc (a panic, caught at the C boundary)"),
        ),
    }
}

fn design_error(e: DesignError) -> MadrcStatus {
    fail(
        MadrcStatus::InvalidConfig,
        e.param(),
        format_args!("config: {e}"),
    )
}

/// The controller behind `c`, after the checks a C pointer allows: not null, aligned, tagged.
///
/// # Safety
/// `c` is null or points to readable memory of at least `size_of::<MadrcController>()` bytes.
unsafe fn handle<'a>(c: *mut MadrcController) -> Result<&'a mut MadrcController, MadrcStatus> {
    if c.is_null() {
        return Err(fail(
            MadrcStatus::NullPointer,
            "controller",
            format_args!("controller is NULL"),
        ));
    }
    if !(c as usize).is_multiple_of(core::mem::align_of::<MadrcController>()) {
        return Err(fail(
            MadrcStatus::BadHandle,
            "controller",
            format_args!("controller pointer is misaligned: not a controller"),
        ));
    }
    // SAFETY: c is non-null and aligned; the caller promises readable memory of the
    // controller's size. The tag is read before the rest is trusted.
    let tag = unsafe { core::ptr::addr_of!((*c).tag).read() };
    if tag != TAG_HEAP && tag != TAG_CALLER {
        return Err(fail(
            MadrcStatus::BadHandle,
            "controller",
            format_args!("not a live controller (freed, or not made by madrc_controller_new/init)"),
        ));
    }
    // SAFETY: the tag says this memory was initialised as a controller by new or init.
    Ok(unsafe { &mut *c })
}

/// Runs `f` on the controller behind `c` under [`guard`], after [`handle`]'s checks.
///
/// # Safety
/// As [`handle`].
unsafe fn with_controller(
    c: *mut MadrcController,
    f: impl FnOnce(&mut MadrcController) -> MadrcStatus,
) -> MadrcStatus {
    guard(|| {
        // SAFETY: the caller's contract on c.
        match unsafe { handle(c) } {
            Ok(h) => f(h),
            Err(s) => s,
        }
    })
}

/// What a state buffer holds, for messages.
const STATE: &str = "the state [sigma_u (n), zeta_hat (n + 1), u] (2 n + 2)";

/// The checks of a caller's buffer of `len` doubles where `want` are needed (`what` says what
/// they hold).
fn check_buffer(null: bool, len: usize, want: usize, what: &str) -> Result<(), MadrcStatus> {
    if null {
        return Err(fail(
            MadrcStatus::NullPointer,
            "buf",
            format_args!("buf is NULL"),
        ));
    }
    if len != want {
        return Err(fail(
            MadrcStatus::BadLength,
            "len",
            format_args!("len = {len}: {what} has {want} values"),
        ));
    }
    Ok(())
}

/// A configuration with every field at its neutral value: order 0 (to be set), `b_sign` 1,
/// `w0` 0 with zero gains (to be set), no limits, zero-order hold.
#[no_mangle]
pub extern "C" fn madrc_config_default() -> MadrcConfig {
    MadrcConfig {
        order: 0,
        gamma: 0.0,
        k0: 0.0,
        b_sign: 1.0,
        w0: 0.0,
        observer_gains: [0.0; 9],
        ts: 0.0,
        u_min: f64::NEG_INFINITY,
        u_max: f64::INFINITY,
        rate_max: f64::INFINITY,
        discretization: MADRC_DISCRETIZATION_ZOH,
    }
}

/// Bytes of memory a controller needs in `madrc_controller_init`.
#[no_mangle]
pub extern "C" fn madrc_controller_size() -> usize {
    core::mem::size_of::<MadrcController>()
}

/// Alignment [bytes] the memory of `madrc_controller_init` must have.
#[no_mangle]
pub extern "C" fn madrc_controller_align() -> usize {
    core::mem::align_of::<MadrcController>()
}

/// Builds a controller on the heap into `*out`; free it with `madrc_controller_free`.
///
/// # Safety
/// `config` and `out` are null or valid pointers.
#[no_mangle]
pub unsafe extern "C" fn madrc_controller_new(
    config: *const MadrcConfig,
    out: *mut *mut MadrcController,
) -> MadrcStatus {
    guard(|| {
        if config.is_null() || out.is_null() {
            return fail(
                MadrcStatus::NullPointer,
                if config.is_null() { "config" } else { "out" },
                format_args!("a required pointer is NULL"),
            );
        }
        // SAFETY: non-null, and valid by the caller's contract.
        let cfg = unsafe { config.read() };
        match build(&cfg) {
            Ok(inner) => {
                let c = Box::new(MadrcController {
                    tag: TAG_HEAP,
                    inner,
                });
                // SAFETY: out is non-null and valid by the caller's contract.
                unsafe { out.write(Box::into_raw(c)) };
                MadrcStatus::Ok
            }
            Err(e) => design_error(e),
        }
    })
}

/// Builds a controller in `memory` (`size` bytes, aligned to `madrc_controller_align()`), with
/// no heap; `*out` then points into `memory`. Nothing needs freeing: the memory is the
/// caller's (`madrc_controller_free` refuses such a controller).
///
/// # Safety
/// `config` and `out` are null or valid pointers; `memory` is null or points to `size`
/// writable bytes that outlive every use of the controller.
#[no_mangle]
pub unsafe extern "C" fn madrc_controller_init(
    config: *const MadrcConfig,
    memory: *mut c_void,
    size: usize,
    out: *mut *mut MadrcController,
) -> MadrcStatus {
    guard(|| {
        if config.is_null() || memory.is_null() || out.is_null() {
            return fail(
                MadrcStatus::NullPointer,
                if config.is_null() {
                    "config"
                } else if memory.is_null() {
                    "memory"
                } else {
                    "out"
                },
                format_args!("a required pointer is NULL"),
            );
        }
        if size < madrc_controller_size() {
            return fail(
                MadrcStatus::BufferTooSmall,
                "size",
                format_args!(
                    "size = {size}: at least madrc_controller_size() = {} bytes",
                    madrc_controller_size()
                ),
            );
        }
        if !(memory as usize).is_multiple_of(madrc_controller_align()) {
            return fail(
                MadrcStatus::Misaligned,
                "memory",
                format_args!(
                    "memory is not aligned to madrc_controller_align() = {} bytes",
                    madrc_controller_align()
                ),
            );
        }
        // SAFETY: non-null and valid by the caller's contract.
        let cfg = unsafe { config.read() };
        match build(&cfg) {
            Ok(inner) => {
                let p = memory.cast::<MadrcController>();
                // SAFETY: memory is non-null, large enough and aligned (checked above) and
                // writable by the caller's contract; a MadrcController has no Drop.
                unsafe {
                    p.write(MadrcController {
                        tag: TAG_CALLER,
                        inner,
                    });
                    out.write(p);
                }
                MadrcStatus::Ok
            }
            Err(e) => design_error(e),
        }
    })
}

/// Frees a controller of `madrc_controller_new` (null is accepted and does nothing).
///
/// # Safety
/// `c` is null or a pointer from `madrc_controller_new` or `madrc_controller_init`, not used
/// after this call.
#[no_mangle]
pub unsafe extern "C" fn madrc_controller_free(c: *mut MadrcController) -> MadrcStatus {
    guard(|| {
        if c.is_null() {
            return MadrcStatus::Ok;
        }
        // SAFETY: the caller's contract on c.
        let h = match unsafe { handle(c) } {
            Ok(h) => h,
            Err(s) => return s,
        };
        if h.tag == TAG_CALLER {
            return fail(
                MadrcStatus::BadHandle,
                "controller",
                format_args!("this controller lives in caller memory (madrc_controller_init): nothing to free"),
            );
        }
        // SAFETY: c is a live controller (checked above). A volatile write: a plain store
        // before the free is dead to the compiler and was removed, leaving the tag in freed
        // memory for a use after free or a second free to pass.
        unsafe { core::ptr::write_volatile(core::ptr::addr_of_mut!((*c).tag), TAG_FREED) };
        // SAFETY: the tag said c came from Box::into_raw in madrc_controller_new.
        drop(unsafe { Box::from_raw(c) });
        MadrcStatus::Ok
    })
}

/// One sample: measured `y` [m] and reference `y_ref` [m] at t_k in; `*out` the command u(k)
/// [V] to hold until t_k + Ts and the diagnostics.
///
/// # Safety
/// `c` is null or a controller pointer; `out` is null or valid.
#[no_mangle]
pub unsafe extern "C" fn madrc_controller_step(
    c: *mut MadrcController,
    y: f64,
    y_ref: f64,
    out: *mut MadrcOutput,
) -> MadrcStatus {
    let work = |h: &mut MadrcController| {
        if out.is_null() {
            return fail(MadrcStatus::NullPointer, "out", format_args!("out is NULL"));
        }
        let o = h.inner.step(y, y_ref);
        // SAFETY: out is non-null and valid by the caller's contract.
        unsafe { out.write(o) };
        if !(o.u.is_finite() && o.z_hat.is_finite() && o.omega_hat.is_finite()) {
            return fail(
                MadrcStatus::NonFinite,
                "controller",
                format_args!(
                    "the step produced u = {}, z_hat = {}, omega_hat = {}: the design overflows or is unstable; reset the controller or change the design",
                    o.u, o.z_hat, o.omega_hat
                ),
            );
        }
        MadrcStatus::Ok
    };
    // SAFETY: the caller's contract on c.
    unsafe { with_controller(c, work) }
}

/// Back to the zero state (the paper's initial condition).
///
/// # Safety
/// `c` is null or a controller pointer.
#[no_mangle]
pub unsafe extern "C" fn madrc_controller_reset(c: *mut MadrcController) -> MadrcStatus {
    let work = |h: &mut MadrcController| {
        h.inner.reset();
        MadrcStatus::Ok
    };
    // SAFETY: the caller's contract on c.
    unsafe { with_controller(c, work) }
}

/// Length of the state vector, `2 n + 2`: `[sigma_u (n), zeta_hat (n + 1), u]`.
///
/// # Safety
/// `c` is null or a controller pointer; `len` is null or valid.
#[no_mangle]
pub unsafe extern "C" fn madrc_controller_state_len(
    c: *mut MadrcController,
    len: *mut usize,
) -> MadrcStatus {
    let work = |h: &mut MadrcController| {
        if len.is_null() {
            return fail(MadrcStatus::NullPointer, "len", format_args!("len is NULL"));
        }
        // SAFETY: len is non-null and valid by the caller's contract.
        unsafe { len.write(2 * h.inner.order() + 2) };
        MadrcStatus::Ok
    };
    // SAFETY: the caller's contract on c.
    unsafe { with_controller(c, work) }
}

/// Copies the state into `buf` of `len` values (`len` must be `madrc_controller_state_len`).
///
/// # Safety
/// `c` is null or a controller pointer; `buf` is null or points to `len` writable doubles.
#[no_mangle]
pub unsafe extern "C" fn madrc_controller_get_state(
    c: *mut MadrcController,
    buf: *mut f64,
    len: usize,
) -> MadrcStatus {
    let work = |h: &mut MadrcController| {
        if let Err(st) = check_buffer(buf.is_null(), len, 2 * h.inner.order() + 2, STATE) {
            return st;
        }
        // SAFETY: buf is non-null with len writable doubles by the caller's contract.
        let s = unsafe { core::slice::from_raw_parts_mut(buf, len) };
        h.inner.get_state(s);
        MadrcStatus::Ok
    };
    // SAFETY: the caller's contract on c.
    unsafe { with_controller(c, work) }
}

/// Sets the state from `buf` of `len` finite values in `madrc_controller_get_state`'s layout
/// (bumpless transfer from another controller).
///
/// # Safety
/// `c` is null or a controller pointer; `buf` is null or points to `len` readable doubles.
#[no_mangle]
pub unsafe extern "C" fn madrc_controller_set_state(
    c: *mut MadrcController,
    buf: *const f64,
    len: usize,
) -> MadrcStatus {
    let work = |h: &mut MadrcController| {
        if let Err(st) = check_buffer(buf.is_null(), len, 2 * h.inner.order() + 2, STATE) {
            return st;
        }
        // SAFETY: buf is non-null with len readable doubles by the caller's contract.
        let s = unsafe { core::slice::from_raw_parts(buf, len) };
        if let Some(i) = s.iter().position(|x| !x.is_finite()) {
            return fail(
                MadrcStatus::BadLength,
                "buf",
                format_args!("buf[{i}] = {}: every state value must be finite", s[i]),
            );
        }
        h.inner.set_state(s);
        MadrcStatus::Ok
    };
    // SAFETY: the caller's contract on c.
    unsafe { with_controller(c, work) }
}

/// The ESO gains in use [L1, .., L(n+1)] into `buf` of `len = n + 1` values.
///
/// # Safety
/// `c` is null or a controller pointer; `buf` is null or points to `len` writable doubles.
#[no_mangle]
pub unsafe extern "C" fn madrc_controller_observer_gains(
    c: *mut MadrcController,
    buf: *mut f64,
    len: usize,
) -> MadrcStatus {
    let work = |h: &mut MadrcController| {
        let what = "the ESO gains [L1, .., L(n+1)] (n + 1)";
        if let Err(st) = check_buffer(buf.is_null(), len, h.inner.order() + 1, what) {
            return st;
        }
        // SAFETY: buf is non-null with len writable doubles by the caller's contract.
        h.inner
            .observer_gains(unsafe { core::slice::from_raw_parts_mut(buf, len) });
        MadrcStatus::Ok
    };
    // SAFETY: the caller's contract on c.
    unsafe { with_controller(c, work) }
}

/// The message of the last error on this thread ("" after a success); valid until the next
/// madrc call on the thread.
#[no_mangle]
pub extern "C" fn madrc_last_error() -> *const c_char {
    LAST.with(|m| m.borrow().text.as_ptr().cast())
}

/// The field the last error names (`"gamma"`, `"order"`, `"out"`, ...; "" when none); valid
/// until the next madrc call on the thread.
#[no_mangle]
pub extern "C" fn madrc_last_error_field() -> *const c_char {
    LAST.with(|m| m.borrow().field.as_ptr().cast())
}

/// The name of a status code, e.g. `"MADRC_STATUS_INVALID_CONFIG"` for 2
/// (`"MADRC_STATUS_UNKNOWN"` for a number that is no status).
#[no_mangle]
pub extern "C" fn madrc_status_name(status: i32) -> *const c_char {
    let s: &'static [u8] = match status {
        0 => b"MADRC_STATUS_OK\0",
        1 => b"MADRC_STATUS_NULL_POINTER\0",
        2 => b"MADRC_STATUS_INVALID_CONFIG\0",
        3 => b"MADRC_STATUS_BUFFER_TOO_SMALL\0",
        4 => b"MADRC_STATUS_MISALIGNED\0",
        5 => b"MADRC_STATUS_BAD_LENGTH\0",
        6 => b"MADRC_STATUS_BAD_HANDLE\0",
        7 => b"MADRC_STATUS_PANIC\0",
        8 => b"MADRC_STATUS_NON_FINITE\0",
        _ => b"MADRC_STATUS_UNKNOWN\0",
    };
    s.as_ptr().cast()
}

/// The library's version, e.g. `"0.1.0"`.
#[no_mangle]
pub extern "C" fn madrc_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}
