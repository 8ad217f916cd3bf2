//! A plant FMU's calls, watched: each FMI call of a run is timed by one watchdog thread, and a
//! call that runs past `[plant.fmu] step_timeout` ends the process with exit 1 and a message
//! naming the FMU, the call and the time (FMI 2.0 gives no way to interrupt a call, and a thread
//! left inside one would hold the FMU for ever). Staged outputs and unpacked folders are removed
//! first. A call that ends the process itself (the FMU's `exit`) is named at exit.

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
/// The watch whose call is in progress (for the exit message).
static ACTIVE: AtomicPtr<Watch> = AtomicPtr::new(std::ptr::null_mut());

extern "C" {
    fn _exit(status: c_int) -> !;
}

impl Watch {
    /// A watch for the FMU `what`, timed by the watchdog thread (started with the first).
    pub fn new(what: String) -> Arc<Watch> {
        let w = Arc::new(Watch {
            what,
            started: AtomicU64::new(0),
            limit: AtomicU64::new(u64::MAX),
            time: AtomicU64::new(0),
            call: AtomicUsize::new(0),
            thread: AtomicU64::new(0),
        });
        let mut all = WATCHES.lock().unwrap_or_else(|e| e.into_inner());
        if all.is_empty() {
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
        let all = WATCHES.lock().unwrap_or_else(|e| e.into_inner()).clone();
        for w in all {
            let started = w.started.load(Ordering::Acquire);
            let limit = w.limit.load(Ordering::Relaxed);
            if started != 0 && now.saturating_sub(started) > limit {
                hung(&w, limit as f64 / 1e9);
            }
        }
    }
}

fn hung(w: &Watch, limit: f64) -> ! {
    use std::io::Write;
    let _ = writeln!(
        std::io::stderr().lock(),
        "error: {}: the plant FMU did not return from {} within plant.fmu.step_timeout = {limit} s; madrc ends the process (exit 1; nothing written, earlier output kept)",
        w.what,
        w.describe()
    );
    crate::output::remove_staged_files();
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
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr().lock(),
            "error: {}: the plant FMU ended the process in {} (it called exit)",
            w.what,
            w.describe()
        );
        crate::output::remove_staged_files();
    }
}
