// The instrument check on the Instrument page: the session of `distoxcal device check`, run by
// the workbench (POST /api/device/check) and followed on the instrument's event stream (its
// "check" and "check-done" events): the shot to take next, each shot taken with its angles under
// the calibration in force, and the verdict; a check file judged and stored
// (POST /api/instruments/{name}/checks); and the instrument's history as a plot: each check's
// score over time, the band its calibration predicts behind it, calibrations and writes marked
// (GET /api/instruments/{name}/history).
import { ApiError, api, esc, fmt, get, post, withToken } from "./api.js";

const PANEL = `<section class="panel" id="check"><h2>Check before a trip</h2>
  <p class="muted small">Shoot one leg as prompted (by default forward at four rolls, then back at four rolls): the shots are judged against what the calibration in force predicts, and kept in the instrument's history.</p>
  <form id="check-form" class="row" autocomplete="off">
    <label class="field">protocol <input name="protocol" value="fore-back" size="10" list="check-protocols"></label>
    <datalist id="check-protocols"><option value="fore-back">one leg forward at 4 rolls, back at 4 rolls</option><option value="four-faces">one leg forward, display up, right, down, left</option><option value="F4B4,F4B1"></option></datalist>
    <label class="field" title="your pointing scatter, instead of the one the calibration's groups showed">pointing (deg) <input name="pointing_deg" value="" size="4" placeholder="calib."></label>
    <label class="field" title="a DistoX2 from firmware 2.3, a DistoX BLE"><input type="checkbox" name="remote_shot"> take each shot from here</label>
    <button class="primary" id="check-start">Start check</button>
    <button type="button" id="check-retake">Shoot last again</button>
    <button type="button" id="check-stop">Stop and judge</button>
    <button type="button" id="check-abandon">Abandon</button></form>
  <p id="check-next" class="next"></p>
  <div class="scroll"><table id="check-shots"><tr><th class="num">#</th><th>leg</th><th class="num">azimuth</th><th class="num">clino</th><th class="num">roll</th></tr></table></div>
  <div id="check-verdict"></div>
  <h3>From a file</h3>
  <form id="check-file-form" class="row" autocomplete="off">
    <label class="field">instrument <select name="instrument" id="check-instrument"></select></label>
    <label class="field">raw check shots <input type="file" name="file" id="check-file"></label>
    <button class="primary" id="check-file-judge">Judge and keep</button></form>
  <div id="check-file-result"></div>
  <h3>History</h3><div id="check-history" style="height:340px"></div><div id="check-history-text" class="muted"></div></section>`;

const LEVEL = { pass: "okmsg", doubtful: "warning", fail: "error" };

// A judgement in words: the level, the reasons with what each usually means, the figures.
export function verdictHtml(c, id) {
  const f = c.figures || {};
  return `<p class="${LEVEL[c.level] || ""}" id="${id}-level"><b>${esc(c.level)}</b>`
    + (c.sensor ? ` (likely the ${esc(c.sensor)})` : "")
    + ` — score ${fmt(f.score_deg, 2, "°")}, the calibration predicts ${fmt(f.predicted_deg, 2, "°")}, fail above about ${fmt(f.limit_deg, 2, "°")}; ${c.shots} shots, ${esc(c.protocol || "")}</p>`
    + (c.reasons || []).map((r) => `<p class="${LEVEL[r.level] || ""} reason" data-code="${esc(r.code)}">${esc(r.text)}</p>`).join("")
    + (c.test ? `<p class="muted small">${esc(c.test)}</p>` : "");
}

function shotRow(s) {
  return `<tr><td class="num">${s.number}</td><td>${esc(s.leg)} ${s.back ? "back" : "forward"}</td><td class="num">${fmt(s.azimuth, 1)}</td><td class="num">${fmt(s.clino, 1)}</td><td class="num">${fmt(s.roll, 0)}</td></tr>`;
}

const HEAD = "<tr><th class=\"num\">#</th><th>leg</th><th class=\"num\">azimuth</th><th class=\"num\">clino</th><th class=\"num\">roll</th></tr>";

