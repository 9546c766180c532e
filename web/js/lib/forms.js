// Forms built from `GET /api/forms` (the API's own models), and its 422 messages shown next
// to the fields they name.
//
//   import { buildFields, readFields, showErrors, clearErrors } from "/js/lib/forms.js";
//   const spec = (await api.get("/api/forms"))["gp-fit"];
//   buildFields(fieldset, spec.fields, { choices: { track: ["paper", ...] } });
//   try { await api.post(spec.post, readFields(form, spec.fields)); }
//   catch (e) { showErrors(form, e); }

import { el } from "/js/lib/format.js";

const label = (name) => name.replace(/_/g, " ");

function inputFor(f, prefix, choices) {
  const id = `${prefix}${f.name}`;
  const options = choices?.[f.name] || f.enum;
  let input;
  if (options) {
    input = el("select", { id, name: f.name },
      f.nullable ? el("option", { value: "" }, "(default)") : null,
      options.map((o) => el("option", { value: String(o), selected: String(o) === String(f.default) }, String(o))));
  } else if (f.type === "boolean") {
    input = el("input", { id, name: f.name, type: "checkbox", checked: Boolean(f.default) });
  } else {
    const numeric = f.type === "integer" || f.type === "number";
    input = el("input", {
      id, name: f.name,
      type: numeric ? "number" : "text",
      // No min/max here: the API checks, and its message is the one the user reads.
      step: f.type === "integer" ? "1" : numeric ? "any" : null,
      value: f.default ?? "",
      placeholder: f.default === null && !f.required ? (f.description || "default") : null,
      required: f.required && !f.nullable ? true : null,
      inputmode: numeric ? "decimal" : null,
    });
  }
  input.dataset.type = f.type;
  if (f.nullable) input.dataset.nullable = "1";
  return input;
}

/** Adds one labelled row per field; `choices` gives dropdowns for named fields. */
export function buildFields(container, fields, { prefix = "", choices = {}, hints = {} } = {}) {
  for (const f of fields) {
    const input = inputFor(f, prefix, choices);
    const hint = hints[f.name] || f.description || bounds(f);
    container.append(el("div", { class: "field", dataset: { field: f.name } },
      el("label", { for: input.id }, label(f.name)), input,
      hint ? el("small", { class: "hint" }, hint) : null,
      el("small", { class: "field-error", role: "alert", id: `${input.id}-error` })));
    input.setAttribute("aria-describedby", `${input.id}-error`);
  }
}

function bounds(f) {
  const lo = f.minimum ?? f.exclusiveMinimum;
  const hi = f.maximum;
  if (lo !== undefined && hi !== undefined && hi < 1e12) return `${lo} to ${hi}`;
  if (lo !== undefined) return `at least ${lo}`;
  return "";
}

/** The values of `fields` in `root` as JSON (empty optional inputs left out). */
export function readFields(root, fields, { prefix = "" } = {}) {
  const out = {};
  for (const f of fields) {
    const input = root.querySelector(`#${CSS.escape(prefix + f.name)}`);
    if (!input) continue;
    if (f.type === "boolean") {
      out[f.name] = input.checked;
      continue;
    }
    const raw = input.value.trim();
    if (raw === "") {
      if (f.required) out[f.name] = "";
      continue;
    }
    // Numbers go as numbers when they parse; otherwise as typed, so the API names the field.
    if (f.type === "integer" || f.type === "number") {
      const n = Number(raw);
      out[f.name] = Number.isFinite(n) ? n : raw;
    } else if (f.type === "list") {
      out[f.name] = raw.split(",").map((x) => x.trim()).filter(Boolean);  // "a, b" -> ["a", "b"]
    } else {
      out[f.name] = raw;
    }
  }
  return out;
}

export function clearErrors(form) {
  for (const e of form.querySelectorAll(".field-error")) e.textContent = "";
  for (const f of form.querySelectorAll(".field.invalid")) f.classList.remove("invalid");
  form.querySelector(".form-error")?.replaceChildren();
}

/** Puts each message of an ApiError beside its field; the rest above the submit button. */
export function showErrors(form, err) {
  clearErrors(form);
  const rest = [];
  for (const [field, msg] of Object.entries(err.fieldErrors || {})) {
    const box = field && form.querySelector(`.field[data-field="${CSS.escape(field)}"]`);
    if (box) {
      box.classList.add("invalid");
      box.querySelector(".field-error").textContent = msg;
    } else {
      rest.push(field ? `${label(field)}: ${msg}` : msg);
    }
  }
  if (!Object.keys(err.fieldErrors || {}).length) rest.push(err.message);
  let general = form.querySelector(".form-error");
  if (!general) {
    general = el("p", { class: "form-error", role: "alert" });
    form.append(general);
  }
  general.replaceChildren(...rest.map((m) => el("span", {}, m)));
  form.querySelector(".field.invalid input, .field.invalid select")?.focus();
}
