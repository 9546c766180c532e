// Line charts on uPlot (web/node_modules/uplot): series, bands, log scale, smoothing, zoom,
// linked cursors, and live appends that redraw at most once per frame. Long series are drawn
// min/max-decimated to about two points per pixel column (decimate.js): a live point costs
// a redraw of the chart's width, not of every point; zooming in re-decimates the visible
// range, so detail comes back at every zoom level.
//
//   import { createChart, alignSeries } from "/js/lib/chart.js";
//   const c = createChart(box, { title: "charts/episodic_return", xLabel: "step",
//     series: [{ label: "run 3" }], smoothing: 0.6, log: false, sync: "run-3" });
//   c.setData(steps, [values]);              // x ascending; one array per series (null: gap)
//   c.append(step, [value]);                 // a live point; drawn on the next frame
//   c.setSmoothing(0.9); c.setLog(true); c.resetZoom(); c.destroy();
//   `decimate: false` draws every point (only the benchmark's comparison uses it).
//   Bands: series [{label:"upper", band:true}, {label:"lower", band:true}, {label:"mean"}],
//     bands: [{ upper: 0, lower: 1, fill: "rgba(...)" }]   (indices into `series`)
//   Drag across a chart zooms along x; a double-click zooms out. Charts created with the same
//   `sync` key share the cursor and the x zoom.

import uPlot from "/lib/uplot/dist/uPlot.esm.js";
import { Decimator } from "/js/lib/decimate.js";

export const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22"];

const groups = new Map();  // sync key -> Set of charts (for the x zoom)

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
    series = [], bands = [], points = false, decimate = true,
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
    if (!decimate) return [x, ...shown];  // every point (the benchmark's comparison)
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
    viewStale = false;
    return [view.x, ...view.ys];
  }

  function build() {
    const width = Math.max(240, container.clientWidth || 600);
    const s = [{ label: xLabel || "x" }, ...series.map((sr, i) => ({
      label: sr.label ?? `series ${i + 1}`,
      stroke: sr.color ?? (sr.band ? "rgba(31,119,180,0.6)" : PALETTE[i % PALETTE.length]),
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
      // Keep the user's x range; setData(…, false) alone does not draw.
      plot.setData(data(), false);
      plot.redraw();
    } else {
      plot.batch(() => plot.setData(data(), true));
    }
  }

  const api = {
    get uplot() { return plot; },
    get length() { return x.length; },
    element: box,
    setData(xs, ys) {
      x = Array.from(xs);
      raw = series.map((_, i) => Array.from(ys[i] || []));
      recompute();
      viewStale = true;
      flush();
    },
    /** One live point (`values`: one number or null per series); drawn on the next frame. */
    append(xv, values) {
      x.push(xv);
      for (let i = 0; i < series.length; i++) {
        raw[i].push(values[i] ?? null);
        if (smoothed(i)) emaInto(shown[i], raw[i], smoothing, states[i]);
      }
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
