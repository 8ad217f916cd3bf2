//! `madrc tune`: a local tuning page. A small HTTP server of its own ([`http`], [`server`]) on 127.0.0.1 serves one
//! page (its script and the vendored uPlot chart library are compiled into the binary) and a
//! JSON API that only translates to the library:
//!
//! - `GET /api/scenario`: the scenario the server was started with, as TOML, with the values and
//!   ranges of the page's controls;
//! - `POST /api/simulate`: a scenario (TOML text, or JSON `{"toml": TOML, "set": {NAME: value}}`
//!   where NAME is a `madrc sweep` parameter) run as `madrc simulate` runs it: the summary, the
//!   trajectory (at most 2000 points for the plots), the loop's poles and stable range of b, and
//!   the TOML that reproduces it;
//! - `POST /api/analyze`: the same scenario through `madrc analyze --json`;
//! - `POST /api/certify`: the same scenario through `madrc certify --json` (robust stability
//!   proven over its `[uncertainty]` box, a budget of [`CERTIFY_BOXES`] sub-boxes, no margin).
//!
//! Safe by default (docs/RELIABILITY.md, "The tuning server"):
//! - bound to loopback; a request whose Host is not the loopback address or `localhost` with the
//!   server's port is refused (DNS rebinding), and so is an API request whose `Origin` is not the
//!   page's own or whose `Sec-Fetch-Site` is `cross-site` / `same-site` (another page the user
//!   visits), or whose body is not `application/json` or `application/toml`;
//! - a request head of at most 16 KiB and a body of at most [`BODY_LIMIT`], both read in 8 KiB
//!   chunks within [`REQUEST_TIME`] of the connection (a client's `Content-Length` is never an
//!   allocation size);
//! - a bounded pool: [`WORKERS`] connections served at once and [`QUEUE`] waiting, at most one
//!   simulation or analysis per core; past these, 503 at once;
//! - a work budget: a scenario of more than [`WORK_LIMIT`] sample-substeps or [`SAMPLE_LIMIT`]
//!   samples is refused (413) before it runs; a run is stopped at its time limit (`--time-limit`,
//!   default [`WORK_TIME`]) and within 50 ms of its client closing the connection;
//! - no file path accepted from the page; a malformed request gets a 4xx and the server goes on.

mod http;
mod server;

use crate::{load, print, Failure};
use http::{Limits, Request, Response};
use madrc::scenario::{Model, Scenario};
use madrc::study::sweep::Param;
use server::{error, Stop, Watch};
use std::path::Path;
use std::time::Duration;

/// Sub-boxes a page's certification may examine.
pub(crate) const CERTIFY_BOXES: usize = 50_000;

/// Largest request body [bytes].
pub(crate) const BODY_LIMIT: usize = 1 << 20;
/// Largest request head (request line and headers) [bytes].
const HEAD_LIMIT: usize = 16 << 10;
/// Time for a whole request to arrive [s].
const REQUEST_TIME: Duration = Duration::from_secs(10);
/// Connections served at once.
const WORKERS: usize = 8;
/// Connections waiting for a worker.
const QUEUE: usize = 32;
/// Most samples x substeps (a tolerance-controlled or adaptive integrator counts one substep) a
/// request may run: 330 times the paper scenario's 60 000 x 1, far above what the page's
/// controls (gains, b, dead-zone, a_i, the valve-cylinder's physics) can make of a scenario.
pub(crate) const WORK_LIMIT: u64 = 20_000_000;
/// Most controller samples a request may run (the page's plots: 2000 points).
pub(crate) const SAMPLE_LIMIT: u64 = 2_000_000;
/// Default wall-clock limit of one request's work [s].
pub(crate) const WORK_TIME: f64 = 30.0;
/// Most trajectory points returned for the plots.
const PLOT_POINTS: usize = 2000;

const PAGE: &str = include_str!("../../assets/web/index.html");
const APP: &str = include_str!("../../assets/web/app.js");
const UPLOT_JS: &str = include_str!("../../assets/web/uplot.iife.min.js");
const UPLOT_CSS: &str = include_str!("../../assets/web/uplot.min.css");

type Reply = Response;

fn reply(status: u16, content_type: &'static str, body: impl Into<Vec<u8>>) -> Reply {
    Response {
        status,
        content_type,
        body: body.into(),
    }
}

