// The home page: the instruments, importing a file, the calibrations.
import { ApiError, api, del, esc, fmt, get, onSubmit, patch, post } from "./api.js";
import { AXES_PLACEHOLDER, STORE_ALGORITHMS, alertBox, axisMaps, check, closeModal, confirmBox, dialog, download, exportName, families, familyOf, familyOptions, familyTitle, field, main, modal, notes, page, renameCalibration, select, text } from "./ui.js";

// Whose files the import reads, from the formats distoxcal.io reads (GET /api/formats):
// "TopoDroid, CSV, TopoLinux, ..., SAP5".
function readers(formats) {
  return [...new Set(formats.map((f) => (f.description.includes("'s ") ? f.description.split("'s ")[0] : "CSV")))].join(", ");
}

// The latest result's verdict, in a word and its colour: a bad calibration stands out in the list.
function verdictCell(r) {
  const level = r && r.verdict && r.verdict.level;
  if (!level) return `<td class="muted">${r ? "imported" : "–"}</td>`;
  return `<td class="nowrap"><span class="pill verdict-${esc(level)}" data-k="verdict">${esc(level)}</span></td>`;
}

// Whether the calibration went into the instrument, and whether its checks failed it since
// (GET /api/calibrations: written, failed_by_checks): one to recalibrate stands out in the list.
function writtenMark(c) {
  if (c.failed_by_checks) return ` <span class="pill verdict-bad" data-k="checks" title="written to the instrument, then failed by its checks (the last one, or two of the last three): recalibrate">failed its checks</span>`;
  return c.written ? ` <span class="pill muted" data-k="checks" title="written to the instrument">written</span>` : "";
}

export async function home() {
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
        ${field("file", `file (${readers(fmts.formats)}, or TopoDroid's device10.sqlite)`, '<input type="file" id="f-file" name="file">')}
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
    ${cals.calibrations.length ? `<div class="scroll"><table><tr><th>instrument</th><th>name</th><th>date</th><th class="num">shots</th><th class="num">deleted</th><th>algorithm</th><th class="num">average error</th><th>verdict</th><th class="num">results</th><th>export</th><th></th></tr>
    ${cals.calibrations.map((c) => `<tr data-id="${c.id}"><td>${esc(c.instrument)}</td><td><a href="#/calibration/${c.id}">${esc(c.name)}</a>${writtenMark(c)}</td>
      <td class="date">${esc(c.date)}</td><td class="num">${c.shots}</td><td class="num">${c.deleted}</td><td>${esc(c.algorithm)}</td>
      <td class="num">${c.latest_result ? fmt(c.latest_result.delta_deg, 3, "°") : "–"}</td>${verdictCell(c.latest_result)}<td class="num">${c.latest_result ? "✓" : ""}</td>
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

  onSubmit(main.querySelector("#new-instrument"), async (v) => { await post("/api/instruments", v); page.route(); });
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
