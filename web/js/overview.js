// Overview: the runs table (filter, sort, pages of the API) and the job queue with live
// progress, cancel, retry and logs; kept current by /api/events without reloading.
import { api, ApiError } from "/js/lib/api.js";
import { el, fmtAgo, fmtInt, fmtNum, fmtPct, statusPill, syntheticLabel } from "/js/lib/format.js";
import { mountShell, requireSession } from "/js/lib/shell.js";
import { subscribe } from "/js/lib/sse.js";
import { pager, renderTable } from "/js/lib/table.js";

await requireSession();
const shell = mountShell({ active: "overview", title: "Overview" });

const RETURN = "charts/episodic_return";
const ROUNDS = "charts/rounds_completed";
const state = {
  sort: "-created_at", offset: 0, runs: [], summaries: new Map(), experiments: new Map(),
  fits: new Map(), latestFitSource: null, selected: new Set(),
  jobOffset: 0, jobs: [], logsJob: null,
};
const $ = (id) => document.getElementById(id);
const JOB_LIMIT = 15;

function debounce(fn, ms) {
  let t = 0;
  return (...a) => { clearTimeout(t); t = setTimeout(() => fn(...a), ms); };
}

async function loadLookups() {
  const [exps, fits] = await Promise.all([
    api.get("/api/experiments", { limit: 1000 }),
    api.get("/api/gp-fits", { limit: 1000 }),
  ]);
  const select = $("f-experiment");
  const keep = select.value;
  select.replaceChildren(el("option", { value: "" }, "all"));
  for (const e of exps.items) {
    state.experiments.set(e.id, e);
    select.append(el("option", { value: e.id }, e.name));
  }
  select.value = keep;
  for (const f of fits.items) state.fits.set(f.id, f);
  // A run without a fit trains on the newest finished one (newest first in the list).
  state.latestFitSource = fits.items.find((f) => (f.status ?? "succeeded") === "succeeded")?.source ?? null;
}

function isSynthetic(run) {
  const fit = run.gp_fit_id ? state.fits.get(run.gp_fit_id) : null;
  return (fit ? fit.source : state.latestFitSource) === "synthetic";
}

function runColumns() {
  return [
    { key: "pick", label: "Pick", render: (r) => el("input", {
      type: "checkbox", "aria-label": `compare run ${r.id}`, checked: state.selected.has(r.id),
      onchange: (e) => { e.target.checked ? state.selected.add(r.id) : state.selected.delete(r.id); updateCompare(); },
    }) },
    { key: "name", label: "Run", sort: "name", render: (r) => el("span", {},
      el("span", { class: "nowrap" }, el("a", { href: `/run?id=${r.id}` }, r.name), " ", el("span", { class: "muted" }, `#${r.id}`)),
      isSynthetic(r) ? [" ", syntheticLabel()] : null) },
    { key: "experiment", label: "Experiment", render: (r) => state.experiments.get(r.experiment_id)?.name ?? `#${r.experiment_id}` },
    { key: "reward", label: "Reward", render: (r) => r.config.reward_mode ?? "–" },
    { key: "policy", label: "Policy", render: (r) => r.config.policy ?? "–" },
    { key: "seed", label: "Seed", num: true, render: (r) => String(r.seed) },
    { key: "status", label: "Status", render: (r) => statusPill(r.status) },
    { key: "last_step", label: "Steps", sort: "last_step", num: true, render: (r) => el("span", { class: "steps" },
      `${fmtInt(r.last_step)} / ${fmtInt(r.config.total_steps)}`) },
    { key: "ret", label: "Newest return", num: true, render: (r) => el("span", { class: "ret" }, fmtNum(state.summaries.get(r.id)?.newest[RETURN]?.value, 4)) },
    { key: "rounds", label: "Rounds", num: true, render: (r) => el("span", { class: "rounds" }, fmtNum(state.summaries.get(r.id)?.newest[ROUNDS]?.value, 3)) },
    { key: "band", label: "D / V in band", num: true, render: (r) => {
      const ev = state.summaries.get(r.id)?.evaluation;
      if (!ev) return "–";
      return el("a", { href: `/human?evaluation=${ev.id}`, title: `evaluation ${ev.id}` }, `${fmtPct(ev.D_in_band)} / ${fmtPct(ev.V_in_band)}`);
    } },
    { key: "created_at", label: "Created", sort: "created_at", render: (r) => el("time", { datetime: r.created_at, title: r.created_at }, fmtAgo(r.created_at)) },
  ];
}

