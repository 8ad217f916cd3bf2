// The tuning page: controls -> POST /api/simulate -> plots, poles, stable range of b, metrics.
// A bad value shows the library's message beside its control and keeps the last good plot.
"use strict";

const state = { base: null, set: {}, last: null, pending: null, busy: false, updates: 0 };
const plots = {};

function fmt(x) {
  if (x === null || x === undefined || !isFinite(x)) return String(x);
  return Number(x).toPrecision(6);
}

function makePlot(id, title, series, unit) {
  const el = document.getElementById(id);
  const opts = {
    title, width: Math.max(500, el.parentElement.clientWidth - 20), height: 200,
    scales: { x: { time: false } },
    axes: [{ label: "t [s]" }, { label: unit }],
    series: [{ label: "t [s]" }].concat(series),
  };
  const empty = [[0]].concat(series.map(() => [0]));
  plots[id] = new uPlot(opts, empty, el);
}

function sliderToValue(c, s) {
  const f = Number(s) / 1000;
  return c.log ? c.min * Math.pow(c.max / c.min, f) : c.min + f * (c.max - c.min);
}

function valueToSlider(c, v) {
  const f = c.log ? Math.log(v / c.min) / Math.log(c.max / c.min) : (v - c.min) / (c.max - c.min);
  return Math.round(Math.min(1, Math.max(0, f)) * 1000);
}

function buildControls(controls) {
  const box = document.getElementById("controls");
  for (const c of controls) {
    const d = document.createElement("div");
    d.className = "ctl";
    d.innerHTML = `<label for="n-${c.name}">${c.label} <span class="unit">[${c.unit}]</span></label>` +
      `<input type="range" id="s-${c.name}" min="0" max="1000" value="${valueToSlider(c, c.value)}">` +
      `<input type="number" id="n-${c.name}" step="any" value="${fmt(c.value)}">` +
      `<span class="err" id="err-${c.name}"></span>`;
    box.appendChild(d);
    const s = d.querySelector("input[type=range]");
    const n = d.querySelector("input[type=number]");
    s.addEventListener("input", () => {
      const v = sliderToValue(c, s.value);
      n.value = fmt(v);
      change(c.name, v);
    });
    n.addEventListener("change", () => {
      const v = Number(n.value);
      s.value = valueToSlider(c, v);
      change(c.name, v);
    });
  }
}

function change(name, value) {
  state.t_input = performance.now();
  state.set[name] = value;
  state.pending = name;
  if (!state.busy) send();
}

async function send() {
  const name = state.pending;
  state.pending = null;
  state.busy = true;
  const body = JSON.stringify({ toml: state.base, set: state.set });
  try {
    const r = await fetch("/api/simulate", { method: "POST", body, headers: { "Content-Type": "application/json" } });
    const js = await r.json();
    for (const el of document.querySelectorAll(".err")) el.textContent = "";
    if (!r.ok) {
      const where = document.getElementById("err-" + name) || document.getElementById("status");
      where.textContent = js.error;
      document.getElementById("status").textContent = "last good plot kept";
    } else {
      state.last = js;
      draw(js);
    }
  } catch (e) {
    document.getElementById("status").textContent = "request failed: " + e;
  }
  state.busy = false;
  if (state.pending !== null) send();
}

function drawPoles(id, poles, unitCircle) {
  const cv = document.getElementById(id);
  const g = cv.getContext("2d");
  const w = cv.width, h = cv.height;
  g.clearRect(0, 0, w, h);
  let r = unitCircle ? 1.1 : 1e-9;
  for (const [re, im] of poles) r = Math.max(r, Math.abs(re) * 1.1, Math.abs(im) * 1.1);
  const sx = (x) => w / 2 + (x / r) * (w / 2), sy = (y) => h / 2 - (y / r) * (h / 2);
  g.strokeStyle = "#bbb";
  g.beginPath(); g.moveTo(0, h / 2); g.lineTo(w, h / 2); g.moveTo(w / 2, 0); g.lineTo(w / 2, h); g.stroke();
  if (unitCircle) {
    g.strokeStyle = "#555";
    g.beginPath(); g.arc(sx(0), sy(0), w / 2 / r, 0, 2 * Math.PI); g.stroke();
  }
  g.strokeStyle = "#1f77b4";
  for (const [re, im] of poles) {
    const x = sx(re), y = sy(im);
    g.beginPath(); g.moveTo(x - 4, y - 4); g.lineTo(x + 4, y + 4); g.moveTo(x - 4, y + 4); g.lineTo(x + 4, y - 4); g.stroke();
  }
  g.fillStyle = "#333";
  g.fillText(`scale ${fmt(r)}`, 4, 12);
}

