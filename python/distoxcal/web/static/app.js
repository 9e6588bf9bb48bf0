// The workbench's pages: a hash router over the JSON API of the same server.
import { ApiError, api, del, esc, fmt, get, onSubmit, patch, post, showErrors, clearErrors } from "./api.js";
import * as plots from "./plots.js";

const main = document.getElementById("main");
const dialog = document.getElementById("dialog");
let leave = null; // what the current page does when the page changes (close an event stream)

// -- small pieces -------------------------------------------------------------------------------
function field(name, label, input) {
  return `<div class="field"><label for="f-${name}">${label}</label>${input}</div>`;
}
function text(name, label, value = "", attrs = "") {
  return field(name, label, `<input id="f-${name}" name="${name}" value="${esc(value)}" ${attrs}>`);
}
function select(name, label, options, value = "", attrs = "") {
  const opts = options.map(([v, t]) => `<option value="${esc(v)}"${String(v) === String(value) ? " selected" : ""}>${esc(t)}</option>`).join("");
  return field(name, label, `<select id="f-${name}" name="${name}" ${attrs}>${opts}</select>`);
}
function check(name, label, on = false) {
  return `<div class="field check"><input type="checkbox" id="f-${name}" name="${name}"${on ? " checked" : ""}><label for="f-${name}">${label}</label></div>`;
}
// The instrument families, as distoxcal.instruments defines them (GET /api/families).
let familyList = null;
async function families() {
  if (!familyList) familyList = (await get("/api/families")).families;
  return familyList;
}
// The family a stored value names (its key, or a name files use for it), or null.
function familyOf(value) {
  const v = String(value ?? "").toLowerCase();
  return (familyList || []).find((f) => f.key === v || f.title.toLowerCase() === v || f.aliases.some((a) => a.toLowerCase() === v)) || null;
}
function familyTitle(value) { const f = familyOf(value); return f ? f.title : String(value ?? ""); }
function familyOptions() { return familyList.map((f) => [f.key, f.title]); }
const ALGORITHMS = [["auto", "auto (by instrument and cross-validation)"], ["linear", "linear (Heeb)"],
  ["nonlinear", "non-linear (Heeb)"], ["min", "min (TopoDroid)"], ["ml", "maximum likelihood"]];
const STORE_ALGORITHMS = [["auto", "auto"], ["linear", "linear"], ["nonlinear", "non-linear"]];
const GROUPINGS = [["file", "the stored groups"], ["four", "four at a time (TopoDroid)"], ["first16", "only first 16 (PocketTopo)"]];

function notes(list, cls = "warning") {
  return list && list.length ? `<ul class="notes ${cls}">${list.map((n) => `<li>${esc(n)}</li>`).join("")}</ul>` : "";
}

function modal(markup) {
  dialog.innerHTML = markup;
  if (!dialog.open) dialog.showModal();
  return dialog;
}
function closeModal() { if (dialog.open) dialog.close(); dialog.innerHTML = ""; }

function confirmBox(message, ok = "OK", danger = false) {
  return new Promise((resolve) => {
    const d = modal(`<form method="dialog"><p>${message}</p><div class="row">
      <button value="ok" class="${danger ? "danger" : "primary"}" id="confirm-ok">${esc(ok)}</button>
      <button value="cancel" id="confirm-cancel">Cancel</button></div></form>`);
    d.addEventListener("close", () => resolve(d.returnValue === "ok"), { once: true });
  });
}

