// Run detail: live CleanRL-named curves (smoothing, log scale, zoom), checkpoints,
// evaluations and the evaluate form. Live points come from /api/events?run_id=N.
import { api, ApiError } from "/js/lib/api.js";
import { createChart } from "/js/lib/chart.js";
import { buildFields, clearErrors, readFields, showErrors } from "/js/lib/forms.js";
import { el, fmtAgo, fmtBytes, fmtInt, fmtNum, fmtPct, statusPill, syntheticLabel } from "/js/lib/format.js";
import { mountShell, requireSession } from "/js/lib/shell.js";
import { subscribe } from "/js/lib/sse.js";
import { renderTable } from "/js/lib/table.js";
import { embedScene, showInScene } from "/js/lib/scene_embed.js";

await requireSession();
const shell = mountShell({ active: "overview", title: "Run" });
const $ = (id) => document.getElementById(id);
const runId = Number(new URLSearchParams(location.search).get("id"));

// The order a researcher reads a PPO run in; names not listed follow, alphabetically.
const ORDER = [
  "charts/episodic_return", "charts/episodic_length", "charts/rounds_completed", "charts/end_reason",
  "rewards", "charts/next_batch_size", "charts/batch_size", "charts/max_episode_length",
  "losses/policy_loss", "losses/value_loss", "losses/entropy", "losses/approx_kl", "losses/old_approx_kl",
  "losses/clipfrac", "losses/explained_variance", "losses/grad_norm", "charts/SPS",
  "charts/learning_rate", "charts/action_clip_fraction", "charts/rollout_s", "charts/update_s",
];
// Families drawn as one chart with a series per member.
const FAMILIES = [["charts/end_reason/", "charts/end_reason", "end reasons (per update)"], ["rewards/", "rewards", "reward terms (mean per step)"]];

const charts = new Map();   // chart key -> {chart, names: [series names], box}
window.__drivelab = { charts };  // read by the latency benchmark and the browser tests
let run = null;
let smoothing = Number($("smoothing").value);
let logScale = false;
const lastStep = new Map();  // series name -> newest step drawn

function chartKey(name) {
  for (const [prefix, key] of FAMILIES) if (name.startsWith(prefix)) return key;
  return name;
}
function chartTitle(key) {
  return FAMILIES.find(([, k]) => k === key)?.[2] ?? key;
}
function rank(key) {
  const i = ORDER.indexOf(key);
  return i < 0 ? ORDER.length : i;
}

function seriesLabel(key, name) {
  return key === name ? "value" : name.slice(key.length + 1);
}

function makeChart(key, names) {
  const box = el("div", { class: "chart-card", dataset: { metric: key } });
  const chart = createChart(box, {
    title: chartTitle(key), xLabel: "global step", height: 220, smoothing, log: logScale,
    series: names.map((n) => ({ label: seriesLabel(key, n) })), sync: `run-${runId}`,
    legend: names.length > 1,
  });
  return { chart, names, box, key };
}

function placeCharts() {
  const keys = [...charts.keys()].sort((a, b) => rank(a) - rank(b) || a.localeCompare(b));
  const grid = $("charts");
  grid.replaceChildren(...keys.map((k) => charts.get(k).box));
  for (const k of keys) charts.get(k).chart.resize();
  applyFilter();
  if (!keys.length) grid.append(el("p", { class: "empty" }, run && run.status === "queued"
    ? "Waiting for the training to start: the curves appear here with its first update."
    : "No metrics recorded for this run."));
}

function drawAll(series) {
  // series: {name: {step: [], value: []}}
  const byKey = new Map();
  for (const name of Object.keys(series)) {
    const key = chartKey(name);
    if (!byKey.has(key)) byKey.set(key, []);
    byKey.get(key).push(name);
  }
  for (const [key, names] of byKey) {
    names.sort();
    charts.get(key)?.chart.destroy();
    const entry = makeChart(key, names);
    charts.set(key, entry);
    // Members of a family share the steps (one update writes them all).
    const x = series[names[0]].step;
    entry.chart.setData(x, names.map((n) => alignTo(x, series[n])));
    for (const n of names) lastStep.set(n, series[n].step.at(-1) ?? -1);
  }
  placeCharts();
}

