// A calibration's page: its header, the compute form, the latest result, its shots and results.
import { esc, fmt, get, onSubmit, patch, post, showErrors, withToken } from "./api.js";
import * as plots from "./plots.js";
import { ALGORITHMS, AXES_PLACEHOLDER, alertBox, check, closeModal, dialog, download, exportName, figuresTable, fillCrossval, main, mlNotes, modal, notes, renameCalibration, groupings, select, sensorDifference, text, tolerance, verdictBox, view } from "./ui.js";

// -- a calibration ------------------------------------------------------------------------------
const RAW_MODES = [["none", "no raw data"], ["gm-dec", "G and M, decimal"], ["gm-hex", "G and M, hex"],
  ["g-dec", "G only, decimal"], ["g-hex", "G only, hex"], ["m-dec", "M only, decimal"], ["m-hex", "M only, hex"]];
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

export async function calibration(id) {
  const [cal, fmts, sh] = await Promise.all([get(`/api/calibrations/${id}`),
    get("/api/formats"), get(`/api/calibrations/${id}/shots` + (view.minError !== null ? `?min_error=${view.minError}` : ""))]);
  const latest = cal.latest_result;
  const st = cal.settings;
  const last = view.compute[id] || {}; // the compute form keeps what was last asked of it
  main.innerHTML = `<h1>Calibration ${esc(cal.name)} <span class="muted">on ${esc(cal.instrument)}</span></h1>
  <section class="panel row" id="cal-head">
    <span>date <b>${esc(cal.date || "–")}</b></span><span id="cal-algorithm">algorithm <b>${esc(cal.algorithm)}</b>${latest && latest.algorithm && latest.algorithm !== cal.algorithm ? ` <span class="muted">(the latest result: ${esc(latest.algorithm)})</span>` : ""}</span>
    <span>${cal.sensors} sensor set${cal.sensors > 1 ? "s" : ""}</span><span id="cal-site">site <b>${esc(cal.site || "–")}</b></span><span id="shot-count"><b>${cal.shots}</b> shots, <b>${cal.deleted}</b> deleted</span>
    ${cal.comment ? `<span>${esc(cal.comment)}</span>` : ""}${cal.origin ? `<span class="muted small">${esc(cal.origin)}</span>` : ""}
    <button id="edit-cal">Edit</button>
    <span class="row"><select id="export-format" aria-label="export format">${fmts.formats.filter((f) => f.writes).map((f) => `<option>${f.name}</option>`).join("")}</select><button id="export">Export</button></span>
    ${latest ? `<a href="${esc(withToken(`/api/calibrations/${id}/report`))}" target="_blank" id="report-link">Report</a>` : ""}
    <a href="#/validate?a=${id}">Validate against another</a>
  </section>
  <div class="grid">
    <section class="panel" id="compute"><h2>Compute</h2>
      <form id="compute-form" class="row" autocomplete="off">
        ${select("algorithm", "algorithm", [["", `the calibration's (${cal.algorithm})`], ...ALGORITHMS], last.algorithm ?? "")}
        ${select("groups", "grouping", [["", st.groups ? `the calibration's (${st.groups})` : "stored groups, else four"], ...groupings()], last.groups ?? "")}
        ${text("eps", "exit error", last.eps ?? "", `placeholder="${st.eps ?? "1e-6"}" size="8"`)}
        ${text("max_iterations", "max. iterations", last.max_iterations ?? "", `placeholder="${st.max_iterations ?? 200}" size="6"`)}
        ${text("axes", "axis map (--axes)", last.axes ?? "", `placeholder="the instrument's" size="18" title="negate or swap raw axes for this computation, e.g. ${AXES_PLACEHOLDER}"`)}
        ${cal.sensors === 2 ? text("axes2", "axis map, set 2 (--axes2)", last.axes2 ?? "", `placeholder="the instrument's" size="18"`) : ""}
        ${cal.sensors === 2 ? select("sensor_set", "sensor set", [["", "both"], [1, "1"], [2, "2"]], last.sensor_set ?? "", "data-int") : ""}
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
      <form id="regroup-form" class="row">${select("policy", "assign groups", [...groupings(false), ["reset", "reset to 0"]])}
        ${text("tolerance", "tolerance (°)", tolerance(), 'size="4"')}<button>Group</button></form></div>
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
    view.compute[id] = { ...v };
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
    ["max. error", (r) => fmt(r.max_error_deg, 3, "°")], ["Heeb's delta", (r) => fmt(r.delta_bh, 3)],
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
      ${select("regroup", "then regroup the shots after it", [["none", "no"], ...groupings(false)])}
      ${text("tolerance", "tolerance (°)", tolerance(), 'size="4"')}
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
