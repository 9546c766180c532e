// Demos: drivers (people apart from synthetic drivers and agents), drives with filters,
// CSV upload and download, and a drive drawn on its track map.
import { api, ApiError, getAll } from "/js/lib/api.js";
import { el, fmtAgo, fmtDuration, fmtInt, fmtNum, syntheticLabel } from "/js/lib/format.js";
import { mountShell, requireSession } from "/js/lib/shell.js";
import { subscribe } from "/js/lib/sse.js";
import { pager, renderTable } from "/js/lib/table.js";
import { embedScene, showInScene } from "/js/lib/scene_embed.js";

await requireSession();
const shell = mountShell({ active: "demos", title: "Demos" });
const $ = (id) => document.getElementById(id);
const LIMIT = 25;
const state = { offset: 0, drivers: [], picked: null };
window.__drivelab = { state };

function driverTable(box, rows, empty) {
  renderTable(box, {
    columns: [
      { key: "name", label: "Driver", render: (d) => el("span", {}, d.name, d.kind === "synthetic" ? [" ", syntheticLabel()] : null, d.expert ? [" ", el("span", { class: "pill", title: "the expert of its place: GP fits default to it" }, "expert")] : null) },
      { key: "kind", label: "Kind" },
      { key: "profile", label: "Profile", render: (d) => profileText(d.profile) },
      { key: "created_at", label: "Added", render: (d) => fmtAgo(d.created_at) },
      { key: "drives", label: "Drives", render: (d) => el("button", { type: "button", class: "small", onclick: () => filterDriver(d.name) }, "Show drives") },
    ],
    rows, empty, compact: true,
  });
}

function profileText(p) {
  const entries = Object.entries(p || {}).filter(([, v]) => typeof v !== "object").slice(0, 4);
  return entries.length ? entries.map(([k, v]) => `${k} ${typeof v === "number" ? fmtNum(v, 3) : v}`).join(", ") : "–";
}

async function loadDrivers() {
  state.drivers = await getAll("/api/drivers");
  const people = state.drivers.filter((d) => d.kind === "person" || d.kind === "import");
  const synthetic = state.drivers.filter((d) => d.kind === "synthetic");
  const agents = state.drivers.filter((d) => d.kind === "agent");
  shell.setSynthetic(synthetic.length > 0);
  driverTable($("people"), people, el("span", {}, "No people yet: drive on the ", el("a", { href: "/drive" }, "Drive page"), ", or upload a CSV below."));
  driverTable($("synthetic"), synthetic, el("span", {}, "No synthetic drivers yet: ", el("a", { href: "/new#demos" }, "queue demos"), "."));
  driverTable($("agents"), agents, "No agent drives yet: evaluating a run records its rounds here.");
  const select = $("d-driver");
  const keep = select.value;
  select.replaceChildren(el("option", { value: "" }, "all"), ...state.drivers.map((d) => el("option", { value: d.name }, d.name)));
  select.value = keep;
}

function filterDriver(name) {
  $("d-driver").value = name;
  state.offset = 0;
  loadDrives();
  $("drives-h").scrollIntoView({ block: "start" });
}