function alignTo(x, s) {
  if (s.step.length === x.length) return s.value;
  const at = new Map(s.step.map((st, i) => [st, s.value[i]]));
  return x.map((st) => at.get(st) ?? null);
}

function onMetrics(data) {
  const fresh = Object.entries(data.values).filter(([n]) => data.step > (lastStep.get(n) ?? -1));
  if (!fresh.length) return;
  const newKeys = [];
  const perKey = new Map();
  for (const [name, value] of fresh) {
    const key = chartKey(name);
    if (!perKey.has(key)) perKey.set(key, {});
    perKey.get(key)[name] = value;
    lastStep.set(name, data.step);
  }
  for (const [key, values] of perKey) {
    let entry = charts.get(key);
    const names = Object.keys(values);
    if (entry && names.some((n) => !entry.names.includes(n))) {
      entry = null;  // a new member of a family: rebuild that chart from the API
      refetch();
      continue;
    }
    if (!entry) {
      entry = makeChart(key, names.sort());
      charts.set(key, entry);
      newKeys.push(key);
    }
    entry.chart.append(data.step, entry.names.map((n) => values[n] ?? null));
  }
  if (newKeys.length) placeCharts();
  if (run) {
    run.last_step = Math.max(run.last_step, data.step);
    $("steps").textContent = stepsText(run);
    $("steps-bar").value = progressOf(run);
  }
  refreshCheckpoints();
}

let refetchTimer = 0;
function refetch() {
  clearTimeout(refetchTimer);
  refetchTimer = setTimeout(async () => drawAll((await api.get(`/api/runs/${runId}/metrics`)).series), 500);
}

function applyFilter() {
  const q = $("metric-filter").value.trim().toLowerCase();
  for (const [key, entry] of charts) entry.box.hidden = Boolean(q) && !key.toLowerCase().includes(q) && !entry.names.some((n) => n.toLowerCase().includes(q));
}

// -- about, checkpoints, evaluations ----------------------------------------------------

// A run written without a training config (an imported agent) has no total to count to.
const progressOf = (r) => (r.config?.total_steps > 0 ? Math.min(1, r.last_step / r.config.total_steps) : 0);
const stepsText = (r) => (r.config?.total_steps > 0 ? `${fmtInt(r.last_step)} of ${fmtInt(r.config.total_steps)}` : fmtInt(r.last_step));

async function loadRun() {
  run = await api.get(`/api/runs/${runId}`);
  const [exp, fit] = await Promise.all([
    api.get(`/api/experiments/${run.experiment_id}`),
    run.gp_fit_id ? api.get(`/api/gp-fits/${run.gp_fit_id}`).catch(() => null) : api.get("/api/gp-fits", { limit: 1, status: "succeeded" }).then((p) => p.items[0] ?? null),
  ]);
  document.title = `${run.name} · drivelab`;
  $("title").replaceChildren(`Run ${run.name} `, el("span", { class: "muted" }, `#${run.id}`), " ", statusPill(run.status));
  const synthetic = fit?.source === "synthetic";
  shell.setSynthetic(synthetic);
  const c = run.config;
  const rows = [
    ["Experiment", exp.name], ["Status", statusPill(run.status)],
    ["Steps", el("span", {}, el("progress", { id: "steps-bar", max: 1, value: progressOf(run) }), " ", el("span", { id: "steps" }, stepsText(run)))],
    ["Track", `${c.track} / ${c.layout}${c.layout_seed !== null && c.layout_seed !== undefined ? ` (seed ${c.layout_seed})` : ""}`],
    ["Reward", c.reward_mode], ["Policy", c.policy], ["Seed", String(run.seed)], ["Parallel cars", String(c.num_envs)],
    ["Human reference", fit ? el("span", {}, el("a", { href: `/human?fit=${fit.id}` }, `GP fit ${fit.name || fit.id}`), synthetic ? [" ", syntheticLabel()] : null) : "the newest GP fit, when the training starts"],
    ["Overrides", Object.keys(c.overrides || {}).length ? el("code", {}, JSON.stringify(c.overrides)) : "none"],
    ["Training job", run.job_id ? el("a", { href: `/overview` }, `job ${run.job_id}`) : "–"],
    ["Created", fmtAgo(run.created_at)],
  ];
  $("about").replaceChildren(...rows.flatMap(([k, v]) => [el("dt", {}, k), el("dd", {}, v)]));
  const actions = $("run-actions");
  actions.replaceChildren();
  if (run.job_id && (run.status === "queued" || run.status === "running")) {
    actions.append(el("button", { type: "button", class: "danger", id: "cancel-run", onclick: cancelRun }, "Cancel training"));
  }
  if (run.job_id && (run.status === "failed" || run.status === "cancelled")) {
    actions.append(el("button", { type: "button", onclick: retryRun }, "Retry training"));
  }
  actions.append(el("a", { class: "button", href: `/compare?runs=${run.id}` }, "Compare with…"),
    el("a", { class: "button", href: `/human?run=${run.id}` }, "Human vs agent"));
}

