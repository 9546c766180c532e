// Turing-test studies (admin): the list with open/pause/close, a new-study form, and the
// live results of the chosen study (accuracy, Wilson 95 % interval, exact binomial p,
// d′ and criterion, the paper's 40 % as a reference) per agent, stretch and clip.
import { api, ApiError } from "/js/lib/api.js";
import { createChart } from "/js/lib/chart.js";
import { el, fmtAgo, fmtNum, fmtPct, statusPill, syntheticLabel } from "/js/lib/format.js";
import { clearErrors, showErrors } from "/js/lib/forms.js";
import { mountShell, requireSession } from "/js/lib/shell.js";
import { renderTable } from "/js/lib/table.js";

await requireSession();
const shell = mountShell({ active: "studies", title: "Studies" });
const $ = (id) => document.getElementById(id);
const POLL_MS = 3000;
const state = { studies: [], chosen: Number(new URLSearchParams(location.search).get("id")) || null, chart: null, timer: 0 };

const isSynthetic = (s) => (s.human_truths || []).includes("synthetic");

function actions(s) {
  const act = async (action) => {
    try {
      await api.post(`/api/studies/${s.id}/${action}`, {});
      shell.notice(`Study ${s.id}: ${action === "pause" ? "paused" : action === "open" ? "open" : "closed"}`, "ok");
      await loadStudies();
    } catch (e) {
      shell.notice(e.message, "error");
    }
  };
  const b = (label, action, show) =>
    show ? el("button", { type: "button", onclick: () => act(action), "aria-label": `${label} study ${s.id}` }, label) : null;
  return el("span", { class: "nowrap" },
    b("Open", "open", (s.status === "draft" || s.status === "paused") && s.build_status === "ready"),
    " ", b("Pause", "pause", s.status === "open"),
    " ", b("Close", "close", s.status !== "closed"),
    " ", el("button", { type: "button", onclick: () => choose(s.id), "aria-label": `results of study ${s.id}` }, "Results"));
}

async function loadStudies() {
  const page = await api.get("/api/studies", { limit: 100 });
  state.studies = page.items;
  shell.setSynthetic(page.items.some(isSynthetic));
  renderTable($("studies"), {
    columns: [
      { key: "name", label: "Study", render: (s) => el("span", {}, s.name, " ", el("span", { class: "muted" }, `#${s.id}`),
        isSynthetic(s) ? [" ", syntheticLabel("synthetic humans")] : null) },
      { key: "mode", label: "Mode" },
      { key: "status", label: "Status", render: (s) => el("span", {}, statusPill(s.status),
        s.build_status !== "ready" ? [" ", el("span", { class: "muted", title: s.build_message }, `clips ${s.build_status}`)] : null) },
      { key: "items", label: "Clips", num: true },
      { key: "votes", label: "Votes", num: true },
      { key: "voters", label: "Voters", num: true },
      { key: "vote_url", label: "Voting page", render: (s) => (s.status === "draft" ? el("span", { class: "muted" }, "opens with the study")
        : el("a", { href: s.vote_url, target: "_blank", rel: "noopener" }, new URL(s.vote_url).pathname)) },
      { key: "created_at", label: "Made", render: (s) => fmtAgo(s.created_at) },
      { key: "actions", label: "", render: actions },
    ],
    rows: page.items,
    rowKey: "id",
    empty: "No study yet: make one below.",
  });
  if (!state.chosen && page.items.length) choose(page.items[0].id);
}

function intervalBar(box, r) {
  box.replaceChildren();
  const pos = (x) => `${(x * 100).toFixed(2)}%`;
  if (r.n) {
    box.append(el("div", { class: "ci", style: { left: pos(r.ci_low), width: pos(r.ci_high - r.ci_low) } }));
    box.append(el("div", { class: "dot", style: { left: pos(r.accuracy) } }));
  }
  box.append(el("div", { class: "ref", style: { left: pos(r.chance) } }, el("span", {}, "chance 50 %")));
  box.append(el("div", { class: "ref paper", style: { left: pos(r.paper_accuracy) } }, el("span", {}, "paper 40 %")));
}

const statColumns = (first) => [
  ...first,
  { key: "n", label: "Votes", num: true },
  { key: "accuracy", label: "Accuracy", render: (r) => fmtPct(r.accuracy, 1) },
  { key: "ci", label: "95 % interval", render: (r) => (r.n ? `${fmtPct(r.ci_low, 1)} – ${fmtPct(r.ci_high, 1)}` : "–") },
  { key: "p_value", label: "p vs 50 %", render: (r) => fmtNum(r.p_value, 3) },
];

