// Human vs agent: D(s) and V(s) of a GP fit (mean, 99 % band, rounds, 100 sample paths on
// demand) and an agent's evaluation against that band; zoom and cursors linked across panels.
import { api, getAll } from "/js/lib/api.js";
import { alignSeries, createChart } from "/js/lib/chart.js";
import { el, fmtNum, fmtPct, syntheticLabel } from "/js/lib/format.js";
import { mountShell, requireSession } from "/js/lib/shell.js";
import { subscribe } from "/js/lib/sse.js";
import { renderTable } from "/js/lib/table.js";
import { embedScene, showInScene } from "/js/lib/scene_embed.js";

await requireSession();
const shell = mountShell({ active: "human", title: "Human vs agent" });
embedScene(document.getElementById("scene-view"));  // the 3D view follows the picks below
const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);

const PANELS = {
  D: { column: "D_m", title: "D(s): track position (m, right lane positive)", unit: "m" },
  V: { column: "V_kmh", title: "V(s): speed (km/h)", unit: "km/h" },
};
const COLORS = { band: "rgba(31,119,180,0.55)", fill: "rgba(31,119,180,0.16)", mean: "#1f3f8f", round: "rgba(90,90,90,0.45)", sample: "rgba(255,127,14,0.18)", agent: "#d62728", agentMean: "#8b0000" };
const POINTS = 800;
const EVERY = 5;  // keep every 5th drive sample (10 Hz -> 2 Hz) for the round lines

const state = { fit: null, bands: null, rounds: [], samples: null, evaluation: null, agentRounds: [] };
const panels = {};
window.__drivelab = { panels };  // read by the browser tests

const inLap = (cols, L) => {
  // Station within the lap, cut where it wraps so that no line jumps across the panel.
  const x = [], d = [], v = [];
  for (let i = 0; i < cols.s_m.length; i++) {
    const s = cols.s_m[i] - cols.lap[i] * L;
    if (s < 0 || s > L || (x.length && s < x.at(-1))) continue;
    x.push(s); d.push(cols.D_m[i]); v.push(cols.V_kmh[i]);
  }
  return { x, D: d, V: v };
};

async function loadFitChoices() {
  // Fits still queued or running are listed but cannot be picked: they have no band yet.
  const all = await getAll("/api/gp-fits");
  const select = $("fit");
  select.replaceChildren(...all.map((f) => el("option", { value: f.id, disabled: f.status !== "succeeded" },
    `#${f.id} ${f.name || "(fitting)"} (${f.source})${f.status === "succeeded" ? "" : `: ${f.status}`}`)));
  return all.filter((f) => f.status === "succeeded");
}

async function loadEvaluationChoices() {
  const evs = (await getAll("/api/evaluations")).filter((e) => (e.status ?? "succeeded") === "succeeded");
  const select = $("evaluation");
  const keep = select.value;
  select.replaceChildren(el("option", { value: "" }, "none"), ...evs.slice().reverse().map((e) => el("option", { value: e.id }, `#${e.id}: run ${e.run_id}, ${e.mode}, ${e.completed}/${e.rounds} rounds`)));
  select.value = keep;
  return evs;
}

async function selectFit(id) {
  showInScene("gp_fit", id).catch(() => {});
  const fit = await api.get(`/api/gp-fits/${id}`);
  const [bands, drives] = await Promise.all([
    api.get(`/api/gp-fits/${id}/bands`, { points: POINTS }),
    Promise.all((fit.drive_ids || []).map((d) => api.get(`/api/drives/${d}/samples`, { every: EVERY }).catch(() => null))),
  ]);
  state.fit = fit;
  state.bands = bands;
  state.rounds = drives.filter(Boolean).map((d) => inLap(d.columns, fit.track_length_m));
  state.samples = null;
  $("samples").textContent = "Show 100 sample paths";
  $("fit").value = String(id);
  const synthetic = fit.source === "synthetic";
  shell.setSynthetic(synthetic);
  $("fit-label").replaceChildren(synthetic ? syntheticLabel("synthetic driver") : el("span", { class: "pill" }, fit.source));
  const sum = fit.summary || {};
  const info = [
    ["Driver", sum.driver ?? "–"], ["Source", fit.source], ["Rounds", String(state.rounds.length)],
    ["Track length", `${fmtNum(fit.track_length_m, 5)} m`], ["Band", `mean ± ${fmtNum(bands.z, 4)} σ (99 %)`],
    ["D: length scale, coverage", `${fmtNum(sum.D?.length_scale_m, 3)} m, ${fmtPct(sum.D?.coverage, 1)}`],
    ["V: length scale, coverage", `${fmtNum(sum.V?.length_scale_m, 3)} m, ${fmtPct(sum.V?.coverage, 1)}`],
  ];
  $("fit-info").replaceChildren(...info.flatMap(([k, v]) => [el("dt", {}, k), el("dd", {}, v)]));
  draw();
}

