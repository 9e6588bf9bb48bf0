// The pieces every page of the workbench shares: form fields, dialogs, the families, the verdict
// and the figures of a result.
import { ApiError, authHeaders, esc, fmt, get, onSubmit, patch } from "./api.js";

export const main = document.getElementById("main");
export const dialog = document.getElementById("dialog");
// The router's hooks: what the current page does when the page changes (close an event stream),
// and how a page asks for the current page to be drawn again.
export const page = { leave: null, route: null };

// -- small pieces -------------------------------------------------------------------------------
export function field(name, label, input) {
  return `<div class="field"><label for="f-${name}">${label}</label>${input}</div>`;
}
export function text(name, label, value = "", attrs = "") {
  return field(name, label, `<input id="f-${name}" name="${name}" value="${esc(value)}" ${attrs}>`);
}
export function select(name, label, options, value = "", attrs = "") {
  const opts = options.map(([v, t]) => `<option value="${esc(v)}"${String(v) === String(value) ? " selected" : ""}>${esc(t)}</option>`).join("");
  return field(name, label, `<select id="f-${name}" name="${name}" ${attrs}>${opts}</select>`);
}
export function check(name, label, on = false) {
  return `<div class="field check"><input type="checkbox" id="f-${name}" name="${name}"${on ? " checked" : ""}><label for="f-${name}">${label}</label></div>`;
}
// The instrument families, as distoxcal.instruments defines them (GET /api/families).
export let familyList = null;
export async function families() {
  if (!familyList) familyList = (await get("/api/families")).families;
  return familyList;
}
// The family a stored value names (its key, or a name files use for it), or null.
export function familyOf(value) {
  const v = String(value ?? "").toLowerCase();
  return (familyList || []).find((f) => f.key === v || f.title.toLowerCase() === v || f.aliases.some((a) => a.toLowerCase() === v)) || null;
}
export function familyTitle(value) { const f = familyOf(value); return f ? f.title : String(value ?? ""); }
export function familyOptions() { return familyList.map((f) => [f.key, f.title]); }
export const ALGORITHMS = [["auto", "auto (by instrument and cross-validation)"], ["linear", "linear (Heeb)"],
  ["nonlinear", "non-linear (Heeb)"], ["min", "min (TopoDroid)"], ["ml", "maximum likelihood"]];
export const STORE_ALGORITHMS = [["auto", "auto"], ["linear", "linear"], ["nonlinear", "non-linear"]];
// The grouping policies, as distoxcal.grouping lists them (GET /api/policies): name, words,
// default tolerance. Loaded once, before the first page (app.js).
export let policyList = null;
export async function policies() {
  if (!policyList) policyList = (await get("/api/policies")).policies;
  return policyList;
}
// [name, words] of each policy; without "file" (the stored groups) where groups are assigned.
export function groupings(withFile = true) {
  return policyList.filter((p) => withFile || p.name !== "file").map((p) => [p.name, p.title]);
}
// The default tolerance (degrees) of the policy that takes one.
export function tolerance() { return String(policyList.find((p) => p.tolerance !== null).tolerance); }

export function notes(list, cls = "warning") {
  return list && list.length ? `<ul class="notes ${cls}">${list.map((n) => `<li>${esc(n)}</li>`).join("")}</ul>` : "";
}

export function modal(markup) {
  dialog.innerHTML = markup;
  if (!dialog.open) dialog.showModal();
  return dialog;
}
export function closeModal() { if (dialog.open) dialog.close(); dialog.innerHTML = ""; }

export function confirmBox(message, ok = "OK", danger = false) {
  return new Promise((resolve) => {
    const d = modal(`<form method="dialog"><p>${message}</p><div class="row">
      <button value="ok" class="${danger ? "danger" : "primary"}" id="confirm-ok">${esc(ok)}</button>
      <button value="cancel" id="confirm-cancel">Cancel</button></div></form>`);
    d.addEventListener("close", () => resolve(d.returnValue === "ok"), { once: true });
  });
}

