//! The callbacks an FMU calls (`fmi2CallbackFunctions`): its logger, with the printf-style
//! formatting of its messages, and its memory.

use super::{description, Status};
use std::ffi::{c_char, c_void, CStr};
use std::sync::Mutex;

/// The logger's type as madrc defines it: see [`logger`].
type Logger = unsafe extern "C" fn(
    *mut c_void,
    *const c_char,
    Status,
    *const c_char,
    *const c_char,
    // The variadic arguments, as x86-64 System V passes them: one more integer register, the
    // eight vector registers, then the stack.
    usize,
    f64,
    f64,
    f64,
    f64,
    f64,
    f64,
    f64,
    f64,
    usize,
    usize,
    usize,
    usize,
    usize,
    usize,
);

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub(super) struct Callbacks {
    pub(super) logger: Logger,
    pub(super) allocate: unsafe extern "C" fn(usize, usize) -> *mut c_void,
    pub(super) free: unsafe extern "C" fn(*mut c_void),
    pub(super) step_finished: *const c_void,
    pub(super) env: *mut c_void,
}

extern "C" {
    fn calloc(n: usize, size: usize) -> *mut c_void;
    fn free(p: *mut c_void);
}

/// Lines of an FMU's log kept for a run's error.
pub(super) const LOG_LINES: usize = 20;
/// Characters of one log line kept.
const LOG_LINE_CHARS: usize = 160;

/// The logger. The FMI type is C-variadic (`fmt, ...`), which Rust cannot define on stable. On
/// x86-64 System V (the only platform whose binaries are loaded: `linux64`) a variadic call
/// passes its arguments as a fixed one does: integers and pointers in the sixth integer
/// register and then on the stack, doubles in the eight vector registers. So the logger is
/// defined with those as parameters, and [`format_c`] takes them in the order the format's
/// conversions name: up to 7 integer or pointer arguments and 8 doubles (conversions past
/// those are kept as written). Lines are escaped and clipped; the first [`LOG_LINES`] are kept
/// for the error of a failed step.
#[allow(clippy::too_many_arguments)]
pub(super) unsafe extern "C" fn logger(
    env: *mut c_void,
    _name: *const c_char,
    status: Status,
    _category: *const c_char,
    message: *const c_char,
    i0: usize,
    d0: f64,
    d1: f64,
    d2: f64,
    d3: f64,
    d4: f64,
    d5: f64,
    d6: f64,
    d7: f64,
    i1: usize,
    i2: usize,
    i3: usize,
    i4: usize,
    i5: usize,
    i6: usize,
) {
    if env.is_null() || message.is_null() {
        return;
    }
    // SAFETY: message is NUL-terminated (FMI contract).
    let fmt = unsafe { CStr::from_ptr(message) }.to_bytes();
    let ints = [i0, i1, i2, i3, i4, i5, i6];
    let doubles = [d0, d1, d2, d3, d4, d5, d6, d7];
    // SAFETY: the format's %s conversions are matched by char pointers (FMI contract: the
    // arguments are those of printf for the format).
    let text = unsafe { format_c(fmt, &ints, &doubles) };
    // SAFETY: env is the run's Log, alive for the instance's life (see Instance).
    let log = unsafe { &*(env as *const Log) };
    if let Ok(mut v) = log.0.lock() {
        if v.len() < LOG_LINES {
            v.push(format!(
                "[{}] {}",
                status_name(status),
                description::clip_to(&text, LOG_LINE_CHARS)
            ));
        } else if v.len() == LOG_LINES {
            v.push("(more lines not kept)".into());
        }
    }
}