async function selectEvaluation(id) {
  if (id) showInScene("evaluation", id).catch(() => {});
  state.evaluation = null;
  state.agentRounds = [];
  if (id) {
    const ev = await api.get(`/api/evaluations/${id}`);
    const drives = (await getAll("/api/drives", { run_id: ev.run_id })).filter((d) => d.evaluation_id === ev.id);
    const L = state.fit?.track_length_m;
    const samples = await Promise.all(drives.map((d) => api.get(`/api/drives/${d.id}/samples`, { every: EVERY })));
    state.evaluation = ev;
    state.agentRounds = L ? samples.map((s) => inLap(s.columns, L)) : [];
    if (ev.human_gp_fit_id && state.fit?.id !== ev.human_gp_fit_id) {
      await selectFit(ev.human_gp_fit_id);  // draws
      showAgent();
      return;
    }
  }
  showAgent();
  draw();
}

function showAgent() {
  const ev = state.evaluation;
  $("evaluation").value = ev ? String(ev.id) : "";
  $("scorecard").replaceChildren();
  if (!ev) {
    $("agent-info").replaceChildren(el("p", { class: "empty" }, "Pick an agent evaluation above (evaluate a run on its page first)."));
    return;
  }
  const b = ev.similarity?.band || {};
  const rows = [
    ["Run", el("a", { href: `/run?id=${ev.run_id}` }, `run ${ev.run_id}`)], ["Mode", ev.mode],
    ["Rounds completed", `${ev.completed} of ${ev.rounds}`], ["Collisions", String(ev.collisions)],
    ["D inside the band", fmtPct(b.D_in_band, 1)], ["V inside the band", fmtPct(b.V_in_band, 1)],
    ["D error", `${fmtNum(b.D_mae_m, 3)} m`], ["V error", `${fmtNum(b.V_mae_kmh, 3)} km/h`], ["Speed bias", `${fmtNum(b.speed_bias_kmh, 3)} km/h`],
  ];
  const gp = ev.similarity?.gp?.variables;
  if (gp) for (const k of ["D", "V"]) if (gp[k]) rows.push([`${k}: mean KL, IoU`, `${fmtNum(gp[k].kl_mean ?? gp[k].mean_kl, 3)}, ${fmtNum(gp[k].iou_mean ?? gp[k].mean_iou, 3)}`]);
  $("agent-info").replaceChildren(el("dl", { class: "kv" }, rows.flatMap(([k, v]) => [el("dt", {}, k), el("dd", {}, v)])));
  const card = ev.similarity?.scorecard ?? ev.scorecard;
  if (Array.isArray(card) && card.length) {
    const cols = Object.keys(card[0]).map((k) => ({ key: k, label: k.replace(/_/g, " "), num: typeof card[0][k] === "number" }));
    $("scorecard").append(el("h3", {}, "Scorecard"));
    renderTable($("scorecard").appendChild(el("div")), { columns: cols, rows: card, caption: `evaluation #${ev.id}` });
  }
}

function agentMean(which) {
  // The agent's own GP mean, from the comparison's curves: human mean - dmean, on its grid.
  const v = state.evaluation?.similarity?.gp?.variables?.[which];
  const c = v?.curves;
  if (!c?.s_m || !c.dmean || !state.bands) return null;
  const human = state.bands[which].mean;
  const s = state.bands.s_m;
  const y = c.s_m.map((si, i) => {
    let j = Math.min(s.length - 1, Math.max(0, Math.round((si / s.at(-1)) * (s.length - 1))));
    return c.dmean[i] === null ? null : human[j] - c.dmean[i];
  });
  return { x: c.s_m, y };
}

