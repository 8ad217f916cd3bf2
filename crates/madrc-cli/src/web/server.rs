//! The tuning server's connections: a bounded pool of workers fed by the accepting thread
//! (a connection that finds the queue full is answered 503 at once), a deadline for every
//! request's arrival, and a [`Watch`] that stops a request's work when its client leaves or its
//! wall-clock limit passes.

use super::http::{self, Limits, Refusal, Request, Response};
use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How the server is bounded.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Config {
    /// Connection workers (threads).
    pub workers: usize,
    /// Connections waiting for a worker; one more is answered 503.
    pub queue: usize,
    /// Requests that may compute at once; one more is answered 503.
    pub compute: usize,
    /// The request's size and arrival limits.
    pub limits: Limits,
    /// Wall-clock limit of one request's work [s].
    pub work_time: Duration,
}

/// Why a request's work was stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Stop {
    /// The client closed its connection.
    ClientLeft,
    /// The work ran past [`Config::work_time`].
    TimeLimit,
}

/// What a handler gets beside the request: a way to run work that stops when the client
/// leaves or the time limit passes, and the compute slots.
pub(crate) struct Watch<'a> {
    stream: &'a TcpStream,
    work_time: Duration,
    computing: &'a AtomicUsize,
    compute: usize,
}

/// A held compute slot, released on drop.
pub(crate) struct Slot<'a>(&'a AtomicUsize);

impl Drop for Slot<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

impl Watch<'_> {
    /// A compute slot, or `None` when [`Config::compute`] requests already compute.
    pub fn slot(&self) -> Option<Slot<'_>> {
        let mut n = self.computing.load(Ordering::Acquire);
        loop {
            if n >= self.compute {
                return None;
            }
            match self
                .computing
                .compare_exchange(n, n + 1, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => return Some(Slot(self.computing)),
                Err(m) => n = m,
            }
        }
    }

    /// Requests that may compute at once.
    pub fn compute(&self) -> usize {
        self.compute
    }

    /// The wall-clock limit of a request's work [s].
    pub fn work_time(&self) -> Duration {
        self.work_time
    }

    /// Runs `work` on a thread of its own, handing it a flag that is set when the client closes
    /// its connection (looked at every 50 ms) or the wall-clock limit passes; returns its result
    /// and why the flag was set, if it was.
    pub fn run<R: Send>(&self, work: impl FnOnce(&AtomicBool) -> R + Send) -> (R, Option<Stop>) {
        let stop = AtomicBool::new(false);
        let start = Instant::now();
        std::thread::scope(|sc| {
            let (tx, rx) = mpsc::channel();
            let stop_ref = &stop;
            sc.spawn(move || {
                let _ = tx.send(work(stop_ref));
            });
            let mut cause = None;
            loop {
                match rx.recv_timeout(Duration::from_millis(50)) {
                    Ok(r) => return (r, cause),
                    Err(mpsc::RecvTimeoutError::Timeout) => {
                        if cause.is_none() {
                            if peer_closed(self.stream) {
                                cause = Some(Stop::ClientLeft);
                            } else if start.elapsed() > self.work_time {
                                cause = Some(Stop::TimeLimit);
                            }
                            if cause.is_some() {
                                stop.store(true, Ordering::Relaxed);
                            }
                        }
                    }
                    Err(mpsc::RecvTimeoutError::Disconnected) => {
                        // The work panicked (its thread ended without a result): the scope
                        // re-raises the panic at its end, where the worker catches it.
                        std::panic::resume_unwind(Box::new("the request's work panicked"));
                    }
                }
            }
        })
    }
}

