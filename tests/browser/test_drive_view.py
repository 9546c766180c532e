"""The chase view's cheap mode (web/js/lib/road3d.js, `flatUnlit`, used by the drive page):
the ground and road drawn unlit in their lit colours, and the road merged into one mesh per
piece, give the same pixels as the lit scene with fewer draw calls."""

from __future__ import annotations

from typing import Any

COMPARE = """async () => {
  const { createRoad3D } = await import('/js/lib/road3d.js');
  const res = await fetch('/api/tracks/paper/geometry?layout=paper17');
  const geo = await res.json();
  const shot = (flatUnlit) => {
    const c = document.createElement('canvas');
    c.style.width = '640px';
    c.style.height = '280px';
    document.body.append(c);
    const v = createRoad3D(c, geo, { flatUnlit, preserveDrawingBuffer: true, maxPixelRatio: 1 });
    const k = 500;  // a pose on the road, looking along it
    const [x, y] = geo.centerline[k];
    v.setPose({ x, y, heading_rad: geo.headings_rad[k], speed_kmh: 50 });
    v.render();
    const calls = v.renderer.info.render.calls;
    const gl = v.renderer.getContext();
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    const px = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    v.dispose();
    c.remove();
    return { px, calls, w, h };
  };
  const lit = shot(false), flat = shot(true);
  let differ = 0, road = 0;
  for (let i = 0; i < lit.px.length; i += 4) {
    const d = Math.abs(lit.px[i] - flat.px[i]) + Math.abs(lit.px[i + 1] - flat.px[i + 1])
      + Math.abs(lit.px[i + 2] - flat.px[i + 2]);
    if (d > 6) differ += 1;
    // The road's grey (about 0x4a4d52 lit): the scene is not just sky.
    if (Math.abs(lit.px[i] - lit.px[i + 2]) < 12 && lit.px[i] < 140 && lit.px[i] > 40) road += 1;
  }
  return { differ, road, pixels: lit.w * lit.h, callsLit: lit.calls, callsFlat: flat.calls };
}"""


def test_flat_unlit_view_draws_the_same_pixels_with_fewer_calls(signed_in_page: Any) -> None:
    page = signed_in_page
    page.goto("/drive")  # a page with three.js in its import map
    page.wait_for_selector("body[data-ready=true]")
    r = page.evaluate(COMPARE)
    assert r["road"] > 0.05 * r["pixels"], r  # the road is in the picture
    assert r["differ"] <= 0.001 * r["pixels"], r
    assert r["callsFlat"] < r["callsLit"] / 2, r