function updateCompare() {
  const link = $("compare-link");
  const ids = [...state.selected];
  link.href = ids.length ? `/compare?runs=${ids.join(",")}` : "/compare";
  link.setAttribute("aria-disabled", String(ids.length < 2));
  link.textContent = ids.length ? `Compare selected (${ids.length})` : "Compare selected";
}

async function loadRuns() {
  const form = $("run-filters");
  const limit = Number($("f-limit").value);
  const query = {
    experiment_id: form.experiment_id.value, status: form.status.value, name: form.name.value.trim(),
    sort: state.sort, limit, offset: state.offset,
  };
  let page;
  try {
    page = await api.get("/api/runs", query);
  } catch (e) {
    if (e instanceof ApiError) { shell.notice(e.message, "error"); return; }
    throw e;
  }
  state.runs = page.items;
  if (page.items.length) {
    const sums = await api.get("/api/run-summaries", { ids: page.items.map((r) => r.id).join(",") });
    for (const s of sums) state.summaries.set(s.run_id, s);
  }
  const filtered = query.experiment_id || query.status || query.name;
  shell.setSynthetic(page.items.some(isSynthetic) || state.jobs.some((j) => j.kind === "demos"));
  renderTable($("runs"), {
    columns: runColumns(), rows: page.items, sort: state.sort, rowKey: "id", compact: true,
    onSort: (s) => { state.sort = s; state.offset = 0; loadRuns(); },
    caption: `${page.total} run${page.total === 1 ? "" : "s"}`,
    empty: filtered
      ? el("span", {}, "No run matches these filters. ", el("button", { type: "button", class: "link", onclick: clearFilters }, "Clear the filters"), ".")
      : el("span", {}, "No runs yet. ", el("a", { href: "/new#run" }, "Create a run"), " (it trains on the newest GP fit; ", el("a", { href: "/new#demos" }, "make demos"), " and ", el("a", { href: "/new#gp-fit" }, "fit a GP"), " first on a new database)."),
  });
  pager($("runs-pager"), { total: page.total, limit, offset: state.offset, onPage: (o) => { state.offset = o; loadRuns(); } });
}

function clearFilters() {
  const form = $("run-filters");
  form.experiment_id.value = ""; form.status.value = ""; form.name.value = "";
  state.offset = 0;
  loadRuns();
}

// -- jobs --------------------------------------------------------------------------------

function progressCell(j) {
  const running = j.status === "running";
  return el("div", { class: "progress-cell" },
    el("progress", { max: 1, value: j.status === "succeeded" ? 1 : j.progress, "aria-label": `job ${j.id} progress` }),
    " ", el("span", { class: "pct" }, running || j.progress > 0 ? fmtPct(j.status === "succeeded" ? 1 : j.progress) : ""),
    j.message ? el("div", { class: "muted msg" }, j.message) : null,
    j.error ? el("div", { class: "field-error" }, j.error.split("\n").slice(-1)[0].slice(0, 200)) : null);
}

function actions(j) {
  const box = el("div", { class: "actions" });
  if (j.status === "queued" || j.status === "running") {
    box.append(el("button", { type: "button", class: "small danger", disabled: j.cancel_requested,
      onclick: () => jobAction(j, "cancel") }, j.cancel_requested ? "Cancelling…" : "Cancel"));
  }
  if (j.status === "failed" || j.status === "cancelled") {
    box.append(el("button", { type: "button", class: "small", onclick: () => jobAction(j, "retry") }, "Retry"));
  }
  box.append(" ", el("button", { type: "button", class: "small", onclick: () => showLogs(j.id) }, "Logs"));
  return box;
}

async function jobAction(j, verb) {
  try {
    const updated = await api.post(`/api/jobs/${j.id}/${verb}`);
    shell.notice(`Job ${j.id}: ${verb === "cancel" ? "cancel requested" : "queued again"}`, "ok");
    mergeJob(updated);
  } catch (e) {
    if (e instanceof ApiError) shell.notice(`Job ${j.id}: ${e.message}`, "error");
    else throw e;
  }
}

const jobColumns = [
  { key: "id", label: "Job", render: (j) => el("span", {}, `#${j.id}`, el("div", { class: "muted nowrap" }, fmtAgo(j.created_at))) },
  { key: "kind", label: "Kind", render: (j) => el("span", {}, j.kind, j.kind === "demos" ? [" ", syntheticLabel()] : null) },
  { key: "status", label: "Status", render: (j) => statusPill(j.status) },
  { key: "progress", label: "Progress", render: progressCell },
  { key: "run", label: "Run", render: (j) => {
    const id = j.run_id ?? j.params?.run_id;
    return id ? el("a", { href: `/run?id=${id}` }, `run ${id}`) : "–";
  } },
  { key: "actions", label: "Actions", render: actions },
];