// The history as a plot: each check's score over time (coloured by its verdict), the band from
// the predicted score to the fail limit behind it, calibrations and writes as marked lines.
export function drawHistory(el, h) {
  const Plotly = window.Plotly;
  const events = h.events || [];
  const checks = events.filter((e) => e.kind === "check");
  const fig = (e, k) => e[k] ?? null;
  const colour = { pass: "#1a7f37", doubtful: "#b26a00", fail: "#c62828" };
  // The band of each calibration judged against: from when it came in force (its write, else
  // its result) to its last check, between the score it predicts and the score that fails.
  const since = (c) => {
    const at = events.filter((e) => (e.kind === "write" || e.kind === "result") && e.result_id === c.result_id && e.at <= c.at).map((e) => e.at);
    return at.length ? at[at.length - 1] : c.at;
  };
  const bands = [];
  checks.forEach((c, i) => {
    const prev = i ? checks[i - 1] : null;
    if (!prev || prev.result_id !== c.result_id) bands.push({ x: [since(c)], lo: [fig(c, "predicted_deg")], hi: [fig(c, "limit_deg")] });
    const b = bands[bands.length - 1];
    b.x.push(c.at); b.lo.push(fig(c, "predicted_deg")); b.hi.push(fig(c, "limit_deg"));
  });
  const traces = bands.flatMap((b, k) => [
    { x: b.x, y: b.hi, mode: "lines", line: { width: 0, shape: "hv" }, name: "fail limit", hoverinfo: "skip", showlegend: false, legendgroup: "band" },
    { x: b.x, y: b.lo, mode: "lines", fill: "tonexty", fillcolor: "rgba(26,127,55,0.15)", line: { color: "#1a7f37", dash: "dot", shape: "hv" },
      name: "predicted .. fail limit", showlegend: k === 0, legendgroup: "band" }]);
  traces.push({ x: checks.map((e) => e.at), y: checks.map((e) => fig(e, "score_deg")), mode: "markers", name: "checks",
    text: checks.map((e) => e.level), marker: { size: 11, color: checks.map((e) => colour[e.level] || "#555") } });
  const top = Math.max(1, ...checks.map((e) => Math.max(fig(e, "score_deg") || 0, fig(e, "limit_deg") || 0))) * 1.15;
  for (const kind of ["result", "write"]) {
    const m = events.filter((e) => e.kind === kind);
    if (!m.length) continue;
    traces.push({ x: m.flatMap((e) => [e.at, e.at, null]), y: m.flatMap(() => [0, top, null]), mode: "lines", name: kind === "write" ? "writes" : "calibrations",
      line: { color: kind === "write" ? "#1f4e9c" : "#888", dash: kind === "write" ? "solid" : "dash", width: 1.5 }, hoverinfo: "skip" });
  }
  Plotly.react(el, traces, { title: { text: `${esc((h.instrument && h.instrument.name) || "")}: checks` }, yaxis: { range: [0, top], title: { text: "score (deg)" } },
    margin: { l: 50, r: 10, t: 40, b: 60 }, legend: { orientation: "h", y: -0.25 } }, { displayModeBar: false, responsive: true });
}