fn json(status: u16, v: &serde_json::Value) -> Reply {
    reply(status, "application/json", v.to_string())
}

/// The origins of the page: the loopback address and `localhost` with the server's port.
fn origins(port: u16) -> [String; 3] {
    [
        format!("127.0.0.1:{port}"),
        format!("localhost:{port}"),
        format!("[::1]:{port}"),
    ]
}

/// The request's Host names this server on loopback.
fn host_ok(req: &Request, port: u16) -> Result<(), String> {
    let allowed = origins(port);
    match req.header("Host") {
        Some(h) if allowed.iter().any(|a| a.eq_ignore_ascii_case(h)) => Ok(()),
        Some(h) => Err(format!(
            "Host `{}`: allowed {} (requests through another name are refused)",
            http::clip(h),
            allowed.join(", ")
        )),
        None => Err("no Host header".into()),
    }
}

/// An API request comes from the page itself: its `Origin`, when sent, is the page's, and its
/// `Sec-Fetch-Site`, when sent, is `same-origin` or `none` (typed by the user, a script, curl).
fn origin_ok(req: &Request, port: u16) -> Result<(), String> {
    if let Some(o) = req.header("Origin") {
        let allowed = origins(port).map(|h| format!("http://{h}"));
        if !allowed.iter().any(|a| a.eq_ignore_ascii_case(o)) {
            return Err(format!(
                "Origin `{}`: allowed {} (the API answers the tuning page only)",
                http::clip(o),
                allowed.join(", ")
            ));
        }
    }
    match req.header("Sec-Fetch-Site") {
        None | Some("same-origin") | Some("none") => Ok(()),
        Some(v) => Err(format!(
            "Sec-Fetch-Site `{}`: allowed same-origin or none (the API answers the tuning page only)",
            http::clip(v)
        )),
    }
}

/// The body's media type is one the API reads: `application/json` or `application/toml`
/// (parameters such as `charset=utf-8` allowed). Browsers send other pages' cross-site forms as
/// `text/plain`, `application/x-www-form-urlencoded` or `multipart/form-data` without a preflight.
fn content_type_ok(req: &Request) -> Result<(), String> {
    let t = req.header("Content-Type").unwrap_or("");
    let media = t.split(';').next().unwrap_or("").trim();
    if media.eq_ignore_ascii_case("application/json")
        || media.eq_ignore_ascii_case("application/toml")
    {
        Ok(())
    } else {
        Err(format!(
            "Content-Type `{}`: allowed application/json or application/toml",
            http::clip(t)
        ))
    }
}

fn body(req: &Request) -> Result<&str, Reply> {
    std::str::from_utf8(&req.body).map_err(|_| error(400, "the request body is not UTF-8"))
}

/// The work a run costs: samples x substeps (one for the integrators that choose their own).
fn work(m: &Model) -> (u64, u64) {
    use madrc::solve::integrate::Method;
    let samples = m.settings.steps();
    let substeps = match m.settings.method {
        Method::Rk4 { substeps } | Method::Etd2 { substeps } | Method::Etd3 { substeps } => {
            substeps as u64
        }
        _ => 1,
    };
    (samples, samples.saturating_mul(substeps))
}

/// Refuses a scenario over the work budget before it runs (413, naming the fields).
fn within_budget(m: &Model) -> Result<(), Reply> {
    let (samples, work) = work(m);
    if samples > SAMPLE_LIMIT {
        return Err(error(
            413,
            format!(
                "simulation.duration / simulation.ts = {samples} samples: the tuning page runs at most {SAMPLE_LIMIT} (use `madrc simulate` for longer runs)"
            ),
        ));
    }
    if work > WORK_LIMIT {
        return Err(error(
            413,
            format!(
                "{samples} samples x simulation.substeps = {work} substeps: the tuning page runs at most {WORK_LIMIT} (use `madrc simulate` for heavier runs)"
            ),
        ));
    }
    Ok(())
}