async function download(url, fallbackName) {
  const resp = await fetch(url, { credentials: "same-origin" });
  if (!resp.ok) {
    const data = await resp.json().catch(() => ({ detail: resp.statusText }));
    throw new ApiError(resp.status, data.detail, data.field);
  }
  const blob = await resp.blob();
  const cd = resp.headers.get("content-disposition") || "";
  const star = cd.match(/filename\*=UTF-8''([^;]+)/i);
  const m = cd.match(/filename="([^"]+)"/);
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = star ? decodeURIComponent(star[1]) : m ? m[1] : fallbackName;
  document.body.appendChild(a);
  a.click();
  setTimeout(() => { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
  const w = resp.headers.get("x-distoxcal-warnings");
  return w ? w.split(" | ") : [];
}

// The verdict on a result: good, doubtful or bad, with the reasons.
const VERDICT_WORDS = { good: "good", doubtful: "doubtful: look before you write it", bad: "bad: do not write it to the instrument" };
function verdictBox(v) {
  if (!v || !v.level) return "";
  const reasons = (v.reasons || []).map((r) => `<li>${esc(r.text || r.code)}</li>`).join("");
  return `<div class="verdict verdict-${esc(v.level)}" data-level="${esc(v.level)}"><b>Verdict: ${esc(VERDICT_WORDS[v.level] || v.level)}</b>${reasons ? `<ul class="notes">${reasons}</ul>` : ""}</div>`;
}

// What maximum likelihood adds: the uncertainty bound, the noise, the outliers.
function mlNotes(s, nsets = 1) {
  const lines = [];
  const pre = nsets > 1 ? `set ${s.sensor_set}: ` : "";
  if (s.bound_determined === false) lines.push(`<li data-k="bound">${pre}Uncertainty (Cramér-Rao bound): not determined (the shots do not pin the calibration down)</li>`);
  else if (s.bound_rms_deg !== null && s.bound_rms_deg !== undefined) lines.push(`<li data-k="bound">${pre}Uncertainty (Cramér-Rao bound): RMS ${fmt(s.bound_rms_deg, 3, "°")}, worst ${fmt(s.bound_max_deg, 3, "°")} over the sphere</li>`);
  if (s.sigma_g !== null && s.sigma_g !== undefined) lines.push(`<li data-k="noise">${pre}Noise: G ${fmt(s.sigma_g, 1)}, M ${fmt(s.sigma_m, 1)} counts</li>`);
  if (s.outliers !== null && s.outliers !== undefined) {
    const w = s.outlier_weights || [];
    lines.push(`<li data-k="outliers">${pre}Outliers: ${s.outliers.length ? s.outliers.map((i, k) => `${i + 1}${w[k] !== undefined && w[k] !== null ? ` (weight ${fmt(w[k], 2)})` : ""}`).join(", ") : "none"}</li>`);
  }
  return lines.length ? `<ul class="ml-notes small">${lines.join("")}</ul>` : "";
}

// What a computation warned of (the result carries it; the command line prints "warning: ...").
function resultWarnings(sets) {
  const ws = [...new Set(sets.flatMap((s) => s.warnings || []))];
  return ws.length ? `<ul class="notes warning result-warnings">${ws.map((w) => `<li>warning: ${esc(w)}</li>`).join("")}</ul>` : "";
}

// The angle between the directions the two sensor sets give.
function sensorDifference(d) {
  if (!d) return "";
  return `<p class="small" id="sensor-difference">Direction difference of the two sensor sets: ${fmt(d.mean_deg, 3, "°")} ± ${fmt(d.stddev_deg, 3, "°")} (max ${fmt(d.max_deg, 3, "°")})</p>`;
}

function figuresTable(s, id = "") {
  const p = id ? `id="${id}-` : "";
  const row = (key, label, value) => `<tr><td>${label}</td><td ${p ? `${p}${key}"` : ""}>${value}</td></tr>`;
  return `<table class="figures">
    ${row("delta", "Average error", `${fmt(s.delta_deg, 3, "°")} <span class="muted">(BH delta ${fmt(s.delta_bh, 3)})</span>`)}
    ${row("stddev", "Error stddev", fmt(s.delta_stddev_deg, 3, "°"))}
    ${row("max", "Max. error", fmt(s.max_error_deg, 3, "°"))}
    ${row("iterations", "Iterations", `${s.iterations ?? "–"} ${s.converged === false ? '<span class="error">not converged</span>' : ""}`)}
    ${row("dip", "Magn. dip", fmt(s.dip_deg, 2, "°"))}
    ${row("roll", "Roll diff.", fmt(s.roll_diff_deg, 2, "°"))}
  </table>`;
}

function spreadRows(sets) {
  return sets.map((s) => `<tr><td>${sets.length > 1 ? `set ${s.sensor_set} ` : ""}in-sample</td>
      <td class="num" data-k="in_sample_rms">${fmt(s.in_sample && s.in_sample.rms_deg, 3, "°")}</td>
      <td class="num">${fmt(s.in_sample && s.in_sample.mean_deg, 3, "°")}</td>
      <td class="num">${fmt(s.in_sample && s.in_sample.max_deg, 3, "°")}</td></tr>
    <tr><td>${sets.length > 1 ? `set ${s.sensor_set} ` : ""}cross-validated (leave one group out)</td>
      <td class="num" data-k="crossval_rms">${fmt(s.crossval && s.crossval.rms_deg, 3, "°")}</td>
      <td class="num">${fmt(s.crossval && s.crossval.mean_deg, 3, "°")}</td>
      <td class="num">${fmt(s.crossval && s.crossval.max_deg, 3, "°")}</td></tr>`).join("");
}

async function fillCrossval(el, resultId) {
  el.innerHTML = '<p class="muted">cross-validating…</p>';
  try {
    const cv = await get(`/api/results/${resultId}/crossval`);
    if (!cv.sets.length) { el.innerHTML = `<p class="muted">${esc(cv.message || "no figures")}</p>`; return; }
    el.innerHTML = `<table class="crossval"><tr><th>spread of the calibrated laser directions</th><th class="num">RMS</th><th class="num">mean</th><th class="num">max</th></tr>
      ${spreadRows(cv.sets)}</table>${cv.message ? `<p class="warning small">${esc(cv.message)}</p>` : ""}`;
  } catch (err) {
    el.innerHTML = `<p class="error">${esc(err instanceof ApiError ? err.text() : err)}</p>`;
  }
}

// -- home: instruments and calibrations ---------------------------------------------------------
// The file name of an export: the calibration's name and the format's suffix (GET /api/formats,
// from distoxcal.io's table of formats).
function exportName(cal, formats, name) {
  const f = formats.find((x) => x.name === name);
  return `${cal.name}${f && f.suffixes.length ? f.suffixes[0] : ""}`;
}

async function home() {
  const [ins, cals, fmts] = await Promise.all([get("/api/instruments"), get("/api/calibrations"), get("/api/formats"), families()]);
  const instOptions = ins.instruments.map((i) => [i.id, i.name]);
  const fmtOptions = fmts.formats.map((f) => [f.name, `${f.name}: ${f.description}`]);
  const exportFormats = fmts.formats.filter((f) => f.writes).map((f) => f.name);
  main.innerHTML = `<h1>Instruments and calibrations</h1>
    <section class="panel" id="instruments"><h2>Instruments</h2>
      ${ins.instruments.length ? `<table id="instrument-list"><tr><th>name</th><th>family</th><th>address</th><th>firmware</th><th>axis maps</th><th>comment</th><th class="num">calibrations</th><th></th></tr>
      ${ins.instruments.map((i) => `<tr data-id="${i.id}"><td class="nowrap">${esc(i.name)}</td><td>${esc(familyTitle(i.family))}</td><td class="mono">${esc(i.address || "")}</td>
        <td>${esc(i.firmware || "")}</td><td class="mono small" data-k="axes">${axisMaps(i)}</td><td class="wrap">${esc(i.comment)}</td><td class="num">${i.calibrations}</td>
        <td class="actions"><div class="row nowrap"><button data-act="edit-inst">Edit</button><button data-act="del-inst" class="danger">Delete</button>
        <a href="#/instrument?instrument=${i.id}">Connect</a></div></td></tr>`).join("")}</table>` : '<p class="muted">No instrument yet: add one, or import a file.</p>'}
      <h3>New instrument</h3>
      <form id="new-instrument" class="row" autocomplete="off">
        ${text("name", "name")}${select("family", "family", familyOptions(), "x310")}
        ${text("address", "Bluetooth address", "", 'placeholder="00:13:43:..."')}${text("firmware", "firmware", "", 'size="6"')}
        ${text("axes", "axis map", "", `placeholder="${AXES_PLACEHOLDER}" size="18"`)}
        ${text("comment", "comment")}<button class="primary">Add</button></form>
    </section>
  <div class="grid">
    <section class="panel" id="import"><h2>Import a file</h2>
      <form id="import-form" class="row" autocomplete="off">
        ${field("file", "file (CSV, TopoDroid, TopoLinux, PocketTopo, SexyTopo, device10.sqlite)", '<input type="file" id="f-file" name="file">')}
        ${select("format", "format", [["", "found from the file"], ...fmtOptions])}
        ${text("name", "calibration name", "", 'placeholder="the file\'s"')}
        ${select("instrument_id", "instrument", [["", "by the file, or the only one"], ...instOptions], "", "data-int")}
        ${text("instrument", "or a new instrument")}
        ${check("append", "add to the calibration of that name")}
        ${check("skip_existing", "skip what is in the store already (TopoDroid's database)")}
        <button class="primary">Import</button></form>
      <div id="import-result"></div>
    </section>
  </div>
  <section class="panel" id="calibrations"><h2>Calibrations</h2>
    ${cals.calibrations.length ? `<div class="scroll"><table><tr><th>instrument</th><th>name</th><th>date</th><th class="num">shots</th><th class="num">deleted</th><th>algorithm</th><th class="num">average error</th><th class="num">results</th><th>export</th><th></th></tr>
    ${cals.calibrations.map((c) => `<tr data-id="${c.id}"><td>${esc(c.instrument)}</td><td><a href="#/calibration/${c.id}">${esc(c.name)}</a></td>
      <td>${esc(c.date)}</td><td class="num">${c.shots}</td><td class="num">${c.deleted}</td><td>${esc(c.algorithm)}</td>
      <td class="num">${c.latest_result ? fmt(c.latest_result.delta_deg, 3, "°") : "–"}</td><td class="num">${c.latest_result ? "✓" : ""}</td>
      <td><div class="row nowrap"><select class="fmt" aria-label="format">${exportFormats.map((v) => `<option>${v}</option>`).join("")}</select><button data-act="export">Export</button></div></td>
      <td><div class="row nowrap"><button data-act="edit-cal">Rename</button><button data-act="del-cal" class="danger">Delete</button></div></td></tr>`).join("")}</table></div>`
      : '<p class="muted">No calibration yet.</p>'}
    <h3>New calibration</h3>
    <form id="new-calibration" class="row" autocomplete="off">
      ${text("name", "name")}${select("instrument_id", "instrument", instOptions, "", "data-int")}
      ${text("date", "date", "", 'placeholder="today"')}${text("comment", "comment")}
      ${select("algorithm", "algorithm", STORE_ALGORITHMS)}${select("sensors", "sensor sets", [[1, "1"], [2, "2 (Cavway)"]], 1, "data-int")}
      <button class="primary">Create</button></form>
  </section>`;

  onSubmit(main.querySelector("#new-instrument"), async (v) => { await post("/api/instruments", v); route(); });
  onSubmit(main.querySelector("#new-calibration"), async (v) => {
    const c = await post("/api/calibrations", v);
    location.hash = `#/calibration/${c.id}`;
  });
  onSubmit(main.querySelector("#import-form"), async (v, form) => {
    main.querySelector("#import-result").innerHTML = "";
    const fd = new FormData();
    const file = form.querySelector("[name=file]").files[0];
    if (!file) throw new ApiError(422, [{ loc: ["body", "file"], msg: "choose a file to import" }]);
    fd.append("file", file, file.name);
    for (const [k, x] of Object.entries(v)) fd.append(k, String(x));
    const r = await api("POST", "/api/import", fd);
    const c = r.calibration;
    await home();
    main.querySelector("#import-result").innerHTML = c
      ? `<p class="okmsg" id="import-ok">Imported ${r.calibrations.length > 1 ? `${r.calibrations.length} calibrations` : `${c.shots} shots`} into <a href="#/calibration/${c.id}">${esc(c.name)}</a> (${esc(c.instrument)}).</p>${notes(r.warnings)}`
      : `<p>Nothing new.</p>${notes(r.warnings)}`;
  });

  main.querySelector("#instruments").addEventListener("click", async (ev) => {
    const b = ev.target.closest("button[data-act]");
    if (!b) return;
    const id = b.closest("tr").dataset.id;
    const inst = ins.instruments.find((i) => String(i.id) === id);
    if (b.dataset.act === "edit-inst") {
      modal(`<h2>Instrument ${esc(inst.name)}</h2><form id="edit-form" class="row" autocomplete="off">
        ${text("name", "name", inst.name)}${select("family", "family", familyOptions(), (familyOf(inst.family) || { key: inst.family }).key)}
        ${text("address", "address", inst.address || "")}${text("firmware", "firmware", inst.firmware || "")}${text("comment", "comment", inst.comment)}
        ${text("axes", "axis map", inst.axes || "", `placeholder="${AXES_PLACEHOLDER}" size="18"`)}${text("axes2", "axis map, second sensor set", inst.axes2 || "", `placeholder="${AXES_PLACEHOLDER}" size="18"`)}
        <p class="small muted">An axis map negates or swaps raw axes before every computation of this instrument's calibrations (the shots stay as read); empty: none.</p>
        <button class="primary">Save</button><button type="button" id="edit-cancel">Cancel</button></form>`);
      dialog.querySelector("#edit-cancel").onclick = closeModal;
      onSubmit(dialog.querySelector("#edit-form"), async (v) => {
        await patch(`/api/instruments/${id}`, { ...v, axes: v.axes ?? "", axes2: v.axes2 ?? "" }); closeModal(); home();
      });
    } else if (b.dataset.act === "del-inst") {
      const force = inst.calibrations > 0;
      if (!await confirmBox(force ? `Delete ${esc(inst.name)} <b>with its ${inst.calibrations} calibration(s)</b>? This cannot be undone.` : `Delete instrument ${esc(inst.name)}?`, "Delete", true)) return;
      try { await del(`/api/instruments/${id}?force=${force}`); } catch (err) { alertBox(err); }
      home();
    }
  });

  main.querySelector("#calibrations").addEventListener("click", async (ev) => {
    const b = ev.target.closest("button[data-act]");
    if (!b) return;
    const tr = b.closest("tr");
    const cal = cals.calibrations.find((c) => String(c.id) === tr.dataset.id);
    if (b.dataset.act === "export") {
      try {
        const fmtName = tr.querySelector(".fmt").value;
        const w = await download(`/api/calibrations/${cal.id}/export?format=${fmtName}`, exportName(cal, fmts.formats, fmtName));
        if (w.length) alertBox(w.join("\n"), "Exported, with warnings");
      } catch (err) { alertBox(err); }
    } else if (b.dataset.act === "edit-cal") {
      renameCalibration(cal, home);
    } else if (b.dataset.act === "del-cal") {
      if (!await confirmBox(`Delete calibration ${esc(cal.name)} with its ${cal.shots} shots and every result? This cannot be undone.`, "Delete", true)) return;
      try { await del(`/api/calibrations/${cal.id}`); } catch (err) { alertBox(err); }
      home();
    }
  });
}

// An instrument's axis maps, as stored ("–" for none).
const AXES_PLACEHOLDER = "gx,gy,gz,mx,my,mz";
function axisMaps(i) {
  const maps = [i.axes, i.axes2 ? `set 2: ${i.axes2}` : null].filter(Boolean);
  return maps.length ? maps.map(esc).join("<br>") : "–";
}

function alertBox(err, title = "Refused") {
  const msg = err instanceof ApiError ? err.text() : String(err);
  modal(`<h2>${esc(title)}</h2><p class="${title === "Refused" ? "error" : "warning"}" id="alert-text">${esc(msg)}</p><form method="dialog"><button class="primary">OK</button></form>`);
}

function renameCalibration(cal, after) {
  modal(`<h2>Calibration ${esc(cal.name)}</h2><form id="edit-form" class="row" autocomplete="off">
    ${text("name", "name", cal.name)}${text("date", "date", cal.date)}${text("comment", "comment", cal.comment)}
    ${select("algorithm", "algorithm", STORE_ALGORITHMS, cal.algorithm)}
    ${select("groups", "default grouping", [["", "–"], ...GROUPINGS], cal.settings.groups || "")}
    ${text("eps", "default exit error", cal.settings.eps ?? "", 'size="8"')}
    ${text("max_iterations", "default max. iterations", cal.settings.max_iterations ?? "", 'size="6"')}
    ${text("site", "site (latitude, longitude[, altitude m])", cal.site || "", 'placeholder="47.5,13.6,1600" size="16"')}
    <button class="primary">Save</button><button type="button" id="edit-cancel">Cancel</button></form>`);
  dialog.querySelector("#edit-cancel").onclick = closeModal;
  onSubmit(dialog.querySelector("#edit-form"), async (v) => {
    await patch(`/api/calibrations/${cal.id}`, { ...v, site: v.site ?? "" }); closeModal(); after();
  });
}

// -- a calibration ------------------------------------------------------------------------------
const RAW_MODES = [["none", "no raw data"], ["gm-dec", "G and M, decimal"], ["gm-hex", "G and M, hex"],
  ["g-dec", "G only, decimal"], ["g-hex", "G only, hex"], ["m-dec", "M only, decimal"], ["m-hex", "M only, hex"]];
const view = { raw: "none", deleted: false, minError: null, colourBy: "group" };

function word(v, hex) { return hex ? (v & 0xffff).toString(16).padStart(4, "0") : String(v); }

function rawCells(s, mode, sensors) {
  if (mode === "none") return "";
  const [which, base] = mode.split("-");
  const hex = base === "hex";
  const pick = (r) => (which === "gm" ? r : which === "g" ? r.slice(0, 3) : r.slice(3));
  let vals = pick(s.raw);
  if (sensors === 2 && s.raw2) vals = vals.concat(pick(s.raw2));
  return vals.map((v) => `<td class="dcell num mono">${word(v, hex)}</td>`).join("");
}
function rawHeads(mode, sensors) {
  if (mode === "none") return "";
  const which = mode.split("-")[0];
  const names = (sfx) => (which === "gm" ? ["gx", "gy", "gz", "mx", "my", "mz"] : which === "g" ? ["gx", "gy", "gz"] : ["mx", "my", "mz"]).map((n) => n + sfx);
  const cols = sensors === 2 ? names("").concat(names("2")) : names("");
  return cols.map((c) => `<th class="num">${c}</th>`).join("");
}

const LEGEND = `<div class="legend">
  <span><i style="background:var(--g-none)"></i>group ≤ 0</span><span><i style="background:var(--g-odd)"></i>odd group</span>
  <span><i style="background:var(--g-even)"></i>even group</span><span><i style="background:var(--d-saturated)"></i>saturated</span>
  <span><i style="background:var(--d-gzero)"></i>G zero</span><span><i style="background:var(--d-deleted)"></i>deleted</span>
  <span><i style="background:var(--d-error)"></i>error &gt; 1°</span><span><i style="background:var(--d-far)"></i>far from its group</span>
  <span><i style="background:var(--d-found)"></i>found by the search</span></div>`;

async function calibration(id) {
  const [cal, fmts, sh] = await Promise.all([get(`/api/calibrations/${id}`),
    get("/api/formats"), get(`/api/calibrations/${id}/shots` + (view.minError !== null ? `?min_error=${view.minError}` : ""))]);
  const latest = cal.latest_result;
  const st = cal.settings;
  main.innerHTML = `<h1>Calibration ${esc(cal.name)} <span class="muted">on ${esc(cal.instrument)}</span></h1>
  <section class="panel row" id="cal-head">
    <span>date <b>${esc(cal.date || "–")}</b></span><span>algorithm <b>${esc(cal.algorithm)}</b> (now ${esc(cal.default_algorithm)})</span>
    <span>${cal.sensors} sensor set${cal.sensors > 1 ? "s" : ""}</span><span id="cal-site">site <b>${esc(cal.site || "–")}</b></span><span id="shot-count"><b>${cal.shots}</b> shots, <b>${cal.deleted}</b> deleted</span>
    ${cal.comment ? `<span>${esc(cal.comment)}</span>` : ""}${cal.origin ? `<span class="muted small">${esc(cal.origin)}</span>` : ""}
    <button id="edit-cal">Edit</button>
    <span class="row"><select id="export-format" aria-label="export format">${fmts.formats.filter((f) => f.writes).map((f) => `<option>${f.name}</option>`).join("")}</select><button id="export">Export</button></span>
    ${latest ? `<a href="/api/calibrations/${id}/report" target="_blank" id="report-link">Report</a>` : ""}
    <a href="#/validate?a=${id}">Validate against another</a>
  </section>
  <div class="grid">
    <section class="panel" id="compute"><h2>Compute</h2>
      <form id="compute-form" class="row" autocomplete="off">
        ${select("algorithm", "algorithm", [["", `the calibration's (${cal.default_algorithm})`], ...ALGORITHMS])}
        ${select("groups", "grouping", [["", st.groups ? `the calibration's (${st.groups})` : "stored groups, else four"], ...GROUPINGS])}
        ${text("eps", "exit error", "", `placeholder="${st.eps ?? "1e-6"}" size="8"`)}
        ${text("max_iterations", "max. iterations", "", `placeholder="${st.max_iterations ?? 200}" size="6"`)}
        ${cal.sensors === 2 ? select("sensor_set", "sensor set", [["", "both"], [1, "1"], [2, "2"]], "", "data-int") : ""}
        <button class="primary" id="compute-button">Compute</button></form>
      <div id="compute-notes"></div>
    </section>
    <section class="panel" id="latest"><h2>Latest result</h2>
      ${latest ? `<p><a href="#/result/${latest.id}" id="latest-link">Result ${latest.id}</a> <span class="muted">${esc(latest.created)} · ${esc(latest.algorithm || latest.origin)} · groups ${esc(latest.policy || "–")}</span></p>
        <div id="latest-verdict"></div>${figuresTable(latest, "fig")}<div id="latest-ml"></div><div id="latest-cv"></div>` : '<p class="muted" id="no-result">No result yet: compute one.</p>'}
    </section>
  </div>
  ${latest ? `<div class="grid"><section class="panel"><div id="hist" class="plot"></div></section>
    <section class="panel"><div class="row"><span>colour by</span>${select("colour", "", [["group", "group"], ["error", "error"]], view.colourBy)}</div><div id="sphere" class="plot tall"></div></section></div>` : ""}
  <section class="panel" id="shots"><h2>Shots</h2>
    <div class="row" id="shot-controls">${select("raw", "raw data", RAW_MODES, view.raw)}${check("show-deleted", "show deleted", view.deleted)}
      <form id="search-form" class="row">${text("min_error", "search: error at least (°)", view.minError ?? "1.0", 'size="5"')}<button>Search</button><button type="button" id="search-clear">Clear</button></form>
      <form id="regroup-form" class="row">${select("policy", "assign groups", [["four", "four at a time"], ["first16", "only first 16"], ["angle", "by angle"], ["reset", "reset to 0"]])}
        ${text("tolerance", "tolerance (°)", "40", 'size="4"')}<button>Group</button></form></div>
    ${LEGEND}<div class="scroll" id="shot-table"></div>
  </section>
  <section class="panel" id="history"><h2>Results, side by side</h2><div class="scroll" id="history-table"></div></section>`;

  const shots = sh.shots;
  const drawShots = () => {
    const rows = shots.filter((s) => view.deleted || s.status === 0);
    main.querySelector("#shot-table").innerHTML = `<table class="shots" id="shot-list"><tr><th class="num">#</th><th class="num">group</th><th class="num">error</th>
      <th class="num">azimuth</th><th class="num">clino</th><th class="num">roll</th>${rawHeads(view.raw, cal.sensors)}<th>flags</th></tr>
      ${rows.map((s) => `<tr data-seq="${s.seq}" class="g-${s.group_colour} d-${s.data_colour}${s.found ? " found" : ""}">
        <td class="gcell num">${s.seq}</td><td class="gcell num">${s.group}</td>
        <td class="dcell ecell num">${s.error_deg === null ? "–" : s.error_deg.toFixed(2)}</td>
        <td class="dcell num">${fmt(s.azimuth_deg, 1)}</td><td class="dcell num">${fmt(s.clino_deg, 1)}</td><td class="dcell num">${fmt(s.roll_deg, 1)}</td>
        ${rawCells(s, view.raw, cal.sensors)}<td class="small">${s.flags.join(", ")}</td></tr>`).join("")}</table>
      <p class="muted small">${rows.length} of ${shots.length} shots shown. Click a shot to edit its group, delete or undelete it.</p>`;
  };
  drawShots();
  main.querySelector("#f-raw").onchange = (e) => { view.raw = e.target.value; drawShots(); };
  main.querySelector("#f-show-deleted").onchange = (e) => { view.deleted = e.target.checked; drawShots(); };
  onSubmit(main.querySelector("#search-form"), async (v) => {
    await get(`/api/calibrations/${id}/shots?min_error=${encodeURIComponent(v.min_error ?? "")}`);
    view.minError = v.min_error; await calibration(id);
  });
  main.querySelector("#search-clear").onclick = () => { view.minError = null; calibration(id); };
  onSubmit(main.querySelector("#regroup-form"), async (v) => {
    await post(`/api/calibrations/${id}/regroup`, v); await calibration(id);
  });
  main.querySelector("#shot-table").addEventListener("click", (ev) => {
    const tr = ev.target.closest("tr[data-seq]");
    if (tr) datum(cal, shots.find((s) => String(s.seq) === tr.dataset.seq));
  });
  main.querySelector("#edit-cal").onclick = () => renameCalibration(cal, () => calibration(id));
  main.querySelector("#export").onclick = async () => {
    try {
      const fmtName = main.querySelector("#export-format").value;
      const w = await download(`/api/calibrations/${id}/export?format=${fmtName}`, exportName(cal, fmts.formats, fmtName));
      if (w.length) alertBox(w.join("\n"), "Exported, with warnings");
    } catch (err) { alertBox(err); }
  };
  onSubmit(main.querySelector("#compute-form"), async (v) => {
    const r = await post(`/api/calibrations/${id}/compute`, v);
    await calibration(id);
    main.querySelector("#compute-notes").innerHTML = `<p class="okmsg" id="computed">Computed result ${r.result.id}.</p>${notes(r.warnings.map((w) => `warning: ${w}`))}`;
  });

  if (latest) {
    fillCrossval(main.querySelector("#latest-cv"), latest.id);
    const full = await get(`/api/results/${latest.id}`);
    main.querySelector("#latest-verdict").innerHTML = verdictBox(full.verdict);
    main.querySelector("#latest-ml").innerHTML = full.sets.map((s) => mlNotes(s, full.sets.length)).join("") + sensorDifference(full.sensor_difference);
    plots.histogram(main.querySelector("#hist"), full.histogram);
    plots.sphere(main.querySelector("#sphere"), full.plot_shots, view.colourBy);
    main.querySelector("#f-colour").onchange = (e) => {
      view.colourBy = e.target.value; plots.sphere(main.querySelector("#sphere"), full.plot_shots, view.colourBy);
    };
  }
  drawHistory(main.querySelector("#history-table"), cal.results);
}

function drawHistory(el, results) {
  if (!results.length) { el.innerHTML = '<p class="muted">No result yet.</p>'; return; }
  const rs = results.slice().reverse();
  const rows = [
    ["created", (r) => esc(r.created.replace("T", " ").replace("+00:00", ""))],
    ["origin", (r) => esc(r.origin)], ["algorithm", (r) => esc(r.algorithm || "–")],
    ["grouping", (r) => esc(r.policy || "–")], ["exit error", (r) => (r.eps === null ? "–" : r.eps.toExponential(0))],
    ["max. iterations", (r) => r.max_iterations ?? "–"], ["iterations", (r) => r.iterations ?? "–"],
    ["converged", (r) => (r.converged === null ? "–" : r.converged ? "yes" : '<span class="error">no</span>')],
    ["average error", (r) => fmt(r.delta_deg, 3, "°")], ["error stddev", (r) => fmt(r.delta_stddev_deg, 3, "°")],
    ["max. error", (r) => fmt(r.max_error_deg, 3, "°")], ["BH delta", (r) => fmt(r.delta_bh, 3)],
    ["magn. dip", (r) => fmt(r.dip_deg, 2, "°")], ["roll diff.", (r) => fmt(r.roll_diff_deg, 2, "°")],
    ["non-linear", (r) => (r.nonlinear ? "yes" : "no")],
    ["block", (r) => `<span class="mono small">${esc((r.coeff_hex || "–").slice(0, 16))}…</span>`],
  ];
  el.innerHTML = `<table class="side" id="history-side"><tr><th></th>${rs.map((r, i) => `<th class="num${i === 0 ? " current" : ""}"><a href="#/result/${r.id}">result ${r.id}</a>${i === 0 ? " (latest)" : ""}</th>`).join("")}</tr>
    ${rows.map(([label, f]) => `<tr><td class="muted">${label}</td>${rs.map((r) => `<td class="num">${f(r)}</td>`).join("")}</tr>`).join("")}</table>`;
}

function datum(cal, s) {
  const deleted = s.status !== 0;
  modal(`<h2>Shot ${s.seq}</h2>
    <p>azimuth ${fmt(s.azimuth_deg, 1)}°, clino ${fmt(s.clino_deg, 1)}°, roll ${fmt(s.roll_deg, 1)}° <span class="muted">(uncalibrated)</span><br>
    error ${s.error_deg === null ? "–" : s.error_deg.toFixed(4) + "°"} · raw <span class="mono">${s.raw.join(" ")}</span>
    ${s.flags.length ? `<br><span class="warning">${s.flags.join(", ")}</span>` : ""}</p>
    ${deleted ? `<p>This shot is deleted.</p><div class="row"><button class="primary" id="undelete">Undelete</button><button id="datum-cancel">Cancel</button></div>`
    : `<form id="datum-form" class="row" autocomplete="off">${text("group", "group", s.group, 'size="5"')}
      ${select("regroup", "then regroup the shots after it", [["none", "no"], ["four", "four at a time"], ["first16", "only first 16"], ["angle", "by angle"]])}
      ${text("tolerance", "tolerance (°)", "40", 'size="4"')}
      <button class="primary" id="datum-ok">OK</button><button type="button" class="danger" id="delete-shot">Delete</button><button type="button" id="datum-cancel">Cancel</button></form>`}`);
  dialog.querySelector("#datum-cancel").onclick = closeModal;
  if (deleted) {
    dialog.querySelector("#undelete").onclick = async () => {
      await post(`/api/calibrations/${cal.id}/shots/undelete`, { seqs: [s.seq] }); closeModal(); calibration(cal.id);
    };
    return;
  }
  const form = dialog.querySelector("#datum-form");
  onSubmit(form, async (v) => { await patch(`/api/calibrations/${cal.id}/shots/${s.seq}`, v); closeModal(); calibration(cal.id); });
  dialog.querySelector("#delete-shot").onclick = async () => {
    try {
      await post(`/api/calibrations/${cal.id}/shots/delete`, { seqs: [s.seq] }); closeModal(); calibration(cal.id);
    } catch (err) { showErrors(form, err); }
  };
}

// -- a result -----------------------------------------------------------------------------------
function coefficientTable(s) {
  const f = (x) => fmt(x, 4);
  const rows = [];
  for (const [name, b, a] of [["G", s.bG, s.aG], ["M", s.bM, s.aM]]) {
    for (let k = 0; k < 3; k++) rows.push(`<tr><td>${name}${"xyz"[k]}</td><td class="num">${f(b[k])}</td>${a[k].map((v) => `<td class="num">${f(v)}</td>`).join("")}</tr>`);
  }
  rows.push(`<tr><td>NL</td><td></td>${s.nL.map((v) => `<td class="num">${f(v)}</td>`).join("")}</tr>`);
  return `<table class="coefficients"><tr><th></th><th class="num">b</th><th class="num">a·x</th><th class="num">a·y</th><th class="num">a·z</th></tr>${rows.join("")}</table>
    <p class="small">block <span class="mono hex">${esc(s.coeff_hex || "")}</span></p>`;
}

async function result(id) {
  const r = await get(`/api/results/${id}`);
  const cal = r.calibration;
  main.innerHTML = `<h1>Result ${r.id} <span class="muted">of <a href="#/calibration/${cal.id}">${esc(cal.name)}</a> on ${esc(cal.instrument)}</span></h1>
  <section class="panel row"><span>${esc(r.created)}</span><span>${r.imported ? `imported from <b>${esc(r.origin)}</b>` : `algorithm <b>${esc(r.algorithm)}</b>, grouping <b>${esc(r.policy)}</b>, exit error ${r.eps}, at most ${r.max_iterations} iterations`}</span>
    <a href="#/instrument?result=${r.id}">Write to the instrument…</a></section>
  <div class="grid">
    ${r.sets.map((s) => `<section class="panel"><h2>Coefficients${r.sets.length > 1 ? `, sensor set ${s.sensor_set}` : ""}</h2>${coefficientTable(s)}
      ${verdictBox(s.verdict)}${figuresTable(s, r.sets.length > 1 ? "" : "res")}${s.choice ? `<p class="small muted">auto: ${esc(s.choice)}</p>` : ""}
      ${mlNotes(s)}${resultWarnings([s])}</section>`).join("")}
    ${r.sensor_difference ? `<section class="panel">${sensorDifference(r.sensor_difference)}</section>` : ""}
    <section class="panel"><h2>Errors</h2><div id="cv"></div><div id="hist" class="plot"></div></section>
  </div>
  <div class="grid">
    <section class="panel"><h2>Per group</h2><div id="groups-plot" class="plot"></div>
      ${r.groups.length ? `<table><tr><th class="num">run</th><th class="num">group</th><th>shots</th><th class="num">mean</th><th class="num">max</th></tr>
        ${r.groups.map((g, i) => `<tr><td class="num">${i + 1}</td><td class="num">${g.group}</td><td>${g.seqs.join(", ")}</td><td class="num">${fmt(g.mean_error_deg, 3, "°")}</td><td class="num">${fmt(g.max_error_deg, 3, "°")}</td></tr>`).join("")}</table>` : '<p class="muted">No per-group errors (an imported block).</p>'}</section>
    <section class="panel" id="flagged"><h2>Flagged shots</h2>${r.flagged.length ? `<table><tr><th class="num">shot</th><th class="num">group</th><th class="num">error</th><th>why</th></tr>
      ${r.flagged.map((f) => `<tr><td class="num">${f.seq}</td><td class="num">${f.group}</td><td class="num">${fmt(f.error_deg, 2, "°")}</td><td>${f.reasons.map(esc).join("; ")}</td></tr>`).join("")}</table>` : '<p class="muted">None.</p>'}</section>
  </div>
  <div class="grid">
    <section class="panel"><div class="row"><span>colour by</span>${select("colour", "", [["group", "group"], ["error", "error"]], view.colourBy)}</div><div id="sphere" class="plot tall"></div></section>
    <section class="panel"><h2>Coverage</h2><div id="coverage">${r.coverage && r.coverage.available ? `
      <div class="row"><table class="figures" id="coverage-figures"><tr><td>raw</td><td id="cov-raw">${fmt(r.coverage.raw_percent, 1, " %")}</td><td>calibrated</td><td>${fmt(r.coverage.calibrated_percent, 1, " %")}</td>
        <td>G</td><td>${fmt(r.coverage.g_percent, 1, " %")}</td><td>M</td><td>${fmt(r.coverage.m_percent, 1, " %")}</td><td>roll</td><td>${fmt(r.coverage.roll_percent, 1, " %")}</td></tr></table>
        ${r.coverage.discs.length > 1 ? select("cover-kind", "discs", r.coverage.discs.map((d) => [d.kind, d.kind])) : ""}</div>
      ${r.coverage.warning ? `<p class="warning">${esc(r.coverage.warning)}</p>` : ""}<div id="coverage-plot" class="plot"></div>`
      : `<p class="muted" id="coverage-missing">${esc((r.coverage && r.coverage.message) || "no coverage")}</p>`}</div></section>
  </div>
  <section class="panel"><div id="diag" class="plot tall">${r.diagnostics ? "" : '<p class="muted">Per-shot |G|, |M| and G-M angle need a computed result.</p>'}</div></section>`;
  plots.histogram(main.querySelector("#hist"), r.histogram);
  if (r.groups.length) plots.groupBars(main.querySelector("#groups-plot"), r.groups);
  plots.sphere(main.querySelector("#sphere"), r.plot_shots, view.colourBy);
  main.querySelector("#f-colour").onchange = (e) => { view.colourBy = e.target.value; plots.sphere(main.querySelector("#sphere"), r.plot_shots, view.colourBy); };
  if (r.diagnostics) plots.diagnostics(main.querySelector("#diag"), r.diagnostics);
  if (r.coverage && r.coverage.available) {
    plots.coverageDiscs(main.querySelector("#coverage-plot"), r.coverage, "raw");
    const k = main.querySelector("#f-cover-kind");
    if (k) k.onchange = () => plots.coverageDiscs(main.querySelector("#coverage-plot"), r.coverage, k.value);
  }
  fillCrossval(main.querySelector("#cv"), r.id);
}

// -- validation, checks -------------------------------------------------------------------------
async function validatePage(params) {
  const cals = await get("/api/calibrations");
  const opts = cals.calibrations.map((c) => [c.id, `${c.name} (${c.instrument})`]);
  main.innerHTML = `<h1>Validate two calibrations</h1>
    <section class="panel"><p class="muted">Each calibration's coefficients on the other's shots, and the difference of the directions the two give for every shot of both.</p>
    <form id="validate-form" class="row">${select("a", "current calibration", opts, params.get("a") || "", "data-int")}${select("b", "other calibration", opts, params.get("b") || (opts[1] ? opts[1][0] : ""), "data-int")}<button class="primary">Validate</button></form>
</section>
    <div id="validation"></div>`;
  onSubmit(main.querySelector("#validate-form"), async (v) => {
    const r = await get(`/api/validate?a=${v.a}&b=${v.b}`);
    const col = (c) => `<section class="panel"><h2><a href="#/calibration/${c.id}">${esc(c.name)}</a> <span class="muted">${esc(c.instrument)}</span></h2>
      <p>${c.shots} shots, result <a href="#/result/${c.latest_result.id}">${c.latest_result.id}</a></p>${figuresTable(c.latest_result)}</section>`;
    const val = r.validation;
    const out = main.querySelector("#validation");
    const stat = (label, s) => `<tr><td>${label}</td><td class="num">${fmt(s.mean_deg, 3, "°")}</td><td class="num">${fmt(s.stddev_deg, 3, "°")}</td><td class="num">${fmt(s.max_deg, 3, "°")}</td><td class="num">${s.values_deg.length}</td></tr>`;
    out.innerHTML = `<div class="grid">${col(r.a)}${col(r.b)}</div>
      <section class="panel" id="validation-result">${val.available ? `<h2>Validation of ${esc(r.b.name)} against ${esc(r.a.name)}</h2>
        <table><tr><th></th><th class="num">mean</th><th class="num">stddev</th><th class="num">max</th><th class="num">shots</th></tr>
        ${stat(`accuracy of ${esc(r.b.name)} on the shots of ${esc(r.a.name)}`, val.b_on_a)}${stat(`accuracy of ${esc(r.a.name)} on the shots of ${esc(r.b.name)}`, val.a_on_b)}
        ${stat("direction difference over both", val.difference)}</table>
        <div class="grid"><div id="hist-b-on-a" class="plot"></div><div id="hist-a-on-b" class="plot"></div><div id="hist-diff" class="plot"></div></div>`
        : `<p class="muted">${esc(val.message)}</p>`}</section>`;
    if (val.available) {
      const bins = (vals, width) => {
        const counts = new Array(40).fill(0); let over = 0;
        for (const x of vals) { const k = Math.floor(x / width); if (k >= 0 && k < 40) counts[k]++; else if (k >= 40) over++; }
        return { bin_deg: width, counts, over };
      };
      const draw = (id, vals, title) => plots.histogram(out.querySelector(id), bins(vals, 0.05), title, 2.0);
      draw("#hist-b-on-a", val.b_on_a.values_deg, `${r.b.name} on ${r.a.name}`);
      draw("#hist-a-on-b", val.a_on_b.values_deg, `${r.a.name} on ${r.b.name}`);
      draw("#hist-diff", val.difference.values_deg, "direction differences");
    }
  });
  if (params.get("a") && params.get("b")) main.querySelector("#validate-form").requestSubmit();
}

function legTable(legs) {
  return `<table id="legs"><tr><th>leg</th><th class="num">shots</th><th class="num">length</th><th class="num">roll spread (RMS / max)</th><th class="num">forward-back</th><th>flags</th></tr>
    ${legs.map((l) => `<tr class="${l.roll_flagged || l.back_flagged ? "flagged" : ""}"><td class="nowrap">${esc(l.from)}–${esc(l.to)}</td><td class="num">${l.shots}</td><td class="num">${fmt(l.length, 2)}</td>
      <td class="num">${fmt(l.spread_rms_deg, 2, "°")} / ${fmt(l.spread_max_deg, 2, "°")}</td><td class="num">${fmt(l.back_deg, 2, "°")}</td>
      <td class="error">${[l.roll_flagged ? "roll spread" : "", l.back_flagged ? "forward and back disagree" : ""].filter(Boolean).join(", ")}</td></tr>`).join("")}</table>`;
}

async function checksPage() {
  const cals = await get("/api/calibrations");
  const computed = cals.calibrations.filter((c) => c.latest_result && !c.latest_result.imported);
  main.innerHTML = `<h1>Checks</h1>
    <div class="grid">
    <section class="panel"><h2>Survey shots</h2><p class="muted small">Legs shot at several rolls and forward and back, and triangle closures. A CSV with the header <code>from,to,length,azimuth,clino,roll</code>, or Survex data lines.</p>
      <form id="survey-form" class="row">${field("file", "file", '<input type="file" id="f-survey-file" name="file">')}
        ${text("roll_spread_deg", "roll spread limit (°)", "0.5", 'size="4"')}${text("back_deg", "forward-back limit (°)", "1.0", 'size="4"')}<button class="primary">Check</button></form>
      <div id="survey-result"></div></section>
    <section class="panel"><h2>Raw check shots</h2><p class="muted small">Shots taken in calibration mode, in the simple CSV with two more columns, <code>leg</code> and <code>back</code>, judged under each calibration chosen and each result file given (as <code>distoxcal calibrate --json</code> writes it), best first.</p>
      <form id="raw-form" class="row">${field("file", "file", '<input type="file" id="f-raw-file" name="file">')}
        ${field("calibration_ids", "calibrations", `<select id="f-calibration_ids" name="calibration_ids" multiple size="4">${computed.map((c) => `<option value="${c.id}">${esc(c.name)} (${esc(c.instrument)})</option>`).join("")}</select>`)}
        ${field("result_files", "or results' JSON files", '<input type="file" id="f-result-files" name="result_files" multiple accept=".json,application/json">')}
        ${text("roll_spread_deg", "roll spread limit (°)", "0.5", 'size="4"')}${text("back_deg", "forward-back limit (°)", "1.0", 'size="4"')}<button class="primary">Judge</button></form>
      <div id="raw-result"></div></section></div>`;
  const upload = (form, url, extra) => async (v) => {
    const fd = new FormData();
    const file = form.querySelector("[name=file]").files[0];
    if (!file) throw new ApiError(422, [{ loc: ["body", "file"], msg: "choose a file" }]);
    fd.append("file", file, file.name);
    for (const k of ["roll_spread_deg", "back_deg"]) if (v[k] !== undefined) fd.append(k, v[k]);
    if (extra) extra(fd);
    return api("POST", url, fd);
  };
  const sf = main.querySelector("#survey-form");
  onSubmit(sf, async (v) => {
    const r = await upload(sf, "/api/checks/survey")(v);
    main.querySelector("#survey-result").innerHTML = `<p>${r.flagged.length ? `<span class="error" id="survey-flagged">Flagged: ${r.flagged.map(esc).join(", ")}</span>` : '<span class="okmsg" id="survey-flagged">No leg flagged.</span>'}</p>
      ${legTable(r.legs)}${r.triangles.length ? `<h3>Triangles</h3><table><tr><th>stations</th><th class="num">closure</th><th class="num">% of the loop</th><th class="num">degrees</th><th></th></tr>
      ${r.triangles.map((t) => `<tr><td>${esc((t.stations || []).join("–"))}</td><td class="num">${fmt(t.closure, 3)}</td><td class="num">${fmt(t.percent, 2)}</td><td class="num">${fmt(t.closure_deg, 2, "°")}</td><td class="error">${t.flagged ? "flagged" : ""}</td></tr>`).join("")}</table>` : ""}`;
  });
  const rf = main.querySelector("#raw-form");
  onSubmit(rf, async (v) => {
    const ids = [...rf.querySelector("[name=calibration_ids]").selectedOptions].map((o) => o.value);
    const results = [...rf.querySelector("[name=result_files]").files];
    if (!ids.length && !results.length) throw new ApiError(422, [{ loc: ["body", "calibration_ids"], msg: "choose at least one calibration, or a result's JSON file" }]);
    delete v.calibration_ids;
    const r = await upload(rf, "/api/checks/raw", (fd) => {
      ids.forEach((i) => fd.append("calibration_ids", i));
      results.forEach((f) => fd.append("result_files", f, f.name));
    })(v);
    main.querySelector("#raw-result").innerHTML = `<table id="ranking"><tr><th class="num">rank</th><th>calibration</th><th class="num">score (RMS)</th><th class="num">roll spread RMS</th><th class="num">forward-back RMS</th><th>flagged legs</th></tr>
      ${r.ranking.map((c, i) => `<tr><td class="num">${i + 1}</td><td>${esc(c.name)}</td><td class="num">${fmt(c.score_deg, 3, "°")}</td><td class="num">${fmt(c.spread_rms_deg, 3, "°")}</td><td class="num">${fmt(c.back_rms_deg, 3, "°")}</td><td>${(c.flagged || []).map(esc).join(", ")}</td></tr>`).join("")}</table>`;
  });
}

async function apiPage() {
  const schema = await get("/openapi.json");
  const rows = [];
  for (const [path, ops] of Object.entries(schema.paths)) {
    for (const [method, op] of Object.entries(ops)) rows.push(`<tr><td class="mono">${method.toUpperCase()}</td><td class="mono">${esc(path)}</td><td>${esc(op.summary || "")}</td><td class="small">${esc((op.description || "").split("\n")[0])}</td></tr>`);
  }
  main.innerHTML = `<h1>The JSON API</h1><section class="panel"><p>${esc(schema.info.description).replace(/\n\n/g, "<br><br>")}</p>
    <p>The schema: <a href="/openapi.json" target="_blank">/openapi.json</a> (OpenAPI ${esc(schema.openapi)}).</p>
    <table><tr><th>method</th><th>path</th><th>what</th><th>details</th></tr>${rows.join("")}</table></section>`;
}

// -- the instrument -----------------------------------------------------------------------------
async function instrumentPage(params) {
  const [status, ports, ins, cals] = await Promise.all([get("/api/device"), get("/api/device/ports"), get("/api/instruments"), get("/api/calibrations"), families()]);
  const preInst = ins.instruments.find((i) => String(i.id) === params.get("instrument"));
  const talking = familyList.filter((f) => f.link);
  const preFam = preInst ? familyOf(preInst.family) : null;
  const fam = preFam && preFam.link ? preFam.key : (familyOf(status.family) || { key: "x310" }).key;
  const transport = status.connected ? status.transport : (preInst && preInst.address && ["ble", "cavway"].includes(fam) ? "ble" : "serial");
  const resultParam = params.get("result");
  main.innerHTML = `<h1>Instrument</h1>
  <div class="grid">
    <section class="panel" id="connect"><h2>Connection</h2><div id="device-status"></div>
      <form id="connect-form" class="row" autocomplete="off">
        ${select("family", "family", [["", "ask the instrument (serial port)"], ...talking.map((f) => [f.key, f.title])], fam)}
        ${select("transport", "by", [["serial", "serial port (Bluetooth SPP)"], ["ble", "Bluetooth LE"], ["simulated", "a simulated instrument"]], transport)}
        ${text("port", "serial port", status.connected && status.transport === "serial" ? status.link : "", `list="port-list" placeholder="/dev/rfcomm0"`)}<datalist id="port-list">${ports.serial.map((p) => `<option value="${esc(p.port)}">${esc(p.description)}</option>`).join("")}</datalist>
        ${text("address", "BLE address", preInst && preInst.address ? preInst.address : "")}
        ${text("shot_interval", "simulator: seconds per shot", "1.0", 'size="4"')}
        ${select("instrument_id", "instrument in the store", [["", "by its name or address"], ...ins.instruments.map((i) => [i.id, i.name])], preInst ? preInst.id : "", "data-int")}
        <button class="primary" id="connect-button">Connect</button><button type="button" id="disconnect">Disconnect</button></form>
    </section>
    <section class="panel" id="mode"><h2>Calibration mode</h2><p id="mode-state"></p>
      <div class="row"><button id="mode-on">On</button><button id="mode-off">Off</button><button id="read-coeff">Read coefficients</button></div><div id="mode-notes"></div><div id="coeff-read"></div></section>
  </div>
  <div class="grid">
    <section class="panel" id="download"><h2>Download</h2>
      <form id="download-form" class="row" autocomplete="off">
        ${select("calibration_id", "into calibration", [["", "a new one:"], ...cals.calibrations.map((c) => [c.id, `${c.name} (${c.instrument}, ${c.shots} shots)`])], "", "data-int")}
        ${text("new_name", "new calibration", "")}${check("add_instrument", "add the instrument to the store if it is new")}${text("count", "at most (shots)", "", 'size="5"')}${text("idle", "stop when idle (s, 0: never)", "0", 'size="4"')}
        <button class="primary" id="download-start">Start</button><button type="button" id="download-stop">Stop</button></form>
      <p id="download-state" class="muted"></p>
      <div class="scroll" style="max-height:22rem"><table id="live-shots"><tr><th class="num">#</th><th class="num">gx</th><th class="num">gy</th><th class="num">gz</th><th class="num">mx</th><th class="num">my</th><th class="num">mz</th></tr></table></div>
    </section>
    <section class="panel" id="upload"><h2>Write coefficients</h2>
      <form id="upload-form" class="row">${select("result_id", "result", [["", "choose a result"], ...cals.calibrations.filter((c) => c.latest_result).map((c) => [c.latest_result.id, `${c.name}: latest, result ${c.latest_result.id} (${fmt(c.latest_result.delta_deg, 2, "°")})`]),
        ...(resultParam && !cals.calibrations.some((c) => c.latest_result && String(c.latest_result.id) === resultParam) ? [[resultParam, `result ${resultParam}`]] : [])], resultParam || "", "data-int")}
        <button class="primary" id="upload-check">Check and write…</button></form><div id="upload-result"></div>
      <h3>Events</h3><div class="log" id="event-log"></div></section>
  </div>`;

  const showStatus = (s) => {
    const el = main.querySelector("#device-status");
    el.innerHTML = s.connected
      ? `<p class="okmsg" id="connected">Connected: <b>${esc(s.title)}</b> on <span class="mono">${esc(s.link)}</span>, firmware ${esc(s.firmware)}${s.nonlinear_supported ? ", takes non-linear terms" : ", linear only"}.</p>`
      : '<p class="muted" id="not-connected">Not connected.</p>';
    main.querySelector("#mode-state").innerHTML = s.connected ? `Calibration mode <span class="pill ${s.calibration_mode ? "on" : "off"}" id="mode-pill">${s.calibration_mode ? "on" : "off"}</span>` : '<span class="muted">–</span>';
    const dl = s.download;
    main.querySelector("#download-state").textContent = dl ? `${dl.running ? "downloading into" : "downloaded into"} ${dl.name}: ${dl.taken} shot(s)${dl.reason ? ` (${dl.reason})` : ""}${dl.error ? `: ${dl.error}` : ""}` : "";
  };
  showStatus(status);

  const log = main.querySelector("#event-log");
  const live = main.querySelector("#live-shots");
  const logLine = (t, cls = "") => { const p = document.createElement("div"); p.className = `event ${cls}`; p.textContent = `${new Date().toLocaleTimeString()} ${t}`; log.prepend(p); };
  const source = new EventSource(`/api/device/events?after=${status.last_event}`);
  const refresh = async () => showStatus(await get("/api/device"));
  source.addEventListener("shot", (e) => {
    const d = JSON.parse(e.data);
    const tr = document.createElement("tr");
    tr.className = "live-shot";
    tr.innerHTML = `<td class="num">${d.seq}</td>${d.raw.map((v) => `<td class="num mono">${v}</td>`).join("")}`;
    live.querySelector("tbody").appendChild(tr);
    main.querySelector("#download-state").textContent = `downloading: ${d.taken} shot(s), the latest is shot ${d.seq}`;
  });
  for (const kind of ["connected", "disconnected", "mode", "download", "done", "error", "upload"]) {
    source.addEventListener(kind, (e) => {
      // The stream closes every so often and the browser reconnects: that is an "error" event
      // without data, not an event of the instrument.
      if (e.data === undefined) return;
      let d = {};
      try { d = JSON.parse(e.data); } catch { d = { message: e.data }; }
      logLine(eventWords(kind, d), kind === "error" || (kind === "upload" && !d.ok) ? "error" : "");
      refresh();
    });
  }
  leave = () => source.close();

  const connectForm = main.querySelector("#connect-form");
  const showFields = () => {
    const t = connectForm.querySelector("[name=transport]").value;
    const show = (n, on) => { const f = connectForm.querySelector(`[name=${n}]`); f.disabled = !on; f.closest(".field").style.display = on ? "" : "none"; };
    show("port", t === "serial"); show("address", t === "ble"); show("shot_interval", t === "simulated");
  };
  connectForm.querySelector("[name=transport]").onchange = showFields;
  showFields();
  onSubmit(connectForm, async (v) => { showStatus(await post("/api/device/connect", v)); });
  main.querySelector("#disconnect").onclick = async () => { showStatus(await post("/api/device/disconnect")); };
  const modeButton = (on) => async () => {
    const n = main.querySelector("#mode-notes");
    n.innerHTML = "";
    try { showStatus(await post("/api/device/mode", { on })); } catch (err) { n.innerHTML = `<p class="error">${esc(err instanceof ApiError ? err.text() : err)}</p>`; }
  };
  main.querySelector("#mode-on").onclick = modeButton(true);
  main.querySelector("#mode-off").onclick = modeButton(false);
  main.querySelector("#read-coeff").onclick = async () => {
    const el = main.querySelector("#coeff-read");
    try {
      const c = await post("/api/device/coefficients");
      el.innerHTML = c.sets.map((s) => coefficientTable({ ...s, coeff_hex: c.coeff_hex })).join("");
    } catch (err) { el.innerHTML = `<p class="error">${esc(err instanceof ApiError ? err.text() : err)}</p>`; }
  };
  onSubmit(main.querySelector("#download-form"), async (v) => {
    if (v.calibration_id !== undefined) { delete v.new_name; delete v.add_instrument; }
    showStatus(await post("/api/device/download", v));
  });
  main.querySelector("#download-stop").onclick = async () => {
    try { showStatus(await post("/api/device/download/stop")); } catch (err) { alertBox(err); }
  };
  onSubmit(main.querySelector("#upload-form"), async (v) => {
    const c = await post("/api/device/upload/check", v);
    const out = main.querySelector("#upload-result");
    if (c.errors.length) { out.innerHTML = `<p class="error">Cannot write:</p>${notes(c.errors, "error")}`; return; }
    const d = modal(`<h2>Write coefficients</h2><p>${esc(c.question)}</p>${c.warnings.length ? `<p class="warning">Warnings:</p>${notes(c.warnings)}` : "<p>No warnings.</p>"}
      <p class="small">The instrument's coefficients are read and kept as a backup first, then the new ones are written and read back; on any mismatch the old ones are written back.</p>
      <form method="dialog" class="row"><button value="ok" class="primary" id="upload-confirm">Write${c.warnings.length ? " despite the warnings" : ""}</button><button value="cancel" id="upload-cancel">Cancel</button></form>`);
    d.addEventListener("close", async () => {
      if (d.returnValue !== "ok") { out.innerHTML = '<p class="muted">Not written.</p>'; return; }
      out.innerHTML = '<p class="muted">Writing…</p>';
      try {
        const w = await post("/api/device/upload", { result_id: c.result_id, confirm: c.confirm });
        out.innerHTML = `<p class="${w.ok ? "okmsg" : "error"}" id="upload-done">${w.ok ? "The instrument holds the new coefficients" : "The instrument holds its old coefficients"}: ${esc(w.message)}${(w.backup_id ?? w.backup_result_id) ? ` (the old block is kept as backup ${w.backup_id ?? w.backup_result_id})` : ""}.</p>`;
      } catch (err) { out.innerHTML = `<p class="error">${esc(err instanceof ApiError ? err.text() : err)}</p>`; }
    }, { once: true });
  });
}

// An event of the instrument, in words.
function eventWords(kind, d) {
  const shots = (n) => `${n ?? 0} shot${n === 1 ? "" : "s"}`;
  switch (kind) {
    case "connected": return `Connected to ${familyTitle(d.family)} on ${d.link}${d.firmware ? `, firmware ${d.firmware}` : ""}; calibration mode ${d.calibration_mode ? "on" : "off"}.`;
    case "disconnected": return `Disconnected${d.link ? ` from ${d.link}` : ""}.`;
    case "mode": return `Calibration mode ${d.calibration_mode ? "on" : "off"}.`;
    case "download": return `Downloading into ${d.name}.`;
    case "done": return `Download finished: ${shots(d.taken)}${d.reason ? ` (${d.reason})` : ""}.`;
    case "error": return `The download stopped after ${shots(d.taken)}: ${d.message || "an error"}.`;
    case "upload": return d.ok ? `Coefficients of result ${d.result_id} written: ${d.message}` : `Writing the coefficients of result ${d.result_id} failed: ${d.message}`;
    default: return `${kind}.`;
  }
}

// -- router -------------------------------------------------------------------------------------
async function route() {
  if (leave) { leave(); leave = null; }
  closeModal();
  delete main.dataset.ready;
  const hash = location.hash.replace(/^#/, "") || "/";
  const [path, query] = hash.split("?");
  const params = new URLSearchParams(query || "");
  const parts = path.split("/").filter(Boolean);
  const nav = parts[0] || "home";
  for (const a of document.querySelectorAll("header nav a")) a.classList.toggle("active", a.dataset.nav === nav);
  try {
    if (!parts.length) await home();
    else if (parts[0] === "calibration") await calibration(Number(parts[1]));
    else if (parts[0] === "result") await result(Number(parts[1]));
    else if (parts[0] === "validate") await validatePage(params);
    else if (parts[0] === "checks") await checksPage();
    else if (parts[0] === "instrument") await instrumentPage(params);
    else if (parts[0] === "api") await apiPage();
    else main.innerHTML = "<p>No such page.</p>";
    main.dataset.ready = hash;
  } catch (err) {
    main.innerHTML = `<p class="error" id="page-error">${esc(err instanceof ApiError ? err.text() : err)}</p>`;
    main.dataset.ready = hash;
  }
}

window.addEventListener("hashchange", route);
get("/api/version").then((v) => { document.getElementById("status").textContent = `distoxcal ${v.version} · ${v.db}`; });
route();
void clearErrors;