export async function download(url, fallbackName) {
  const resp = await fetch(url, { headers: authHeaders(), credentials: "omit" });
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
export const VERDICT_WORDS = { good: "good", doubtful: "doubtful: look before you write it", bad: "bad: do not write it to the instrument" };
export function verdictBox(v) {
  if (!v || !v.level) return "";
  const reasons = (v.reasons || []).map((r) => `<li>${esc(r.text || r.code)}</li>`).join("");
  return `<div class="verdict verdict-${esc(v.level)}" data-level="${esc(v.level)}"><b>Verdict: ${esc(VERDICT_WORDS[v.level] || v.level)}</b>${reasons ? `<ul class="notes">${reasons}</ul>` : ""}</div>`;
}

// What maximum likelihood adds: the uncertainty bound, the noise, the outliers.
export function mlNotes(s, nsets = 1) {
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
export function resultWarnings(sets) {
  const ws = [...new Set(sets.flatMap((s) => s.warnings || []))];
  return ws.length ? `<ul class="notes warning result-warnings">${ws.map((w) => `<li>warning: ${esc(w)}</li>`).join("")}</ul>` : "";
}

// The angle between the directions the two sensor sets give.
export function sensorDifference(d) {
  if (!d) return "";
  return `<p class="small" id="sensor-difference">Direction difference of the two sensor sets: ${fmt(d.mean_deg, 3, "°")} ± ${fmt(d.stddev_deg, 3, "°")} (max ${fmt(d.max_deg, 3, "°")})</p>`;
}

export function figuresTable(s, id = "") {
  const p = id ? `id="${id}-` : "";
  const row = (key, label, value) => `<tr><td>${label}</td><td ${p ? `${p}${key}"` : ""}>${value}</td></tr>`;
  return `<table class="figures">
    ${row("delta", "Average error", `${fmt(s.delta_deg, 3, "°")} <span class="muted" title="Beat Heeb's figure of the fit, as TopoDroid computes it">(Heeb's delta ${fmt(s.delta_bh, 3)})</span>`)}
    ${row("stddev", "Error stddev", fmt(s.delta_stddev_deg, 3, "°"))}
    ${row("max", "Max. error", fmt(s.max_error_deg, 3, "°"))}
    ${row("iterations", "Iterations", `${s.iterations ?? "–"} ${s.converged === false ? '<span class="error">not converged</span>' : ""}`)}
    ${row("dip", "Magn. dip", fmt(s.dip_deg, 2, "°"))}
    ${row("roll", "Roll diff.", fmt(s.roll_diff_deg, 2, "°"))}
  </table>`;
}

export function spreadRows(sets) {
  return sets.map((s) => `<tr><td>${sets.length > 1 ? `set ${s.sensor_set} ` : ""}in-sample</td>
      <td class="num" data-k="in_sample_rms">${fmt(s.in_sample && s.in_sample.rms_deg, 3, "°")}</td>
      <td class="num">${fmt(s.in_sample && s.in_sample.mean_deg, 3, "°")}</td>
      <td class="num">${fmt(s.in_sample && s.in_sample.max_deg, 3, "°")}</td></tr>
    <tr><td>${sets.length > 1 ? `set ${s.sensor_set} ` : ""}cross-validated (leave one group out)</td>
      <td class="num" data-k="crossval_rms">${fmt(s.crossval && s.crossval.rms_deg, 3, "°")}</td>
      <td class="num">${fmt(s.crossval && s.crossval.mean_deg, 3, "°")}</td>
      <td class="num">${fmt(s.crossval && s.crossval.max_deg, 3, "°")}</td></tr>`).join("");
}

export async function fillCrossval(el, resultId) {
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


// The file name of an export: the calibration's name and the format's suffix (GET /api/formats,
// from distoxcal.io's table of formats).
export function exportName(cal, formats, name) {
  const f = formats.find((x) => x.name === name);
  return `${cal.name}${f && f.suffixes.length ? f.suffixes[0] : ""}`;
}


// An instrument's axis maps, as stored ("–" for none).
export const AXES_PLACEHOLDER = "gx,gy,gz,mx,my,mz";
export function axisMaps(i) {
  const maps = [i.axes, i.axes2 ? `set 2: ${i.axes2}` : null].filter(Boolean);
  return maps.length ? maps.map(esc).join("<br>") : "–";
}

export function alertBox(err, title = "Refused") {
  const msg = err instanceof ApiError ? err.text() : String(err);
  modal(`<h2>${esc(title)}</h2><p class="${title === "Refused" ? "error" : "warning"}" id="alert-text">${esc(msg)}</p><form method="dialog"><button class="primary">OK</button></form>`);
}

export function renameCalibration(cal, after) {
  modal(`<h2>Calibration ${esc(cal.name)}</h2><form id="edit-form" class="row" autocomplete="off">
    ${text("name", "name", cal.name)}${text("date", "date", cal.date)}${text("comment", "comment", cal.comment)}
    ${select("algorithm", "algorithm", STORE_ALGORITHMS, cal.algorithm)}
    ${select("groups", "default grouping", [["", "–"], ...groupings()], cal.settings.groups || "")}
    ${text("eps", "default exit error", cal.settings.eps ?? "", 'size="8"')}
    ${text("max_iterations", "default max. iterations", cal.settings.max_iterations ?? "", 'size="6"')}
    ${text("site", "site (latitude, longitude[, altitude m])", cal.site || "", 'placeholder="47.5,13.6,1600" size="16"')}
    <button class="primary">Save</button><button type="button" id="edit-cancel">Cancel</button></form>`);
  dialog.querySelector("#edit-cancel").onclick = closeModal;
  onSubmit(dialog.querySelector("#edit-form"), async (v) => {
    await patch(`/api/calibrations/${cal.id}`, { ...v, site: v.site ?? "" }); closeModal(); after();
  });
}

// What the calibration and result pages remember while the workbench is open.
export const view = { raw: "none", deleted: false, minError: null, colourBy: "group", compute: {} };

export function coefficientTable(s) {
  const f = (x) => fmt(x, 4);
  const rows = [];
  for (const [name, b, a] of [["G", s.bG, s.aG], ["M", s.bM, s.aM]]) {
    for (let k = 0; k < 3; k++) rows.push(`<tr><td>${name}${"xyz"[k]}</td><td class="num">${f(b[k])}</td>${a[k].map((v) => `<td class="num">${f(v)}</td>`).join("")}</tr>`);
  }
  rows.push(`<tr><td>NL</td><td></td>${s.nL.map((v) => `<td class="num">${f(v)}</td>`).join("")}</tr>`);
  return `<table class="coefficients"><tr><th></th><th class="num">b</th><th class="num">a·x</th><th class="num">a·y</th><th class="num">a·z</th></tr>${rows.join("")}</table>
    <p class="small">block <span class="mono hex">${esc(s.coeff_hex || "")}</span></p>`;
}

