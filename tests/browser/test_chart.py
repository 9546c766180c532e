"""The chart's min/max decimation (web/js/lib/decimate.js) in Chromium: what is drawn keeps
every bucket's extremes, live points give the same view as a rebuild, and a long series is
drawn with about two points per pixel column; live points drawn as segments on top of the
chart (web/js/lib/chart.js) give the pixels of a full redraw."""

from __future__ import annotations

from typing import Any

DECIMATION_CHECK = """async () => {
  const { Decimator } = await import('/js/lib/decimate.js');
  const n = 20000, width = 500;
  const x = Array.from({ length: n }, (_, i) => i * 10);
  const a = x.map((_, i) => Math.sin(i / 97) * 5 + ((i * 7919) % 13) / 13);
  const b = x.map((_, i) => (i % 2000 < 200 ? null : Math.cos(i / 41)));  // gaps of 5 buckets
  const whole = new Decimator();
  whole.rebuild(x, [a, b], 0, n, width);
  // Live: a third first, then points one by one (and a few at a time).
  const live = new Decimator();
  const lx = x.slice(0, 7001), la = a.slice(0, 7001), lb = b.slice(0, 7001);
  live.rebuild(lx, [la, lb], 0, lx.length, width);
  for (let i = 7001; i < n; i += (i % 3) + 1) {
    for (let j = i; j < Math.min(n, i + (i % 3) + 1); j++) {
      lx.push(x[j]); la.push(a[j]); lb.push(b[j]);
    }
    live.extend(lx, [la, lb], width);
  }
  const max = (ys) => Math.max(...ys.filter((v) => v !== null));
  const min = (ys) => Math.min(...ys.filter((v) => v !== null));
  const ascending = (xs) => xs.every((v, i) => i === 0 || v >= xs[i - 1]);
  // Every bucket's extremes are drawn: the envelope of the view is the data's.
  const size = whole.size;
  let extremesKept = true;
  for (let k = 0; k * size < n; k++) {
    const seg = a.slice(k * size, (k + 1) * size);
    const out = whole.ys[0].slice(2 * k, 2 * k + 2);
    const same = Math.max(...out) === Math.max(...seg) && Math.min(...out) === Math.min(...seg);
    if (!same) extremesKept = false;
  }
  return {
    size, points: whole.x.length, liveSize: live.size, livePoints: live.x.length,
    extremesKept, ascending: ascending(whole.x) && ascending(live.x),
    lastX: [whole.x.at(-1), live.x.at(-1), x.at(-1)],
    envelope: [max(whole.ys[0]), max(a), min(whole.ys[1]), min(b), max(live.ys[0])],
    gapsKept: whole.ys[1].includes(null),
  };
}"""


def test_decimation_keeps_extremes_and_live_points_match(signed_in_page: Any) -> None:
    page = signed_in_page
    page.goto("/bench-chart?skip=1")
    r = page.evaluate(DECIMATION_CHECK)
    assert r["size"] == 40 and r["points"] == 1000, r  # 20,000 samples on 500 px: 2 per px
    # Live points regroup at two buckets per pixel: at most four drawn points per pixel column.
    assert r["points"] <= 2 * 500 + 2 and r["livePoints"] <= 2 * 2 * 500 + 2, r
    assert r["extremesKept"] and r["ascending"] and r["gapsKept"], r
    assert r["lastX"][0] == r["lastX"][1] == r["lastX"][2], r  # the newest point is drawn
    env = r["envelope"]
    assert env[0] == env[1] == env[4] and env[2] == env[3], r


def test_live_chart_draws_the_newest_point_and_zoom_brings_back_detail(
    signed_in_page: Any,
) -> None:
    page = signed_in_page
    page.goto("/bench-chart?skip=1")
    r = page.evaluate(
        """async () => {
          const { createChart } = await import('/js/lib/chart.js');
          const box = document.createElement('div');
          box.style.width = '600px';
          document.body.append(box);
          const c = createChart(box, { series: [{ label: 'y' }], smoothing: 0 });
          const x = Array.from({ length: 50000 }, (_, i) => i);
          c.setData(x, [x.map((i) => Math.sin(i / 50))]);
          const drawnAll = c.uplot.data[0].length;
          c.append(50000, [7]);
          c.flush();
          const u = c.uplot;
          const newest = [u.data[0].at(-1), u.data[1].at(-1), Math.max(...u.data[1])];
          // Zoom to 300 samples: every one of them is drawn again.
          c._followX(1000, 1300, true);
          await new Promise((res) => requestAnimationFrame(() => requestAnimationFrame(res)));
          const zoomed = u.data[0].filter((v) => v >= 1000 && v <= 1300).length;
          c.resetZoom();
          return { drawnAll, newest, zoomed, afterReset: u.data[0].length };
        }"""
    )
    assert r["drawnAll"] < 2000, r  # 50,000 samples, drawn as about two per pixel
    assert r["newest"] == [50000, 7, 7], r
    assert r["zoomed"] == 301, r
    assert r["afterReset"] < 2000, r


