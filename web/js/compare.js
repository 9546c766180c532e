// Compare: 2-6 runs overlaid on one metric (live), and a table of their newest evaluations.
import { api } from "/js/lib/api.js";
import { alignSeries, createChart, PALETTE } from "/js/lib/chart.js";
import { el, fmtInt, fmtNum, fmtPct, statusPill } from "/js/lib/format.js";
import { mountShell, requireSession } from "/js/lib/shell.js";
import { subscribe } from "/js/lib/sse.js";
import { renderTable } from "/js/lib/table.js";

await requireSession();
const shell = mountShell({ active: "compare", title: "Compare runs" });
const $ = (id) => document.getElementById(id);
const MAX_RUNS = 6;
const params = new URLSearchParams(location.search);
let picked = (params.get("runs") || "").split(",").map(Number).filter((n) => Number.isInteger(n) && n > 0).slice(0, MAX_RUNS);
let metric = params.get("metric") || "charts/episodic_return";
const data = new Map();  // run id -> {name: {step: [], value: []}}
let chart = null;
let runs = [];

function saveUrl() {
  const q = new URLSearchParams({ runs: picked.join(","), metric });
  history.replaceState(null, "", `/compare?${q}`);
}

async function loadPicker() {
  runs = (await api.get("/api/runs", { limit: 200, sort: "-created_at" })).items;
  renderTable($("picker"), {
    columns: [
      { key: "pick", label: "Pick", render: (r) => el("input", {
        type: "checkbox", checked: picked.includes(r.id), "aria-label": `compare run ${r.id}`,
        onchange: (e) => toggle(r.id, e.target),
      }) },
      { key: "name", label: "Run", render: (r) => el("a", { href: `/run?id=${r.id}` }, `${r.name} #${r.id}`) },
      { key: "status", label: "Status", render: (r) => statusPill(r.status) },
      { key: "last_step", label: "Steps", num: true, render: (r) => fmtInt(r.last_step) },
    ],
    rows: runs, compact: true,
    empty: el("span", {}, "No runs yet: ", el("a", { href: "/new#run" }, "create two runs"), " to compare them."),
  });
}

async function toggle(id, box) {
  if (box.checked) {
    if (picked.length >= MAX_RUNS) {
      box.checked = false;
      shell.notice(`At most ${MAX_RUNS} runs at once.`, "info");
      return;
    }
    picked.push(id);
  } else {
    picked = picked.filter((x) => x !== id);
  }
  saveUrl();
  await refresh();
}

async function loadMetrics(id) {
  const answer = await api.get(`/api/runs/${id}/metrics`);
  data.set(id, answer.series);
}

function drawChart() {
  $("chart").replaceChildren();
  chart?.destroy();
  chart = null;
  if (picked.length < 2) {
    $("chart").append(el("p", { class: "empty" }, picked.length ? "Pick one more run in the list." : "Pick 2 to 6 runs in the list to overlay their curves."));
    return;
  }
  const names = new Set();
  for (const id of picked) for (const n of Object.keys(data.get(id) || {})) names.add(n);
  const select = $("metric");
  select.replaceChildren(...[...names].sort().map((n) => el("option", { value: n, selected: n === metric }, n)));
  if (!names.has(metric) && names.size) metric = names.has("charts/episodic_return") ? "charts/episodic_return" : [...names].sort()[0];
  select.value = metric;
  const label = (id) => runs.find((r) => r.id === id)?.name ?? `run ${id}`;
  chart = createChart($("chart"), {
    title: metric, xLabel: "global step", height: 320, smoothing: Number($("smoothing").value), log: $("log").checked,
    series: picked.map((id, i) => ({ label: `${label(id)} #${id}`, color: PALETTE[i % PALETTE.length] })),
  });
  const [x, ys] = alignSeries(picked.map((id) => {
    const s = data.get(id)?.[metric] ?? { step: [], value: [] };
    return { x: s.step, y: s.value };
  }));
  chart.setData(x, ys);
}

async function drawFinals() {
  if (!picked.length) {
    $("finals").replaceChildren(el("p", { class: "empty" }, "Pick runs to see their final evaluations."));
    return;
  }
  const evs = await Promise.all(picked.map((id) => api.get("/api/evaluations", { run_id: id, limit: 1000 }).then((p) => p.items.filter((e) => (e.status ?? "succeeded") === "succeeded").at(-1) ?? null)));
  const band = (ev, k) => ev?.similarity?.band?.[k];
  const rows = picked.map((id, i) => ({ id, ev: evs[i], run: runs.find((r) => r.id === id) }));
  renderTable($("finals"), {
    columns: [
      { key: "run", label: "Run", render: (r) => el("a", { href: `/run?id=${r.id}` }, `${r.run?.name ?? "run"} #${r.id}`) },
      { key: "ev", label: "Evaluation", render: (r) => (r.ev ? el("a", { href: `/human?evaluation=${r.ev.id}` }, `#${r.ev.id} (${r.ev.mode})`) : "none yet") },
      { key: "rounds", label: "Rounds completed", num: true, render: (r) => (r.ev ? `${r.ev.completed} / ${r.ev.rounds}` : "–") },
      { key: "col", label: "Collisions", num: true, render: (r) => (r.ev ? String(r.ev.collisions) : "–") },
      { key: "D", label: "D in band", num: true, render: (r) => fmtPct(band(r.ev, "D_in_band")) },
      { key: "V", label: "V in band", num: true, render: (r) => fmtPct(band(r.ev, "V_in_band")) },
      { key: "dm", label: "D error (m)", num: true, render: (r) => fmtNum(band(r.ev, "D_mae_m"), 3) },
      { key: "vm", label: "V error (km/h)", num: true, render: (r) => fmtNum(band(r.ev, "V_mae_kmh"), 3) },
      { key: "bias", label: "Speed bias (km/h)", num: true, render: (r) => fmtNum(band(r.ev, "speed_bias_kmh"), 3) },
    ],
    rows,
  });
}

async function refresh() {
  await Promise.all(picked.filter((id) => !data.has(id)).map(loadMetrics));
  drawChart();
  await drawFinals();
}

let redraw = 0;
function onMetrics(d) {
  if (!picked.includes(d.run_id) || d.values[metric] === undefined) return;
  const series = data.get(d.run_id);
  if (!series) return;
  const s = (series[metric] ??= { step: [], value: [] });
  if (s.step.length && d.step <= s.step.at(-1)) return;
  s.step.push(d.step);
  s.value.push(d.values[metric]);
  // Runs report at different steps: re-align and redraw, at most once a second.
  if (!redraw) redraw = setTimeout(() => { redraw = 0; drawChart(); }, 1000);
}

$("metric").addEventListener("change", (e) => { metric = e.target.value; saveUrl(); drawChart(); });
$("smoothing").addEventListener("input", (e) => chart?.setSmoothing(Number(e.target.value)));
$("log").addEventListener("change", (e) => chart?.setLog(e.target.checked));

await loadPicker();
await refresh();
subscribe({ topic: "metrics" }, { metrics: onMetrics }, { onStatus: shell.setLive });
subscribe({ topic: "job" }, { job: (d) => { if (d.kind === "evaluate" && d.status === "succeeded") drawFinals(); } });
shell.ready();
