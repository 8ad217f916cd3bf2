//! `madrc tune`: a local tuning page. A small HTTP server (tiny_http) on 127.0.0.1 serves one
//! page (its script and the vendored uPlot chart library are compiled into the binary) and a
//! JSON API that only translates to the library:
//!
//! - `GET /api/scenario`: the scenario the server was started with, as TOML, with the values and
//!   ranges of the page's controls;
//! - `POST /api/simulate`: a scenario (TOML text, or JSON `{"toml": TOML, "set": {NAME: value}}`
//!   where NAME is a `madrc sweep` parameter) run as `madrc simulate` runs it: the summary, the
//!   trajectory (at most 2000 points for the plots), the loop's poles and stable range of b, and
//!   the TOML that reproduces it;
//! - `POST /api/analyze`: the same scenario through `madrc analyze --json`.
//!
//! Safe by default: bound to loopback; a request whose Host is not the loopback address or
//! `localhost` with the server's port is refused (DNS rebinding); bodies are limited to
//! [`BODY_LIMIT`]; no file path is accepted from the page; a malformed request gets a 4xx and the
//! server goes on.

use crate::{load, print, Failure};
use madrc::scenario::{Model, Scenario};
use madrc::sweep::Param;
use std::io::Read;
use std::path::Path;
use tiny_http::{Header, Method, Request, Response, Server};

/// Largest request body [bytes].
pub(crate) const BODY_LIMIT: usize = 1 << 20;
/// Most trajectory points returned for the plots.
const PLOT_POINTS: usize = 2000;

const PAGE: &str = include_str!("../assets/web/index.html");
const APP: &str = include_str!("../assets/web/app.js");
const UPLOT_JS: &str = include_str!("../assets/web/uplot.iife.min.js");
const UPLOT_CSS: &str = include_str!("../assets/web/uplot.min.css");

type Reply = Response<std::io::Cursor<Vec<u8>>>;

fn reply(status: u16, content_type: &str, body: impl Into<Vec<u8>>) -> Reply {
    let mut r = Response::from_data(body.into()).with_status_code(status);
    for (k, v) in [
        ("Content-Type", content_type),
        ("Cache-Control", "no-store"),
        ("X-Content-Type-Options", "nosniff"),
    ] {
        if let Ok(h) = Header::from_bytes(k.as_bytes(), v.as_bytes()) {
            r.add_header(h);
        }
    }
    r
}

fn json(status: u16, v: &serde_json::Value) -> Reply {
    reply(status, "application/json", v.to_string())
}

fn error(status: u16, message: impl std::fmt::Display) -> Reply {
    json(status, &serde_json::json!({ "error": message.to_string() }))
}

/// The request's Host names this server on loopback.
fn host_ok(req: &Request, port: u16) -> Result<(), String> {
    let host = req
        .headers()
        .iter()
        .find(|h| h.field.equiv("Host"))
        .map(|h| h.value.as_str().to_string());
    let allowed = [
        format!("127.0.0.1:{port}"),
        format!("localhost:{port}"),
        format!("[::1]:{port}"),
    ];
    match host {
        Some(h) if allowed.iter().any(|a| a.eq_ignore_ascii_case(&h)) => Ok(()),
        Some(h) => Err(format!(
            "Host `{h}`: allowed {} (requests through another name are refused)",
            allowed.join(", ")
        )),
        None => Err("no Host header".into()),
    }
}

