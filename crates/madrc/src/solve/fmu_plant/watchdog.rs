//! A plant FMU's calls, watched: each FMI call of a run is timed by one watchdog thread, and a
//! call that runs past `[plant.fmu] step_timeout` ends the process with exit 1 and a message
//! naming the FMU, the call and the time (FMI 2.0 gives no way to interrupt a call, and a thread
//! left inside one would hold the FMU for ever). Staged outputs and unpacked folders are removed
//! first. A call that ends the process itself is named: its `exit` at exit, a fatal signal
//! (`abort`, a segmentation fault, a bus error, an illegal instruction, a floating-point trap)
//! by a handler that writes a prepared line and hands the signal to the handler before it.

use std::ffi::c_int;
use std::sync::atomic::{AtomicPtr, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// The FMI calls watched.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Call {
    /// `fmi2Instantiate`.
    Instantiate,
    /// Setup, start values and the initialisation mode.
    Initialise,
    /// `fmi2SetReal`, `fmi2DoStep`, `fmi2GetReal` of one step.
    DoStep,
    /// `fmi2Terminate` and `fmi2FreeInstance`.
    Free,
}

const CALLS: [&str; 4] = [
    "fmi2Instantiate",
    "the initialisation (fmi2SetupExperiment .. fmi2ExitInitializationMode)",
    "fmi2DoStep",
    "fmi2Terminate / fmi2FreeInstance",
];

/// One FMU's calls.
pub struct Watch {
    /// The FMU, as messages name it.
    what: String,
    /// Start of the call in progress [ns since [`base`]] + 1, or 0.
    started: AtomicU64,
    /// Its limit [ns].
    limit: AtomicU64,
    /// Its time in the simulation [s], as f64 bits.
    time: AtomicU64,
    /// Its [`Call`], as an index of [`CALLS`].
    call: AtomicUsize,
    /// The calling thread's token.
    thread: AtomicU64,
    /// The line a fatal signal inside a call writes (prepared: a signal handler cannot format).
    fatal: Vec<u8>,
}

/// The signals a faulty FMU ends the process with.
const FATAL: [c_int; 5] = [
    libc::SIGSEGV,
    libc::SIGBUS,
    libc::SIGABRT,
    libc::SIGILL,
    libc::SIGFPE,
];

/// The actions before [`on_fatal`] was installed, by signal number (< 32).
static mut PREVIOUS: [std::mem::MaybeUninit<libc::sigaction>; 32] =
    [const { std::mem::MaybeUninit::uninit() }; 32];

/// Writes the FMU's line if a call is in progress, then restores the action before this one
/// and returns: the fault repeats (or `abort` raises again) under that action.
extern "C" fn on_fatal(sig: c_int) {
    let p = ACTIVE.load(Ordering::Acquire);
    if !p.is_null() {
        // SAFETY: a watch is never freed (WATCHES holds every one for the process's life).
        let w = unsafe { &*p };
        if w.started.load(Ordering::Acquire) != 0 {
            // SAFETY: write(2) is async-signal-safe; the buffer lives as long as the watch.
            unsafe { libc::write(2, w.fatal.as_ptr().cast(), w.fatal.len()) };
        }
    }
    if (0..32).contains(&sig) {
        // SAFETY: PREVIOUS[sig] was written by install_fatal before this handler was installed
        // for sig; sigaction is async-signal-safe.
        unsafe {
            let prev = std::ptr::addr_of!(PREVIOUS[sig as usize]).cast::<libc::sigaction>();
            libc::sigaction(sig, prev, std::ptr::null_mut());
        }
    }
}

/// Installs [`on_fatal`] for the [`FATAL`] signals (once, from [`Watch::new`] under its lock).
fn install_fatal() {
    for sig in FATAL {
        // SAFETY: a zeroed sigaction with a plain handler (no SA_SIGINFO) and an empty mask is
        // valid; PREVIOUS[sig] is written before the new action can run, and only here.
        unsafe {
            let mut act: libc::sigaction = std::mem::zeroed();
            act.sa_sigaction = on_fatal as extern "C" fn(c_int) as usize;
            act.sa_flags = libc::SA_NODEFER;
            libc::sigemptyset(&mut act.sa_mask);
            let prev = std::ptr::addr_of_mut!(PREVIOUS[sig as usize]).cast::<libc::sigaction>();
            libc::sigaction(sig, &act, prev);
        }
    }
}

fn base() -> Instant {
    static BASE: OnceLock<Instant> = OnceLock::new();
    *BASE.get_or_init(Instant::now)
}

fn token() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    thread_local! {
        static TOKEN: u64 = NEXT.fetch_add(1, Ordering::Relaxed);
    }
    TOKEN.with(|t| *t)
}

static WATCHES: Mutex<Vec<Arc<Watch>>> = Mutex::new(Vec::new());
/// What the host runs before the watchdog ends the process, or at an FMU's `exit`: the command
/// line removes its staged outputs ([`at_forced_exit`]).
static CLEANUP: Mutex<Vec<fn()>> = Mutex::new(Vec::new());

