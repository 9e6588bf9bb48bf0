// The guided calibration on the Instrument page: the session of `distoxcal device calibrate`,
// run by the workbench (POST /api/device/guided) and followed on the instrument's event stream
// (its "guided" and "guided-done" events): the sphere of the design filling slot by slot, the
// roll of the current group on a dial, the bound against the shots, the next shot, the problems.
import { ApiError, esc, fmt, get, post, withToken } from "./api.js";

const PANEL = `<section class="panel" id="guided"><h2>Guided calibration</h2>
  <form id="guided-form" class="row" autocomplete="off">
    <label class="field">calibration <input name="new_name" value="" size="16" placeholder="instrument and time"></label>
    <label class="field">target (deg) <input name="target" value="0.3" size="4"></label>
    <label class="field">max shots <input name="max_shots" value="80" size="4"></label>
    <label class="field"><input type="checkbox" name="add_instrument" checked> add the instrument if new</label>
    <label class="field" title="a DistoX2 from firmware 2.3, a DistoX BLE"><input type="checkbox" name="remote_shot"> take each shot from here</label>
    <button class="primary" id="guided-start">Start</button>
    <button type="button" id="guided-delete-last">Delete last</button>
    <button type="button" id="guided-stop">Stop</button>
    <button type="button" id="guided-compute">Compute</button>
    <button type="button" id="guided-write">Write…</button></form>
  <p id="guided-next" class="next"></p><p id="guided-missing" class="muted"></p><p id="guided-stop-rule" class="muted"></p>
  <div id="guided-problems"></div>
  <div class="grid" id="guided-plots" hidden><div id="guided-sphere" style="height:320px"></div><div id="guided-dial" style="height:320px"></div>
  <div id="guided-curve" style="height:320px"></div></div><div id="guided-result"></div><div id="guided-groups"></div></section>`;

function unit(heading, clino) {
  const h = (heading ?? 0) * Math.PI / 180, c = clino * Math.PI / 180;
  return [Math.cos(c) * Math.cos(h), Math.cos(c) * Math.sin(h), Math.sin(c)];
}

// The sphere's frame, drawn once: the horizon, the circles 45 deg up and down, and the meridian
// of the first shot's heading (the design's headings count from it), so that the slots read as
// directions a caver knows.
const RINGS = (() => {
  const ring = (pts, name) => ({ type: "scatter3d", mode: "lines", name, hoverinfo: "skip",
    x: pts.map((p) => p[0]), y: pts.map((p) => p[1]), z: pts.map((p) => p[2]),
    line: { color: "#c8c8c8", width: 2 } });
  const steps = [...Array(73).keys()].map((k) => k * 5);
  const out = [0, 45, -45].map((c) => ring(steps.map((h) => unit(h, c)), `clino ${c}`));
  out.push(ring([...Array(37).keys()].map((k) => unit(0, k * 5 - 90)), "heading 0"));
  out.push({ type: "scatter3d", mode: "text", name: "labels", hoverinfo: "skip",
    x: [1.1, 0, 0], y: [0, 0, 0], z: [0, 1.12, -1.12], text: ["first shot's heading", "up", "down"],
    textfont: { size: 14, color: "#555" } });
  return out;
})();

