// The JSON API, and forms: values out, errors next to their fields.

export class ApiError extends Error {
  constructor(status, detail, field) {
    super(typeof detail === "string" ? detail : "the request was refused");
    this.status = status;
    this.detail = detail;
    this.field = field;
  }
  // [{field, message}] of the answer
  entries() {
    if (Array.isArray(this.detail)) {
      return this.detail.map((d) => {
        const loc = d.loc || [];
        const field = loc.length > 1 ? String(loc[loc.length - 1]) : null;
        return { field, message: d.msg };
      });
    }
    return [{ field: this.field || null, message: this.message }];
  }
  text() { return this.entries().map((e) => (e.field ? `${e.field}: ` : "") + e.message).join("; "); }
}

// The token: the printed URL brings it (?token=...); it is kept in this origin's localStorage,
// which no other port can read, dropped from the address, and sent with each request as a
// header. Never a cookie: cookies do not know ports, so every server on 127.0.0.1 would get it.
const TOKEN_KEY = "distoxcal-token";

function takeToken() {
  const url = new URL(location.href);
  const given = url.searchParams.get("token");
  if (given) {
    try { localStorage.setItem(TOKEN_KEY, given); } catch (_) { /* storage off: this page only */ }
    url.searchParams.delete("token");
    history.replaceState(history.state, "", url.pathname + url.search + url.hash);
    return given;
  }
  try { return localStorage.getItem(TOKEN_KEY) || ""; } catch (_) { return ""; }
}

export const token = takeToken();

// The headers that carry the token, for a fetch.
export function authHeaders(extra = {}) { return { ...extra, "X-Distoxcal-Token": token }; }

// A URL of this server with the token in its query: for what cannot send a header (an
// EventSource, a link that opens in a new tab).
export function withToken(url) {
  return url + (url.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(token);
}

async function parse(resp) {
  const type = resp.headers.get("content-type") || "";
  return type.includes("json") ? resp.json() : resp.text();
}

export async function api(method, url, body) {
  const init = { method, headers: authHeaders(), credentials: "omit" };
  if (body instanceof FormData) {
    init.body = body;
  } else if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const resp = await fetch(url, init);
  const data = await parse(resp);
  if (!resp.ok) {
    const detail = data && typeof data === "object" ? data.detail : data;
    throw new ApiError(resp.status, detail, data && data.field);
  }
  return data;
}

export const get = (url) => api("GET", url);
export const post = (url, body) => api("POST", url, body === undefined ? {} : body);
export const patch = (url, body) => api("PATCH", url, body);
export const del = (url) => api("DELETE", url);

// The named fields of a form as a JSON body: text as typed (the server checks it), empty
// fields left out, check boxes as booleans, selects with data-int as numbers.
export function values(form) {
  const out = {};
  for (const el of form.querySelectorAll("[name]")) {
    if (el.disabled || el.type === "file" || el.dataset.skip !== undefined) continue;
    if (el.type === "checkbox") { out[el.name] = el.checked; continue; }
    if (el.type === "radio") { if (el.checked) out[el.name] = el.value; continue; }
    const v = el.value.trim();
    if (v === "") continue;
    out[el.name] = el.dataset.int !== undefined ? Number(v) : v;
  }
  return out;
}

export function clearErrors(form) {
  for (const e of form.querySelectorAll(".field-error, .form-error")) e.remove();
  for (const e of form.querySelectorAll(".invalid")) e.classList.remove("invalid");
}

// Show an ApiError in a form: each message next to its field, the rest at the bottom.
export function showErrors(form, err) {
  clearErrors(form);
  const entries = err instanceof ApiError ? err.entries() : [{ field: null, message: String(err) }];
  const loose = [];
  for (const { field, message } of entries) {
    const el = field ? form.querySelector(`[name="${CSS.escape(field)}"]`) : null;
    if (!el) { loose.push(field ? `${field}: ${message}` : message); continue; }
    el.classList.add("invalid");
    const span = document.createElement("span");
    span.className = "field-error";
    span.dataset.for = field;
    span.textContent = message;
    const wrapper = el.closest(".field");
    if (wrapper) wrapper.appendChild(span); else el.after(span);
  }
  if (loose.length) {
    const p = document.createElement("p");
    p.className = "form-error";
    p.textContent = loose.join("; ");
    form.appendChild(p);
  }
}

// Run a form's submission: clear its errors, call work(values), show errors on failure.
export function onSubmit(form, work) {
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    clearErrors(form);
    const button = form.querySelector("button[type=submit], button:not([type])");
    if (button) button.disabled = true;
    try {
      await work(values(form), form);
    } catch (err) {
      showErrors(form, err);
    } finally {
      if (button) button.disabled = false;
    }
  });
}

export function esc(s) {
  return String(s ?? "").replace(/[&<>"']/g, (c) => (
    { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));
}

export function fmt(x, digits = 3, unit = "") {
  if (x === null || x === undefined || Number.isNaN(x)) return "–";
  return Number(x).toFixed(digits) + unit;
}

export function html(el, markup) { el.innerHTML = markup; return el; }
