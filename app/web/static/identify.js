// The identification page: an IdentificationRequest from a file (or simulated from predictions
// of this service), POST /v1/identifications, estimates with standard errors and the
// combinations the data cannot see. Everything it loads comes from this service.
"use strict";

(function () {
  const $ = (id) => document.getElementById(id);
  const ARCSEC = (180.0 * 3600.0) / Math.PI;
  const AXES = ["x", "y", "z"];
  let running = null;

  function headers(extra) {
    const h = Object.assign({}, extra || {});
    const key = $("api_key").value.trim();
    if (key) h["X-API-Key"] = key;
    return h;
  }

  // A deterministic normal sequence (Park-Miller + Box-Muller): the example is the same each time.
  function normals(seed) {
    let s = seed;
    const uniform = () => { s = (s * 16807) % 2147483647; return s / 2147483647; };
    return () => Math.sqrt(-2 * Math.log(uniform())) * Math.cos(2 * Math.PI * uniform());
  }

  const TRUTH = {
    rate_unit: "deg/h", acceleration_unit: "g",
    terms: [
      { powers: [0, 0, 0], coefficients: [0.5, -0.3, 0.2] },
      { powers: [1, 0, 0], coefficients: [0.5, 0.2, -0.4] },
      { powers: [0, 1, 0], coefficients: [0.1, 0.6, 0.3] },
      { powers: [0, 0, 1], coefficients: [-0.3, 0.2, 0.7] },
    ],
  };
  const POSITIONS = [
    ["level", 0, 0, 0], ["roll 180", 0, 0, 180], ["pitch +90", 0, 90, 0],
    ["pitch -90", 0, -90, 0], ["roll -90", 0, 0, -90], ["roll +90", 0, 0, 90],
  ];
  const SIGMA = 4.85e-6; // 1 arcsec

  async function simulate() {
    $("simulate_status").textContent = "simulating six positions with the service...";
    const noise = normals(12345);
    const experiments = [];
    for (const [name, yaw, pitch, roll] of POSITIONS) {
      const attitude = { yaw_deg: yaw, pitch_deg: pitch, roll_deg: roll };
      const response = await fetch("/v1/predictions", {
        method: "POST",
        headers: headers({ "Content-Type": "application/json" }),
        body: JSON.stringify({ site: { latitude_deg: 47.23 }, attitude, drift: TRUTH,
          output: { t_end_s: 1800, step_s: 60 }, method: "picard" }),
      });
      if (!response.ok) { $("simulate_status").textContent = `simulation refused: ${response.status}`; return; }
      const doc = await response.json();
      const t = doc.t_s.slice(1);
      const readings = {};
      for (const a of AXES) readings[a] = doc.drift_angle_rad[a].slice(1).map((v) => v + SIGMA * noise());
      experiments.push({ name, attitude, measurements: { t_s: t, drift_angle_rad: readings, sigma_rad: SIGMA } });
    }
    const request = {
      site: { latitude_deg: 47.23 },
      model: { rate_unit: "deg/h", acceleration_unit: "g", terms: TRUTH.terms.map((t) => ({ powers: t.powers })) },
      experiments,
    };
    $("json_editor").value = JSON.stringify(request, null, 1);
    $("simulate_status").textContent = "six positions, 30 readings each, 1 arcsec noise; true coefficients (deg/h, deg/h/g): " +
      TRUTH.terms.map((t) => `[${t.powers}]: ${t.coefficients.join(", ")}`).join("; ");
  }

  function show(doc) {
    const rows = [];
    for (const term of doc.terms) {
      AXES.forEach((a, j) => {
        const se = term.standard_errors[j];
        const est = term.estimable[j];
        rows.push(`<tr><td>[${term.powers.join(", ")}]</td><td>${a.toUpperCase()}</td><td>${term.coefficients[j].toPrecision(6)}</td>` +
          `<td>${se === null ? "&mdash;" : se.toPrecision(3)}</td><td>${est === null ? "held" : est ? "yes" : "no"}</td></tr>`);
      });
    }
    $("estimates").tBodies[0].innerHTML = rows.join("");
    const un = doc.observability.unidentifiable;
    $("unidentifiable").innerHTML = un.length
      ? un.map((c) => `<li>${c.description}</li>`).join("")
      : "<li>none: every estimated coefficient is determined by the data</li>";
    $("residuals").tBodies[0].innerHTML = doc.residuals.map((r) =>
      `<tr><td>${r.name}</td><td>${r.readings}</td><td>${(r.rms_rad * ARCSEC).toPrecision(3)}</td><td>${(r.max_rad * ARCSEC).toPrecision(3)}</td><td>${r.rejected.length}</td></tr>`).join("");
    $("summary").textContent = `units ${doc.rate_unit} per ${doc.acceleration_unit}^order; rank ${doc.observability.rank} of ${doc.observability.parameters.length}; ` +
      `chi2 ${doc.chi2.toPrecision(4)} for ${doc.dof} dof; ${doc.converged ? "converged" : "NOT converged"} in ${doc.iterations} iterations; id ${doc.id.slice(0, 12)}`;
  }

  async function run() {
    $("general_error").textContent = "";
    const controller = new AbortController();
    running = controller;
    $("run").disabled = true; $("cancel").disabled = false;
    const started = performance.now();
    const timer = setInterval(() => {
      const s = (performance.now() - started) / 1000;
      if (s >= 1.0) { $("progress").hidden = false; $("elapsed").textContent = `fitting, ${s.toFixed(1)} s`; }
    }, 100);
    try {
      const response = await fetch("/v1/identifications", {
        method: "POST", body: $("json_editor").value, signal: controller.signal,
        headers: headers({ "Content-Type": "application/json" }),
      });
      if (!response.ok) {
        let problem = null;
        try { problem = await response.json(); } catch (_) { /* not JSON */ }
        const lines = problem && problem.errors ? problem.errors.map((e) => `${e.loc.join(".")}: ${e.msg}`) : [`${response.status}: ${problem ? problem.detail : response.statusText}`];
        $("general_error").innerHTML = "";
        for (const l of lines) { const d = document.createElement("div"); d.textContent = l; $("general_error").appendChild(d); }
        return;
      }
      show(await response.json());
    } catch (e) {
      $("summary").textContent = e.name === "AbortError" ? "cancelled" : `request failed: ${e.message}`;
    } finally {
      clearInterval(timer);
      running = null;
      $("run").disabled = false; $("cancel").disabled = true; $("progress").hidden = true;
    }
  }

  $("form").addEventListener("submit", (e) => { e.preventDefault(); run(); });
  $("cancel").addEventListener("click", () => { if (running) running.abort(); });
  $("simulate").addEventListener("click", simulate);
  $("request_file").addEventListener("change", async (e) => {
    const file = e.target.files[0];
    if (file) $("json_editor").value = await file.text();
  });
  $("api_key").value = sessionStorage.getItem("gyrodrift_api_key") || "";
  $("api_key").addEventListener("input", (e) => sessionStorage.setItem("gyrodrift_api_key", e.target.value));
})();