function renderJobs(total = state.jobsTotal) {
  state.jobsTotal = total;
  renderTable($("jobs"), {
    columns: jobColumns, rows: state.jobs, rowKey: "id", compact: true,
    caption: `${total} job${total === 1 ? "" : "s"}, newest first`,
    empty: "The queue is empty. Queue work on the New page: demos, a GP fit, a run, an evaluation.",
  });
  pager($("jobs-pager"), { total, limit: JOB_LIMIT, offset: state.jobOffset, onPage: (o) => { state.jobOffset = o; loadJobs(); } });
}

async function loadJobs() {
  const page = await api.get("/api/jobs", { status: $("j-status").value, kind: $("j-kind").value, limit: JOB_LIMIT, offset: state.jobOffset });
  state.jobs = page.items;
  renderJobs(page.total);
}

function mergeJob(update) {
  const j = state.jobs.find((x) => x.id === update.id);
  if (!j) { reloadJobs(); return; }
  Object.assign(j, update);
  const row = document.querySelector(`#jobs tr[data-key="${j.id}"]`);
  if (!row) { renderJobs(); return; }
  const cells = row.children;
  cells[2].replaceChildren(statusPill(j.status));
  cells[3].replaceChildren(progressCell(j));
  cells[5].replaceChildren(actions(j));
  if (state.logsJob === j.id) refreshLogs();
}

async function showLogs(id) {
  state.logsJob = id;
  $("logs-panel").hidden = false;
  $("logs-title").textContent = `Logs of job ${id}`;
  await refreshLogs();
  $("logs-panel").scrollIntoView({ block: "nearest" });
}

const refreshLogs = debounce(async () => {
  if (state.logsJob === null) return;
  const logs = await api.get(`/api/jobs/${state.logsJob}/logs`);
  const text = [logs.log_tail, logs.error].filter(Boolean).join("\n") || "(no output yet)";
  const pre = $("logs");
  const atEnd = pre.scrollTop + pre.clientHeight >= pre.scrollHeight - 4;
  pre.textContent = text;
  if (atEnd) pre.scrollTop = pre.scrollHeight;
}, 300);

// -- live --------------------------------------------------------------------------------

const reloadRuns = debounce(loadRuns, 400);
const reloadJobs = debounce(loadJobs, 400);
const reloadLookups = debounce(() => loadLookups().then(loadRuns), 800);

function onMetrics(data) {
  const run = state.runs.find((r) => r.id === data.run_id);
  if (!run) return;
  run.last_step = Math.max(run.last_step, data.step);
  const sum = state.summaries.get(run.id) ?? { run_id: run.id, newest: {}, evaluation: null };
  for (const name of [RETURN, ROUNDS]) {
    if (data.values[name] !== undefined) sum.newest[name] = { step: data.step, value: data.values[name] };
  }
  state.summaries.set(run.id, sum);
  const row = document.querySelector(`#runs tr[data-key="${run.id}"]`);
  if (!row) return;
  row.querySelector(".steps").textContent = `${fmtInt(run.last_step)} / ${fmtInt(run.config.total_steps)}`;
  row.querySelector(".ret").textContent = fmtNum(sum.newest[RETURN]?.value, 4);
  row.querySelector(".rounds").textContent = fmtNum(sum.newest[ROUNDS]?.value, 3);
}

function onJob(data) {
  mergeJob(data);
  if (["succeeded", "failed", "cancelled"].includes(data.status)) {
    if (data.kind === "gp-fit" || data.kind === "evaluate") reloadLookups();
    if (data.kind === "evaluate") reloadRuns();
  }
}

for (const id of ["f-experiment", "f-status", "f-limit"]) $(id).addEventListener("change", () => { state.offset = 0; loadRuns(); });
$("f-name").addEventListener("input", debounce(() => { state.offset = 0; loadRuns(); }, 300));
$("run-filters").addEventListener("submit", (e) => e.preventDefault());
for (const id of ["j-status", "j-kind"]) $(id).addEventListener("change", () => { state.jobOffset = 0; loadJobs(); });
$("compare-link").addEventListener("click", (e) => {
  if (state.selected.size < 2) { e.preventDefault(); shell.notice("Pick 2 to 6 runs in the table to compare them.", "info"); }
});

await loadLookups();
await Promise.all([loadRuns(), loadJobs()]);
updateCompare();
subscribe({}, { metrics: onMetrics, job: onJob, run: reloadRuns }, { onStatus: shell.setLive });
shell.ready();