/// Registers `f` to run before the process is ended for a plant FMU (a call past its
/// `step_timeout`, or the FMU's own `exit` inside a call): the command line registers the
/// removal of its staged output files.
pub fn at_forced_exit(f: fn()) {
    CLEANUP.lock().unwrap_or_else(|e| e.into_inner()).push(f);
}

fn cleanup() {
    if let Ok(v) = CLEANUP.try_lock() {
        for f in v.iter() {
            f();
        }
    }
}
/// The watch whose call is in progress (for the exit message).
static ACTIVE: AtomicPtr<Watch> = AtomicPtr::new(std::ptr::null_mut());

extern "C" {
    fn _exit(status: c_int) -> !;
}

impl Watch {
    /// A watch for the FMU `what`, timed by the watchdog thread (started with the first).
    pub fn new(what: String) -> Arc<Watch> {
        let fatal = format!(
            "error: {what}: the plant FMU ended the process with a fatal signal (abort, a fault) inside an FMI call\n"
        )
        .into_bytes();
        let w = Arc::new(Watch {
            what,
            fatal,
            started: AtomicU64::new(0),
            limit: AtomicU64::new(u64::MAX),
            time: AtomicU64::new(0),
            call: AtomicUsize::new(0),
            thread: AtomicU64::new(0),
        });
        let mut all = WATCHES.lock().unwrap_or_else(|e| e.into_inner());
        if all.is_empty() {
            install_fatal();
            let _ = base();
            let _ = std::thread::Builder::new()
                .name("madrc-fmu-watchdog".into())
                .spawn(watchdog);
        }
        all.push(w.clone());
        w
    }

    /// Marks the start of `call` at simulation time `t` [s] with the limit `limit` [s].
    pub fn enter(&self, call: Call, t: f64, limit: f64) {
        self.call.store(call as usize, Ordering::Relaxed);
        self.time.store(t.to_bits(), Ordering::Relaxed);
        self.limit
            .store((limit * 1e9).min(u64::MAX as f64) as u64, Ordering::Relaxed);
        self.thread.store(token(), Ordering::Relaxed);
        ACTIVE.store(self as *const Watch as *mut Watch, Ordering::Release);
        let now = base().elapsed().as_nanos() as u64 + 1;
        self.started.store(now, Ordering::Release);
    }

    /// Marks the end of the call.
    pub fn leave(&self) {
        self.started.store(0, Ordering::Release);
        ACTIVE.store(std::ptr::null_mut(), Ordering::Release);
    }

    fn describe(&self) -> String {
        let call = CALLS[self.call.load(Ordering::Relaxed).min(CALLS.len() - 1)];
        let t = f64::from_bits(self.time.load(Ordering::Relaxed));
        format!("{call} at t = {t} s")
    }
}

fn watchdog() {
    loop {
        std::thread::sleep(Duration::from_millis(20));
        let now = base().elapsed().as_nanos() as u64 + 1;
        let all = WATCHES.lock().unwrap_or_else(|e| e.into_inner());
        for w in all.iter() {
            let started = w.started.load(Ordering::Acquire);
            let limit = w.limit.load(Ordering::Relaxed);
            if started != 0 && now.saturating_sub(started) > limit {
                hung(w, limit as f64 / 1e9);
            }
        }
    }
}

/// Says on stderr what `w`'s FMU did in its call (`what`, with `{}` for the call and the time),
/// then runs the host's [`at_forced_exit`] cleanup.
fn end_of(w: &Watch, what: &str) {
    use std::io::Write;
    let _ = writeln!(
        std::io::stderr().lock(),
        "error: {}: the plant FMU {}",
        w.what,
        what.replacen("{}", &w.describe(), 1)
    );
    cleanup();
}

fn hung(w: &Watch, limit: f64) -> ! {
    end_of(
        w,
        &format!("did not return from {{}} within plant.fmu.step_timeout = {limit} s; madrc ends the process (exit 1; nothing written, earlier output kept)"),
    );
    super::remove_extracted();
    // SAFETY: _exit ends the process at once, without running atexit handlers or the FMU's
    // library destructors while a thread is still inside the FMU.
    unsafe { _exit(1) }
}

/// At exit: if the exiting thread is inside an FMU call, the FMU ended the process (it called
/// `exit`); says so on stderr.
pub(super) fn name_at_exit() {
    let p = ACTIVE.load(Ordering::Acquire);
    if p.is_null() {
        return;
    }
    // SAFETY: a watch is never freed (WATCHES holds every one for the process's life).
    let w = unsafe { &*p };
    if w.started.load(Ordering::Acquire) != 0 && w.thread.load(Ordering::Relaxed) == token() {
        end_of(w, "ended the process in {} (it called exit)");
    }
}