async function loadDrives() {
  const practice = $("d-practice").value;
  const page = await api.get("/api/drives", {
    driver: $("d-driver").value, source: $("d-source").value, round: $("d-round").value,
    practice, track: $("d-track").value, limit: LIMIT, offset: state.offset,
  });
  renderTable($("drives"), {
    columns: [
      { key: "id", label: "Drive", render: (d) => `#${d.id}` },
      { key: "driver", label: "Driver" },
      { key: "source", label: "Source", render: (d) => (d.source === "synthetic" ? syntheticLabel() : d.source) },
      { key: "round", label: "Round", num: true, render: (d) => String(d.round) },
      { key: "practice", label: "Practice", render: (d) => (d.practice ? "yes" : "no") },
      { key: "place", label: "Track", render: (d) => `${d.track} / ${d.layout}` },
      { key: "duration_s", label: "Time", num: true, render: (d) => fmtDuration(d.duration_s) },
      { key: "distance_m", label: "Distance", num: true, render: (d) => `${fmtInt(d.distance_m)} m` },
      { key: "act", label: "", render: (d) => el("span", { class: "nowrap" },
        el("button", { type: "button", class: "small", onclick: () => drawDrive(d) }, "Map"), " ",
        el("a", { class: "button small", href: `/api/drives/${d.id}/csv`, download: `drive-${d.id}.csv` }, "CSV")) },
    ],
    rows: page.items, rowKey: "id", compact: true, caption: `${page.total} drive${page.total === 1 ? "" : "s"}`,
    rowClass: (d) => (state.picked === d.id ? "selected" : null),
    empty: "No drive matches. Queue synthetic demos on the New page, drive one on the Drive page, or upload a CSV.",
  });
  pager($("drives-pager"), { total: page.total, limit: LIMIT, offset: state.offset, onPage: (o) => { state.offset = o; loadDrives(); } });
}

// -- upload ------------------------------------------------------------------------------

$("upload-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const file = $("csv-file").files[0];
  const error = $("upload-error");
  error.replaceChildren();
  if (!file) {
    error.textContent = "Choose a CSV file first.";
    return;
  }
  try {
    const result = await api.request("POST", "/api/drives/csv", { body: await file.text(), contentType: "text/csv" });
    shell.notice(`Stored ${result.drives.length} drive${result.drives.length === 1 ? "" : "s"} from ${file.name}.`, "ok");
    $("csv-file").value = "";
    await loadDrivers();
    await loadDrives();
  } catch (err) {
    if (!(err instanceof ApiError)) throw err;
    // The API names the line: "upload line 7: column V_kmh is not a number".
    error.replaceChildren(...err.detail.map((d) => el("span", {}, d.msg)));
  }
});

// -- the track map -----------------------------------------------------------------------

const geometryCache = new Map();
async function geometry(track, layout, seed) {
  const key = `${track}|${layout}|${seed}`;
  if (!geometryCache.has(key)) geometryCache.set(key, api.get(`/api/tracks/${encodeURIComponent(track)}/geometry`, { layout, layout_seed: seed }));
  return geometryCache.get(key);
}

function speedColor(t) {
  // Blue (slow) to red (fast).
  const c = Math.max(0, Math.min(1, t));
  return `rgb(${Math.round(40 + 200 * c)},${Math.round(90 + 60 * (1 - Math.abs(c - 0.5) * 2))},${Math.round(220 - 190 * c)})`;
}

