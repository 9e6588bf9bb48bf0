// The figures, drawn with the Plotly.js of the installed plotly package.
/* global Plotly */

const CONFIG = { displaylogo: false, responsive: true };

// Text from files and users as Plotly shows it: Plotly takes a subset of HTML in titles, labels
// and hover text (a name holding <a href=...> became a live link), and it turns entities back
// into the characters (only these three: a quote would stay escaped), so that escaped text is
// shown exactly as it is.
export function plotText(s) {
  return String(s ?? "").replace(/[&<>]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;" }[c]));
}

export function groupColour(g) {
  if (g <= 0) return "#888";
  return `hsl(${(g * 137.508) % 360}, 68%, 42%)`;
}

// TopoDroid's histogram: 0.1° bins, a yellow line at 0.5°, a red one at 1.0°. The title is
// text (a calibration's name may be in it), never markup.
export function histogram(el, h, title = "Error histogram", xmax = 2) {
  const x = h.counts.map((_, i) => (i + 0.5) * h.bin_deg);
  const traces = [{ type: "bar", x, y: h.counts, width: h.bin_deg * 0.92,
                    marker: { color: "#2f62b6" }, name: "shots",
                    hovertemplate: "%{x:.2f}°: %{y} shots<extra></extra>" }];
  const layout = {
    title: { text: plotText(title) + (h.over ? ` (${h.over} over ${xmax}°)` : ""), font: { size: 14 } },
    margin: { l: 45, r: 15, t: 40, b: 40 }, bargap: 0,
    xaxis: { title: { text: "error (°)" }, range: [0, xmax] },
    yaxis: { title: { text: "shots" }, rangemode: "tozero" },
    shapes: [0.5, 1.0].map((v, i) => ({ type: "line", x0: v, x1: v, y0: 0, y1: 1,
      yref: "paper", line: { color: i ? "#d22" : "#e0b000", width: 2 } })),
  };
  return Plotly.react(el, traces, layout, CONFIG);
}

// Shot directions on the unit sphere, coloured by group or by error.
export function sphere(el, shots, colourBy = "group") {
  const n = 24;
  const sx = [], sy = [], sz = [];
  for (let i = 0; i <= n; i++) {
    const rx = [], ry = [], rz = [];
    const c = -Math.PI / 2 + (Math.PI * i) / n;
    for (let j = 0; j <= 2 * n; j++) {
      const b = (Math.PI * j) / n;
      rx.push(Math.cos(c) * Math.sin(b)); ry.push(Math.cos(c) * Math.cos(b)); rz.push(Math.sin(c));
    }
    sx.push(rx); sy.push(ry); sz.push(rz);
  }
  const ball = { type: "surface", x: sx, y: sy, z: sz, opacity: 0.12, showscale: false,
                 hoverinfo: "skip", colorscale: [[0, "#9fb3cc"], [1, "#9fb3cc"]] };
  const text = shots.map((s) => `shot ${s.seq}, group ${s.group}, error ${
    s.error_deg === null ? "–" : s.error_deg.toFixed(2) + "°"}`);
  const marker = { size: 5, line: { width: 0 } };
  if (colourBy === "error") {
    Object.assign(marker, { color: shots.map((s) => s.error_deg ?? 0), colorscale: "YlOrRd",
      cmin: 0, cmax: Math.max(1.0, ...shots.map((s) => s.error_deg ?? 0)), showscale: true,
      colorbar: { title: { text: "error °" }, len: 0.6 } });
  } else {
    marker.color = shots.map((s) => groupColour(s.group));
  }
  const points = { type: "scatter3d", mode: "markers", name: "shots", text, hoverinfo: "text",
                   x: shots.map((s) => s.x), y: shots.map((s) => s.y), z: shots.map((s) => s.z),
                   marker };
  const axis = (t) => ({ title: { text: t }, range: [-1.1, 1.1], showspikes: false });
  const layout = {
    margin: { l: 0, r: 0, t: 30, b: 0 }, showlegend: false,
    title: { text: `Shot directions (${shots[0] && shots[0].calibrated ? "calibrated" : "uncalibrated"}), by ${colourBy}`, font: { size: 14 } },
    scene: { xaxis: axis("east"), yaxis: axis("north"), zaxis: axis("up"),
             aspectmode: "cube", camera: { eye: { x: 1.35, y: -1.35, z: 0.9 } } },
  };
  return Plotly.react(el, [ball, points], layout, CONFIG);
}

// Calibrated |G|, |M| and the G-M angle of each shot, with the mean and ±3σ.
export function diagnostics(el, diag) {
  const seqs = diag.seqs;
  const parts = [["g_abs", "|G|", "y"], ["m_abs", "|M|", "y2"], ["gm_angle_deg", "G-M angle (°)", "y3"]];
  const traces = [];
  const shapes = [];
  parts.forEach(([key, label, ax], k) => {
    const d = diag[key];
    const flagged = new Set(d.flagged);
    traces.push({ type: "scatter", mode: "markers", x: seqs, y: d.values, yaxis: ax, name: label,
      marker: { size: 6, color: seqs.map((_, i) => (flagged.has(i) ? "#d22" : (diag.in_fit[i] ? "#2f62b6" : "#aaa"))) },
      hovertemplate: `shot %{x}: ${label} %{y:.4f}<extra></extra>` });
    if (d.mean !== null) {
      for (const [v, dash] of [[d.mean, "solid"], [d.mean + 3 * (d.std || 0), "dot"], [d.mean - 3 * (d.std || 0), "dot"]]) {
        shapes.push({ type: "line", xref: "paper", x0: 0, x1: 1, yref: ax, y0: v, y1: v,
                      line: { color: dash === "solid" ? "#444" : "#d22", width: 1, dash } });
      }
    }
    void k;
  });
  const layout = {
    grid: { rows: 3, columns: 1, pattern: "independent", roworder: "top to bottom" },
    margin: { l: 70, r: 15, t: 30, b: 40 }, showlegend: false, shapes,
    title: { text: "Per shot: calibrated |G|, |M| and G-M angle (mean, ±3σ)", font: { size: 14 } },
    xaxis3: { title: { text: "shot" } },
    yaxis: { title: { text: "|G|" } }, yaxis2: { title: { text: "|M|" } },
    yaxis3: { title: { text: "G-M (°)" } },
  };
  traces[1].xaxis = "x2"; traces[2].xaxis = "x3";
  shapes.forEach((s) => { s.xref = { y: "x domain", y2: "x2 domain", y3: "x3 domain" }[s.yref]; });
  return Plotly.react(el, traces, layout, CONFIG);
}

// Mean error of each group.
export function groupBars(el, groups) {
  const traces = [{ type: "bar", x: groups.map((g, i) => `${i + 1}: g${g.group}`),
    y: groups.map((g) => g.mean_error_deg), marker: { color: groups.map((g) => groupColour(g.group)) },
    hovertemplate: "%{x}: %{y:.3f}°<extra></extra>", name: "mean" },
    { type: "scatter", mode: "markers", x: groups.map((g, i) => `${i + 1}: g${g.group}`),
      y: groups.map((g) => g.max_error_deg), marker: { symbol: "line-ew-open", size: 14, color: "#333" },
      name: "max", hovertemplate: "max %{y:.3f}°<extra></extra>" }];
  const layout = { margin: { l: 45, r: 15, t: 30, b: 60 }, showlegend: false,
    title: { text: "Error per group (bar: mean, tick: max)", font: { size: 14 } },
    yaxis: { title: { text: "°" }, rangemode: "tozero" } };
  return Plotly.react(el, traces, layout, CONFIG);
}

// The two coverage discs: upper and lower hemisphere seen from above, north up, east right;
// green covered, red uncovered. Each disc is drawn whole, with room around it for its N and E.
export function coverageDiscs(el, cov, kind = "raw") {
  const d = (cov.discs || []).find((x) => x.kind === kind) || cov.discs[0];
  const pct = kind === "calibrated" ? cov.calibrated_percent : cov.raw_percent;
  const n = d.upper.length;
  const c = (n - 1) / 2;
  const pad = Math.max(6, Math.round(n * 0.09));
  const traces = ["upper", "lower"].map((half, i) => ({
    type: "heatmap", z: d[half], xaxis: i ? "x2" : "x", yaxis: i ? "y2" : "y",
    colorscale: [[0, "#00c000"], [1, "#e00000"]], zmin: 0, zmax: 1, showscale: false,
    hovertemplate: "uncovered %{z:.2f}<extra></extra>" }));
  const range = [-pad, n - 1 + pad];
  const xaxis = (anchor, domain) => ({ visible: false, range, domain, scaleanchor: anchor, scaleratio: 1, constrain: "domain" });
  const yaxis = () => ({ visible: false, range: [n - 1 + pad, -pad], constrain: "domain" });
  const marks = [];
  for (const [xa, ya] of [["x", "y"], ["x2", "y2"]]) {
    marks.push({ text: "<b>N</b>", x: c, y: -pad / 2, xref: xa, yref: ya, showarrow: false, font: { size: 13 } });
    marks.push({ text: "<b>E</b>", x: n - 1 + pad / 2, y: c, xref: xa, yref: ya, showarrow: false, font: { size: 13 } });
  }
  const circle = (xa, ya) => ({ type: "circle", xref: xa, yref: ya, x0: -0.5, x1: n - 0.5, y0: -0.5, y1: n - 0.5, line: { color: "#555", width: 1 } });
  const layout = {
    margin: { l: 10, r: 10, t: 56, b: 10 }, showlegend: false, height: 360,
    title: { text: `${d.kind} coverage ${pct === null || pct === undefined ? "–" : pct.toFixed(1) + " %"}${pct !== null && pct < 95 ? " (below 95 %)" : ""}`, font: { size: 14 } },
    xaxis: xaxis("y", [0, 0.47]), yaxis: yaxis(),
    xaxis2: xaxis("y2", [0.53, 1]), yaxis2: yaxis(),
    shapes: [circle("x", "y"), circle("x2", "y2")],
    annotations: [...[["upper hemisphere", 0.235], ["lower hemisphere", 0.765]].map(([t, x]) => ({
      text: t, x, xanchor: "center", y: 1.0, yanchor: "bottom", xref: "paper", yref: "paper", showarrow: false, font: { size: 12 } })), ...marks],
  };
  return Plotly.react(el, traces, layout, CONFIG);
}
