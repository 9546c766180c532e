// A wheel and pedals (or any gamepad) through the Gamepad API: axis mapping, calibration,
// and the mapping remembered per browser and device (localStorage).
//
//   import { connectedPads, loadMapping, saveMapping, readControls, Calibration } from "/js/lib/gamepad.js";
//   const pad = connectedPads()[0];
//   const mapping = loadMapping(pad.id) || defaultMapping();
//   const { steering, torque } = readControls(pad, mapping);   // the simulator's scale
//
// Steering is in [-1, 1] with positive turning left (the simulator's convention); torque is
// throttle minus brake, in [-1, 1]. A pedal is an axis or an analog button, whichever moved.

const STORE_PREFIX = "drivelab.gamepad.v1:";
const DEADZONE = 0.03; // of the full steering range: a wheel rests a hair off centre
export const CALIBRATION_STEPS = [
  ["center", "Let go of the wheel (or stick) so it rests in the centre"],
  ["left", "Turn the wheel fully left and hold it"],
  ["right", "Turn the wheel fully right and hold it"],
  ["throttle_released", "Release the accelerator pedal"],
  ["throttle_pressed", "Press the accelerator fully and hold it"],
  ["brake_released", "Release the brake pedal"],
  ["brake_pressed", "Press the brake fully and hold it"],
];

export function connectedPads() {
  const pads = navigator.getGamepads ? navigator.getGamepads() : [];
  return Array.from(pads || []).filter((p) => p && p.connected !== false);
}

/** A standard gamepad: left stick steers, right trigger accelerates, left trigger brakes. */
export function defaultMapping() {
  return {
    steer: { kind: "axis", index: 0, center: 0, left: -1, right: 1 },
    throttle: { kind: "button", index: 7, released: 0, pressed: 1 },
    brake: { kind: "button", index: 6, released: 0, pressed: 1 },
    invertSteering: false,
  };
}

export function loadMapping(padId) {
  try {
    const raw = localStorage.getItem(STORE_PREFIX + padId);
    return raw ? JSON.parse(raw) : null;
  } catch {
    return null;
  }
}

export function saveMapping(padId, mapping) {
  localStorage.setItem(STORE_PREFIX + padId, JSON.stringify(mapping));
}

export function forgetMapping(padId) {
  localStorage.removeItem(STORE_PREFIX + padId);
}

/** Every axis and button value of a pad, as plain numbers. */
export function readRaw(pad) {
  return {
    axes: Array.from(pad.axes || [], Number),
    buttons: Array.from(pad.buttons || [], (b) => Number(typeof b === "object" ? b.value : b)),
  };
}

function valueOf(raw, src) {
  const list = src.kind === "button" ? raw.buttons : raw.axes;
  const v = list[src.index];
  return Number.isFinite(v) ? v : 0;
}

const clamp = (x, lo, hi) => Math.min(hi, Math.max(lo, x));

function pedal(raw, src) {
  if (!src) return 0;
  const span = src.pressed - src.released;
  if (Math.abs(span) < 1e-6) return 0;
  return clamp((valueOf(raw, src) - src.released) / span, 0, 1);
}

/** The mapped controls of a raw reading (see readRaw). */
export function mapControls(raw, mapping) {
  const s = mapping.steer;
  const v = valueOf(raw, s);
  let steering;
  if ((v - s.center) * (s.left - s.center) >= 0) {
    steering = Math.abs(s.left - s.center) > 1e-6 ? (v - s.center) / (s.left - s.center) : 0;
  } else {
    steering = Math.abs(s.right - s.center) > 1e-6 ? -(v - s.center) / (s.right - s.center) : 0;
  }
  steering = clamp(steering, -1, 1);
  if (Math.abs(steering) < DEADZONE) steering = 0;
  if (mapping.invertSteering) steering = -steering;
  const torque = clamp(pedal(raw, mapping.throttle) - pedal(raw, mapping.brake), -1, 1);
  return { steering, torque };
}

export function readControls(pad, mapping) {
  return mapControls(readRaw(pad), mapping);
}

function biggestChange(a, b, exclude = []) {
  let best = null;
  for (const kind of ["axes", "buttons"]) {
    const n = Math.min(a[kind].length, b[kind].length);
    for (let i = 0; i < n; i++) {
      const src = { kind: kind === "axes" ? "axis" : "button", index: i };
      if (exclude.some((e) => e && e.kind === src.kind && e.index === i)) continue;
      const d = Math.abs(b[kind][i] - a[kind][i]);
      if (!best || d > best.d) best = { ...src, d };
    }
  }
  return best && best.d > 0.2 ? { kind: best.kind, index: best.index } : null;
}

/** Step by step: capture(raw) for each of CALIBRATION_STEPS, then mapping(). */
export class Calibration {
  constructor() {
    this.step = 0;
    this.captured = {};
  }
  get done() {
    return this.step >= CALIBRATION_STEPS.length;
  }
  get prompt() {
    return this.done ? "Calibration complete" : CALIBRATION_STEPS[this.step][1];
  }
  capture(raw) {
    if (this.done) return;
    this.captured[CALIBRATION_STEPS[this.step][0]] = raw;
    this.step += 1;
  }
  /** The mapping the captures imply; throws Error naming what did not move. */
  mapping() {
    const c = this.captured;
    const steerSrc = biggestChange(c.left, c.right);
    if (!steerSrc) throw new Error("the wheel did not move between full left and full right");
    const throttle = biggestChange(c.throttle_released, c.throttle_pressed, [steerSrc]);
    if (!throttle) throw new Error("the accelerator pedal did not move");
    const brake = biggestChange(c.brake_released, c.brake_pressed, [steerSrc, throttle]);
    if (!brake) throw new Error("the brake pedal did not move");
    return {
      steer: {
        ...steerSrc,
        center: valueOf(c.center, steerSrc),
        left: valueOf(c.left, steerSrc),
        right: valueOf(c.right, steerSrc),
      },
      throttle: {
        ...throttle,
        released: valueOf(c.throttle_released, throttle),
        pressed: valueOf(c.throttle_pressed, throttle),
      },
      brake: {
        ...brake,
        released: valueOf(c.brake_released, brake),
        pressed: valueOf(c.brake_pressed, brake),
      },
      invertSteering: false,
    };
  }
}
