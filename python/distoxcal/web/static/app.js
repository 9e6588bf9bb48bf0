// The workbench's pages: a hash router over the JSON API of the same server, one script per page.
import { ApiError, esc, get } from "./api.js";
import { closeModal, main, page, policies, policyList } from "./ui.js";
import { home } from "./home.js";
import { calibration } from "./calibration.js";
import { result } from "./result.js";
import { validatePage } from "./validate.js";
import { checksPage } from "./checks.js";
import { instrumentPage } from "./instrument.js";
import { apiPage } from "./apipage.js";

// -- the header's menu (a phone shows the pages behind it) ----------------------------------------
const header = document.querySelector("header");
const menuButton = document.getElementById("menu-button");
function openMenu(on) { header.classList.toggle("open", on); menuButton.setAttribute("aria-expanded", String(on)); }
menuButton.onclick = () => openMenu(!header.classList.contains("open"));
document.addEventListener("click", (ev) => { if (!header.contains(ev.target)) openMenu(false); });

// Every table scrolls inside its panel when the screen is narrower than it: one that is in no
// scroll box yet gets one, whenever a page or a part of it is drawn.
function boxTables() {
  for (const t of main.querySelectorAll("table")) {
    if (t.closest(".scroll")) continue;
    const box = document.createElement("div");
    box.className = "scroll";
    t.replaceWith(box);
    box.appendChild(t);
  }
}
new MutationObserver(boxTables).observe(main, { childList: true, subtree: true });

// -- router -------------------------------------------------------------------------------------
let shown = null; // the page shown: a new one opens at its top, one drawn again stays where it was
async function route() {
  if (page.leave) { page.leave(); page.leave = null; }
  closeModal();
  openMenu(false);
  delete main.dataset.ready;
  const hash = location.hash.replace(/^#/, "") || "/";
  const [path, query] = hash.split("?");
  const params = new URLSearchParams(query || "");
  const parts = path.split("/").filter(Boolean);
  const nav = parts[0] || "home";
  for (const a of document.querySelectorAll("header nav a")) a.classList.toggle("active", a.dataset.nav === nav);
  try {
    if (!policyList) await policies();
    if (!parts.length) await home();
    else if (parts[0] === "calibration") await calibration(Number(parts[1]));
    else if (parts[0] === "result") await result(Number(parts[1]));
    else if (parts[0] === "validate") await validatePage(params);
    else if (parts[0] === "checks") await checksPage();
    else if (parts[0] === "instrument") await instrumentPage(params);
    else if (parts[0] === "api") await apiPage();
    else main.innerHTML = "<p>No such page.</p>";
    if (shown !== hash) window.scrollTo(0, 0);
    shown = hash;
    main.dataset.ready = hash;
  } catch (err) {
    main.innerHTML = `<p class="error" id="page-error">${esc(err instanceof ApiError ? err.text() : err)}</p>`;
    main.dataset.ready = hash;
  }
}

page.route = route;
window.addEventListener("hashchange", route);
get("/api/version").then((v) => { document.getElementById("status").textContent = `distoxcal ${v.version} · ${v.db}`; });
route();
