// Min/max decimation of aligned series for drawing: a chart never draws more than about two
// points per pixel column, so a redraw costs the chart's width, not the length of its series.
//
//   import { Decimator } from "/js/lib/decimate.js";
//   const d = new Decimator();
//   d.rebuild(x, ys, 0, x.length, widthPx);   // ys: one array per series (null: a gap)
//   x.push(...); ys[i].push(...); d.extend(x, ys, widthPx);   // live points: only the tail
//   d.x, d.ys                                 // what to hand to uPlot
//   d.changedFrom                             // first output index the last call changed
//                                             // (0 after a rebuild: everything)
//
// Raw samples are grouped into buckets of `size` consecutive indices (size = samples per
// pixel). A bucket of one sample is drawn as it is; a bucket of several is drawn as two
// points, at its first and last x: its minimum and its maximum, in the order they occur. At
// under one pixel per bucket the line's envelope is the same as with every sample drawn
// (uPlot does the same per pixel column while it draws, but only after walking every point).

export class Decimator {
  constructor() {
    this.x = [];
    this.ys = [];
    this.size = 1;      // raw samples per bucket
    this.from = 0;      // raw index of the first bucket's first sample
    this.to = 0;        // raw index after the last sample taken
    this.open = true;   // the range runs to the end of the data (live points extend it)
    this.tail = 0;      // output points of the last bucket (1 or 2)
    this.changedFrom = 0;  // output points before this index are as the last call left them
    this.rebuilt = true;   // the last call regrouped everything (a chart must redraw it all)
  }

  /** Decimates raw indices [from, to) for a chart `widthPx` wide. */
  rebuild(x, ys, from, to, widthPx) {
    const n = Math.max(0, to - from);
    const px = Math.max(1, Math.floor(widthPx));
    const size = Math.ceil(n / px);
    // Two samples per bucket would be drawn as two points anyway: no saving, so none.
    this.size = size <= 2 ? 1 : size;
    this.from = from;
    this.to = from;
    this.open = to >= x.length;
    this.x = [];
    this.ys = ys.map(() => []);
    this.tail = 0;
    this._take(x, ys, to);
    this.changedFrom = 0;
    this.rebuilt = true;
  }

  /** Takes the raw samples appended since the last call (an open range only). */
  extend(x, ys, widthPx) {
    this.changedFrom = this.x.length;
    this.rebuilt = false;
    if (!this.open || x.length <= this.to) return;
    // Twice as many buckets as pixels: regroup, so the drawing cost stays bounded (a regroup
    // halves the buckets, so it comes once per doubling of the data).
    if ((x.length - this.from) / this.size > 2 * Math.max(1, widthPx)) {
      this.rebuild(x, ys, this.from, x.length, widthPx);
      return;
    }
    this._take(x, ys, x.length);
  }

  _take(x, ys, to) {
    const size = this.size;
    if (size === 1) {
      for (let i = this.to; i < to; i++) {
        this.x.push(x[i]);
        for (let s = 0; s < ys.length; s++) this.ys[s].push(ys[s][i] ?? null);
      }
      this.to = to;
      this.tail = 1;
      return;
    }
    // The last bucket may be partial: drop its points and redo it with the new samples.
    let start = this.from + Math.floor((this.to - this.from) / size) * size;
    if (start < this.to && this.tail) {
      this.x.length -= this.tail;
      for (const out of this.ys) out.length -= this.tail;
      this.changedFrom = Math.min(this.changedFrom, this.x.length);
    } else {
      start = this.to;
    }
    for (let b = start; b < to; b += size) this._bucket(x, ys, b, Math.min(to, b + size));
    this.to = to;
  }

  _bucket(x, ys, a, b) {
    if (b - a === 1) {
      this.x.push(x[a]);
      for (let s = 0; s < ys.length; s++) this.ys[s].push(ys[s][a] ?? null);
      this.tail = 1;
      return;
    }
    this.x.push(x[a], x[b - 1]);
    for (let s = 0; s < ys.length; s++) {
      const y = ys[s];
      let lo = Infinity, hi = -Infinity, iLo = -1, iHi = -1;
      for (let i = a; i < b; i++) {
        const v = y[i];
        if (v === null || v === undefined || !Number.isFinite(v)) continue;
        if (v < lo) { lo = v; iLo = i; }
        if (v > hi) { hi = v; iHi = i; }
      }
      const out = this.ys[s];
      if (iLo < 0) out.push(null, null);
      else if (iLo <= iHi) out.push(lo, hi);
      else out.push(hi, lo);
    }
    this.tail = 2;
  }
}
