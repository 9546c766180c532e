// The forms of the pipeline: a training run, synthetic demos, a GP fit, an evaluation. Built
// from GET /api/forms; the API's 422 messages are shown beside the fields they name.
import { api, ApiError, getAll } from "/js/lib/api.js";
import { buildFields, clearErrors, readFields, showErrors } from "/js/lib/forms.js";
import { el } from "/js/lib/format.js";
import { mountShell, requireSession } from "/js/lib/shell.js";

await requireSession();
const shell = mountShell({ active: "new", title: "New" });
shell.setSynthetic(true);  // the demos form makes synthetic drivers
const $ = (id) => document.getElementById(id);
const NEW_EXPERIMENT = "__new__";

const [forms, tracks, layouts, experiments, fits, drivers, runs] = await Promise.all([
  api.get("/api/forms"), api.get("/api/tracks"), api.get("/api/layouts"),
  getAll("/api/experiments"), api.get("/api/gp-fits", { limit: 200 }),
  getAll("/api/drivers"), api.get("/api/runs", { limit: 200, sort: "-created_at" }),
]);
const place = { track: tracks.map((t) => t.name), layout: layouts.map((l) => l.name) };

function guard(form, fn) {
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    clearErrors(form);
    const button = form.querySelector("button[type=submit]");
    button.disabled = true;
    try {
      await fn(form);
    } catch (err) {
      if (err instanceof ApiError) showErrors(form, err);
      else throw err;
    } finally {
      button.disabled = false;
    }
  });
}

// -- run ---------------------------------------------------------------------------------

const runSpec = forms.run;
const expSelect = $("run-experiment");
expSelect.append(...experiments.map((x) => el("option", { value: x.id }, x.name)), el("option", { value: NEW_EXPERIMENT }, "a new experiment…"));
if (!experiments.length) expSelect.value = NEW_EXPERIMENT;
const syncExperiment = () => { $("run-experiment-name").hidden = expSelect.value !== NEW_EXPERIMENT; };
expSelect.addEventListener("change", syncExperiment);
syncExperiment();

const readyFits = fits.items.filter((f) => (f.status ?? "succeeded") === "succeeded");
const fitChoices = readyFits.map((f) => f.id);
buildFields($("run-fields"), runSpec.fields, {
  prefix: "run-", choices: { gp_fit_id: fitChoices },
  hints: { gp_fit_id: readyFits.length ? `empty: the newest (${readyFits.map((f) => `${f.id}: ${f.name} (${f.source})`).slice(0, 3).join(", ")})` : "no GP fit yet: queue one below" },
});
buildFields($("run-config"), runSpec.config, { prefix: "run-", choices: place });
// Advanced options start empty: only what the user types is sent.
const overrideFields = runSpec.overrides.map((f) => ({
  ...f, default: null, nullable: true, description: `default ${JSON.stringify(f.default)}`,
  ...(f.type === "boolean" ? { enum: ["true", "false"], type: "boolean-choice" } : {}),
}));
buildFields($("run-overrides"), overrideFields, { prefix: "ov-" });

guard($("run-form"), async (form) => {
  let experimentId = expSelect.value;
  if (experimentId === NEW_EXPERIMENT) {
    const name = $("run-experiment-name").value.trim();
    try {
      experimentId = (await api.post("/api/experiments", { name })).id;
    } catch (err) {
      // Its messages name `name`: they belong to the experiment box here.
      if (err instanceof ApiError) err.fieldErrors = { experiment: err.message };
      throw err;
    }
    expSelect.insertBefore(el("option", { value: experimentId }, name), expSelect.lastChild);
    expSelect.value = experimentId;
    syncExperiment();
  }
  const body = readFields(form, runSpec.fields, { prefix: "run-" });
  body.config = readFields(form, runSpec.config, { prefix: "run-" });
  const overrides = readFields(form, overrideFields, { prefix: "ov-" });
  for (const f of overrideFields) if (f.type === "boolean-choice" && f.name in overrides) overrides[f.name] = overrides[f.name] === "true";
  if (Object.keys(overrides).length) body.config.overrides = overrides;
  const created = await api.post(`/api/experiments/${experimentId}/runs`, body);
  location.assign(`/run?id=${created.run.id}`);
});

// -- demos -------------------------------------------------------------------------------

buildFields($("demos-fields"), forms.demos.fields, { prefix: "demos-", choices: place });
guard($("demos-form"), async (form) => {
  const job = await api.post("/api/jobs", { kind: "demos", params: readFields(form, forms.demos.fields, { prefix: "demos-" }) });
  shell.notice(el("span", {}, `Demos queued as job ${job.id}. `, el("a", { href: "/overview" }, "Follow it in the queue"), "."), "ok", 10000);
});

// -- GP fit ------------------------------------------------------------------------------

const driverNames = drivers.filter((d) => d.kind !== "agent").map((d) => d.name);
buildFields($("gp-fields"), forms["gp-fit"].fields, {
  prefix: "gp-", choices: { ...place, driver: driverNames },
  hints: { driver: driverNames.length ? "empty: the expert of the place" : "no drivers yet: queue demos first" },
});
guard($("gp-form"), async (form) => {
  const body = await api.post("/api/gp-fits", readFields(form, forms["gp-fit"].fields, { prefix: "gp-" }));
  shell.notice(el("span", {}, `GP fit queued (job ${body.job_id ?? body.id}). `, el("a", { href: "/human" }, "See the fits"), "."), "ok", 10000);
});

// -- evaluation --------------------------------------------------------------------------

const runSelect = $("ev-run");
runSelect.append(...runs.items.map((r) => el("option", { value: r.id }, `${r.name} (#${r.id}, ${r.status})`)));
if (!runs.items.length) runSelect.append(el("option", { value: "" }, "no runs yet: create one above"));
buildFields($("ev-fields"), forms.evaluation.fields, {
  prefix: "ev-", choices: place,
  hints: { checkpoint_step: "empty: the newest checkpoint", track: "default: the run's", layout: "default: the run's" },
});
guard($("ev-form"), async (form) => {
  if (!runSelect.value) {
    const err = new ApiError(422, [{ loc: ["body", "run_id"], msg: "pick a run (create one above first)" }]);
    throw err;
  }
  const body = await api.post(`/api/runs/${runSelect.value}/evaluations`, readFields(form, forms.evaluation.fields, { prefix: "ev-" }));
  shell.notice(el("span", {}, `Evaluation queued (job ${body.job_id ?? body.id}). `, el("a", { href: `/run?id=${runSelect.value}` }, "Open the run"), "."), "ok", 10000);
});

if (location.hash) document.querySelector(location.hash)?.scrollIntoView();
shell.ready();