function draw() {
  if (!state.bands) return;
  const showRounds = $("show-rounds").checked;
  const legend = [
    [COLORS.mean, "GP mean"], [COLORS.fill, "99 % band"],
    showRounds ? [COLORS.round, `rounds (${state.rounds.length})`] : null,
    state.samples ? [COLORS.sample, `sample paths (${state.samples.D.length})`] : null,
    state.agentRounds.length ? [COLORS.agent, `agent rounds (${state.agentRounds.length})`] : null,
  ].filter(Boolean);
  $("legend").replaceChildren(...legend.map(([c, t]) => el("span", {}, el("span", { class: "swatch", style: { background: c, height: "0.5rem" } }), t)));
  for (const [which, spec] of Object.entries(PANELS)) {
    const b = state.bands;
    const list = [
      { x: b.s_m, y: b[which].upper, s: { label: "upper", color: COLORS.band, band: true, width: 1 } },
      { x: b.s_m, y: b[which].lower, s: { label: "lower", color: COLORS.band, band: true, width: 1 } },
    ];
    if (state.samples) for (const [i, path] of state.samples[which].entries()) list.push({ x: state.samples.s_m, y: path, s: { label: `sample ${i + 1}`, color: COLORS.sample, width: 1 } });
    if (showRounds) for (const [i, r] of state.rounds.entries()) list.push({ x: r.x, y: r[which], s: { label: `round ${i + 1}`, color: COLORS.round, width: 0.8 } });
    list.push({ x: b.s_m, y: b[which].mean, s: { label: "GP mean", color: COLORS.mean, width: 2 } });
    for (const [i, r] of state.agentRounds.entries()) list.push({ x: r.x, y: r[which], s: { label: `agent round ${i + 1}`, color: COLORS.agent, width: 1.2 } });
    const am = agentMean(which);
    if (am) list.push({ x: am.x, y: am.y, s: { label: "agent GP mean", color: COLORS.agentMean, width: 2, dash: [6, 4] } });
    const [x, ys] = alignSeries(list);
    panels[which]?.chart.destroy();
    const box = $(`panel-${which}`);
    box.replaceChildren();
    const chart = createChart(box, {
      title: spec.title, xLabel: "s: station along the lap (m)", height: 300, legend: false,
      series: list.map((l) => ({ ...l.s, smooth: false })), bands: [{ upper: 0, lower: 1, fill: COLORS.fill }], sync: "human-gp",
    });
    chart.setData(x, ys);
    panels[which] = { chart, series: list.map((l) => l.s.label), get uplot() { return chart.uplot; } };
  }
}

$("fit").addEventListener("change", (e) => selectFit(Number(e.target.value)));
$("evaluation").addEventListener("change", (e) => selectEvaluation(e.target.value ? Number(e.target.value) : null));
$("show-rounds").addEventListener("change", draw);
$("samples").addEventListener("click", async () => {
  if (state.samples) {
    state.samples = null;
    $("samples").textContent = "Show 100 sample paths";
  } else {
    $("samples").disabled = true;
    try {
      state.samples = await api.get(`/api/gp-fits/${state.fit.id}/samples`, { n: 100, points: 400 });
    } finally {
      $("samples").disabled = false;
    }
    $("samples").textContent = "Hide the sample paths";
  }
  draw();
});

const fits = await loadFitChoices();
const evs = await loadEvaluationChoices();
let evId = Number(params.get("evaluation")) || null;
if (!evId && params.get("run")) evId = evs.filter((e) => e.run_id === Number(params.get("run"))).at(-1)?.id ?? null;
const fitId = Number(params.get("fit")) || evs.find((e) => e.id === evId)?.human_gp_fit_id || fits[0]?.id;
if (!fitId) {
  for (const w of ["D", "V"]) $(`panel-${w}`).replaceChildren(el("p", { class: "empty" }, "No GP fit yet. ",
    el("a", { href: "/new#demos" }, "Queue demos"), ", then ", el("a", { href: "/new#gp-fit" }, "a GP fit"), "; the bands appear here."));
} else {
  await selectFit(fitId);
  if (evId) await selectEvaluation(evId);
}
// New fits and evaluations show up in the pickers as their jobs end.
subscribe({ topic: "job" }, {
  job: async (d) => {
    if (d.status !== "succeeded") return;
    if (d.kind === "gp-fit") { const now = $("fit").value; await loadFitChoices(); $("fit").value = now; }
    if (d.kind === "evaluate") await loadEvaluationChoices();
  },
}, { onStatus: shell.setLive });
shell.ready();
