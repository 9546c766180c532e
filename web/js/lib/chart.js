// Line charts on uPlot (web/node_modules/uplot): series, bands, log scale, smoothing, zoom,
// linked cursors, and live appends that redraw at most once per frame. Long series are drawn
// min/max-decimated to about two points per pixel column (decimate.js): a live point costs
// a redraw of the chart's width, not of every point; zooming in re-decimates the visible
// range, so detail comes back at every zoom level.
//
// A live point whose values fit the scales on screen is drawn as a new segment on top of the
// chart (no axes, no other points redrawn); the x scale grows with headroom
// (LIVE_HEADROOM_SHARE), so only a few live points need a full redraw. A full redraw follows within
// SETTLE_MS of the last segment drawn that way, so the legend and cursor reach the newest
// point and the tail is exactly what a redraw would draw.
//
//   import { createChart, alignSeries } from "/js/lib/chart.js";
//   const c = createChart(box, { title: "charts/episodic_return", xLabel: "step",
//     series: [{ label: "run 3" }], smoothing: 0.6, log: false, sync: "run-3" });
//   c.setData(steps, [values]);              // x ascending; one array per series (null: gap)
//   c.append(step, [value]);                 // a live point; drawn on the next frame
//   c.setSmoothing(0.9); c.setLog(true); c.resetZoom(); c.destroy();
//   `decimate: false` draws every point, `incremental: false` redraws the whole chart for each
//   live frame (only the benchmark's comparison uses them).
//   Bands: series [{label:"upper", band:true}, {label:"lower", band:true}, {label:"mean"}],
//     bands: [{ upper: 0, lower: 1, fill: "rgba(...)" }]   (indices into `series`)
//   Drag across a chart zooms along x; a double-click zooms out. Charts created with the same
//   `sync` key share the cursor and the x zoom.

import uPlot from "/lib/uplot/dist/uPlot.esm.js";
import { Decimator } from "/js/lib/decimate.js";

export const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22"];

const groups = new Map();  // sync key -> Set of charts (for the x zoom)
// When a live point passes the x scale's end, the scale grows past it by this share of its
// span (5 %: 1 full redraw per 500 live points on a 10,000-point series).
const LIVE_HEADROOM_SHARE = 0.05;
const SETTLE_MS = 1000;  // a full redraw at most this long after segments drawn on top

/** Many (x, y) series on one ascending x: [x, [y1, y2, ...]] with null where a series has none. */
export function alignSeries(list) {
  if (list.length === 0) return [[], []];
  const joined = uPlot.join(list.map(({ x, y }) => [x, y]));
  return [joined[0], joined.slice(1)];
}

function emaInto(out, raw, weight, state) {
  // TensorBoard's smoothing: an exponential moving average, debiased at the start.
  let { last, n } = state;
  for (let i = out.length; i < raw.length; i++) {
    const y = raw[i];
    if (y === null || y === undefined || !Number.isFinite(y)) { out.push(y ?? null); continue; }
    last = last * weight + (1 - weight) * y;
    n += 1;
    out.push(last / (1 - weight ** n));
  }
  state.last = last;
  state.n = n;
}