async function cancelRun() {
  try {
    await api.post(`/api/jobs/${run.job_id}/cancel`);
    shell.notice("Cancel requested: the worker stops the training within seconds.", "ok");
    $("cancel-run").disabled = true;
  } catch (e) {
    if (e instanceof ApiError) shell.notice(e.message, "error"); else throw e;
  }
}
async function retryRun() {
  try {
    await api.post(`/api/jobs/${run.job_id}/retry`);
    shell.notice("Training queued again; it resumes from its newest checkpoint.", "ok");
    await loadRun();
  } catch (e) {
    if (e instanceof ApiError) shell.notice(e.message, "error"); else throw e;
  }
}

let ckBusy = 0;
async function refreshCheckpoints(force = false) {
  const now = Date.now();
  if (!force && now - ckBusy < 5000) return;  // at most every 5 s while points stream in
  ckBusy = now;
  const rows = await api.get(`/api/runs/${runId}/checkpoints`);
  renderTable($("checkpoints"), {
    columns: [
      { key: "step", label: "Step", num: true, render: (r) => fmtInt(r.step) },
      { key: "size_bytes", label: "Size", num: true, render: (r) => fmtBytes(r.size_bytes) },
      { key: "sha256", label: "SHA-256", render: (r) => el("code", { title: r.sha256 }, r.sha256.slice(0, 12)) },
      { key: "created_at", label: "Saved", render: (r) => fmtAgo(r.created_at) },
      { key: "dl", label: "File", render: (r) => el("a", { href: `/api/checkpoints/${r.id}/download`, download: "" }, "Download") },
    ],
    rows, caption: `${rows.length} checkpoint${rows.length === 1 ? "" : "s"}`,
    empty: "No checkpoint yet: the training saves one every few updates and at its end.",
  });
}

async function loadEvaluations() {
  const page = await api.get("/api/evaluations", { run_id: runId, limit: 1000 });
  const done = page.items.filter((r) => (r.status ?? "succeeded") === "succeeded");
  const ev = (r, k) => r.similarity?.band?.[k];
  renderTable($("evaluations"), {
    columns: [
      { key: "id", label: "Evaluation", render: (r) => el("a", { href: `/human?evaluation=${r.id}` }, `#${r.id}`) },
      { key: "mode", label: "Mode", render: (r) => (r.status && r.status !== "succeeded" ? el("span", {}, r.mode, " ", statusPill(r.status)) : r.mode) },
      { key: "completed", label: "Rounds", num: true, render: (r) => `${r.completed ?? "–"} / ${r.rounds}` },
      { key: "collisions", label: "Collisions", num: true, render: (r) => String(r.collisions) },
      { key: "D", label: "D in band", num: true, render: (r) => fmtPct(ev(r, "D_in_band")) },
      { key: "V", label: "V in band", num: true, render: (r) => fmtPct(ev(r, "V_in_band")) },
      { key: "bias", label: "Speed bias", num: true, render: (r) => `${fmtNum(ev(r, "speed_bias_kmh"), 3)} km/h` },
      { key: "created_at", label: "When", render: (r) => fmtAgo(r.created_at) },
    ],
    rows: page.items.slice().reverse(), caption: "newest first",
    empty: "No evaluation yet: evaluate a checkpoint with the form above.",
  });
  const newest = done.at(-1);
  const card = newest?.similarity?.scorecard ?? newest?.scorecard;
  $("scorecard").replaceChildren();
  if (Array.isArray(card) && card.length) {
    const cols = Object.keys(card[0]).map((k) => ({ key: k, label: k.replace(/_/g, " "), num: typeof card[0][k] === "number" }));
    $("scorecard").append(el("h3", {}, `Scorecard of evaluation #${newest.id}`));
    renderTable($("scorecard").appendChild(el("div")), { columns: cols, rows: card });
  }
}

