// The checks: survey shots, and raw check shots judged under calibrations.
import { ApiError, api, esc, fmt, get, onSubmit } from "./api.js";
import { field, main, text } from "./ui.js";

function legTable(legs) {
  return `<table id="legs"><tr><th>leg</th><th class="num">shots</th><th class="num">length</th><th class="num">roll spread (RMS / max)</th><th class="num">forward-back</th><th>flags</th></tr>
    ${legs.map((l) => `<tr class="${l.roll_flagged || l.back_flagged ? "flagged" : ""}"><td class="nowrap">${esc(l.from)}–${esc(l.to)}</td><td class="num">${l.shots}</td><td class="num">${fmt(l.length, 2)}</td>
      <td class="num">${fmt(l.spread_rms_deg, 2, "°")} / ${fmt(l.spread_max_deg, 2, "°")}</td><td class="num">${fmt(l.back_deg, 2, "°")}</td>
      <td class="error">${[l.roll_flagged ? "roll spread" : "", l.back_flagged ? "forward and back disagree" : ""].filter(Boolean).join(", ")}</td></tr>`).join("")}</table>`;
}

export async function checksPage() {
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