async function drawDrive(d) {
  state.picked = d.id;
  // The 3D view (its own server) follows the pick; without one the map still draws.
  showInScene("drive", d.id).then(() => {
    $("scene-caption").textContent = `Drive #${d.id} (${d.driver}, round ${d.round}) in the 3D view: use its replay panel to play it.`;
  }).catch(() => {});
  for (const tr of document.querySelectorAll("#drives tr")) tr.classList.toggle("selected", tr.dataset.key === String(d.id));
  const [geo, samples] = await Promise.all([geometry(d.track, d.layout, d.layout_seed), api.get(`/api/drives/${d.id}/samples`, { every: 2 })]);
  const canvas = $("map");
  const size = Math.round(canvas.clientWidth * devicePixelRatio) || 600;
  canvas.width = size;
  canvas.height = size;
  const ctx = canvas.getContext("2d");
  const pts = [...geo.left_edge, ...geo.right_edge];
  const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  const pad = 0.04 * size;
  const scale = (size - 2 * pad) / Math.max(x1 - x0, y1 - y0);
  const ox = pad + ((size - 2 * pad) - (x1 - x0) * scale) / 2, oy = pad + ((size - 2 * pad) - (y1 - y0) * scale) / 2;
  const P = ([x, y]) => [ox + (x - x0) * scale, size - (oy + (y - y0) * scale)];
  ctx.clearRect(0, 0, size, size);
  const line = (points, color, width, dash = []) => {
    ctx.beginPath();
    ctx.strokeStyle = color; ctx.lineWidth = width; ctx.setLineDash(dash);
    points.forEach((p, i) => { const [a, b] = P(p); i ? ctx.lineTo(a, b) : ctx.moveTo(a, b); });
    ctx.stroke();
  };
  // The road as a wide grey band, then its edges and the lane divider.
  line(geo.centerline, "#dde2ea", Math.max(2, 2 * geo.lane_width_m * scale));
  line(geo.left_edge, "#8894a6", 1);
  line(geo.right_edge, "#8894a6", 1);
  line(geo.lane_divider, "#b3bccb", 1, [4, 4]);
  ctx.setLineDash([]);
  ctx.fillStyle = "#333";
  for (const ob of geo.obstacles || []) {
    // At the scale of a whole track an obstacle is under a pixel: draw it as a dot.
    const n = ob.polygon.length;
    const [a, b] = P([ob.polygon.reduce((s, p) => s + p[0], 0) / n, ob.polygon.reduce((s, p) => s + p[1], 0) / n]);
    ctx.beginPath();
    ctx.arc(a, b, 2.5 * devicePixelRatio, 0, 2 * Math.PI);
    ctx.fill();
  }
  const c = samples.columns;
  const v = c.V_kmh;
  const vmin = Math.min(...v), vmax = Math.max(...v);
  ctx.lineWidth = Math.max(2, 1.5 * devicePixelRatio);
  for (let i = 1; i < c.x_m.length; i++) {
    ctx.beginPath();
    ctx.strokeStyle = speedColor((v[i] - vmin) / Math.max(1e-9, vmax - vmin));
    const [a, b] = P([c.x_m[i - 1], c.y_m[i - 1]]);
    const [e, f] = P([c.x_m[i], c.y_m[i]]);
    ctx.moveTo(a, b); ctx.lineTo(e, f); ctx.stroke();
  }
  const [sx, sy] = P([c.x_m[0], c.y_m[0]]);
  ctx.fillStyle = "#1e7d3a";
  ctx.beginPath(); ctx.arc(sx, sy, 5 * devicePixelRatio, 0, 2 * Math.PI); ctx.fill();
  $("map-caption").replaceChildren(`Drive #${d.id}: ${d.driver}, round ${d.round}${d.practice ? " (practice)" : ""}, on ${d.track} / ${d.layout}. `,
    d.source === "synthetic" ? syntheticLabel() : el("span", { class: "pill" }, d.source));
  $("map-legend").replaceChildren(
    el("span", {}, el("span", { class: "swatch", style: { background: speedColor(0) } }), `${fmtNum(vmin, 3)} km/h`),
    el("span", {}, el("span", { class: "swatch", style: { background: speedColor(1) } }), `${fmtNum(vmax, 3)} km/h`),
    el("span", {}, el("span", { class: "swatch", style: { background: "#1e7d3a" } }), "start"),
    el("span", {}, el("span", { class: "swatch", style: { background: "#333" } }), "obstacles"));
  canvas.dataset.drawn = String(d.id);
}

for (const id of ["d-driver", "d-source", "d-practice", "d-track"]) $(id).addEventListener("change", () => { state.offset = 0; loadDrives(); });
$("d-round").addEventListener("input", () => { state.offset = 0; loadDrives(); });
$("drive-filters").addEventListener("submit", (e) => e.preventDefault());

embedScene($("scene-view"));  // the viser view: the picked drive, replayed on its road
const tracks = await api.get("/api/tracks");
$("d-track").append(...tracks.map((t) => el("option", { value: t.name }, t.name)));
await loadDrivers();
await loadDrives();
subscribe({ topic: "job" }, {
  job: (d) => {
    if (d.status === "succeeded" && ["demos", "import", "evaluate"].includes(d.kind)) { loadDrivers(); loadDrives(); }
  },
}, { onStatus: shell.setLive });
shell.ready();
