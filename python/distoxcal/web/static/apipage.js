// The JSON API's page: the OpenAPI schema as a table.
import { esc, get, withToken } from "./api.js";
import { main } from "./ui.js";

// The first paragraph of a route's description, whole (its lines joined), ``code`` as code.
function paragraph(text) {
  const first = (text || "").split(/\n\s*\n/)[0].replace(/\s*\n\s*/g, " ").trim();
  return esc(first).replace(/``([^`]+)``/g, "<code>$1</code>");
}

export async function apiPage() {
  const schema = await get("/openapi.json");
  const rows = [];
  for (const [path, ops] of Object.entries(schema.paths)) {
    for (const [method, op] of Object.entries(ops)) rows.push(`<tr><td class="mono">${method.toUpperCase()}</td><td class="mono">${esc(path)}</td><td>${esc(op.summary || "")}</td><td class="small">${paragraph(op.description)}</td></tr>`);
  }
  main.innerHTML = `<h1>The JSON API</h1><section class="panel"><p>${esc(schema.info.description).replace(/\n\n/g, "<br><br>").replace(/``([^`]+)``/g, "<code>$1</code>")}</p>
    <p>The schema: <a href="${esc(withToken("/openapi.json"))}" target="_blank">/openapi.json</a> (OpenAPI ${esc(schema.openapi)}).</p>
    <table><tr><th>method</th><th>path</th><th>what</th><th>details</th></tr>${rows.join("")}</table></section>`;
}