export function createChart(container, opts = {}) {
  const {
    title = "", xLabel = "", yLabel = "", height = 240, legend = true, sync = null,
    series = [], bands = [], points = false, decimate = true, incremental = true,
  } = opts;
  let smoothing = opts.smoothing ?? 0;
  let log = Boolean(opts.log);
  let x = [];
  let raw = series.map(() => []);
  let shown = series.map(() => []);
  let states = series.map(() => ({ last: 0, n: 0 }));
  let zoomed = false;
  let frame = 0;
  let plot = null;
  let fromGroup = false;
  const view = new Decimator();  // what uPlot draws: `shown`, decimated
  let viewStale = true;          // the view must be rebuilt (new data, smoothing, size, zoom)
  let viewRange = null;          // [min, max] of x the view was built for while zoomed
  let liveXMax = null;           // the x scale's end while live points grow it (null: data's end)
  let drawnLength = 0;           // every-point mode: points already drawn
  let changedFrom = 0;           // first point of data() that is not on the canvas yet
  let settleTimer = 0;
  const counts = { full: 0, segments: 0 };  // redraws of each kind (tests and the benchmark)
  const strokes = series.map((sr, i) => sr.color ?? (sr.band ? "rgba(31,119,180,0.6)" : PALETTE[i % PALETTE.length]));
  // Segments on top are drawn only where a redraw would draw plain lines: no fill under a
  // series, no band, no points, no dashes.
  const segmentsDrawable = incremental && bands.length === 0 && !points &&
    series.every((sr) => !sr.fill && !sr.dash && !sr.points && !sr.band);

  const box = document.createElement("div");
  box.className = "chart";
  container.append(box);

  const smoothed = (i) => smoothing > 0 && series[i].smooth !== false && !series[i].band;

  function recompute() {
    shown = series.map((s, i) => {
      if (!smoothed(i)) return raw[i];
      states[i] = { last: 0, n: 0 };
      const out = [];
      emaInto(out, raw[i], smoothing, states[i]);
      return out;
    });
  }

  function plotWidthPx() {
    return plot ? plot.bbox.width / uPlot.pxRatio : Math.max(240, container.clientWidth || 600);
  }

  function lowerBound(v) {
    let lo = 0, hi = x.length;
    while (lo < hi) { const mid = (lo + hi) >> 1; if (x[mid] < v) lo = mid + 1; else hi = mid; }
    return lo;
  }

  function data() {
    if (!decimate) {  // every point (the benchmark's comparison)
      changedFrom = viewStale ? 0 : Math.min(drawnLength, x.length);
      drawnLength = x.length;
      viewStale = false;
      return [x, ...shown];
    }
    if (zoomed && plot && plot.scales.x.min != null) {
      const { min, max } = plot.scales.x;
      if (viewStale || !viewRange || viewRange[0] !== min || viewRange[1] !== max) {
        // One sample beyond each edge, so that the lines run to the borders.
        const from = Math.max(0, lowerBound(min) - 1);
        const to = Math.min(x.length, lowerBound(max) + 2);
        view.rebuild(x, shown, from, to, plotWidthPx());
        viewRange = [min, max];
      }
    } else if (viewStale || viewRange) {
      view.rebuild(x, shown, 0, x.length, plotWidthPx());
      viewRange = null;
    } else {
      view.extend(x, shown, plotWidthPx());
    }
    changedFrom = view.rebuilt ? 0 : view.changedFrom;
    viewStale = false;
    return [view.x, ...view.ys];
  }

  function build() {
    const width = Math.max(240, container.clientWidth || 600);
    const s = [{ label: xLabel || "x" }, ...series.map((sr, i) => ({
      label: sr.label ?? `series ${i + 1}`,
      stroke: strokes[i],
      width: sr.width ?? (sr.band ? 1 : 1.5),
      dash: sr.dash,
      fill: sr.fill,
      show: sr.show ?? true,
      spanGaps: true,
      points: { show: sr.points ?? points },
      value: (_u, v) => (v === null || v === undefined ? "–" : Math.abs(v) >= 1e4 || (Math.abs(v) < 1e-3 && v !== 0) ? v.toExponential(3) : Number(v.toPrecision(4))),
    }))];
    const options = {
      title, width, height,
      series: s,
      bands: bands.map((b) => ({ series: [b.upper + 1, b.lower + 1], fill: b.fill ?? "rgba(31,119,180,0.18)" })),
      scales: { x: { time: false }, y: log ? { distr: 3 } : {} },
      axes: [{ label: xLabel, size: xLabel ? 42 : 30 }, { label: yLabel, size: 60 }],
      legend: { show: legend, live: true },
      cursor: { drag: { x: true, y: false }, sync: sync ? { key: sync, setSeries: false } : undefined },
      hooks: {
        setSelect: [(u) => { if (u.select.width > 2) zoomed = true; }],
        setScale: [(u, key) => {
          if (key !== "x") return;
          // Zoomed to a new x range: re-decimate it on the next frame (not inside uPlot's commit).
          if (zoomed && (!viewRange || viewRange[0] !== u.scales.x.min || viewRange[1] !== u.scales.x.max)) {
            if (!frame) frame = requestAnimationFrame(flush);
          }
          if (!sync || fromGroup) return;
          const { min, max } = u.scales.x;
          for (const other of groups.get(sync) || []) if (other !== api) other._followX(min, max, zoomed);
        }],
      },
    };
    plot?.destroy();
    plot = null;  // data() below sizes the view for the new chart's width
    plot = new uPlot(options, data(), box);
    viewStale = true;  // a new width: the view is regrouped for it
    plot.over.addEventListener("dblclick", () => {
      zoomed = false;
      flush();  // uPlot zoomed out to the view it had: draw the whole series again
      if (sync) for (const other of groups.get(sync) || []) if (other !== api) other._unzoom();
    });
  }

  function flush() {
    cancelAnimationFrame(frame);
    frame = 0;
    if (zoomed) {
      clearTimeout(settleTimer);
      settleTimer = 0;
      // Keep the user's x range; setData(…, false) alone does not draw.
      plot.setData(data(), false);
      plot.redraw();
      counts.full += 1;
      return;
    }
    const d = data();
    if (liveXMax !== null && segmentsDrawable && changedFrom > 0 && fitsScales(d, changedFrom)) {
      plot.setData(d, false);  // uPlot holds the new data; only the new segments are drawn
      drawSegments(d, changedFrom);
      counts.segments += 1;
      if (!settleTimer) settleTimer = setTimeout(settle, SETTLE_MS);
      return;
    }
    redrawAll(d);
  }

  function settle() {
    settleTimer = 0;
    if (zoomed) flush();  // keeps the user's x range (and redraws it whole)
    else redrawAll();
  }

  /** Redraws everything; after live points, the x scale ends past the newest one. */
  function redrawAll(d = null) {
    clearTimeout(settleTimer);
    settleTimer = 0;
    if (!plot) return;
    if (!d) {
      viewStale = true;
      d = data();
    }
    const xs = d[0];
    const n = xs.length;
    if (liveXMax !== null && n > 1 && xs[n - 1] > liveXMax) {
      liveXMax = xs[n - 1] + LIVE_HEADROOM_SHARE * (xs[n - 1] - xs[0]);
    }
    plot.batch(() => {
      plot.setData(d, true);
      if (liveXMax !== null && n > 1) plot.setScale("x", { min: xs[0], max: liveXMax });
    });
    counts.full += 1;
  }

  /** Whether the points from `from` on lie inside the scales drawn now (else: a full redraw). */
  function fitsScales(d, from) {
    const xs = d[0];
    const sx = plot.scales.x;
    if (sx.min == null || xs[xs.length - 1] > sx.max || xs[from] < sx.min) return false;
    const { min, max } = plot.scales.y;
    if (min == null || max == null) return false;
    for (let i = 1; i < d.length; i++) {
      if (!plot.series[i].show) continue;
      const ys = d[i];
      for (let k = from; k < ys.length; k++) {
        const v = ys[k];
        if (v !== null && v !== undefined && (v < min || v > max || !Number.isFinite(v))) return false;
      }
    }
    return true;
  }

  /** Strokes each series from its last drawn point through the new ones, as uPlot would
   *  (pixel-rounded coordinates, its half-pixel offset, round joins, clipped to the plot). */
  function drawSegments(d, from) {
    const u = plot;
    const ctx = u.ctx;
    const { left, top, width, height } = u.bbox;
    ctx.save();
    ctx.beginPath();
    ctx.rect(left, top, width, height);
    ctx.clip();
    ctx.lineJoin = "round";
    ctx.lineCap = "butt";
    ctx.setLineDash([]);
    const xs = d[0];
    for (let i = 1; i < d.length; i++) {
      const s = u.series[i];
      if (!s.show) continue;
      const ys = d[i];
      let k = from - 1;  // the segment starts at the last drawn point (gaps are spanned)
      while (k >= 0 && (ys[k] === null || ys[k] === undefined)) k--;
      if (k < 0) k = from;
      const lineWidth = Math.round(s.width * uPlot.pxRatio * 1000) / 1000;
      const offset = (lineWidth % 2) / 2;
      ctx.beginPath();
      let started = false;
      for (let j = k; j < ys.length; j++) {
        const v = ys[j];
        if (v === null || v === undefined) continue;
        const px = Math.round(u.valToPos(xs[j], "x", true)) + offset;
        const py = Math.round(u.valToPos(v, "y", true)) + offset;
        if (started) ctx.lineTo(px, py);
        else { ctx.moveTo(px, py); started = true; }
      }
      ctx.strokeStyle = strokes[i - 1];
      ctx.lineWidth = lineWidth;
      ctx.stroke();
    }
    ctx.restore();
  }

  const api = {
    get uplot() { return plot; },
    get length() { return x.length; },
    /** Redraws so far: { full, segments } (segments: live frames drawn on top). */
    get redraws() { return { ...counts }; },
    element: box,
    setData(xs, ys) {
      x = Array.from(xs);
      raw = series.map((_, i) => Array.from(ys[i] || []));
      recompute();
      viewStale = true;
      liveXMax = null;  // a whole new series: the x scale fits it exactly
      flush();
    },
    /** One live point (`values`: one number or null per series); drawn on the next frame. */
    append(xv, values) {
      x.push(xv);
      for (let i = 0; i < series.length; i++) {
        raw[i].push(values[i] ?? null);
        if (smoothed(i)) emaInto(shown[i], raw[i], smoothing, states[i]);
      }
      if (liveXMax === null) liveXMax = x.length > 1 ? x[x.length - 2] : xv;  // live from here on
      if (!frame) frame = requestAnimationFrame(flush);
    },
    /** Draw now (the benchmark's way to time a redraw). */
    flush,
    setSmoothing(w) {
      smoothing = Math.min(0.999, Math.max(0, Number(w) || 0));
      recompute();
      viewStale = true;
      flush();
    },
    setLog(on) {
      log = Boolean(on);
      build();
    },
    setSeriesVisible(i, on) {
      plot.setSeries(i + 1, { show: on });
    },
    resetZoom() {
      zoomed = false;
      flush();
    },
    resize() {
      plot.setSize({ width: Math.max(240, container.clientWidth || 600), height });
      viewStale = true;
      flush();
    },
    destroy() {
      cancelAnimationFrame(frame);
      clearTimeout(settleTimer);
      observer.disconnect();
      groups.get(sync)?.delete(api);
      plot.destroy();
      box.remove();
    },
    _followX(min, max, isZoomed) {
      fromGroup = true;
      zoomed = isZoomed;
      plot.setScale("x", { min, max });
      fromGroup = false;
    },
    _unzoom() {
      zoomed = false;
      flush();
    },
  };

  build();
  if (sync) {
    if (!groups.has(sync)) groups.set(sync, new Set());
    groups.get(sync).add(api);
  }
  const observer = new ResizeObserver(() => {
    if (plot && Math.abs(plot.width - container.clientWidth) > 4) api.resize();
  });
  observer.observe(container);
  return api;
}