/// The client has closed its end (a read would see end of file or a reset). A client that sends
/// more bytes after its request is still there. A client that only half-closes (shuts down its
/// sending side, then waits for the answer) is taken as gone; browsers and curl do not do that.
fn peer_closed(stream: &TcpStream) -> bool {
    if stream
        .set_read_timeout(Some(Duration::from_millis(1)))
        .is_err()
    {
        return true;
    }
    let mut b = [0u8; 1];
    match stream.peek(&mut b) {
        Ok(0) => true,
        Ok(_) => false,
        Err(e) => !matches!(
            e.kind(),
            std::io::ErrorKind::WouldBlock
                | std::io::ErrorKind::TimedOut
                | std::io::ErrorKind::Interrupted
        ),
    }
}

/// A JSON error body `{"error": message}`.
pub(crate) fn error(status: u16, message: impl std::fmt::Display) -> Response {
    Response {
        status,
        content_type: "application/json",
        body: serde_json::json!({ "error": message.to_string() })
            .to_string()
            .into_bytes(),
    }
}

fn refusal(r: Refusal) -> Response {
    error(r.status, r.message)
}

/// Writes `r` and closes the connection, first reading (at most 2 MiB, twice the body limit, and
/// at most 500 ms) what the client still sends, so that its unread bytes do not turn the close
/// into a reset that loses the answer (a refused oversized body is read to its end).
fn answer(mut stream: TcpStream, r: &Response) {
    let _ = stream.set_write_timeout(Some(Duration::from_secs(10)));
    if r.write_to(&mut stream).is_err() {
        return;
    }
    let _ = stream.shutdown(Shutdown::Write);
    let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
    let end = Instant::now() + Duration::from_millis(500);
    let mut sink = [0u8; http::CHUNK];
    let mut drained = 0;
    while drained < 2 << 20 && Instant::now() < end {
        match stream.read(&mut sink) {
            Ok(0) | Err(_) => break,
            Ok(n) => drained += n,
        }
    }
}

/// Serves connections from `listener` until the process ends: `handle` answers each request.
pub(crate) fn serve<H>(listener: TcpListener, cfg: Config, handle: H)
where
    H: Fn(&Request, &Watch) -> Response + Send + Sync + 'static,
{
    let (tx, rx) = mpsc::sync_channel::<TcpStream>(cfg.queue);
    let rx = Arc::new(Mutex::new(rx));
    let handle = Arc::new(handle);
    let computing = Arc::new(AtomicUsize::new(0));
    for _ in 0..cfg.workers.max(1) {
        let rx = rx.clone();
        let handle = handle.clone();
        let computing = computing.clone();
        std::thread::spawn(move || loop {
            let next = rx.lock().unwrap_or_else(|e| e.into_inner()).recv();
            let Ok(stream) = next else { return };
            connection(stream, &cfg, &*handle, &computing);
        });
    }
    for stream in listener.incoming() {
        let Ok(stream) = stream else { continue };
        if let Err(mpsc::TrySendError::Full(mut stream)) = tx.try_send(stream) {
            // Answered from the accepting thread with a short write limit: it must not block.
            let _ = stream.set_write_timeout(Some(Duration::from_millis(100)));
            let busy = error(
                503,
                format!(
                    "the server is busy ({} connections are being served and {} wait); try again",
                    cfg.workers, cfg.queue
                ),
            );
            let _ = busy.write_to(&mut stream);
            let _ = stream.shutdown(Shutdown::Both);
        }
    }
}

fn connection<H>(mut stream: TcpStream, cfg: &Config, handle: &H, computing: &AtomicUsize)
where
    H: Fn(&Request, &Watch) -> Response,
{
    let start = Instant::now();
    let _ = stream.set_write_timeout(Some(Duration::from_secs(10)));
    let req = match http::read_request(&mut stream, &cfg.limits, start) {
        Ok(r) => r,
        Err(r) => return answer(stream, &refusal(r)),
    };
    let watch = Watch {
        stream: &stream,
        work_time: cfg.work_time,
        computing,
        compute: cfg.compute,
    };
    // A panic in one request must not stop the server: it becomes a 500.
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| handle(&req, &watch)))
        .unwrap_or_else(|_| error(500, "internal error in madrc (a panic, caught)"));
    let mut out = stream;
    let _ = out.flush();
    answer(out, &r);
}