/// The scenario a request names: TOML text, or `{"toml": .., "set": {..}}` / `{"set": {..}}`
/// on the server's scenario.
fn scenario_of(text: &str, base: &Scenario) -> Result<(Scenario, Model), Reply> {
    let trimmed = text.trim_start();
    let s = if trimmed.starts_with('{') {
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| error(400, format!("request JSON: {e}")))?;
        let mut s = match v.get("toml") {
            Some(serde_json::Value::String(t)) => {
                Scenario::from_toml(t, "the page's scenario").map_err(|e| error(400, e))?
            }
            Some(_) => return Err(error(400, "request JSON: `toml` must be a string")),
            None => base.clone(),
        };
        if let Some(set) = v.get("set") {
            let set = set
                .as_object()
                .ok_or_else(|| error(400, "request JSON: `set` must be an object"))?;
            for (name, value) in set {
                let x = value
                    .as_f64()
                    .ok_or_else(|| error(400, format!("`{name}` = {value}: allowed a number")))?;
                if !x.is_finite() {
                    return Err(error(
                        400,
                        format!("`{name}` = {x}: allowed a finite number"),
                    ));
                }
                let p = Param {
                    name: name.clone(),
                    values: vec![x],
                    log: false,
                };
                p.apply(&mut s, x)
                    .map_err(|e| error(400, e.replace("--param ", "")))?;
            }
        }
        s
    } else {
        Scenario::from_toml(text, "the page's scenario").map_err(|e| error(400, e))?
    };
    // The page accepts no file paths.
    if s.plant.fmu.is_some() {
        return Err(error(
            400,
            "[plant.fmu]: the tuning page accepts no file paths",
        ));
    }
    let m = s
        .build()
        .map_err(|e| error(400, format!("the page's scenario: {e}")))?;
    Ok((s, m))
}

/// The page's scenario certified over its box: `madrc certify --json`'s report.
fn certify(s: &Scenario, m: &Model, stop: &std::sync::atomic::AtomicBool) -> Reply {
    use madrc::study::certification;
    let p = match certification::problem(s, m) {
        Ok(p) => p,
        Err(r) => return error(400, format!("{}: {}", r.section, r.message)),
    };
    let opts = madrc::certify::Options {
        max_boxes: CERTIFY_BOXES,
        ..Default::default()
    };
    match certification::certify_until(&p, &opts, stop) {
        Ok((o, cert)) => {
            let margin = certification::Margin {
                lower: if o.verdict == madrc::certify::Verdict::Certified {
                    1.0
                } else {
                    0.0
                },
                upper: None,
                cap: 1.0,
            };
            match serde_json::to_value(certification::report(&p, &o, &cert, margin)) {
                Ok(v) => json(200, &v),
                Err(e) => error(500, e.to_string()),
            }
        }
        Err(e) => error(400, e),
    }
}

fn simulate(s: &Scenario, m: &Model, stop: &std::sync::atomic::AtomicBool) -> Reply {
    let steps = m.settings.steps() as usize;
    let stride = steps.div_ceil(PLOT_POINTS).max(1);
    let mut cols: [Vec<f64>; 5] = Default::default();
    let mut k = 0usize;
    let start = std::time::Instant::now();
    let res = m.run_stoppable(stop, |smp| {
        if k.is_multiple_of(stride) || k + 1 == steps {
            for (c, v) in cols.iter_mut().zip([smp.t, smp.y, smp.y_ref, smp.e, smp.u]) {
                c.push(v);
            }
        }
        k += 1;
    });
    let wall = start.elapsed().as_secs_f64();
    match res {
        Ok(outcome) => {
            let summary =
                madrc::io::artifacts::simulate_summary("the page's scenario", m, &outcome, wall);
            let [t, y, y_ref, e, u] = cols;
            json(
                200,
                &serde_json::json!({
                    "summary": summary,
                    "t": t, "y": y, "y_ref": y_ref, "e": e, "u": u,
                    "view": madrc::io::report::loop_view(m),
                    "toml": s.to_toml(),
                }),
            )
        }
        Err(e) => error(422, e),
    }
}