async function loadResults() {
  if (!state.chosen) return;
  let r;
  try {
    r = await api.get(`/api/studies/${state.chosen}/results`);
  } catch (e) {
    if (e instanceof ApiError && e.status === 404) { state.chosen = null; $("results-card").hidden = true; return; }
    throw e;
  }
  const s = state.studies.find((x) => x.id === state.chosen);
  $("results-card").hidden = false;
  $("results-h").textContent = `Results: ${s ? s.name : `study ${state.chosen}`}`;
  $("results-note").replaceChildren(el("span", {},
    `${r.mode} mode, ${r.status}; ${r.voters} voter${r.voters === 1 ? "" : "s"}. Accuracy is the share of correct answers `,
    r.mode === "single" ? "(Person for a human clip, Computer for an agent clip)" : "(the person picked in the pair)",
    "; live, refreshed every few seconds. ",
    r.human_truths.includes("synthetic") ? syntheticLabel("the human drives are synthetic") : null));
  const head = [
    el("span", {}, "Accuracy ", el("b", { id: "accuracy" }, fmtPct(r.accuracy, 1))),
    el("span", {}, "95 % Wilson interval ", el("b", {}, r.n ? `${fmtPct(r.ci_low, 1)} – ${fmtPct(r.ci_high, 1)}` : "–")),
    el("span", {}, "exact binomial p vs 50 % ", el("b", {}, fmtNum(r.p_value, 3))),
    el("span", {}, "votes ", el("b", { id: "n-votes" }, String(r.n))),
  ];
  if (r.mode === "single") {
    head.push(el("span", {}, "d′ ", el("b", {}, fmtNum(r.d_prime, 3))), el("span", {}, "criterion c ", el("b", {}, fmtNum(r.criterion, 3))));
  }
  $("headline").replaceChildren(...head);
  intervalBar($("interval"), r);
  if (!state.chart) {
    state.chart = createChart($("curve"), {
      title: "accuracy as votes come in", xLabel: "votes", height: 220,
      series: [{ label: "95 % upper", band: true }, { label: "95 % lower", band: true }, { label: "accuracy" },
        { label: "chance", color: "#555", dash: [6, 4] }, { label: "paper 40 %", color: "#b3261e", dash: [6, 4] }],
      bands: [{ upper: 0, lower: 1 }],
    });
  }
  const c = r.curve;
  state.chart.setData(c.n, [c.ci_high, c.ci_low, c.accuracy, c.n.map(() => 0.5), c.n.map(() => 0.4)]);
  $("csv").href = `/api/studies/${state.chosen}/votes.csv`;
  renderTable($("by-agent"), { columns: statColumns([{ key: "agent", label: "Agent" }]), rows: r.by_agent, empty: "No votes yet." });
  renderTable($("by-stretch"), { columns: statColumns([{ key: "stretch", label: "Stretch", render: (x) => `${x.stretch} (from ${fmtNum(x.start_m, 4)} m)` }]), rows: r.by_stretch, empty: "No votes yet." });
  renderTable($("by-clip"), {
    columns: statColumns([
      { key: "clip", label: "Clip", render: (x) => el("code", {}, x.clip) },
      { key: "truth", label: "Truth", render: (x) => (x.truth === "synthetic" ? syntheticLabel() : x.truth) },
      { key: "stretch", label: "Stretch", num: true },
    ]),
    rows: r.by_clip, compact: true,
  });
}

function choose(id) {
  state.chosen = id;
  history.replaceState(null, "", `/studies?id=${id}`);
  state.chart?.destroy();
  state.chart = null;
  loadResults().catch((e) => shell.notice(e.message, "error"));
}

async function loadSources() {
  const src = await api.get("/api/studies/sources");
  const humans = $("s-humans");
  humans.replaceChildren();
  // Clips of a study are compared on one road: by default, the synthetic drivers of the
  // road of the evaluation checked below (the first), or all of them without one.
  const road = src.evaluations[0];
  const onRoad = (g) => !road || (g.track === road.track && g.layout === road.layout);
  for (const g of src.humans) {
    humans.append(el("label", {},
      el("input", { type: "checkbox", name: "human", value: g.drive_ids.join(","), checked: g.source === "synthetic" && onRoad(g) }),
      `${g.driver} (${g.drive_ids.length} drives, ${g.track}/${g.layout}) `, g.source === "synthetic" ? syntheticLabel() : null));
  }
  if (!src.humans.length) humans.append(el("p", { class: "muted" }, "No human drives yet."));
  const evals = $("s-evals");
  evals.replaceChildren();
  src.evaluations.forEach((e, i) => {
    evals.append(el("label", {},
      el("input", { type: "checkbox", name: "evaluation", value: String(e.id), checked: i === 0 }),
      `evaluation ${e.id} of run ${e.run_id} (${e.mode}, ${e.drives} drives, ${e.track}/${e.layout})`));
  });
  if (!src.evaluations.length) evals.append(el("p", { class: "muted" }, "No agent evaluation yet."));
}

$("new-study").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const form = ev.target;
  clearErrors(form);
  const ids = (name) => [...form.querySelectorAll(`input[name=${name}]:checked`)].flatMap((x) => x.value.split(",").map(Number));
  const stretches = form.stretches_m.value.trim();
  const body = {
    name: form.name.value,
    mode: form.mode.value,
    clip_length_s: Number(form.clip_length_s.value),
    n_clips: Number(form.n_clips.value),
    human_drive_ids: ids("human"),
    evaluation_ids: ids("evaluation"),
    stretches_m: stretches ? stretches.split(",").map((x) => Number(x.trim())) : null,
    intro: form.intro.value,
    consent: form.consent.value,
    show_labels: form.show_labels.checked,
    open_when_built: form.open_when_built.checked,
  };
  $("create").disabled = true;
  try {
    const s = await api.post("/api/studies", body);
    shell.notice(`Study ${s.id} made: ${s.items} clips built${s.status === "open" ? ", open for votes" : ""}`, "ok");
    await loadStudies();
    choose(s.id);
  } catch (e) {
    if (e instanceof ApiError) showErrors(form, e);
    else throw e;
  } finally {
    $("create").disabled = false;
  }
});

await Promise.all([loadStudies(), loadSources()]);
if (state.chosen) await loadResults();
state.timer = setInterval(() => {
  if (document.hidden) return;
  Promise.all([loadStudies(), loadResults()]).catch((e) => shell.notice(e.message, "error"));
}, POLL_MS);
shell.ready();