/// printf's conversions of `fmt` with the arguments given (`%d %i %u %x %X %o %c %s %p %f %e
/// %g %E %G %%`, flags, width, precision and length modifiers read and the precision applied;
/// `%n` and conversions past the arguments kept as written).
///
/// # Safety
/// Each `%s` conversion's integer argument is a NUL-terminated string or null.
unsafe fn format_c(fmt: &[u8], ints: &[usize], doubles: &[f64]) -> String {
    let mut out = String::new();
    let (mut ni, mut nd) = (0, 0);
    let mut i = 0;
    while i < fmt.len() {
        if fmt[i] != b'%' {
            let start = i;
            while i < fmt.len() && fmt[i] != b'%' {
                i += 1;
            }
            out.push_str(&String::from_utf8_lossy(&fmt[start..i]));
            continue;
        }
        let start = i;
        i += 1;
        while i < fmt.len() && b"-+ #0".contains(&fmt[i]) {
            i += 1;
        }
        while i < fmt.len() && fmt[i].is_ascii_digit() {
            i += 1;
        }
        let mut precision = None;
        if i < fmt.len() && fmt[i] == b'.' {
            i += 1;
            let p0 = i;
            while i < fmt.len() && fmt[i].is_ascii_digit() {
                i += 1;
            }
            precision = std::str::from_utf8(&fmt[p0..i])
                .ok()
                .and_then(|p| p.parse::<usize>().ok())
                .map(|p| p.min(30))
                .or(Some(0));
        }
        let mut long = false;
        while i < fmt.len() && b"hlLqjzt".contains(&fmt[i]) {
            long |= fmt[i] != b'h';
            i += 1;
        }
        let Some(&conv) = fmt.get(i) else {
            out.push_str(&String::from_utf8_lossy(&fmt[start..]));
            break;
        };
        i += 1;
        let raw = String::from_utf8_lossy(&fmt[start..i]).into_owned();
        let int = |ni: &mut usize| {
            let v = ints.get(*ni).copied();
            *ni += 1;
            v
        };
        let piece = match conv {
            b'%' => Some("%".to_string()),
            b'd' | b'i' => int(&mut ni).map(|v| {
                if long {
                    (v as i64).to_string()
                } else {
                    (v as u32 as i32).to_string()
                }
            }),
            b'u' => int(&mut ni).map(|v| {
                if long {
                    (v as u64).to_string()
                } else {
                    (v as u32).to_string()
                }
            }),
            b'x' => int(&mut ni).map(|v| {
                if long {
                    format!("{v:x}")
                } else {
                    format!("{:x}", v as u32)
                }
            }),
            b'X' => int(&mut ni).map(|v| {
                if long {
                    format!("{v:X}")
                } else {
                    format!("{:X}", v as u32)
                }
            }),
            b'o' => int(&mut ni).map(|v| {
                if long {
                    format!("{v:o}")
                } else {
                    format!("{:o}", v as u32)
                }
            }),
            b'p' => int(&mut ni).map(|v| format!("{v:#x}")),
            b'c' => int(&mut ni).map(|v| char::from(v as u8).to_string()),
            b's' => int(&mut ni).map(|v| {
                if v == 0 {
                    "(null)".to_string()
                } else {
                    // SAFETY: the caller's promise for %s.
                    let s = unsafe { CStr::from_ptr(v as *const c_char) }.to_string_lossy();
                    match precision {
                        Some(p) => s.chars().take(p).collect(),
                        None => s.chars().take(4 * LOG_LINE_CHARS).collect(),
                    }
                }
            }),
            b'f' | b'F' | b'e' | b'E' | b'g' | b'G' => {
                let v = doubles.get(nd).copied();
                nd += 1;
                v.map(|x| match (conv, precision) {
                    (b'f' | b'F', p) => format!("{x:.*}", p.unwrap_or(6)),
                    (b'e', p) => format!("{x:.*e}", p.unwrap_or(6)),
                    (b'E', p) => format!("{x:.*E}", p.unwrap_or(6)),
                    (_, Some(p)) if p > 0 => {
                        // %g: p significant digits.
                        let y: f64 = format!("{x:.*e}", p - 1).parse().unwrap_or(x);
                        y.to_string()
                    }
                    _ => x.to_string(),
                })
            }
            _ => None,
        };
        out.push_str(&piece.unwrap_or(raw));
        if out.len() > 8 * LOG_LINE_CHARS {
            break;
        }
    }
    out
}

pub(super) unsafe extern "C" fn allocate(n: usize, size: usize) -> *mut c_void {
    // SAFETY: libc's calloc.
    unsafe { calloc(n, size) }
}

pub(super) unsafe extern "C" fn release(p: *mut c_void) {
    // SAFETY: libc's free of a pointer from allocate.
    unsafe { free(p) }
}

pub(super) struct Log(pub(super) Mutex<Vec<String>>);

pub(super) fn status_name(s: Status) -> &'static str {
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