/// The controls' start values and ranges for the page.
fn controls(s: &Scenario, m: &Model) -> serde_json::Value {
    let c = &m.controller;
    let w0 = match &c.observer {
        madrc::control::controller::Observer::Bandwidth(w) => *w,
        // Published gains: the bandwidth whose (s + w0)^(n+1) has the same first coefficient.
        madrc::control::controller::Observer::Explicit(l) => l[0] / (c.order as f64 + 1.0),
    };
    let b = m.plant.b_nominal().abs();
    let dz = m.plant.dead_zone().map_or(0.0, |d| d.right);
    // One slider per gain of the scenario's family, a decade or more either side.
    let gain = |name: &str, label: &str, unit: &str, value: f64, span: f64| {
        let (lo, hi) = (value / span, value * span);
        serde_json::json!({"name": name, "label": label, "unit": unit, "value": value,
            "min": lo.min(hi), "max": lo.max(hi), "log": value > 0.0})
    };
    let mut v = match &m.design {
        None => vec![
            gain("k0", "K0", "V/m (eq. 31)", c.k0, 100.0),
            gain("gamma", "gamma", "rad/s (eq. 10)", c.gamma, 20.0),
            gain(
                "w0",
                "w0",
                "rad/s (eq. 18; moving it replaces explicit gains)",
                w0,
                20.0,
            ),
        ],
        Some(d) => d
            .family
            .gain_names()
            .iter()
            .zip(&d.gains)
            .zip(match d.family {
                madrc::control::family::Family::Pid => ["kp", "ki", "kd", "n"].as_slice(),
                _ => ["wc", "wo", "b0"].as_slice(),
            })
            .map(|((label, value), name)| {
                let value = if *name == "b0" {
                    value * m.plant.b_nominal().signum()
                } else {
                    *value
                };
                // A zero gain (a PI's kd) gets a range from zero.
                if value == 0.0 {
                    serde_json::json!({"name": name, "label": label, "unit": "", "value": 0.0,
                        "min": 0.0, "max": 1.0, "log": false})
                } else {
                    gain(name, label, "", value, 20.0)
                }
            })
            .collect(),
    };
    if let Some(vc) = &s.plant.valve_cylinder {
        // The valve-cylinder's physical fields in place of eq. (1)'s b and dead-zone.
        for (name, label, value, lo, hi) in [
            (
                "supply_pressure",
                "supply pressure",
                vc.supply_pressure,
                1e6,
                3e7,
            ),
            (
                "spool_frequency",
                "valve bandwidth w_v",
                vc.spool_frequency,
                50.0,
                1e4,
            ),
            (
                "coulomb_friction",
                "Coulomb friction",
                vc.coulomb_friction,
                0.0,
                5000.0,
            ),
            ("load_force", "load force", vc.load_force, -3e4, 3e4),
        ] {
            let unit = madrc::model::valve_cylinder::ValveCylinderParams::unit(name).unwrap_or("-");
            v.push(serde_json::json!({"name": format!("valve_cylinder.{name}"), "label": label, "unit": unit, "value": value, "min": lo, "max": hi, "log": name == "spool_frequency"}));
        }
    } else {
        v.push(serde_json::json!({"name": "b", "label": "true b", "unit": "m/(s^n V)", "value": b, "min": b / 20.0, "max": b * 20.0, "log": true}));
        v.push(serde_json::json!({"name": "dead_zone", "label": "dead-zone half-width", "unit": "V", "value": dz, "min": 0.0, "max": 0.5, "log": false}));
    }
    if s.plant.a.is_some() {
        for (i, &a) in m.plant.a().iter().enumerate() {
            let mag = a.abs().max(1e-3);
            v.push(serde_json::json!({"name": format!("a{i}"), "label": format!("a{i}"), "unit": madrc::model::plant::a_unit(m.plant.a().len(), i), "value": a, "min": -mag * 5.0, "max": mag * 5.0, "log": false}));
        }
    }
    serde_json::json!({
        "toml": s.to_toml(),
        "controls": v,
        "a": m.plant.a(),
        "a_from_eha": s.plant.eha.is_some(),
    })
}

/// Logs a line on stderr: the server's only output after its address.
fn log(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "madrc tune: {line}");
}