function draw(u) {
  const Plotly = window.Plotly;
  document.getElementById("guided-plots").hidden = false; // shown from the first update on
  const counts = u.slots.map((row) => row.filter((s) => s.length).length);
  const pts = u.directions.map((d) => unit(d.heading, d.clino));
  const shots = u.placements.filter((p) => !p.held_out).map((p) => unit(p.heading, p.clino));
  Plotly.react("guided-sphere", [
    { type: "scatter3d", mode: "markers+text", name: "design", x: pts.map((p) => p[0]), y: pts.map((p) => p[1]), z: pts.map((p) => p[2]),
      text: counts.map((c) => `${c}/4`), textposition: "top center", textfont: { size: 14, color: "#222" },
      marker: { size: 10, color: counts, cmin: 0, cmax: 4, colorscale: [[0, "#d0d0d0"], [1, "#1a7f37"]] } },
    { type: "scatter3d", mode: "markers", name: "shots", x: shots.map((p) => p[0]), y: shots.map((p) => p[1]), z: shots.map((p) => p[2]),
      marker: { size: 3, color: "#1f4e9c" } },
    ...RINGS],
  { title: { text: `${u.filled} of 56 slots` }, margin: { l: 0, r: 0, t: 30, b: 0 }, showlegend: false,
    scene: { xaxis: { visible: false }, yaxis: { visible: false }, zaxis: { visible: false }, aspectmode: "cube",
      camera: { eye: { x: 1.25, y: -1.25, z: 0.2 } } } },
  { displayModeBar: false });
  const g = u.groups.length ? u.groups[u.groups.length - 1] : null;
  const rolls = g ? u.placements.filter((p) => p.group === g.group) : [];
  Plotly.react("guided-dial", [
    { type: "barpolar", r: [1, 1, 1, 1], theta: [0, 90, 180, 270], width: [80, 80, 80, 80], name: "rolls",
      marker: { color: [0, 1, 2, 3].map((s) => (g && g.rolls.includes(s) ? "#1a7f37" : "#e0e0e0")) } },
    { type: "scatterpolar", mode: "markers+text", r: rolls.map(() => 0.75), theta: rolls.map((p) => p.roll), text: rolls.map((p) => String(p.number)),
      marker: { size: 9, color: rolls.map((p) => (p.held_out ? "#c62828" : "#1f4e9c")) }, name: "shots" }],
  { title: { text: g ? `roll of the group (shots ${g.shots.join(", ")})` : "roll" }, showlegend: false, margin: { l: 20, r: 20, t: 40, b: 20 },
    polar: { radialaxis: { visible: false, range: [0, 1] }, angularaxis: { direction: "clockwise" } } }, { displayModeBar: false });
  const h = u.history;
  // The y axis spans the target's region (up to 3 times the target at most): the first points,
  // tens of degrees at 16 shots, run off the top rather than flatten the target line on zero.
  const top = Math.min(3 * u.target, Math.max(1.5 * u.target, ...h.map((p) => Math.max(p[1] ?? 0, p[3] ?? 0))));
  Plotly.react("guided-curve", [
    { x: h.map((p) => p[0]), y: h.map((p) => p[1]), mode: "lines+markers", name: "worst direction" },
    { x: h.map((p) => p[0]), y: h.map((p) => p[2]), mode: "lines", name: "RMS" },
    { x: h.map((p) => p[0]), y: h.map((p) => p[3]), mode: "lines", name: "RMS, 19 times in 20", line: { dash: "dot" } },
    { x: [16, Math.max(56, u.n_shots)], y: [u.target, u.target], mode: "lines", name: "target", line: { dash: "dash", color: "#888" } }],
  { title: { text: "uncertainty (Cramér-Rao bound), deg" }, xaxis: { title: { text: "shots" } }, yaxis: { range: [0, top] },
    margin: { l: 40, r: 10, t: 40, b: 70 }, legend: { orientation: "h", y: -0.3 } }, { displayModeBar: false });
  const main = document.getElementById("guided");
  main.querySelector("#guided-next").innerHTML = u.stop.ready ? `<b>Stop:</b> ${esc(u.stop.text)}`
    : `<b>Next:</b> ${esc(u.next.text)}`;
  main.querySelector("#guided-stop-rule").textContent = `${u.n_shots} shots` + (u.fit
    ? `; bound ${fmt(u.fit.bound_rms_deg, 3)} deg RMS (${fmt(u.fit.bound_rms95_deg, 3)} 19 times in 20), `
      + `${fmt(u.fit.bound_worst_deg, 3)} worst; verdict ${u.fit.verdict.level}` : "")
    + (u.stop.ready ? "" : `; ${u.stop.text}`);
  main.querySelector("#guided-missing").textContent = u.n_shots ? `Missing directions: ${u.missing_text}` : "";
  // each problem that names a shot to repeat has its own delete button (a doubled roll asks
  // only for the missing roll, so it has none)
  const kept = new Set(u.placements.map((p) => p.number));
  main.querySelector("#guided-problems").innerHTML = u.problems.map((p) => `<p class="error problem">${esc(p.text)}`
    + (p.code !== "doubled-roll" && kept.has(p.shots[0])
      ? ` <button type="button" class="guided-delete" data-shot="${p.shots[0]}">Delete shot ${p.shots[0]}</button>` : "")
    + "</p>").join("");
  // each group: its direction, its rolls filled, and its spread under the running calibration
  const words = (d) => (d === null ? "off the design" : u.directions[d].words);
  main.querySelector("#guided-groups").innerHTML = u.groups.length ? `<table id="guided-group-table"><tr><th class="num">group</th><th>direction</th><th>shots</th>`
    + `<th class="num">rolls</th><th class="num" title="the RMS angle of the group's shots to their mean direction, under the running calibration">spread (running fit)</th><th></th></tr>${u.groups.map((g) => `<tr data-group="${g.group}"><td class="num">${g.group}</td>`
    + `<td>${esc(words(g.direction))}</td><td>${g.shots.join(", ")}</td><td class="num">${g.rolls.length}/4</td>`
    + `<td class="num">${g.spread_deg === null ? "–" : fmt(g.spread_deg, 2, "°")}</td>`
    + `<td>${g.complete ? (g.consistent ? "complete" : "complete, a shot named") : ""}</td></tr>`).join("")}</table>` : "";
}

