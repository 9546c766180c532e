"""The chart's min/max decimation (web/js/lib/decimate.js) in Chromium: what is drawn keeps
every bucket's extremes, live points give the same view as a rebuild, and a long series is
drawn with about two points per pixel column."""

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
    assert r["points"] <= 2 * 500 + 2 and r["livePoints"] <= 4 * 2 * 500 + 2, r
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
