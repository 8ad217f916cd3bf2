//! `madrc tune`'s API over real HTTP: the summary of `/api/simulate` equals `madrc simulate` of
//! the TOML it returns; malformed, oversized and foreign-Host requests get 4xx and the server
//! keeps serving; hostile clients (lying, slow, cross-origin, many, heavy, leaving) neither kill
//! nor pin it (module `hostile`).

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

struct Server {
    child: Child,
    port: u16,
    /// The server's stderr, line by line.
    log: mpsc::Receiver<String>,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start() -> Server {
    start_with(&[])
}

fn start_with(extra: &[&str]) -> Server {
    let mut child = Command::new(env!("CARGO_BIN_EXE_madrc"))
        .args(["tune", "--port", "0"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("madrc tune starts");
    let (tx, log) = mpsc::channel();
    let err = child.stderr.take().expect("stderr");
    std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            eprintln!("[madrc tune] {line}");
            let _ = tx.send(line);
        }
    });
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("the URL line");
    let port = line
        .split("http://127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split('/').next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no URL in {line:?}"));
    Server { child, port, log }
}

/// One raw HTTP/1.0 request (HTTP/1.0: the reply is not chunked); returns (status, body).
fn request(port: u16, raw: &[u8]) -> (u16, String) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).expect("connects");
    // A server that never answers fails the test instead of hanging it.
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    // A server may answer and close before a refused body is all sent: the answer is then read
    // after a failed write.
    if let Err(e) = s.write_all(raw) {
        assert!(
            matches!(
                e.kind(),
                std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::ConnectionReset
            ),
            "writes: {e}"
        );
    }
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out).into_owned();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text.split("\r\n\r\n").nth(1).unwrap_or("").to_string();
    (status, body)
}

