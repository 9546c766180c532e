// The drive page: a person drives the real simulator, stepped at 10 Hz on the server over a
// WebSocket (/ws/drive), seen through the chase view at the display's frame rate.
//
// Each 10 Hz state is shown by easing from the pose on screen to the new state over one
// tick, so the picture moves at once when a state arrives (no extra tick of delay) and
// never jumps. Every finished round is stored by the server the moment it ends; this page
// keeps only the session key, so a dropped connection or a reload goes on where it was.

import { api, ApiError } from "/js/lib/api.js";
import { el } from "/js/lib/format.js";
import { clearErrors, showErrors } from "/js/lib/forms.js";
import * as pads from "/js/lib/gamepad.js";
import { createRoad3D } from "/js/lib/road3d.js";
import { mountShell, requireSession } from "/js/lib/shell.js";

const TICK_MS = 100; // the simulator's 10 Hz
const STEER_RATE_PER_S = 2.2; // keyboard steering ramps to full lock in about 0.45 s
const STEER_RETURN_PER_S = 3.5; // and back to straight a little faster
const PEDAL_RATE_PER_S = 3.0;
const MAX_PIXELS = 360_000; // drawn pixels at most: software WebGL pays for each one
const MIN_PIXELS = 180_000; // while frames are slow the budget drops, down to this (half)
const SLOW_FPS = 24; // below this (over one second) the pixel budget drops by a quarter
const FAST_FPS = 40; // above this it grows back
const INPUT_MS = 20; // the keyboard and gamepad are read at 50 Hz
const RESEND_MS = 100; // controls are sent on change, and at least this often
const RECONNECT_DELAYS_MS = [500, 1000, 2000, 4000, 8000];
const SESSIONS_KEY = "drivelab.drive.sessions"; // participant -> session key, this browser
const KEYS = {
  left: ["ArrowLeft", "KeyA"],
  right: ["ArrowRight", "KeyD"],
  up: ["ArrowUp", "KeyW"],
  down: ["ArrowDown", "KeyS"],
};

await requireSession();
mountShell({ active: "drive", title: "Drive" });

const $ = (id) => document.getElementById(id);
const form = $("start-form");
const canvas = $("view");
const overlayText = $("overlay-text");
const goBtn = $("go");
const reconnectBtn = $("reconnect");

// latencies_ms: key press -> the end of the frame callback that drew the first state with its
// controls; shown_latencies_ms: -> the start of the frame after it (the browser had taken the
// drawn frame by then); pixels: what the chase view draws now.
const stats = { frames: 0, fps: 0, states: 0, latencies_ms: [], shown_latencies_ms: [], late_ms: [], connected: false, pixels: 0 };
window.driveStats = stats; // read by the browser tests and the benchmark

let choices = null;
let ws = null;
let startBody = null; // what `start` sent, resent on reconnect
let session = null; // the server's `ready`
let running = false;
let finished = false;
let view = null;
let viewPlace = "";
let from = null; // pose on screen when the newest state arrived
let to = null; // the newest state
let arrivedAt = 0;
let reconnectTry = 0;
let wantOpen = false;
const done = new Map(); // round -> "done" ; attempts counted apart
const attempts = new Map();

// -- controls ------------------------------------------------------------------------------
const held = new Set();
const controls = { steering: 0, torque: 0 };
let seq = 0;
let lastSent = { steering: NaN, torque: NaN, at: 0 };
let pending = null; // {t, seq, ackedAt}: a key press (or release), until a frame shows its effect
let inputSource = "keyboard";

function isKey(code, what) {
  return KEYS[what].includes(code);
}

function drivingKey(code) {
  return Object.values(KEYS).some((list) => list.includes(code));
}

document.addEventListener("keydown", (e) => {
  if (e.target instanceof HTMLInputElement || e.target instanceof HTMLSelectElement) return;
  if (e.code === "Enter" && !goBtn.hidden) {
    e.preventDefault();
    go();
    return;
  }
  if (!drivingKey(e.code)) return;
  e.preventDefault();
  if (!held.has(e.code)) {
    held.add(e.code);
    if (running && !e.repeat && !pending) pending = { t: e.timeStamp || performance.now(), seq: null, ackedAt: null };
    inputTick();  // send now, not at the next 50 Hz read: up to 20 ms sooner at the server
  }
});
document.addEventListener("keyup", (e) => {
  if (!held.delete(e.code)) return;
  if (running && !pending) pending = { t: e.timeStamp || performance.now(), seq: null, ackedAt: null };
  inputTick();
});
window.addEventListener("blur", () => held.clear());

