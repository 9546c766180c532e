// The chart benchmark (no API calls): draw 10 x 10,000 points, then append live points one by
// one, each followed by a synchronous draw (what the page does once per frame). Run three
// times on the same data, in the same page: with every point drawn and the whole chart redrawn
// for each point (`decimate: false, incremental: false`), min/max-decimated and redrawn whole
// (`incremental: false`), and as the dashboard draws (decimated; a live point that fits the
// scales drawn as new segments on top), for before/after figures.
// `?skip=1` loads the page without running it (the browser tests use it as a blank origin).
import { createChart } from "/js/lib/chart.js";

const SERIES = 10;
const POINTS = 10_000;
const DRAWS = 7;
const APPENDS = 200;
const median = (xs) => xs.slice().sort((a, b) => a - b)[Math.floor(xs.length / 2)];
const p95 = (xs) => xs.slice().sort((a, b) => a - b)[Math.floor(xs.length * 0.95)];
// Chromium records canvas drawing and rasterizes it later: reading one pixel back makes it
// rasterize now, so each time below includes putting the pixels on the canvas.
const rasterized = (chart) => chart.uplot.ctx.getImageData(0, 0, 1, 1);

function measure(decimate, incremental, x, ys) {
  const box = document.getElementById("chart");
  const chart = createChart(box, { title: `bench (decimate: ${decimate}, incremental: ${incremental})`, xLabel: "step", height: 300, smoothing: 0.6, decimate, incremental, series: ys.map((_, i) => ({ label: `s${i}` })) });
  const draw = [];
  for (let k = 0; k < DRAWS; k++) {
    const t0 = performance.now();
    chart.setData(x, ys);  // setData draws synchronously (uPlot batch)
    rasterized(chart);
    draw.push(performance.now() - t0);
  }
  const append = [];
  const before = chart.redraws;
  for (let k = 0; k < APPENDS; k++) {
    const step = (POINTS + k) * 100;
    const t0 = performance.now();
    chart.append(step, ys.map((_, s) => Math.sin(k + s)));
    chart.flush();
    rasterized(chart);
    append.push(performance.now() - t0);
  }
  const after = chart.redraws;
  // The live path: appends are queued and drawn together on the next frame.
  const queued = [];
  for (let k = 0; k < APPENDS; k++) {
    const step = (POINTS + APPENDS + k) * 100;
    const t0 = performance.now();
    chart.append(step, ys.map((_, s) => Math.cos(k + s)));
    queued.push(performance.now() - t0);
  }
  chart.flush();
  const drawn = chart.uplot.data[0].length;
  chart.destroy();
  return {
    points_drawn_per_series: drawn,
    // The minimum is the cost when nothing else took the CPU (a busy machine inflates the rest).
    draw_ms_median: median(draw), draw_ms_min: Math.min(...draw), draw_ms_max: Math.max(...draw),
    append_and_redraw_ms_median: median(append), append_and_redraw_ms_min: Math.min(...append),
    append_and_redraw_ms_p95: p95(append), append_and_redraw_ms_max: Math.max(...append),
    // Of the timed appends: how many redrew the whole chart, how many drew segments on top.
    appends_full_redraws: after.full - before.full, appends_segments_on_top: after.segments - before.segments,
    append_queued_ms_median: median(queued), append_queued_ms_p95: p95(queued),
  };
}

function run() {
  const x = Array.from({ length: POINTS }, (_, i) => i * 100);
  const ys = Array.from({ length: SERIES }, (_, s) => x.map((_, i) => Math.sin(i / 300 + s) * (s + 1) + Math.random() * 0.3));
  // Every point first, so that the dashboard's figures do not get a warmer JIT for free.
  const everyPoint = measure(false, false, x, ys);
  const fullRedraw = measure(true, false, x, ys);
  const decimated = measure(true, true, x, ys);
  const result = {
    series: SERIES, points_per_series: POINTS, chart_width_px: document.getElementById("chart").clientWidth,
    ...decimated,
    decimated_full_redraw: fullRedraw,
    every_point: everyPoint,
    user_agent: navigator.userAgent,
  };
  document.getElementById("result").textContent = JSON.stringify(result, null, 2);
  window.__benchResult = result;
}

if (new URLSearchParams(location.search).has("skip")) document.getElementById("result").textContent = "not run (?skip)";
else run();