SEGMENTS_CHECK = """async () => {
  const { createChart, PALETTE } = await import('/js/lib/chart.js');
  const frames = () => new Promise((res) => {
    requestAnimationFrame(() => requestAnimationFrame(res));
  });
  const f = (i) => [Math.sin(i / 50), 0.5 * Math.cos(i / 70)];
  const x = Array.from({ length: 5000 }, (_, i) => i);
  // The same series and live points on two charts: drawn on top, and redrawn whole each time.
  const run = async (incremental) => {
    const box = document.createElement('div');
    box.style.width = '600px';
    document.body.append(box);
    const series = [{ label: 'a' }, { label: 'b' }];
    const c = createChart(box, { series, smoothing: 0, incremental });
    await frames();  // the chart has its final width
    c.setData(x, [x.map((i) => f(i)[0]), x.map((i) => f(i)[1])]);
    const start = c.redraws;
    for (let i = 5000; i < 5060; i++) { c.append(i, f(i)); c.flush(); }
    const end = c.redraws;
    const u = c.uplot;
    const { left, top, width, height } = u.bbox;
    return {
      u, left, width, height,
      full: end.full - start.full, segments: end.segments - start.segments,
      pixels: u.ctx.getImageData(left, top, width, height).data,
      xMax: u.scales.x.max, points: u.data[0].length,
    };
  };
  const onTop = await run(true);
  const whole = await run(false);
  let differ = 0, plotted = 0;
  const a = onTop.pixels, b = whole.pixels;
  for (let k = 0; k < b.length; k += 4) {
    const d = Math.abs(b[k] - a[k]) + Math.abs(b[k + 1] - a[k + 1]) + Math.abs(b[k + 2] - a[k + 2]);
    if (d > 96) differ += 1;
    if (b[k + 3] > 0) plotted += 1;
  }
  // The newest point's pixel column holds series a's colour.
  const u = onTop.u, width = onTop.width;
  const col = Math.round(u.valToPos(5059, 'x', true) - onTop.left);
  const [r0, g0, b0] = [1, 3, 5].map((o) => parseInt(PALETTE[0].slice(o, o + 2), 16));
  let newestDrawn = false;
  for (let row = 0; row < onTop.height; row++) {
    for (let dc = -2; dc <= 0; dc++) {
      const k = 4 * (row * width + col + dc);
      const d = Math.abs(a[k] - r0) + Math.abs(a[k + 1] - g0) + Math.abs(a[k + 2] - b0);
      if (d < 60 && a[k + 3] > 200) newestDrawn = true;
    }
  }
  return {
    full: onTop.full, segments: onTop.segments,
    wholeFull: whole.full, wholeSegments: whole.segments,
    differ, plotted, area: width * onTop.height, newestDrawn,
    xMax: onTop.xMax, xMaxWhole: whole.xMax, points: [onTop.points, whole.points],
    newest: [u.data[0].at(-1), u.data[1].at(-1)], last: f(5059)[0],
  };
}"""


def test_live_points_drawn_on_top_match_a_full_redraw(signed_in_page: Any) -> None:
    page = signed_in_page
    page.goto("/bench-chart?skip=1")
    r = page.evaluate(SEGMENTS_CHECK)
    # The first live point grows the x scale with headroom (one full redraw); the rest fit it
    # and are drawn as segments on top.
    assert r["full"] == 1 and r["segments"] == 59, r
    assert r["wholeFull"] == 60 and r["wholeSegments"] == 0, r
    assert r["xMax"] == r["xMaxWhole"] > 5059 and r["points"][0] == r["points"][1], r
    assert r["newestDrawn"], r
    assert r["newest"] == [5059, r["last"]], r
    # Pixel for pixel as a full redraw, but for anti-aliasing where segments join.
    assert r["plotted"] > 1000 and r["differ"] < 0.002 * r["area"], r