function approach(value, target, rate, dt) {
  const step = rate * dt;
  return Math.abs(target - value) <= step ? target : value + Math.sign(target - value) * step;
}

function keyboardControls(dt) {
  const left = KEYS.left.some((k) => held.has(k));
  const right = KEYS.right.some((k) => held.has(k));
  const up = KEYS.up.some((k) => held.has(k));
  const down = KEYS.down.some((k) => held.has(k));
  const steerTarget = (left ? 1 : 0) - (right ? 1 : 0); // positive turns left
  const returning = steerTarget === 0 || Math.sign(steerTarget) !== Math.sign(controls.steering);
  controls.steering = approach(controls.steering, steerTarget, returning ? STEER_RETURN_PER_S : STEER_RATE_PER_S, dt);
  const torqueTarget = down ? -1 : up ? 1 : 0;
  controls.torque = approach(controls.torque, torqueTarget, PEDAL_RATE_PER_S, dt);
}

function selectedPad() {
  if (inputSource === "keyboard") return null;
  return pads.connectedPads().find((p) => String(p.index) === inputSource) || null;
}

function padMapping(pad) {
  return pads.loadMapping(pad.id) || pads.defaultMapping();
}

let lastPadValues = null;
function padControls(pad) {
  const c = pads.readControls(pad, padMapping(pad));
  if (running && lastPadValues && (Math.abs(c.steering - lastPadValues.steering) > 0.05 || Math.abs(c.torque - lastPadValues.torque) > 0.05)) {
    pending = pending && pending.seq === null ? pending : { t: performance.now(), seq: null, ackedAt: null };
  }
  lastPadValues = c;
  controls.steering = c.steering;
  controls.torque = c.torque;
}

function sendControls(now) {
  if (!running || !ws || ws.readyState !== WebSocket.OPEN) return;
  const changed = Math.abs(controls.steering - lastSent.steering) > 1e-3 || Math.abs(controls.torque - lastSent.torque) > 1e-3;
  if (!changed && now - lastSent.at < RESEND_MS) return;
  seq += 1;
  ws.send(JSON.stringify({ type: "controls", steering: controls.steering, torque: controls.torque, seq }));
  lastSent = { steering: controls.steering, torque: controls.torque, at: now };
  if (pending && pending.seq === null) pending.seq = seq;
}

let shownInput = "";
function showInput() {
  const s = controls.steering;
  const t = controls.torque;
  // The page's DOM is repainted only when something on it changes (software compositing
  // pays for every repaint over the chase view).
  const key = `${s.toFixed(3)} ${t.toFixed(3)}`;
  if (key === shownInput) return;
  shownInput = key;
  $("input-steering").textContent = `${s >= 0 ? "+" : ""}${s.toFixed(2)}`;
  $("input-torque").textContent = `${t >= 0 ? "+" : ""}${t.toFixed(2)}`;
  // Bars grow from the middle: steering left is drawn to the left.
  const bar = (node, v, flip) => {
    const x = flip ? -v : v;
    node.style.left = `${50 + Math.min(0, x) * 50}%`;
    node.style.width = `${Math.abs(x) * 50}%`;
    node.style.background = x < 0 && !flip ? "var(--bad)" : "var(--accent)";
  };
  bar($("steer-bar"), s, true);
  bar($("torque-bar"), t, false);
}

// -- the picture ---------------------------------------------------------------------------
function lerpAngle(a, b, u) {
  const d = Math.atan2(Math.sin(b - a), Math.cos(b - a));
  return a + d * u;
}

function displayedPose(now) {
  if (!to) return null;
  if (!from) return to;
  const u = Math.min(1, Math.max(0, (now - arrivedAt) / TICK_MS));
  return {
    x: from.x + (to.x - from.x) * u,
    y: from.y + (to.y - from.y) * u,
    heading_rad: lerpAngle(from.heading_rad, to.heading_rad, u),
    speed_kmh: from.speed_kmh + (to.speed_kmh - from.speed_kmh) * u,
  };
}