fn post(port: u16, path: &str, host: &str, body: &str) -> (u16, String) {
    let raw = format!(
        "POST {path} HTTP/1.0\r\nHost: {host}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    request(port, raw.as_bytes())
}

fn get(port: u16, path: &str, host: &str) -> (u16, String) {
    request(
        port,
        format!("GET {path} HTTP/1.0\r\nHost: {host}\r\nConnection: close\r\n\r\n").as_bytes(),
    )
}

#[test]
fn simulate_api_equals_the_command_line_on_the_returned_toml() {
    let srv = start();
    let host = format!("127.0.0.1:{}", srv.port);
    let (st, body) = post(
        srv.port,
        "/api/simulate",
        &host,
        r#"{"set": {"k0": 3.1, "b": 120.0, "dead_zone": 0.03}}"#,
    );
    assert_eq!(st, 200, "{body}");
    let js: serde_json::Value = serde_json::from_str(&body).expect("JSON");
    let toml = js["toml"].as_str().expect("toml");
    assert!(toml.contains("k0 = 3.1"));
    let dir = std::env::temp_dir().join(format!("madrc-tune-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("s.toml");
    std::fs::write(&file, toml).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_madrc"))
        .arg("simulate")
        .arg(&file)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .expect("simulate runs");
    assert!(out.status.success());
    let want: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap())
            .unwrap();
    for k in [
        "rms_error",
        "max_abs_error",
        "rms_error_second_half",
        "iae",
        "max_abs_u",
        "total_variation_u",
        "steps",
    ] {
        assert_eq!(js["summary"][k], want[k], "{k}");
    }
    // The plots get at most 2000 points; the loop view its poles and range of b.
    let n = js["t"].as_array().unwrap().len();
    assert!((1000..=2001).contains(&n), "{n}");
    assert_eq!(
        js["view"]["closed_loop_poles_sampled"]
            .as_array()
            .unwrap()
            .len(),
        11
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_requests_get_4xx_and_the_server_keeps_serving() {
    let srv = start();
    let p = srv.port;
    let host = format!("localhost:{p}");
    let (st, body) = post(p, "/api/simulate", &host, "{not json");
    assert_eq!(st, 400, "{body}");
    let (st, body) = post(p, "/api/simulate", &host, r#"{"set": {"k0": -2.0}}"#);
    assert_eq!(st, 400);
    assert!(body.contains("controller.k0"), "{body}");
    let (st, body) = post(p, "/api/simulate", &host, r#"{"set": {"speed": 1.0}}"#);
    assert_eq!(st, 400);
    assert!(body.contains("speed"), "{body}");
    let (st, _) = post(p, "/api/simulate", &host, "[plant]\norder = 99\n");
    assert_eq!(st, 400);
    // Foreign Host (DNS rebinding), no Host.
    let (st, body) = get(p, "/", "evil.example:80");
    assert_eq!(st, 403, "{body}");
    let (st, _) = request(p, b"GET / HTTP/1.0\r\n\r\n");
    assert_eq!(st, 403);
    // Oversized body, declared and real.
    let big = "x".repeat(madrc_body_limit() + 10);
    let (st, _) = post(p, "/api/simulate", &host, &big);
    assert_eq!(st, 413);
    // Garbage, unknown paths and methods.
    let (st, _) = request(p, b"\x00\x01garbage\r\n\r\n");
    assert!(st == 400 || st == 0, "{st}");
    let (st, _) = get(p, "/etc/passwd", &host);
    assert_eq!(st, 404);
    let (st, _) = get(p, "/api/simulate", &host);
    assert_eq!(st, 405);
    // A file path from the page is refused.
    let toml =
        "[plant]\norder = 3\na = [1.0, 1.0, 1.0]\nb = 1.0\n[plant.fmu]\npath = \"/tmp/x.fmu\"\n";
    let (st, _) = post(p, "/api/simulate", &host, toml);
    assert_eq!(st, 400);
    // Still serving.
    let (st, body) = get(p, "/api/scenario", &host);
    assert_eq!(st, 200);
    assert!(body.contains("\"controls\""));
    let (st, page) = get(p, "/", &host);
    assert_eq!(st, 200);
    assert!(page.contains("uplot.js"));
    let (st, js) = get(p, "/uplot.js", &host);
    assert_eq!(st, 200);
    assert!(js.contains("uPlot"));
}

#[test]
fn analyze_api_is_the_command_lines_json() {
    let srv = start();
    let host = format!("127.0.0.1:{}", srv.port);
    let (st, body) = post(srv.port, "/api/analyze", &host, "{}");
    assert_eq!(st, 200);
    let got: serde_json::Value = serde_json::from_str(&body).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_madrc"))
        .args(["analyze", "--json", "--out"])
        .arg(std::env::temp_dir().join(format!("madrc-tune-an-{}", std::process::id())))
        .output()
        .unwrap();
    let want: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(got, want);
}

fn madrc_body_limit() -> usize {
    1 << 20
}

/// On a valve-cylinder scenario the page offers its physical fields in place of eq. (1)'s b and
/// dead-zone, and moving one reaches the plant: the returned TOML carries it and the error grows
/// when the valve is slowed.
#[test]
fn valve_cylinder_controls() {
    let f = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/valve-cylinder.toml");
    let srv = start_with(&[f.to_str().unwrap()]);
    let host = format!("127.0.0.1:{}", srv.port);
    let (st, body) = get(srv.port, "/api/scenario", &host);
    assert_eq!(st, 200, "{body}");
    let js: serde_json::Value = serde_json::from_str(&body).unwrap();
    let names: Vec<&str> = js["controls"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert!(
        names.contains(&"valve_cylinder.spool_frequency"),
        "{names:?}"
    );
    assert!(
        !names.contains(&"b") && !names.contains(&"dead_zone"),
        "{names:?}"
    );
    let rms = |set: &str| {
        let (st, body) = post(srv.port, "/api/simulate", &host, set);
        assert_eq!(st, 200, "{body}");
        let js: serde_json::Value = serde_json::from_str(&body).unwrap();
        (
            js["summary"]["rms_error"].as_f64().unwrap(),
            js["toml"].as_str().unwrap().to_string(),
        )
    };
    let (fast, _) = rms(r#"{"set": {}}"#);
    let (slow, toml) = rms(r#"{"set": {"valve_cylinder.spool_frequency": 200.0}}"#);
    assert!(toml.contains("spool_frequency = 200.0"), "{toml}");
    assert!(slow > 2.0 * fast, "{slow} vs {fast}");
}

/// Hostile and careless clients: each test fails on a server that allocates from a client's
/// number, reads a request to its end on the thread everyone waits on, runs any amount of work
/// to its end, or answers other pages.
mod hostile {
    use super::*;

    fn alive(p: u16) {
        let (st, page) = get(p, "/", &format!("127.0.0.1:{p}"));
        assert_eq!(st, 200, "the server still serves the page");
        assert!(page.contains("uplot.js"));
    }

    /// Time of a `GET /` [s].
    fn time_get(p: u16) -> f64 {
        let t = Instant::now();
        alive(p);
        t.elapsed().as_secs_f64()
    }

    fn post_as(p: u16, path: &str, extra: &str, body: &str) -> (u16, String) {
        let raw = format!(
            "POST {path} HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\n{extra}Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        );
        request(p, raw.as_bytes())
    }

    /// The paper scenario with its `[simulation]` lines replaced by `sim`.
    fn paper_with(sim: &str) -> String {
        let out = Command::new(env!("CARGO_BIN_EXE_madrc"))
            .args(["scenario", "show", "paper"])
            .output()
            .unwrap();
        let text = String::from_utf8(out.stdout).unwrap();
        let mut keep = true;
        let mut s = String::new();
        for line in text.lines() {
            if line.starts_with('[') {
                keep = line != "[simulation]";
                if !keep {
                    s.push_str("[simulation]\n");
                    s.push_str(sim);
                    s.push('\n');
                }
            }
            if keep {
                s.push_str(line);
                s.push('\n');
            }
        }
        s
    }

    /// About 5-10 s of work inside the budget: Dormand-Prince at 1e-13 over 1500 s (1.5e6
    /// samples; counted one substep each).
    fn heavy() -> String {
        serde_json::json!({
            "toml": paper_with("ts = 0.001\nduration = 1500.0\nintegrator = \"dopri5\"\nrtol = 1e-13\natol = 1e-16\n")
        })
        .to_string()
    }

    #[test]
    fn a_huge_content_length_is_refused_without_allocating() {
        let srv = start();
        let p = srv.port;
        let (st, body) = request(
            p,
            format!("POST /api/simulate HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nContent-Type: application/json\r\nContent-Length: 99999999999\r\n\r\n").as_bytes(),
        );
        assert_eq!(st, 413, "{body}");
        assert!(
            body.contains("99999999999") && body.contains("1048576"),
            "{body}"
        );
        // Chunked bodies have no length to check in advance: refused.
        let (st, _) = request(
            p,
            format!("POST /api/simulate HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\nffffffff\r\n").as_bytes(),
        );
        assert_eq!(st, 411);
        let (st, _) = request(
            p,
            format!(
                "GET / HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nX: {}\r\n\r\n",
                "a".repeat(40_000)
            )
            .as_bytes(),
        );
        assert_eq!(st, 431);
        alive(p);
    }

    #[test]
    fn a_client_that_promises_more_than_it_sends_stalls_no_one() {
        let srv = start();
        let p = srv.port;
        let mut liar = TcpStream::connect(("127.0.0.1", p)).unwrap();
        liar.write_all(format!("POST /api/simulate HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nContent-Type: application/json\r\nContent-Length: 5000\r\n\r\n{{\"set\":{{}}").as_bytes()).unwrap();
        std::thread::sleep(Duration::from_millis(200));
        let t = time_get(p);
        eprintln!("GET / while a lying client is held: {:.1} ms", t * 1e3);
        assert!(t < 2.0, "GET / took {t} s");
        // The liar is answered 408 at the request deadline (10 s), not held for ever.
        liar.set_read_timeout(Some(Duration::from_secs(30)))
            .unwrap();
        let mut out = String::new();
        let _ = liar.read_to_string(&mut out);
        assert!(out.starts_with("HTTP/1.1 408"), "{out}");
    }

    #[test]
    fn work_over_the_budget_is_refused_before_it_runs() {
        let srv = start();
        let p = srv.port;
        let ct = "Content-Type: application/toml\r\n";
        let t = Instant::now();
        let (st, body) = post_as(
            p,
            "/api/simulate",
            ct,
            &paper_with("ts = 0.001\nduration = 999000.0\n"),
        );
        assert_eq!(st, 413, "{body}");
        assert!(
            body.contains("simulation.duration") && body.contains("2000000"),
            "{body}"
        );
        let (st, body) = post_as(
            p,
            "/api/simulate",
            ct,
            &paper_with("ts = 0.001\nduration = 60.0\nintegrator = \"rk4\"\nsubsteps = 10000\n"),
        );
        assert_eq!(st, 413, "{body}");
        assert!(
            body.contains("simulation.substeps") && body.contains("20000000"),
            "{body}"
        );
        let (st, body) = post_as(
            p,
            "/api/analyze",
            ct,
            &paper_with("ts = 0.001\nduration = 999000.0\n"),
        );
        assert_eq!(st, 413, "{body}");
        assert!(t.elapsed() < Duration::from_secs(10));
        alive(p);
    }

    #[test]
    fn a_long_run_leaves_the_page_fast_and_stops_when_its_client_leaves() {
        let srv = start();
        let p = srv.port;
        let mut long = TcpStream::connect(("127.0.0.1", p)).unwrap();
        let body = heavy();
        long.write_all(format!("POST /api/simulate HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}", body.len()).as_bytes()).unwrap();
        std::thread::sleep(Duration::from_millis(500));
        let mut worst: f64 = 0.0;
        for _ in 0..5 {
            worst = worst.max(time_get(p));
        }
        eprintln!(
            "GET / while a long run computes: worst of 5 {:.1} ms",
            worst * 1e3
        );
        assert!(worst < 1.0, "GET / took {worst} s while a run computed");
        let left = Instant::now();
        drop(long);
        let line = srv
            .log
            .recv_timeout(Duration::from_secs(5))
            .expect("the server says the run stopped");
        let after = left.elapsed().as_secs_f64();
        eprintln!(
            "the run stopped {:.0} ms after its client left: {line}",
            after * 1e3
        );
        assert!(line.contains("the client left"), "{line}");
        assert!(after < 1.0, "stopped {after} s after the client left");
    }

    #[test]
    fn a_run_past_the_time_limit_is_stopped() {
        let srv = start_with(&["--time-limit", "0.3"]);
        let p = srv.port;
        let t = Instant::now();
        let (st, body) = post_as(
            p,
            "/api/simulate",
            "Content-Type: application/json\r\n",
            &heavy(),
        );
        let secs = t.elapsed().as_secs_f64();
        assert_eq!(st, 503, "{body}");
        assert!(body.contains("time limit of 0.3 s"), "{body}");
        assert!(secs < 2.0, "answered after {secs} s");
        let bad = Command::new(env!("CARGO_BIN_EXE_madrc"))
            .args(["tune", "--port", "0", "--time-limit", "1e308"])
            .output()
            .unwrap();
        assert_eq!(bad.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&bad.stderr).contains("--time-limit"));
    }

    #[test]
    fn many_parallel_runs_get_busy_answers_not_a_queue() {
        let srv = start();
        let p = srv.port;
        let body = heavy();
        let t = Instant::now();
        let clients: Vec<_> = (0..50)
            .map(|_| {
                let body = body.clone();
                std::thread::spawn(move || {
                    let mut s = TcpStream::connect(("127.0.0.1", p)).unwrap();
                    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
                    s.write_all(format!("POST /api/simulate HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}", body.len()).as_bytes()).unwrap();
                    let mut head = [0u8; 12];
                    let _ = s.read_exact(&mut head);
                    let code = String::from_utf8_lossy(&head[9..12]).parse::<u16>().unwrap_or(0);
                    // Leave at once: the runs that were admitted stop.
                    (code, t.elapsed())
                })
            })
            .collect();
        let codes: Vec<(u16, Duration)> = clients.into_iter().map(|c| c.join().unwrap()).collect();
        let busy = codes.iter().filter(|(c, _)| *c == 503).count();
        eprintln!("50 parallel heavy runs: {busy} answered 503");
        assert!(busy >= 40, "{codes:?}");
        for (c, d) in &codes {
            assert!(*c == 503 || *c == 200, "{c}");
            if *c == 503 {
                assert!(*d < Duration::from_secs(5), "a busy answer took {d:?}");
            }
        }
        assert!(time_get(p) < 2.0);
    }

    #[test]
    fn idle_connections_are_bounded() {
        let srv = start();
        let p = srv.port;
        let idle: Vec<TcpStream> = (0..300)
            .map(|_| TcpStream::connect(("127.0.0.1", p)).unwrap())
            .collect();
        std::thread::sleep(Duration::from_millis(500));
        let status = std::fs::read_to_string(format!("/proc/{}/status", srv.child.id())).unwrap();
        let threads: usize = status
            .lines()
            .find_map(|l| l.strip_prefix("Threads:"))
            .and_then(|v| v.trim().parse().ok())
            .unwrap();
        eprintln!("300 idle connections: {threads} threads");
        assert!(threads <= 16, "{threads} threads for 300 idle connections");
        // A request past the pool is answered at once (503), not queued behind the idle ones.
        let t = Instant::now();
        let (st, _) = get(p, "/", &format!("127.0.0.1:{p}"));
        assert!(st == 503 || st == 200, "{st}");
        assert!(t.elapsed() < Duration::from_secs(2));
        drop(idle);
        // Once the idle clients are gone (or time out), the page is served again.
        std::thread::sleep(Duration::from_millis(500));
        alive(p);
    }

    #[test]
    fn other_pages_cannot_use_the_api() {
        let srv = start();
        let p = srv.port;
        let ok = "Content-Type: application/json\r\n";
        let (st, body) = post_as(
            p,
            "/api/simulate",
            &format!("{ok}Origin: http://evil.example\r\n"),
            "{}",
        );
        assert_eq!(st, 403, "{body}");
        assert!(body.contains("evil.example"));
        let (st, _) = post_as(
            p,
            "/api/analyze",
            &format!("{ok}Sec-Fetch-Site: cross-site\r\n"),
            "{}",
        );
        assert_eq!(st, 403);
        let (st, _) = get(
            p,
            "/api/scenario",
            &format!("127.0.0.1:{p}\r\nOrigin: http://evil.example"),
        );
        assert_eq!(st, 403);
        // A form post from another page is text/plain (no preflight): refused.
        let (st, body) = post_as(p, "/api/simulate", "Content-Type: text/plain\r\n", "{}");
        assert_eq!(st, 415, "{body}");
        let (st, _) = post_as(p, "/api/simulate", "", "{}");
        assert_eq!(st, 415);
        // The page itself.
        let (st, _) = post_as(
            p,
            "/api/analyze",
            &format!("{ok}Origin: http://127.0.0.1:{p}\r\nSec-Fetch-Site: same-origin\r\n"),
            "{}",
        );
        assert_eq!(st, 200);
    }

    #[test]
    fn a_scenario_with_a_plant_fmu_is_refused_at_start() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fmu.toml");
        let toml = paper_with("ts = 0.001\nduration = 1.0\n")
            + "[plant.fmu]\npath = \"x.fmu\"\ninput = \"u\"\noutput = \"y\"\n";
        std::fs::write(&path, toml).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_madrc"))
            .args(["tune", "--port", "0"])
            .arg(&path)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("[plant.fmu]") && err.contains("madrc simulate"),
            "{err}"
        );
    }
}