function mount() {
  const main = document.getElementById("main");
  if (!main.querySelector("#connect") || main.querySelector("#check")) return;
  const after = main.querySelector("#guided") || main.querySelector(".grid");
  after.insertAdjacentHTML("afterend", PANEL);
  const panel = main.querySelector("#check");
  const say = (where, t, cls = "muted") => { panel.querySelector(where).innerHTML = `<p class="${cls}">${t}</p>`; };
  const guard = (where, work) => async () => { try { await work(); } catch (err) { say(where, esc(err instanceof ApiError ? err.text() : err), "error"); } };
  const shots = panel.querySelector("#check-shots");
  const picked = () => panel.querySelector("#check-instrument").value;
  const history = async () => {
    const name = picked();
    if (!name) return;
    const h = await get(`/api/instruments/${encodeURIComponent(name)}/history`);
    drawHistory("check-history", h);
    const c = h.changed;
    panel.querySelector("#check-history-text").innerHTML = c ? `<span class="error" id="check-changed">Changed since its calibration ${esc(c.calibration)}: ${c.failed} of the last ${c.of} checks failed${c.sensor ? `, likely the ${esc(c.sensor)}` : ""}. ${esc(c.advice)}</span>` : "";
  };
  const show = (u) => {
    panel.querySelector("#check-next").innerHTML = u.next ? `<b>Next (${u.next.number} of ${u.total}):</b> ${esc(u.next.words)}` : `All ${u.total} shots taken.`;
    if (u.event === "start") shots.innerHTML = HEAD;
    if (u.shot) shots.insertAdjacentHTML("beforeend", shotRow(u.shot));
    if (u.event === "retake") shots.querySelector("tr:last-child:not(:first-child)")?.remove();
  };
  const done = (d) => {
    shots.innerHTML = HEAD + (d.shot_list || []).map(shotRow).join("");
    if (d.check) {
      panel.querySelector("#check-verdict").innerHTML = verdictHtml(d.check, "check")
        + `<p class="muted">Check ${d.check_id} kept for ${esc(d.instrument)}, against result ${d.result_id} (${esc(d.calibration || "")}). Calibration mode ${d.mode_off ? "off" : "still on"}.</p>`;
      history().catch(() => {});
    } else {
      say("#check-verdict", `Stopped (${esc(d.stop_reason)}) after ${d.shots} of ${d.total} shots: nothing judged. ${esc(d.notes.join("; "))}`);
    }
  };
  Promise.all([get("/api/instruments"), get("/api/device")]).then(([ins, s]) => {
    const sel = panel.querySelector("#check-instrument");
    sel.innerHTML = ins.instruments.map((i) => `<option value="${esc(i.name)}"${i.id === s.instrument_id ? " selected" : ""}>${esc(i.name)}</option>`).join("");
    sel.onchange = () => history().catch(() => {});
    history().catch(() => {});
    const source = new EventSource(withToken(`/api/device/events?after=${s.last_event}`));
    source.addEventListener("check", (e) => { if (e.data) show(JSON.parse(e.data)); });
    source.addEventListener("check-done", (e) => { if (e.data) done(JSON.parse(e.data)); });
    window.addEventListener("hashchange", () => source.close(), { once: true });
  }).catch(() => {});
  get("/api/device/check").then((c) => { if (c.update) show(c.update); if (c.summary) done(c.summary); }).catch(() => {});
  panel.querySelector("#check-form").onsubmit = async (ev) => {
    ev.preventDefault();
    const f = ev.target;
    await guard("#check-verdict", async () => {
      const p = f.pointing_deg.value.trim();
      panel.querySelector("#check-verdict").innerHTML = "";
      const r = await post("/api/device/check", { protocol: f.protocol.value.trim() || "fore-back", pointing_deg: p ? Number(p) : null, remote_shot: f.remote_shot.checked });
      say("#check-verdict", `Checking ${esc(r.instrument)}: ${r.shots} shots (${esc(r.protocol)}). Follow the next-shot line.`);
    })();
  };
  panel.querySelector("#check-retake").onclick = guard("#check-verdict", () => post("/api/device/check/retake"));
  panel.querySelector("#check-stop").onclick = guard("#check-verdict", () => post("/api/device/check/stop"));
  panel.querySelector("#check-abandon").onclick = guard("#check-verdict", () => post("/api/device/check/abandon"));
  panel.querySelector("#check-file-form").onsubmit = async (ev) => {
    ev.preventDefault();
    await guard("#check-file-result", async () => {
      const file = panel.querySelector("#check-file").files[0];
      if (!file) throw new ApiError(422, "choose a raw check file (the simple CSV with leg and back)");
      const fd = new FormData();
      fd.append("file", file, file.name);
      const r = await api("POST", `/api/instruments/${encodeURIComponent(picked())}/checks`, fd);
      panel.querySelector("#check-file-result").innerHTML = verdictHtml(r.check, "check-file")
        + `<p class="muted">Check ${r.check_id} kept for ${esc(r.instrument)}, against result ${r.result_id} (${esc(r.calibration || "")}).</p>`;
      await history().catch((err) => { panel.querySelector("#check-history-text").textContent = err instanceof ApiError ? err.text() : String(err); });
    })();
  };
}

new MutationObserver(mount).observe(document.getElementById("main"), { childList: true });