let frameTimes = []; // frames drawn in the last second
let callbackTimes = []; // frame callbacks in the last second (drawn or not: the pace the browser allows)
let pixelBudget = MAX_PIXELS;
let lastBudgetCheck = 0;
let drawnPose = null; // the pose of the last frame drawn (a frame with the same pose is skipped)
let needsDraw = true;
let shownPending = null; // a measured key press whose frame was drawn, until the next frame
const hudText = new Map();
function setHud(id, text) {
  if (hudText.get(id) === text) return;
  hudText.set(id, text);
  $(id).textContent = text;
}
let lastPadCheck = 0;
let padCount = 0;
// The controls are read and sent on their own clock, not per frame: a slow frame (software
// WebGL) must not slow the steering ramp or the controls' way to the server.
let lastInput = performance.now();
function inputTick() {
  const now = performance.now();
  const dt = Math.min(0.25, (now - lastInput) / 1000);
  lastInput = now;
  const pad = selectedPad();
  if (pad) padControls(pad);
  else keyboardControls(dt);
  if (now - lastPadCheck > 1000) {
    lastPadCheck = now;
    if (pads.connectedPads().length !== padCount) refreshPads();
  }
  sendControls(now);
}
setInterval(inputTick, INPUT_MS);

function samePose(a, b) {
  return a && b && a.x === b.x && a.y === b.y && a.heading_rad === b.heading_rad;
}

// Software WebGL: a smaller picture when frames are slow, a sharper one when they are fast.
function adaptPixels(now) {
  if (now - lastBudgetCheck < 1000) return;
  lastBudgetCheck = now;
  let next = pixelBudget;
  const pace = callbackTimes.length;
  if (pace < SLOW_FPS) next = Math.max(MIN_PIXELS, pixelBudget * 0.75);
  else if (pace > FAST_FPS) next = Math.min(MAX_PIXELS, pixelBudget * 1.25);
  if (next !== pixelBudget) {
    pixelBudget = next;
    view.setMaxPixels(pixelBudget);
    needsDraw = true;
  }
  stats.pixels = view.drawnPixels;
}

function frame(now) {
  if (shownPending !== null) {
    stats.shown_latencies_ms.push(performance.now() - shownPending);
    shownPending = null;
  }
  showInput();
  if (view) {
    const pose = displayedPose(now);
    if (pose) view.setPose(pose);
    const draw = needsDraw || (pose && !samePose(pose, drawnPose));
    if (draw) {
      view.render();
      needsDraw = false;
      drawnPose = pose;
      stats.frames += 1;
      frameTimes.push(now);
    }
    callbackTimes.push(now);
    while (callbackTimes.length && now - callbackTimes[0] > 1000) callbackTimes.shift();
    while (frameTimes.length && now - frameTimes[0] > 1000) frameTimes.shift();
    stats.fps = frameTimes.length;
    setHud("hud-fps", `${stats.fps} fps`);
    if (pose) {
      setHud("hud-speed", `${Math.round(pose.speed_kmh)} km/h`);
      $("hud-speed").classList.toggle("over", pose.speed_kmh > 100.5);
    }
    // The first frame drawn after the state that applied the key press shows its effect.
    if (draw && pending && pending.ackedAt !== null) {
      stats.latencies_ms.push(performance.now() - pending.t);
      shownPending = pending.t;
      pending = null;
    }
    if (running) adaptPixels(now);
  }
  requestAnimationFrame(frame);
}
requestAnimationFrame(frame);

async function ensureView(plan) {
  const place = `${plan.track}/${plan.layout}/${plan.layout_seed}`;
  if (view && viewPlace === place) return;
  const query = { layout: plan.layout };
  if (plan.layout_seed) query.layout_seed = plan.layout_seed;
  const geometry = await api.get(`/api/tracks/${encodeURIComponent(plan.track)}/geometry`, query);
  if (view) view.dispose();
  // flatUnlit: the same picture, without per-pixel lighting of the ground and road.
  view = createRoad3D(canvas, geometry, { camera: "chase", maxPixels: pixelBudget, flatUnlit: true });
  viewPlace = place;
  needsDraw = true;
}
new ResizeObserver(() => {
  if (!view) return;
  view.resize();
  needsDraw = true;
}).observe(canvas);

// -- the session ---------------------------------------------------------------------------
function savedSessions() {
  try {
    return JSON.parse(localStorage.getItem(SESSIONS_KEY) || "{}");
  } catch {
    return {};
  }
}

function rememberSession(name, key) {
  const all = savedSessions();
  if (key) all[name] = key;
  else delete all[name];
  localStorage.setItem(SESSIONS_KEY, JSON.stringify(all));
}

function overlay(text, { goLabel = null, reconnect = false } = {}) {
  $("overlay").hidden = text === null;
  if (text !== null) overlayText.replaceChildren(...(Array.isArray(text) ? text : [text]));
  goBtn.hidden = goLabel === null;
  if (goLabel !== null) goBtn.textContent = goLabel;
  reconnectBtn.hidden = !reconnect;
  if (goLabel !== null) goBtn.focus();
}

function isPractice(round) {
  return session && round <= session.plan.practice_rounds;
}

