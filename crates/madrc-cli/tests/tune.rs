//! `madrc tune`'s API over real HTTP: the summary of `/api/simulate` equals `madrc simulate` of
//! the TOML it returns; malformed, oversized and foreign-Host requests get 4xx and the server
//! keeps serving.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};

struct Server {
    child: Child,
    port: u16,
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
        .stderr(Stdio::inherit())
        .spawn()
        .expect("madrc tune starts");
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
    Server { child, port }
}

/// One raw HTTP/1.0 request (HTTP/1.0: the reply is not chunked); returns (status, body).
fn request(port: u16, raw: &[u8]) -> (u16, String) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).expect("connects");
    s.write_all(raw).expect("writes");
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
