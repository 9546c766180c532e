// The public voting page: /vote/<study>. No admin API, no session: its own fetch code below
// talks only to /vote/<study>/api/. Every clip is drawn by the same renderer with the same
// camera, rate and length; nothing on the page depends on who drove.
import { createRoad3D } from "/js/lib/road3d.js";

const slug = location.pathname.split("/")[2] || "";
const base = `/vote/${encodeURIComponent(slug)}/api`;
const $ = (id) => document.getElementById(id);

class VoteError extends Error {
  constructor(status, detail) {
    super((detail && detail[0] && detail[0].msg) || `request failed (${status})`);
    this.status = status;
    this.detail = detail || [];
  }
}

async function call(method, path, body) {
  const res = await fetch(base + path, {
    method,
    credentials: "same-origin",
    headers: body === undefined ? {} : { "Content-Type": "application/json" },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const data = await res.json().catch(() => null);
  if (!res.ok) throw new VoteError(res.status, data && data.detail);
  return data;
}

function decodePoses(clip) {
  const bin = atob(clip.poses);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  const v = new DataView(bytes.buffer);
  const out = [];
  for (let i = 0; i < clip.n; i++) {
    const o = i * 16;
    out.push({
      t: i / clip.rate_hz,
      x: v.getInt32(o, true) / 1000,
      y: v.getInt32(o + 4, true) / 1000,
      heading_rad: v.getInt32(o + 8, true) / 10000,
      speed_kmh: v.getInt32(o + 12, true) / 100,
    });
  }
  return out;
}

let study = null;
let views = [];
let current = null;
let shownAt = 0;
let playStart = 0;
let busy = false;

function message(text) {
  $("message").textContent = text;
  $("message").hidden = !text;
}

function disposeViews() {
  for (const v of views) v.dispose();
  views = [];
  $("clips").replaceChildren();
}

function frame(now) {
  if (!views.length) return;
  const t = (now - playStart) / 1000;
  for (const v of views) {
    v.showAt(Math.min(t, v.duration_s));
    v.render();
  }
  requestAnimationFrame(frame);
}

function answersFor(mode) {
  const box = $("answers");
  box.replaceChildren();
  const choices =
    mode === "single"
      ? [["person", "Person"], ["computer", "Computer"]]
      : [["a", "A is the person"], ["b", "B is the person"]];
  for (const [value, label] of choices) {
    const b = document.createElement("button");
    b.type = "button";
    b.textContent = label;
    b.dataset.answer = value;
    b.disabled = true; // until the first clip is shown (showNext)
    b.addEventListener("click", () => vote(value));
    box.append(b);
  }
}

function setButtons(enabled) {
  for (const b of $("answers").querySelectorAll("button")) b.disabled = !enabled;
}

async function showNext() {
  const next = await call("GET", "/next");
  $("progress").textContent = `Clip ${Math.min(next.done + 1, next.total)} of ${next.total}`;
  if (!next.item) {
    disposeViews();
    $("voting").hidden = true;
    $("done").hidden = false;
    message("");
    return;
  }
  if (next.status !== "open") {
    message(`This study is ${next.status}. Please come back later.`);
    setButtons(false);
    return;
  }
  const clips = await Promise.all(next.clips.map((id) => call("GET", `/clips/${id}`)));
  disposeViews();
  $("clips").className = clips.length > 1 ? "clips pair" : "clips";
  clips.forEach((clip, i) => {
    const wrap = document.createElement("div");
    wrap.className = "clip";
    const canvas = document.createElement("canvas");
    wrap.append(canvas);
    if (clips.length > 1) {
      const tag = document.createElement("span");
      tag.className = "side";
      tag.textContent = i === 0 ? "A" : "B";
      wrap.append(tag);
    }
    $("clips").append(wrap);
    const view = createRoad3D(canvas, clip.geometry, { camera: "chase" });
    view.setTimeline(decodePoses(clip));
    view.resize();
    views.push(view);
  });
  current = next.item;
  shownAt = performance.now();
  playStart = performance.now();
  $("feedback").textContent = "";
  message("");
  setButtons(true);
  requestAnimationFrame(frame);
}

async function vote(answer) {
  if (busy || !current) return;
  busy = true;
  setButtons(false);
  try {
    const res = await call("POST", "/votes", {
      item: current,
      answer,
      response_s: (performance.now() - shownAt) / 1000,
    });
    if (res.truth !== undefined) {
      const who =
        study.mode === "single"
          ? res.truth === "person"
            ? res.synthetic
              ? "the (synthetic) person model"
              : "a person"
            : "the computer"
          : `${res.truth.toUpperCase()} was the person`;
      $("feedback").textContent = study.mode === "single" ? `That was ${who}.` : `${who}.`;
      await new Promise((r) => setTimeout(r, 1200));
    }
    await showNext();
  } catch (err) {
    const wait = err.status === 429 ? " Wait a few seconds, then try again." : "";
    $("feedback").textContent = err.message + wait;
    setButtons(true);
  } finally {
    busy = false;
  }
}

async function begin() {
  try {
    const consent = $("consent").checked;
    study = await call("POST", "/start", { consent });
    $("intro").hidden = true;
    $("voting").hidden = false;
    answersFor(study.mode);
    await showNext();
  } catch (err) {
    message(err.message);
  }
}

async function main() {
  try {
    study = await call("GET", "/study");
  } catch (err) {
    message(err.status === 404 ? "There is no open study at this address." : err.message);
    return;
  }
  $("question").textContent =
    study.mode === "single" ? "Was this driven by a person or by the computer?" : "Which of A and B is the person?";
  $("synthetic-note").hidden = !study.synthetic_humans;
  if (study.status === "closed") {
    message("This study is closed. Thank you for your interest.");
    return;
  }
  if (study.started) {
    message("");
    $("voting").hidden = false;
    answersFor(study.mode);
    await showNext();
    return;
  }
  $("intro-text").textContent =
    study.intro ||
    (study.mode === "single"
      ? `You will see ${study.total} short clips of a car, each ${study.clip_length_s} s long. Say for each whether a person or the computer drove it.`
      : `You will see ${study.total} pairs of clips. In each pair, one car is driven by a person and one by the computer: pick the person.`);
  if (study.consent) {
    $("consent-text").textContent = study.consent;
    $("consent-box").hidden = false;
    $("start").disabled = true;
    $("consent").addEventListener("change", () => ($("start").disabled = !$("consent").checked));
  }
  $("intro").hidden = false;
  message("");
  $("start").addEventListener("click", begin);
}

$("replay").addEventListener("click", () => (playStart = performance.now()));
window.addEventListener("resize", () => views.forEach((v) => v.resize()));
main();