fn body(req: &mut Request) -> Result<String, Reply> {
    if req.body_length().is_some_and(|n| n > BODY_LIMIT) {
        return Err(error(413, format!("request body over {BODY_LIMIT} bytes")));
    }
    let mut buf = Vec::new();
    req.as_reader()
        .take(BODY_LIMIT as u64 + 1)
        .read_to_end(&mut buf)
        .map_err(|e| error(400, format!("cannot read the request body: {e}")))?;
    if buf.len() > BODY_LIMIT {
        return Err(error(413, format!("request body over {BODY_LIMIT} bytes")));
    }
    String::from_utf8(buf).map_err(|_| error(400, "the request body is not UTF-8"))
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

fn simulate(s: &Scenario, m: &Model) -> Reply {
    let steps = m.settings.steps() as usize;
    let stride = steps.div_ceil(PLOT_POINTS).max(1);
    let mut cols: [Vec<f64>; 5] = Default::default();
    let mut k = 0usize;
    let start = std::time::Instant::now();
    let res = m.run(|smp| {
        if k % stride == 0 || k + 1 == steps {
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
                madrc::artifacts::simulate_summary("the page's scenario", m, &outcome, wall);
            let [t, y, y_ref, e, u] = cols;
            json(
                200,
                &serde_json::json!({
                    "summary": summary,
                    "t": t, "y": y, "y_ref": y_ref, "e": e, "u": u,
                    "view": madrc::report::loop_view(m),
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
        madrc::controller::Observer::Bandwidth(w) => *w,
        // Published gains: the bandwidth whose (s + w0)^(n+1) has the same first coefficient.
        madrc::controller::Observer::Explicit(l) => l[0] / (c.order as f64 + 1.0),
    };
    let b = m.plant.b_nominal().abs();
    let dz = m.plant.dead_zone().map_or(0.0, |d| d.right);
    let mut v = vec![
        serde_json::json!({"name": "k0", "label": "K0", "unit": "V/m (eq. 31)", "value": c.k0, "min": c.k0 / 100.0, "max": c.k0 * 100.0, "log": true}),
        serde_json::json!({"name": "gamma", "label": "gamma", "unit": "rad/s (eq. 10)", "value": c.gamma, "min": c.gamma / 20.0, "max": c.gamma * 20.0, "log": true}),
        serde_json::json!({"name": "w0", "label": "w0", "unit": "rad/s (eq. 18; moving it replaces explicit gains)", "value": w0, "min": w0 / 20.0, "max": w0 * 20.0, "log": true}),
    ];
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
            let unit = madrc::valve_cylinder::ValveCylinderParams::unit(name).unwrap_or("-");
            v.push(serde_json::json!({"name": format!("valve_cylinder.{name}"), "label": label, "unit": unit, "value": value, "min": lo, "max": hi, "log": name == "spool_frequency"}));
        }
    } else {
        v.push(serde_json::json!({"name": "b", "label": "true b", "unit": "m/(s^n V)", "value": b, "min": b / 20.0, "max": b * 20.0, "log": true}));
        v.push(serde_json::json!({"name": "dead_zone", "label": "dead-zone half-width", "unit": "V", "value": dz, "min": 0.0, "max": 0.5, "log": false}));
    }
    if s.plant.a.is_some() {
        for (i, &a) in m.plant.a().iter().enumerate() {
            let mag = a.abs().max(1e-3);
            v.push(serde_json::json!({"name": format!("a{i}"), "label": format!("a{i}"), "unit": madrc::plant::a_unit(m.plant.a().len(), i), "value": a, "min": -mag * 5.0, "max": mag * 5.0, "log": false}));
        }
    }
    serde_json::json!({
        "toml": s.to_toml(),
        "controls": v,
        "a": m.plant.a(),
        "a_from_eha": s.plant.eha.is_some(),
    })
}

fn handle(req: &mut Request, base: &Scenario, port: u16) -> Reply {
    if let Err(e) = host_ok(req, port) {
        return error(403, e);
    }
    let path = req.url().split('?').next().unwrap_or("").to_string();
    match (req.method(), path.as_str()) {
        (Method::Get, "/") | (Method::Get, "/index.html") => {
            reply(200, "text/html; charset=utf-8", PAGE)
        }
        (Method::Get, "/app.js") => reply(200, "text/javascript; charset=utf-8", APP),
        (Method::Get, "/uplot.js") => reply(200, "text/javascript; charset=utf-8", UPLOT_JS),
        (Method::Get, "/uplot.css") => reply(200, "text/css; charset=utf-8", UPLOT_CSS),
        (Method::Get, "/api/scenario") => match base.build() {
            Ok(m) => json(200, &controls(base, &m)),
            Err(e) => error(400, e),
        },
        (Method::Post, "/api/simulate") | (Method::Post, "/api/analyze") => {
            let text = match body(req) {
                Ok(t) => t,
                Err(r) => return r,
            };
            let (s, m) = match scenario_of(&text, base) {
                Ok(x) => x,
                Err(r) => return r,
            };
            if path == "/api/simulate" {
                simulate(&s, &m)
            } else {
                let (r, _) = madrc::report::analyze(&s, &m);
                match madrc::artifacts::report_json(&r) {
                    Ok(js) => reply(200, "application/json", js),
                    Err(e) => error(500, e),
                }
            }
        }
        (_, "/" | "/index.html" | "/app.js" | "/uplot.js" | "/uplot.css" | "/api/scenario") => {
            error(405, "method not allowed: GET only")
        }
        (_, "/api/simulate" | "/api/analyze") => error(405, "method not allowed: POST only"),
        _ => error(404, format!("no page `{path}`")),
    }
}

pub(crate) fn run(path: Option<&Path>, port: u16) -> Result<(), Failure> {
    let (name, scenario, _model) = load(path)?;
    let server = Server::http(("127.0.0.1", port)).map_err(|e| {
        Failure::Input(anyhow::anyhow!(
            "--port {port}: cannot listen on 127.0.0.1:{port}: {e}"
        ))
    })?;
    let port = server
        .server_addr()
        .to_ip()
        .map(|a| a.port())
        .ok_or_else(|| Failure::Run(anyhow::anyhow!("the server has no IP address")))?;
    print(&format!(
        "madrc tune: {name} at http://127.0.0.1:{port}/ (loopback only; Ctrl-C stops)\n"
    ))
    .map_err(|e| Failure::Run(e.into()))?;
    for mut req in server.incoming_requests() {
        // A panic in one request must not stop the server: it becomes a 500.
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            handle(&mut req, &scenario, port)
        }))
        .unwrap_or_else(|_| error(500, "internal error in madrc (a panic, caught)"));
        let _ = req.respond(r);
    }
    Ok(())
}