function roundName(round) {
  const total = session.total_rounds;
  return `round ${round} of ${total}${isPractice(round) ? " (practice)" : ""}`;
}

function showRounds(current) {
  const list = $("rounds-list");
  if (!session) return;
  const items = [];
  for (let r = 1; r <= session.total_rounds; r++) {
    const cls = done.has(r) ? "pill done" : r === current ? "pill now" : "pill";
    const n = attempts.get(r) || 0;
    const tag = `${r}${isPractice(r) ? " practice" : ""}${n ? ` · ${n} crash${n > 1 ? "es" : ""}` : ""}`;
    items.push(el("span", { class: cls, "data-round": r }, tag));
  }
  list.replaceChildren(...items);
}

function readStart() {
  const num = (id) => {
    const v = $(id).value.trim();
    return v === "" ? null : Number(v);
  };
  return {
    type: "start",
    participant: $("participant").value.trim(),
    track: $("track").value,
    layout: $("layout").value,
    practice_rounds: num("practice_rounds") ?? 2,
    rounds: num("rounds") ?? 8,
    round_length_m: num("round_length_m"),
  };
}

form.addEventListener("submit", (e) => {
  e.preventDefault();
  clearErrors(form);
  const body = readStart();
  if (!body.participant) {
    showErrors(form, new ApiError(422, [{ loc: ["body", "participant"], msg: "type your name first" }]));
    return;
  }
  const key = savedSessions()[body.participant];
  startBody = key ? { ...body, session_key: key } : body;
  done.clear();
  attempts.clear();
  connect();
});

function wsUrl() {
  return `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws/drive`;
}

function connect() {
  wantOpen = true;
  $("start").disabled = true;
  if (ws) ws.close();
  overlay("Connecting…");
  ws = new WebSocket(wsUrl());
  ws.addEventListener("open", () => {
    stats.connected = true;
    reconnectTry = 0;
    ws.send(JSON.stringify(startBody));
  });
  ws.addEventListener("message", (e) => onMessage(JSON.parse(e.data)));
  ws.addEventListener("close", () => {
    stats.connected = false;
    running = false;
    $("start").disabled = false;
    if (!wantOpen || finished) return;
    const delay = RECONNECT_DELAYS_MS[reconnectTry];
    const msg = "Connection lost. Every finished round is stored; only the round you were driving is lost.";
    if (delay === undefined) {
      overlay(msg, { reconnect: true });
      return;
    }
    overlay(`${msg} Reconnecting…`, { reconnect: true });
    reconnectTry += 1;
    setTimeout(() => wantOpen && ws.readyState === WebSocket.CLOSED && connect(), delay);
  });
}

reconnectBtn.addEventListener("click", () => {
  reconnectTry = 0;
  connect();
});

window.dropConnection = () => ws && ws.close(); // the browser tests cut the line with it

async function onMessage(msg) {
  if (msg.type === "error") {
    const err = new ApiError(422, msg.detail);
    if (!session || !running) {
      showErrors(form, err);
      overlay(err.message);
      if (!session) {
        wantOpen = false;
        ws.close();
      }
    }
    return;
  }
  if (msg.type === "ready") {
    if (msg.finished) {
      // That session is complete: start a new one under the same name.
      rememberSession(msg.participant, null);
      startBody = { ...startBody, session_key: undefined };
      ws.send(JSON.stringify(startBody));
      return;
    }
    session = msg;
    finished = false;
    startBody = { ...startBody, session_key: msg.session_key };
    rememberSession(msg.participant, msg.session_key);
    for (let r = 1; r < msg.next_round; r++) done.set(r, true);
    $("n-practice").textContent = msg.plan.practice_rounds;
    $("n-rounds").textContent = msg.plan.rounds;
    await ensureView(msg.plan);
    showRounds(msg.next_round);
    const resumed = msg.next_round > 1 ? " Welcome back: your finished rounds are kept." : "";
    overlay(`${msg.participant}: ${roundName(msg.next_round)} is next.${resumed}`, {
      goLabel: `Drive ${roundName(msg.next_round)}`,
    });
    return;
  }
  if (msg.type === "state") {
    const now = performance.now();
    stats.states += 1;
    stats.late_ms.push(msg.late_ms);
    from = msg.t === 0 ? null : displayedPose(now);
    to = msg;
    arrivedAt = now;
    if (pending && pending.seq !== null && msg.ack >= pending.seq && pending.ackedAt === null) pending.ackedAt = now;
    setHud("hud-round", roundName(msg.round));
    setHud("hud-lap", `lap ${msg.lap + 1}`);
    setHud("hud-progress", `${Math.round(msg.progress * 100)} %`);
    return;
  }
  if (msg.type === "round_end") {
    running = false;
    pending = null;
    if (msg.completed) done.set(msg.round, true);
    else attempts.set(msg.round, (attempts.get(msg.round) || 0) + 1);
    showRounds(msg.next_round);
    if (msg.finished) {
      finished = true;
      wantOpen = false;
      rememberSession(session.participant, null);
      overlay([
        `All ${session.total_rounds} rounds driven. Thank you! `,
        el("a", { href: "/demos" }, "See your drives on the Demos page"),
      ]);
      ws.close();
      return;
    }
    const what = msg.completed
      ? `Round ${msg.round} done and stored.`
      : `The round ended (${msg.reason.replace("_", " ")}). The attempt is kept as practice; round ${msg.round} starts again.`;
    overlay(what, { goLabel: `Drive ${roundName(msg.next_round)}` });
  }
}

