// The gyrodrift bench page: a form and a raw JSON editor for a prediction request, Run (with a
// progress indicator after one second and Cancel), uPlot charts, the interval table, CSV / PNG
// downloads, history CSV upload. Everything it loads comes from this service.
"use strict";

(function () {
  const SEED = JSON.parse(document.getElementById("seed_scenario").textContent);
  const RATE = { "rad/s": 1.0, "deg/h": (180.0 * 3600.0) / Math.PI };
  const ANGLE = { rad: 1.0, deg: 180.0 / Math.PI, arcmin: (180.0 * 60.0) / Math.PI, arcsec: (180.0 * 3600.0) / Math.PI };
  const G = 9.80665;
  const MAX_POINTS = 4000; // per series drawn (min/max per bucket beyond)
  const MAX_TABLE_ROWS = 500;

  const $ = (id) => document.getElementById(id);
  const form = $("form");
  const field = (name) => form.querySelector(`[name="${name}"]`);
  let jsonEdited = false;
  let history = null; // {id, samples, t_start_s, t_end_s, unit}
  let running = null; // AbortController of the run in flight
  let last = null; // {doc, ref, request}
  const charts = [];

  // ---------- form <-> request ----------

  function num(text) {
    const t = String(text).trim();
    if (t === "") return undefined;
    const v = Number(t);
    return Number.isFinite(v) ? v : t; // a non-number is sent as written: the API says what is wrong
  }

  function fmt(v) {
    return Number.isFinite(v) ? String(Number(v.toPrecision(12))) : "";
  }

  function termRow(powers, coefficients) {
    const tr = document.createElement("tr");
    const k = $("terms").tBodies[0].rows.length;
    tr.dataset.loc = `drift.terms.${k}`;
    const cells = [];
    powers.forEach((p, j) => cells.push(`<td data-loc="drift.terms.${k}.powers.${j}"><input class="power" value="${p}" inputmode="numeric"></td>`));
    coefficients.forEach((c, j) => cells.push(`<td data-loc="drift.terms.${k}.coefficients.${j}"><input class="coef" value="${fmt(c)}" inputmode="decimal"></td>`));
    cells.push('<td><button type="button" class="remove" title="remove this term">&times;</button></td>');
    tr.innerHTML = cells.join("");
    tr.querySelector(".remove").addEventListener("click", () => { tr.remove(); renumberTerms(); formChanged(); });
    $("terms").tBodies[0].appendChild(tr);
  }

  function renumberTerms() {
    [...$("terms").tBodies[0].rows].forEach((tr, k) => {
      tr.dataset.loc = `drift.terms.${k}`;
      [...tr.cells].forEach((td, i) => {
        if (i < 3) td.dataset.loc = `drift.terms.${k}.powers.${i}`;
        else if (i < 6) td.dataset.loc = `drift.terms.${k}.coefficients.${i - 3}`;
      });
    });
  }

  // The request's drift coefficients shown in the form's units (deg/h per g by default).
  function loadForm(req) {
    const set = (name, v) => { field(name).value = v === undefined || v === null ? "" : v; };
    set("site.latitude_deg", req.site?.latitude_deg);
    set("site.height_m", req.site?.height_m ?? 0);
    set("attitude.yaw_deg", req.attitude?.yaw_deg ?? 0);
    set("attitude.pitch_deg", req.attitude?.pitch_deg ?? 0);
    set("attitude.roll_deg", req.attitude?.roll_deg ?? 0);
    const drift = req.drift || { terms: [] };
    const fromRate = RATE[drift.rate_unit || "rad/s"];
    const fromAccel = (drift.acceleration_unit || "m/s^2") === "g" ? G : 1.0;
    const toRate = RATE[field("drift.rate_unit").value];
    const toAccel = field("drift.acceleration_unit").value === "g" ? G : 1.0;
    $("terms").tBodies[0].innerHTML = "";
    for (const term of drift.terms || []) {
      const order = term.powers.reduce((a, b) => a + b, 0);
      const scale = (toRate / fromRate) * Math.pow(toAccel / fromAccel, order);
      termRow(term.powers, term.coefficients.map((c) => c * scale));
    }
    set("output.t_end_s", req.output?.t_end_s);
    set("output.step_s", req.output?.step_s);
    set("method", req.method || "auto");
    set("tolerance", req.tolerance ?? 0.01);
    field("compare").checked = !!req.compare;
    if (req.acceleration?.history_id) {
      field("acceleration.interpolation").value = req.acceleration.interpolation || "linear";
    }
  }

  function formRequest() {
    const terms = [...$("terms").tBodies[0].rows].map((tr) => ({
      powers: [...tr.querySelectorAll(".power")].map((i) => num(i.value)),
      coefficients: [...tr.querySelectorAll(".coef")].map((i) => num(i.value)),
    }));
    const req = {
      site: { latitude_deg: num(field("site.latitude_deg").value), height_m: num(field("site.height_m").value) ?? 0 },
      attitude: {
        yaw_deg: num(field("attitude.yaw_deg").value) ?? 0,
        pitch_deg: num(field("attitude.pitch_deg").value) ?? 0,
        roll_deg: num(field("attitude.roll_deg").value) ?? 0,
      },
      drift: { rate_unit: field("drift.rate_unit").value, acceleration_unit: field("drift.acceleration_unit").value, terms },
      output: { t_end_s: num(field("output.t_end_s").value), step_s: num(field("output.step_s").value) },
      method: field("method").value,
      tolerance: num(field("tolerance").value),
      compare: field("compare").checked,
    };
    if (form.querySelector('[name="accel_mode"]:checked').value === "history" && history) {
      req.acceleration = { history_id: history.id, interpolation: field("acceleration.interpolation").value };
    }
    return req;
  }

  function formChanged() {
    jsonEdited = false;
    $("json_editor").value = JSON.stringify(formRequest(), null, 2);
    $("json_state").textContent = "";
  }

  // ---------- errors next to their fields ----------

  function clearErrors() {
    form.querySelectorAll(".field-error").forEach((e) => e.remove());
    form.querySelectorAll(".has-error").forEach((e) => e.classList.remove("has-error"));
    $("general_error").textContent = "";
  }

  function placeError(loc, msg) {
    const path = loc[0] === "body" ? loc.slice(1) : loc;
    if (!jsonEdited && loc[0] !== "query") {
      for (let n = path.length; n > 0; n--) {
        const key = path.slice(0, n).join(".");
        const target = form.querySelector(`[data-loc="${CSS.escape(key)}"]`);
        if (target && !target.closest("[hidden]")) {
          const note = document.createElement("div");
          note.className = "field-error";
          note.dataset.for = key;
          note.textContent = msg;
          target.classList.add("has-error");
          (target.tagName === "TR" ? target.closest("table") : target).after(note);
          return;
        }
      }
    }
    const line = document.createElement("div");
    line.textContent = `${loc.join(".")}: ${msg}`;
    $("general_error").appendChild(line);
  }

  async function showProblem(response) {
    let problem = null;
    try { problem = await response.json(); } catch (_) { /* not JSON */ }
    if (problem && Array.isArray(problem.errors)) {
      for (const e of problem.errors) placeError(e.loc || [], e.msg || "invalid");
    } else {
      const text = problem ? (problem.detail || problem.title) : response.statusText;
      $("general_error").textContent = `${response.status}: ${text}`;
    }
  }

  // ---------- requests ----------

  function headers(extra) {
    const h = Object.assign({}, extra || {});
    const key = $("api_key").value.trim();
    if (key) h["X-API-Key"] = key;
    return h;
  }

  function unitsQuery() {
    return `angle_unit=${encodeURIComponent($("angle_unit").value)}&rate_unit=${encodeURIComponent($("rate_unit").value)}`;
  }

  async function post(body, signal) {
    return fetch("/v1/predictions", {
      method: "POST", body, signal, headers: headers({ "Content-Type": "application/json", Accept: "application/json" }),
    });
  }

  function setRunning(on) {
    $("run").disabled = on;
    $("cancel").disabled = !on;
    if (!on) $("progress").hidden = true;
  }

  async function run() {
    clearErrors();
    let body;
    let request;
    if (jsonEdited) {
      body = $("json_editor").value;
      try { request = JSON.parse(body); } catch (e) { placeError(["json"], `the JSON editor does not hold JSON: ${e.message}`); return; }
    } else {
      request = formRequest();
      body = JSON.stringify(request);
    }
    const controller = new AbortController();
    running = controller;
    setRunning(true);
    const started = performance.now();
    const timer = setInterval(() => {
      const s = (performance.now() - started) / 1000;
      if (s >= 1.0) {
        $("progress").hidden = false;
        $("elapsed").textContent = `computing, ${s.toFixed(1)} s`;
      }
    }, 100);
    $("summary").textContent = "computing...";
    try {
      const response = await post(body, controller.signal);
      if (!response.ok) { await showProblem(response); $("summary").textContent = `request refused (${response.status})`; return; }
      const doc = await response.json();
      let ref = null;
      if (request.compare && doc.method !== "numerical") {
        const refRequest = Object.assign({}, request, { method: "numerical", compare: false });
        const refResponse = await post(JSON.stringify(refRequest), controller.signal);
        if (refResponse.ok) ref = await refResponse.json();
      }
      const seconds = (performance.now() - started) / 1000;
      last = { doc, ref, request };
      showResult(doc, ref, seconds, response.headers.get("X-Cache"));
    } catch (e) {
      if (e.name === "AbortError") $("summary").textContent = "cancelled";
      else $("general_error").textContent = `request failed: ${e.message}`;
    } finally {
      clearInterval(timer);
      running = null;
      setRunning(false);
    }
  }

  // ---------- results ----------

  function reduce(t, ys) {
    // At most about 2 MAX_POINTS points: the min and max of each bucket of the first series kept.
    const n = t.length;
    if (n <= 2 * MAX_POINTS) return [t, ...ys];
    const keep = [];
    for (let b = 0; b < MAX_POINTS; b++) {
      const lo = Math.floor((b * n) / MAX_POINTS), hi = Math.floor(((b + 1) * n) / MAX_POINTS);
      if (hi <= lo) continue;
      let imin = lo, imax = lo;
      for (let i = lo; i < hi; i++) { if (ys[0][i] < ys[0][imin]) imin = i; if (ys[0][i] > ys[0][imax]) imax = i; }
      keep.push(Math.min(imin, imax)); if (imin !== imax) keep.push(Math.max(imin, imax));
    }
    return [keep.map((i) => t[i]), ...ys.map((y) => keep.map((i) => y[i]))];
  }

  function seriesOf(doc, name, axes, factor) {
    const v = doc && doc[name];
    if (!v) return null;
    return axes ? axes.map((a) => v[a].map((x) => x * factor)) : [v.map((x) => x * factor)];
  }

  // Tick labels with as many digits as the tick spacing needs (a narrow nu range stays legible).
  function ticks(u, values) {
    if (values.length < 2) return values.map((v) => String(v));
    const step = Math.abs(values[1] - values[0]) || 1;
    const big = Math.max(...values.map((v) => Math.abs(v)));
    if (big !== 0 && (big >= 1e6 || big < 1e-3)) return values.map((v) => (v === 0 ? "0" : v.toExponential(Math.max(1, Math.ceil(Math.log10(big / step))))));
    const digits = Math.min(12, Math.max(0, Math.ceil(-Math.log10(step) + 1e-9)));
    return values.map((v) => v.toFixed(digits));
  }

  function drawCharts(doc, ref) {
    charts.forEach((c) => c.destroy());
    charts.length = 0;
    $("charts").innerHTML = "";
    const rate = $("rate_unit").value, angle = $("angle_unit").value;
    const panels = [
      ["nu_rad_s", null, RATE[rate], `nu [${rate}]`, ["|omega|"]],
      ["omega_platform_rad_s", ["x", "y", "z"], RATE[rate], `omega, platform axes [${rate}]`, ["X", "Y", "Z"]],
      ["drift_angle_rad", ["x", "y", "z"], ANGLE[angle], `drift angle [${angle}]`, ["X", "Y", "Z"]],
    ];
    const colors = ["#1f77b4", "#d62728", "#2ca02c"];
    const width = Math.max(320, $("charts").clientWidth - 8);
    const ends = doc.method === "analytic" && doc.intervals ? doc.intervals.map((iv) => iv.t_end_s) : [];
    for (const [name, axes, factor, title, labels] of panels) {
      const ys = seriesOf(doc, name, axes, factor);
      if (!ys) continue;
      const refYs = ref && ref.t_s.length === doc.t_s.length ? seriesOf(ref, name, axes, factor) : null;
      const data = reduce(doc.t_s, refYs ? ys.concat(refYs) : ys);
      const series = [{ label: "t [s]" }];
      labels.forEach((l, k) => series.push({ label: l, stroke: colors[k], width: 1.5 }));
      if (refYs) labels.forEach((l) => series.push({ label: `${l} numerical`, stroke: "#222", width: 1, dash: [6, 4] }));
      const box = document.createElement("div");
      box.className = "chart";
      box.dataset.series = name;
      $("charts").appendChild(box);
      const markEnds = name === "nu_rad_s" && ends.length > 0 && ends.length <= 400;
      const opts = {
        title, width, height: 220, series,
        cursor: { sync: { key: "gyrodrift" } },
        scales: { x: { time: false } },
        axes: [{ label: "t [s]" }, { size: 80, values: ticks }],
        hooks: markEnds ? { draw: [(u) => {
          const ctx = u.ctx; ctx.save(); ctx.strokeStyle = "rgba(120,120,120,0.6)"; ctx.lineWidth = 1;
          for (const t of ends) {
            const x = Math.round(u.valToPos(t, "x", true));
            ctx.beginPath(); ctx.moveTo(x, u.bbox.top); ctx.lineTo(x, u.bbox.top + u.bbox.height); ctx.stroke();
          }
          ctx.restore();
        }] } : {},
      };
      charts.push(new uPlot(opts, data, box));
    }
  }

  function fillTable(doc) {
    const body = $("intervals").tBodies[0];
    body.innerHTML = "";
    const rows = doc.intervals || [];
    $("interval_count").textContent = doc.intervals ? String(rows.length) : "left out";
    const rate = $("rate_unit").value, angle = $("angle_unit").value;
    document.querySelector(".rate-head").textContent = `nu0, ${rate}`;
    document.querySelector(".angle-head").textContent = `rotation, ${angle}`;
    const html = [];
    rows.slice(0, MAX_TABLE_ROWS).forEach((iv, k) => {
      html.push(`<tr><td>${k}</td><td>${fmt(iv.t_start_s)}</td><td>${fmt(iv.t_end_s)}</td><td>${iv.branch}</td><td>${iv.end_reason}</td>` +
        `<td>${(iv.nu0_rad_s * RATE[rate]).toPrecision(7)}</td><td>${(iv.rotation_angle_rad * ANGLE[angle]).toPrecision(7)}</td>` +
        `<td>${iv.axis.map((a) => a.toFixed(5)).join(", ")}</td></tr>`);
    });
    if (rows.length > MAX_TABLE_ROWS) html.push(`<tr><td colspan="8">... ${rows.length - MAX_TABLE_ROWS} more in the JSON document</td></tr>`);
    if (!rows.length) html.push(`<tr><td colspan="8">no intervals (method ${doc.method}: the table is the analytic method's)</td></tr>`);
    body.innerHTML = html.join("");
  }

  function showResult(doc, ref, seconds, cache) {
    let text = `${doc.method}, ${doc.t_s.length} points, ${seconds.toFixed(2)} s (cache ${cache || "?"}), id ${doc.id.slice(0, 12)}`;
    if (doc.comparison) {
      const c = doc.comparison;
      text += ` | compare vs numerical: projections ${c.max_projection_deviation.toPrecision(3)}, drift angle ${(c.max_drift_angle_deviation_rad * ANGLE[$("angle_unit").value]).toPrecision(3)} ${$("angle_unit").value}, time ratio ${c.time_ratio.toPrecision(3)}`;
    }
    if (doc.notes && doc.notes.length) text += ` | notes: ${doc.notes.join("; ")}`;
    $("summary").textContent = text;
    $("downloads").hidden = false;
    drawCharts(doc, ref);
    fillTable(doc);
  }

  async function download(kind) {
    if (!last) return;
    const id = last.doc.id;
    let url = `/v1/predictions/${id}`;
    let accept = "text/csv";
    if (kind !== "csv") {
      url += `/plot.${kind}`;
      accept = kind === "png" ? "image/png" : "image/svg+xml";
    }
    url += `?${unitsQuery()}`;
    if (kind !== "csv" && last.ref) url += `&reference=${last.ref.id}`;
    clearErrors();
    const response = await fetch(url, { headers: headers({ Accept: accept }) });
    if (!response.ok) { await showProblem(response); return; }
    const blob = await response.blob();
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = `prediction-${id.slice(0, 12)}.${kind}`;
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  }

  // ---------- history upload ----------

  async function uploadHistory() {
    clearErrors();
    const text = $("history_csv").value;
    const response = await fetch("/v1/histories", { method: "POST", body: text, headers: headers({ "Content-Type": "text/csv" }) });
    if (!response.ok) {
      let problem = null;
      try { problem = await response.json(); } catch (_) { /* not JSON */ }
      const msgs = problem && problem.errors ? problem.errors.map((e) => e.msg) : [`${response.status} ${response.statusText}`];
      $("history_status").textContent = "";
      placeError(["body", "acceleration", "history_id"], `CSV refused: ${msgs.join("; ")}`);
      history = null;
      return;
    }
    history = await response.json();
    $("history_status").textContent = `history ${history.id.slice(0, 12)}: ${history.samples} samples, ${history.t_start_s} to ${history.t_end_s} s, in ${history.unit}`;
    formChanged();
  }

  // ---------- wiring ----------

  form.addEventListener("input", (e) => {
    if (e.target.id === "json_editor") { jsonEdited = true; $("json_state").textContent = "edited: Run sends this JSON"; return; }
    if (e.target.id === "api_key") { sessionStorage.setItem("gyrodrift_api_key", e.target.value); return; }
    if (["history_csv", "history_file", "angle_unit", "rate_unit"].includes(e.target.id)) return;
    if (e.target.name === "drift.rate_unit" || e.target.name === "drift.acceleration_unit") return; // on change
    formChanged();
  });
  form.addEventListener("change", (e) => {
    if (e.target.name === "accel_mode") { $("history_box").hidden = e.target.value !== "history"; formChanged(); }
    if (e.target.name === "drift.rate_unit" || e.target.name === "drift.acceleration_unit") {
      // Re-express the coefficients in the new units: the previous request, converted.
      const before = JSON.parse($("json_editor").value);
      loadForm(before);
      formChanged();
    }
    if ((e.target.id === "angle_unit" || e.target.id === "rate_unit") && last) showResult(last.doc, last.ref, 0, "redrawn");
  });
  form.addEventListener("submit", (e) => { e.preventDefault(); run(); });
  $("cancel").addEventListener("click", () => { if (running) running.abort(); });
  $("add_term").addEventListener("click", () => { termRow([0, 0, 0], [0, 0, 0]); formChanged(); });
  $("json_to_form").addEventListener("click", () => {
    clearErrors();
    try { loadForm(JSON.parse($("json_editor").value)); formChanged(); } catch (e) { placeError(["json"], e.message); }
  });
  $("upload_history").addEventListener("click", uploadHistory);
  $("history_file").addEventListener("change", async (e) => {
    const file = e.target.files[0];
    if (file) { $("history_csv").value = await file.text(); await uploadHistory(); }
  });
  $("download_csv").addEventListener("click", () => download("csv"));
  $("download_png").addEventListener("click", () => download("png"));
  $("download_svg").addEventListener("click", () => download("svg"));
  window.addEventListener("resize", () => { if (last) drawCharts(last.doc, last.ref); });

  $("api_key").value = sessionStorage.getItem("gyrodrift_api_key") || "";
  loadForm(SEED);
  formChanged();
})();
