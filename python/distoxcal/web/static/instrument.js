// The instrument's page: connect, calibration mode, download, write coefficients, events.
import { ApiError, esc, fmt, get, onSubmit, post, withToken } from "./api.js";
import { alertBox, check, coefficientTable, families, familyList, familyOf, familyTitle, main, modal, notes, page, select, text } from "./ui.js";

export async function instrumentPage(params) {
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
        ${text("shot_interval", "simulator: seconds per shot", "1.0", 'size="4"')}${text("change", "simulator: changed since calibrated (e.g. hard-iron:1)", "", 'size="12"')}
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
        ${text("new_name", "new calibration", "")}${check("add_instrument", "add the instrument to the store if it is new")}${check("mode", "switch calibration mode on first", !status.calibration_mode)}${text("count", "at most (shots)", "", 'size="5"')}${text("idle", "stop when idle (s, 0: never)", "0", 'size="4"')}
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

  // A status is shown only if no newer one was (by the server's last event): the answer to a
  // download's start, or a read made before its end, can come after the end was shown.
  let shownEvent = -1;
  const showStatus = (s) => {
    if (s.last_event < shownEvent) return;
    shownEvent = s.last_event ?? shownEvent;
    const el = main.querySelector("#device-status");
    el.innerHTML = s.connected
      ? `<p class="okmsg" id="connected">Connected: <b>${esc(s.title)}</b> on <span class="mono">${esc(s.link)}</span>, firmware ${esc(s.firmware)}${s.nonlinear_supported ? ", takes non-linear terms" : ", linear only"}.</p>`
      : '<p class="muted" id="not-connected">Not connected.</p>';
    // A write its process never ended (killed, a power cut): the caver settles it here.
    const open = s.connected ? (s.unfinished_writes || []) : [];
    if (open.length) {
      el.insertAdjacentHTML("beforeend", `<div id="unfinished">${open.map((w) => `<p class="error">${esc(w.message)}</p>`).join("")}
        <div class="row"><button id="unfinished-restore" class="primary">Write the old block back</button><button id="unfinished-finish">Finish the new block</button></div></div>`);
      for (const action of ["restore", "finish"]) {
        el.querySelector(`#unfinished-${action}`).onclick = async () => {
          try { const r = await post("/api/device/unfinished", { action }); showStatus(r); logLine(r.settled.map((x) => x.message).join("; ")); } catch (err) { alertBox(err); }
        };
      }
    }
    if (s.connected && s.instrument_id) showBackups(s.instrument_id);
    main.querySelector("#mode-state").innerHTML = s.connected ? `Calibration mode <span class="pill ${s.calibration_mode ? "on" : "off"}" id="mode-pill">${s.calibration_mode ? "on" : "off"}</span>` : '<span class="muted">–</span>';
    const dl = s.download;
    const state = main.querySelector("#download-state");
    state.textContent = dl ? `${dl.running ? "downloading into" : "downloaded into"} ${dl.name}: ${dl.taken} shot(s)${dl.reason ? ` (${dl.reason})` : ""}${dl.error ? `: ${dl.error}` : ""}` : "";
    // why no shot comes, when the reason is known (calibration mode off)
    state.classList.toggle("warning", Boolean(dl && dl.hint));
    if (dl && dl.hint) state.textContent += `. No shots come: ${dl.hint}.`;
    main.querySelector("#download-stop").disabled = !(dl && dl.running);
  };
  // The connected instrument's backups (the blocks read before each write), each with its restore.
  const showBackups = async (id) => {
    const el = main.querySelector("#device-status");
    const inst = await get(`/api/instruments/${id}`);
    el.querySelector("#backups")?.remove();
    el.insertAdjacentHTML("beforeend", `<div id="backups"><h3>Backups of ${esc(inst.name)}</h3>${(inst.backup_list || []).length ? `<div class="scroll"><table><tr><th class="num">id</th><th>read</th><th>origin</th><th></th></tr>${inst.backup_list.map((b) => `<tr><td class="num">${b.id}</td><td>${esc(b.read_at)}</td><td>${esc(b.origin)}</td><td><button data-backup="${b.id}">Restore</button></td></tr>`).join("")}</table></div>` : '<p class="muted">none yet</p>'}</div>`);
    for (const b of el.querySelectorAll("[data-backup]")) {
      b.onclick = async () => {
        try { const w = await post(`/api/device/restore?backup_id=${b.dataset.backup}`); logLine(w.message, w.ok ? "" : "error"); } catch (err) { alertBox(err); }
      };
    }
  };
  showStatus(status);

  const log = main.querySelector("#event-log");
  const live = main.querySelector("#live-shots");
  const logLine = (t, cls = "") => { const p = document.createElement("div"); p.className = `event ${cls}`; p.textContent = `${new Date().toLocaleTimeString()} ${t}`; log.prepend(p); };
  const source = new EventSource(withToken(`/api/device/events?after=${status.last_event}`));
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
  page.leave = () => source.close();

  const connectForm = main.querySelector("#connect-form");
  const showFields = () => {
    const t = connectForm.querySelector("[name=transport]").value;
    const show = (n, on) => { const f = connectForm.querySelector(`[name=${n}]`); f.disabled = !on; f.closest(".field").style.display = on ? "" : "none"; };
    show("port", t === "serial"); show("address", t === "ble"); show("shot_interval", t === "simulated"); show("change", t === "simulated");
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
    // a download that has ended meanwhile (its count reached) needs no stop: show how it ended
    const now = await get("/api/device");
    if (!(now.download && now.download.running)) { showStatus(now); return; }
    try { showStatus(await post("/api/device/download/stop")); } catch (err) { alertBox(err); }
  };
  onSubmit(main.querySelector("#upload-form"), async (v) => {
    const out = main.querySelector("#upload-result");
    out.innerHTML = ""; // what the last check or write said is not about this one
    const c = await post("/api/device/upload/check", v);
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