function draw(js) {
  plots["plot-y"].setData([js.t, js.y_ref.map((v) => v * 1e3), js.y.map((v) => v * 1e3)]);
  plots["plot-e"].setData([js.t, js.e.map((v) => v * 1e6)]);
  plots["plot-u"].setData([js.t, js.u]);
  const s = js.summary;
  const rows = [
    ["rms_error [m]", s.rms_error], ["max_abs_error [m]", s.max_abs_error],
    ["rms_error_second_half [m]", s.rms_error_second_half], ["max_abs_u [V]", s.max_abs_u],
    ["total_variation_u [V]", s.total_variation_u], ["simulation [s]", s.wall_time_s],
  ];
  document.getElementById("metrics").innerHTML = rows
    .map(([k, v]) => `<tr><td>${k}</td><td class="v" id="m-${k.split(" ")[0]}">${fmt(v)}</td></tr>`).join("");
  const v = js.view;
  drawPoles("zplane", v.closed_loop_poles_sampled, true);
  drawPoles("splane", v.observer_poles, false);
  const bar = document.getElementById("bar"), st = document.getElementById("stable"), mk = document.getElementById("mark");
  const rg = v.stable_b_range_sampled;
  const bmax = Math.max(Math.abs(v.b) * 2, rg ? Math.abs(rg[1]) * 1.2 : 0, 1e-9);
  const px = (b) => (Math.abs(b) / bmax) * bar.clientWidth;
  if (rg) { st.style.left = px(Math.min(Math.abs(rg[0]), Math.abs(rg[1]))) + "px"; st.style.width = Math.abs(px(rg[1]) - px(rg[0])) + "px"; }
  else { st.style.width = "0px"; }
  mk.style.left = px(v.b) + "px";
  document.getElementById("range").textContent = rg
    ? `stable for b in [${fmt(rg[0])}, ${fmt(rg[1])}]; b = ${fmt(v.b)} (${v.stable_sampled ? "stable" : "UNSTABLE"}, max |z| = ${fmt(v.max_abs_sampled)})`
    : `no stable b near ${fmt(v.b)} (max |z| = ${fmt(v.max_abs_sampled)})`;
  state.updates += 1;
  const status = document.getElementById("status");
  status.dataset.updates = String(state.updates);
  if (state.t_input !== undefined) status.dataset.latency = String(Math.round(performance.now() - state.t_input));
  status.textContent = `updated (${state.updates}); rms_error ${fmt(s.rms_error)} m`;
}

async function main() {
  const r = await fetch("/api/scenario");
  const js = await r.json();
  state.base = js.toml;
  buildControls(js.controls);
  document.getElementById("anote").textContent = js.a_from_eha
    ? `a = [${js.a.map(fmt).join(", ")}] follows from [plant.eha]; b scales its valve gain.`
    : "";
  makePlot("plot-y", "y and y* (eq. 57)", [{ label: "y* [mm]", stroke: "#333", dash: [6, 4] }, { label: "y [mm]", stroke: "#1f77b4" }], "mm");
  makePlot("plot-e", "tracking error e = y - y*", [{ label: "e [um]", stroke: "#d62728" }], "um");
  makePlot("plot-u", "valve command u", [{ label: "u [V]", stroke: "#2ca02c" }], "V");
  document.getElementById("download").addEventListener("click", () => {
    const text = state.last ? state.last.toml : state.base;
    const a = document.createElement("a");
    a.href = URL.createObjectURL(new Blob([text], { type: "application/toml" }));
    a.download = "madrc-tuned.toml";
    a.click();
  });
  document.getElementById("certify").addEventListener("click", certify);
  state.pending = "status";
  send();
}

// The current gains proven (or refuted) over the scenario's whole box: POST /api/certify.
async function certify() {
  const out = document.getElementById("certified");
  out.dataset.verdict = "";
  out.textContent = "certifying...";
  const body = JSON.stringify({ toml: state.base, set: state.set });
  try {
    const r = await fetch("/api/certify", { method: "POST", body, headers: { "Content-Type": "application/json" } });
    const js = await r.json();
    if (!r.ok) {
      out.textContent = js.error;
      out.dataset.verdict = "error";
      return;
    }
    out.dataset.verdict = js.verdict;
    if (js.verdict === "certified") {
      out.textContent = `CERTIFIED: every sampled-loop pole |z| < ${js.worst_radius_bound.toPrecision(6)} for every plant of the box (${js.boxes} sub-boxes proven)`;
    } else if (js.verdict === "counterexample") {
      const c = js.counterexample;
      out.textContent = `UNSTABLE in the box: a = [${c.a.map(fmt).join(", ")}], b = ${fmt(c.b)} gives |z| = ${c.spectral_radius.toPrecision(6)}`;
    } else {
      out.textContent = `undecided: ${(100 * js.certified_fraction).toFixed(2)} % of the box proven before the budget ran out`;
    }
  } catch (e) {
    out.textContent = "request failed: " + e;
  }
}

main();
