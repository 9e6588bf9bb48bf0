// A result's page: coefficients, figures, errors per group, flagged shots, coverage, diagnostics.
import { esc, fmt, get } from "./api.js";
import * as plots from "./plots.js";
import { coefficientTable, figuresTable, fillCrossval, main, mlNotes, resultWarnings, select, sensorDifference, verdictBox, view } from "./ui.js";

export async function result(id) {
  const r = await get(`/api/results/${id}`);
  const cal = r.calibration;
  main.innerHTML = `<h1>Result ${r.id} <span class="muted">of <a href="#/calibration/${cal.id}">${esc(cal.name)}</a> on ${esc(cal.instrument)}</span></h1>
  <section class="panel row"><span>${esc(r.created)}</span><span>${r.imported ? `imported from <b>${esc(r.origin)}</b>` : `algorithm <b>${esc(r.algorithm)}</b>, grouping <b>${esc(r.policy)}</b>, exit error ${r.eps}, at most ${r.max_iterations} iterations`}</span>
    <a href="#/instrument?result=${r.id}">Write to the instrument…</a></section>
  <div class="grid">
    ${r.sets.map((s) => `<section class="panel"><h2>Coefficients${r.sets.length > 1 ? `, sensor set ${s.sensor_set}` : ""}</h2>${coefficientTable(s)}
      ${verdictBox(s.verdict)}${figuresTable(s, r.sets.length > 1 ? "" : "res")}${s.choice ? `<p class="small muted">auto: ${esc(s.choice)}</p>` : ""}
      ${mlNotes(s)}${resultWarnings([s])}</section>`).join("")}
    <section class="panel"><h2>Errors</h2>${sensorDifference(r.sensor_difference)}<div id="cv"></div><div id="hist" class="plot"></div></section>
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
    <section class="panel"><h2 id="coverage-title">Coverage${r.coverage && r.coverage.sensor_sets > 1 ? ` of sensor set ${r.coverage.sensor_set}` : ""}</h2><div id="coverage">${r.coverage && r.coverage.available ? `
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
