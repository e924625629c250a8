// Quality histogram on a 2D canvas, linked to the min-quality filter: bins below the threshold
// are greyed, clicking a bin sets the threshold to its lower edge.

import { css } from './palette.js';

export const BINS = 20;

export class Histogram {
  constructor(canvas, { onPick } = {}) {
    this.canvas = canvas;
    this.onPick = onPick ?? (() => {});
    this.values = [];
    this.lo = 0;
    this.hi = 1;
    this.threshold = -Infinity;
    this.palette = 'green-red';
    canvas.addEventListener('click', (e) => {
      if (this.values.length === 0) return;
      const r = canvas.getBoundingClientRect();
      const bin = Math.min(BINS - 1, Math.max(0, Math.floor(((e.clientX - r.left) / r.width) * BINS)));
      this.onPick(this.lo + (bin * (this.hi - this.lo)) / BINS, bin);
    });
  }

  /** Counts per bin of the current values. */
  counts() {
    const c = new Array(BINS).fill(0);
    const span = this.hi - this.lo;
    for (const v of this.values) {
      const b = span > 0 ? Math.floor(((v - this.lo) / span) * BINS) : BINS - 1;
      c[Math.min(BINS - 1, Math.max(0, b))] += 1;
    }
    return c;
  }

  set(values, lo, hi, palette) {
    Object.assign(this, { values, lo, hi, palette });
    this.draw();
  }

  setThreshold(t) {
    this.threshold = t;
    this.draw();
  }

  draw() {
    const cv = this.canvas;
    const dpr = window.devicePixelRatio || 1;
    const w = cv.clientWidth || 240;
    const h = cv.clientHeight || 64;
    cv.width = Math.round(w * dpr);
    cv.height = Math.round(h * dpr);
    const ctx = cv.getContext('2d');
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    if (this.values.length === 0) return;
    const counts = this.counts();
    const max = Math.max(...counts, 1);
    const bw = w / BINS;
    const span = this.hi - this.lo;
    for (let i = 0; i < BINS; i++) {
      const upper = this.lo + ((i + 1) * span) / BINS;
      const bh = (counts[i] / max) * (h - 4);
      const below = span > 0 ? upper <= this.threshold + 1e-15 : false;
      ctx.fillStyle = below ? '#3a4048' : css(this.palette, (i + 0.5) / BINS);
      ctx.fillRect(i * bw + 1, h - bh, bw - 2, bh);
    }
    if (Number.isFinite(this.threshold) && span > 0) {
      const x = ((this.threshold - this.lo) / span) * w;
      ctx.fillStyle = 'rgba(20, 24, 28, 0.55)';
      ctx.fillRect(0, 0, Math.max(0, x), h);
      ctx.strokeStyle = '#ffffff';
      ctx.beginPath();
      ctx.moveTo(x, 0);
      ctx.lineTo(x, h);
      ctx.stroke();
    }
  }
}