function go() {
  if (!ws || ws.readyState !== WebSocket.OPEN || !session) return;
  overlay(null);
  from = null;
  to = null;
  controls.steering = 0;
  controls.torque = 0;
  lastSent = { steering: NaN, torque: NaN, at: 0 };
  running = true;
  ws.send(JSON.stringify({ type: "go" }));
  canvas.focus?.();
}
goBtn.addEventListener("click", go);

// -- gamepads ------------------------------------------------------------------------------
function refreshPads() {
  const select = $("input-source");
  const list = pads.connectedPads();
  padCount = list.length;
  const keep = select.value;
  select.replaceChildren(
    el("option", { value: "keyboard" }, "keyboard"),
    ...list.map((p) => el("option", { value: String(p.index) }, p.id || `gamepad ${p.index}`)),
  );
  select.value = [...select.options].some((o) => o.value === keep) ? keep : "keyboard";
  inputSource = select.value;
  $("pad-status").textContent = list.length
    ? `${list.length} gamepad(s) connected. ${selectedPad() && pads.loadMapping(selectedPad().id) ? "Calibrated." : "Choose one and calibrate it."}`
    : "No gamepad found: press a button on it to connect.";
  $("calibrate").disabled = !selectedPad();
  const pad = selectedPad();
  $("invert").checked = pad ? !!padMapping(pad).invertSteering : false;
}
window.addEventListener("gamepadconnected", refreshPads);
window.addEventListener("gamepaddisconnected", refreshPads);
$("input-source").addEventListener("change", (e) => {
  inputSource = e.target.value;
  refreshPads();
});
$("invert").addEventListener("change", (e) => {
  const pad = selectedPad();
  if (!pad) return;
  pads.saveMapping(pad.id, { ...padMapping(pad), invertSteering: e.target.checked });
});

let calibration = null;
$("calibrate").addEventListener("click", () => {
  calibration = new pads.Calibration();
  $("calibration").hidden = false;
  $("calibration-prompt").textContent = calibration.prompt;
});
$("calibration-cancel").addEventListener("click", () => {
  calibration = null;
  $("calibration").hidden = true;
});
$("calibration-next").addEventListener("click", () => {
  const pad = selectedPad();
  if (!calibration || !pad) return;
  calibration.capture(pads.readRaw(pad));
  if (!calibration.done) {
    $("calibration-prompt").textContent = calibration.prompt;
    return;
  }
  try {
    pads.saveMapping(pad.id, calibration.mapping());
    $("calibration").hidden = true;
    refreshPads();
  } catch (e) {
    $("calibration-prompt").textContent = `${e.message}: start the calibration again.`;
  }
  calibration = null;
});

// -- start-up ------------------------------------------------------------------------------
async function loadChoices() {
  choices = await api.get("/api/drive/choices");
  const params = new URLSearchParams(location.search);
  const fill = (id, options, value) => {
    $(id).replaceChildren(...options.map((o) => el("option", { value: o }, o)));
    $(id).value = options.includes(value) ? value : options[0];
  };
  fill("track", choices.tracks, params.get("track") || choices.track);
  fill("layout", choices.layouts, params.get("layout") || choices.layout);
  $("participants").replaceChildren(...choices.participants.map((n) => el("option", { value: n })));
  for (const id of ["practice_rounds", "rounds", "round_length_m"]) {
    if (params.has(id)) $(id).value = params.get(id);
  }
  $("n-practice").textContent = $("practice_rounds").value;
  $("n-rounds").textContent = $("rounds").value;
  if (params.has("participant")) $("participant").value = params.get("participant");
}

await loadChoices();
refreshPads();
document.body.dataset.ready = "true";
