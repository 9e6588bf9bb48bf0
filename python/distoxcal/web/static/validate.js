// Validating two calibrations against each other.
import { esc, fmt, get, onSubmit } from "./api.js";
import * as plots from "./plots.js";
import { figuresTable, main, select } from "./ui.js";

export async function validatePage(params) {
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
      <section class="panel" id="validation-result">${val.available ? `<h2 id="validation-title">Validation of ${esc(r.a.name)} against ${esc(r.b.name)}</h2>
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