// -- the evaluate form -------------------------------------------------------------------

let evalSpec = null;
async function buildEvalForm() {
  const [forms, tracks, layouts] = await Promise.all([api.get("/api/forms"), api.get("/api/tracks"), api.get("/api/layouts")]);
  evalSpec = forms.evaluation;
  buildFields($("eval-fields"), evalSpec.fields, {
    prefix: "ev-",
    choices: { track: tracks.map((t) => t.name), layout: layouts.map((l) => l.name) },
    hints: { checkpoint_step: "empty: the newest checkpoint", track: "default: the run's track", layout: "default: the run's layout" },
  });
}
$("eval-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const form = e.target;
  clearErrors(form);
  try {
    const body = await api.post(`/api/runs/${runId}/evaluations`, readFields(form, evalSpec.fields, { prefix: "ev-" }));
    shell.notice(`Evaluation queued (job ${body.job_id ?? body.id}); its numbers appear below when it ends.`, "ok");
  } catch (err) {
    if (err instanceof ApiError) showErrors(form, err); else throw err;
  }
});

// -- controls ----------------------------------------------------------------------------

$("smoothing").addEventListener("input", (e) => {
  smoothing = Number(e.target.value);
  $("smoothing-out").textContent = smoothing.toFixed(2);
  for (const { chart } of charts.values()) chart.setSmoothing(smoothing);
});
$("log").addEventListener("change", (e) => {
  logScale = e.target.checked;
  for (const { chart } of charts.values()) chart.setLog(logScale);
});
$("metric-filter").addEventListener("input", applyFilter);
$("reset-zoom").addEventListener("click", () => { for (const { chart } of charts.values()) chart.resetZoom(); });

// -- start -------------------------------------------------------------------------------

if (!Number.isInteger(runId) || runId < 1) {
  shell.main.replaceChildren(el("h1", {}, "Run"), el("p", { class: "empty" }, "No run named in the address. Pick one in the ", el("a", { href: "/overview" }, "overview"), "."));
} else {
  try {
    await loadRun();
    embedScene(document.getElementById("scene-view"));  // the 3D view: this run's newest evaluation
    showInScene("run", runId).catch(() => {});
  } catch (e) {
    if (!(e instanceof ApiError && e.status === 404)) throw e;
    shell.main.replaceChildren(el("h1", {}, "Run not found"), el("p", { class: "empty" }, `There is no run ${runId}. Pick one in the `, el("a", { href: "/overview" }, "overview"), "."));
  }
}
if (run) {
  // Subscribe first and hold the points that arrive while the history loads, so that none
  // falls between the two.
  let held = [];
  // Unfiltered: evaluation jobs do not carry the run's id, and their end is news here.
  const live = subscribe({}, {
    metrics: (d) => { if (d.run_id === runId) (held ? held.push(d) : onMetrics(d)); },
    job: (d) => {
      if (d.kind === "evaluate") loadEvaluations();
      if (d.id === run.job_id && d.status !== run.status) loadRun();
    },
    run: (d) => { if (d.status !== run.status) loadRun(); },
  }, { onStatus: shell.setLive });
  await new Promise((resolve) => {
    const t = setInterval(() => { if (live.lastId !== null) { clearInterval(t); resolve(); } }, 20);
  });
  drawAll((await api.get(`/api/runs/${runId}/metrics`)).series);
  for (const d of held) onMetrics(d);
  held = null;
  await Promise.all([refreshCheckpoints(true), loadEvaluations(), buildEvalForm()]);
}
shell.ready();