fn handle(req: &Request, watch: &Watch, base: &Scenario, port: u16) -> Reply {
    if let Err(e) = host_ok(req, port) {
        return error(403, e);
    }
    let path = req.path.as_str();
    let api = path.starts_with("/api/");
    if api {
        if let Err(e) = origin_ok(req, port) {
            return error(403, e);
        }
    }
    match (req.method.as_str(), path) {
        ("GET", "/") | ("GET", "/index.html") => reply(200, "text/html; charset=utf-8", PAGE),
        ("GET", "/app.js") => reply(200, "text/javascript; charset=utf-8", APP),
        ("GET", "/uplot.js") => reply(200, "text/javascript; charset=utf-8", UPLOT_JS),
        ("GET", "/uplot.css") => reply(200, "text/css; charset=utf-8", UPLOT_CSS),
        ("GET", "/api/scenario") => match base.build() {
            Ok(m) => json(200, &controls(base, &m)),
            Err(e) => error(400, e),
        },
        ("POST", "/api/simulate") | ("POST", "/api/analyze") | ("POST", "/api/certify") => {
            if let Err(e) = content_type_ok(req) {
                return error(415, e);
            }
            let text = match body(req) {
                Ok(t) => t,
                Err(r) => return r,
            };
            let (s, m) = match scenario_of(text, base) {
                Ok(x) => x,
                Err(r) => return r,
            };
            if let Err(r) = within_budget(&m) {
                return r;
            }
            let Some(_slot) = watch.slot() else {
                return error(
                    503,
                    format!(
                        "busy: {} simulations are running (one per core); try again",
                        watch.compute()
                    ),
                );
            };
            let started = std::time::Instant::now();
            let (r, stopped) = watch.run(|stop| {
                if path == "/api/simulate" {
                    simulate(&s, &m, stop)
                } else if path == "/api/certify" {
                    certify(&s, &m, stop)
                } else {
                    match madrc::io::artifacts::analysis_json(&s, &m) {
                        Ok((js, _)) => reply(200, "application/json", js),
                        Err(e) => error(400, e),
                    }
                }
            });
            let secs = started.elapsed().as_secs_f64();
            match stopped {
                None => r,
                Some(Stop::ClientLeft) => {
                    log(&format!(
                        "POST {path} stopped after {secs:.3} s: the client left"
                    ));
                    r
                }
                Some(Stop::TimeLimit) => {
                    let limit = watch.work_time().as_secs_f64();
                    log(&format!(
                        "POST {path} stopped after {secs:.3} s: over the time limit of {limit} s"
                    ));
                    error(
                        503,
                        format!(
                            "the run was stopped at the server's time limit of {limit} s (madrc tune --time-limit)"
                        ),
                    )
                }
            }
        }
        (_, "/" | "/index.html" | "/app.js" | "/uplot.js" | "/uplot.css" | "/api/scenario") => {
            error(405, "method not allowed: GET only")
        }
        (_, "/api/simulate" | "/api/analyze" | "/api/certify") => {
            error(405, "method not allowed: POST only")
        }
        _ => error(404, format!("no page `{}`", http::clip(path))),
    }
}

pub(crate) fn run(path: Option<&Path>, port: u16, time_limit: f64) -> Result<(), Failure> {
    // Refused before the scenario is built (which would open the FMU).
    let fmu = path.and_then(|p| {
        let text = std::fs::read_to_string(p).ok()?;
        let s = Scenario::from_toml(&text, "").ok()?;
        s.plant.fmu.is_some().then(|| p.display().to_string())
    });
    if let Some(name) = fmu {
        return Err(Failure::Input(anyhow::anyhow!(
            "{name}: [plant.fmu]: the tuning page runs scenarios without files (its requests name no paths); tune a scenario with an eq. (1), physical or valve-cylinder plant, or run this one with `madrc simulate`"
        )));
    }
    let (name, scenario, _model) = load(path)?;
    if !(time_limit.is_finite() && (0.01..=86_400.0).contains(&time_limit)) {
        return Err(Failure::Input(anyhow::anyhow!(
            "--time-limit {time_limit}: allowed 0.01 to 86400 s"
        )));
    }
    let listener = std::net::TcpListener::bind(("127.0.0.1", port)).map_err(|e| {
        Failure::Input(anyhow::anyhow!(
            "--port {port}: cannot listen on 127.0.0.1:{port}: {e}"
        ))
    })?;
    let port = listener
        .local_addr()
        .map(|a| a.port())
        .map_err(|e| Failure::Run(anyhow::anyhow!("the server has no address: {e}")))?;
    print(&format!(
        "madrc tune: {name} at http://127.0.0.1:{port}/ (loopback only; Ctrl-C stops)\n"
    ))
    .map_err(|e| Failure::Run(e.into()))?;
    let cfg = server::Config {
        workers: WORKERS,
        queue: QUEUE,
        compute: std::thread::available_parallelism().map_or(1, |n| n.get()),
        limits: Limits {
            head: HEAD_LIMIT,
            body: BODY_LIMIT,
            deadline: REQUEST_TIME,
        },
        work_time: Duration::from_secs_f64(time_limit),
    };
    server::serve(listener, cfg, move |req, watch| {
        handle(req, watch, &scenario, port)
    });
    Ok(())
}