function mount() {
  const main = document.getElementById("main");
  if (!main.querySelector("#connect") || main.querySelector("#guided")) return;
  main.querySelector(".grid").insertAdjacentHTML("afterend", PANEL);
  const panel = main.querySelector("#guided");
  const say = (t, cls = "muted") => { panel.querySelector("#guided-result").innerHTML = `<p class="${cls}">${t}</p>`; };
  const guard = (work) => async () => { try { await work(); } catch (err) { say(esc(err instanceof ApiError ? err.text() : err), "error"); } };
  let resultId = null;
  const done = (d) => {
      resultId = d.result_id;
      say(d.result ? `Stopped (${esc(d.stop_reason)}) after ${d.shots} shots. Result ${d.result_id}: verdict <b>${esc(d.result.verdict.level)}</b>, `
        + `uncertainty ${fmt(d.result.bound_rms_deg ?? d.result.running_bound_rms_deg, 3)} deg RMS, `
        + `${fmt(d.result.bound_worst_deg ?? d.result.running_bound_worst_deg, 3)} worst. Calibration mode ${d.mode_off ? "off" : "still on"}.`
          + (d.notes.length ? ` Note: ${esc(d.notes.join("; "))}.` : "")
        : `Stopped (${esc(d.stop_reason)}) after ${d.shots} shots; ${esc(d.notes.join("; "))}`, d.result ? "okmsg" : "muted");
  };
  // The session as the server holds it: after a reload the last update (running or not) and,
  // once ended, its summary with the result to write; then the events from there on.
  get("/api/device/guided").then((g) => {
    if (g.update) draw(g.update);
    if (g.summary) done(g.summary);
  }).catch(() => {});
  get("/api/device").then((s) => {
    const source = new EventSource(withToken(`/api/device/events?after=${s.last_event}`));
    source.addEventListener("guided", (e) => { if (e.data) draw(JSON.parse(e.data)); });
    source.addEventListener("guided-done", (e) => { if (e.data) done(JSON.parse(e.data)); });
    window.addEventListener("hashchange", () => source.close(), { once: true });
  });
  panel.querySelector("#guided-form").onsubmit = async (ev) => {
    ev.preventDefault();
    const f = ev.target;
    await guard(async () => {
      await post("/api/device/guided", { new_name: f.new_name.value.trim() || null, target: Number(f.target.value), max_shots: Number(f.max_shots.value), add_instrument: f.add_instrument.checked, remote_shot: f.remote_shot.checked });
      say("Shooting: follow the next-shot line.");
    })();
  };
  panel.querySelector("#guided-stop").onclick = guard(() => post("/api/device/guided/stop"));
  panel.querySelector("#guided-delete-last").onclick = guard(() => post("/api/device/guided/delete-last"));
  panel.querySelector("#guided-problems").addEventListener("click", (ev) => {
    const b = ev.target.closest("button.guided-delete");
    if (b) guard(() => post(`/api/device/guided/delete?number=${b.dataset.shot}`))();
  });
  panel.querySelector("#guided-compute").onclick = guard(async () => { const d = await post("/api/device/guided/compute"); resultId = d.result_id; });
  panel.querySelector("#guided-write").onclick = guard(async () => {
    if (!resultId) { say("Compute first.", "error"); return; }
    const chk = await post("/api/device/upload/check", { result_id: resultId });
    if (chk.errors.length) { say(`Not written: ${esc(chk.errors.join("; "))}`, "error"); return; }
    if (!window.confirm(`${chk.question}${chk.warnings.length ? "\n" + chk.warnings.join("\n") : ""}`)) return;
    const up = await post("/api/device/upload", { result_id: resultId, confirm: chk.confirm });
    say(esc(up.message || "written"), up.ok === false ? "error" : "okmsg");
  });
}

new MutationObserver(mount).observe(document.getElementById("main"), { childList: true });
