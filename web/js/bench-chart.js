// The chart benchmark (no API calls): draw 10 x 10,000 points, then append live points one by
// one, each followed by a full synchronous redraw (what the page does once per frame).
import { createChart } from "/js/lib/chart.js";

const SERIES = 10;
const POINTS = 10_000;
const DRAWS = 7;
const APPENDS = 200;
const median = (xs) => xs.slice().sort((a, b) => a - b)[Math.floor(xs.length / 2)];
const p95 = (xs) => xs.slice().sort((a, b) => a - b)[Math.floor(xs.length * 0.95)];

const x = Array.from({ length: POINTS }, (_, i) => i * 100);
const ys = Array.from({ length: SERIES }, (_, s) => x.map((_, i) => Math.sin(i / 300 + s) * (s + 1) + Math.random() * 0.3));
const box = document.getElementById("chart");
const chart = createChart(box, { title: "bench", xLabel: "step", height: 300, smoothing: 0.6, series: ys.map((_, i) => ({ label: `s${i}` })) });

const draw = [];
for (let k = 0; k < DRAWS; k++) {
  const t0 = performance.now();
  chart.setData(x, ys);  // setData draws synchronously (uPlot batch)
  draw.push(performance.now() - t0);
}
const append = [];
for (let k = 0; k < APPENDS; k++) {
  const step = (POINTS + k) * 100;
  const t0 = performance.now();
  chart.append(step, ys.map((_, s) => Math.sin(k + s)));
  chart.flush();
  append.push(performance.now() - t0);
}
// The live path: appends are queued and drawn together on the next frame.
const queued = [];
for (let k = 0; k < APPENDS; k++) {
  const step = (POINTS + APPENDS + k) * 100;
  const t0 = performance.now();
  chart.append(step, ys.map((_, s) => Math.cos(k + s)));
  queued.push(performance.now() - t0);
}
chart.flush();
const result = {
  series: SERIES, points_per_series: POINTS,
  draw_ms_median: median(draw), draw_ms_max: Math.max(...draw),
  append_and_redraw_ms_median: median(append), append_and_redraw_ms_p95: p95(append),
  append_queued_ms_median: median(queued), append_queued_ms_p95: p95(queued),
  user_agent: navigator.userAgent,
};
document.getElementById("result").textContent = JSON.stringify(result, null, 2);
window.__benchResult = result;
