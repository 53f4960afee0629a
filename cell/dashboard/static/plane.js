// A drawing of a plan on the work plane, to scale (mm, plane frame, y up): the contours, the free
// travel between them, the part already drawn, the tool's trail ([x, y, height] mm) and marker.
"use strict";

class PlaneView {
  constructor(canvas) {
    this.canvas = canvas;
    this.plan = null;
    this.trail = [];
    this.tool = null;
    this.drawnUpTo = -1; // contours before this position of the drawing order are drawn
  }

  setPlan(plan) {
    this.plan = plan;
    const xs = [], ys = [];
    for (const c of plan.contours) for (const [x, y] of c.points) { xs.push(x); ys.push(y); }
    if (plan.start) { xs.push(plan.start[0]); ys.push(plan.start[1]); }
    const margin = 5;
    this.box = { x0: Math.min(...xs) - margin, x1: Math.max(...xs) + margin, y0: Math.min(...ys) - margin, y1: Math.max(...ys) + margin };
    this.position = new Map(plan.order.map((contour, k) => [contour, k]));
    this.draw();
  }

  // Pixel coordinates of plane point (x, y) mm.
  px(x, y) {
    const b = this.box, w = this.canvas.width, h = this.canvas.height;
    const s = Math.min((w - 20) / (b.x1 - b.x0), (h - 30) / (b.y1 - b.y0));
    this.scale = s;
    const ox = (w - s * (b.x1 - b.x0)) / 2, oy = (h - 10 - s * (b.y1 - b.y0)) / 2;
    return [ox + s * (x - b.x0), h - 10 - oy - s * (y - b.y0)];
  }

  polyline(ctx, points, closed) {
    ctx.beginPath();
    points.forEach(([x, y], i) => { const [u, v] = this.px(x, y); if (i) ctx.lineTo(u, v); else ctx.moveTo(u, v); });
    if (closed) ctx.closePath();
    ctx.stroke();
  }

  exitOf(k) {
    const c = this.plan.contours[this.plan.order[k]], entry = this.plan.entries[k];
    if (c.closed) return entry;
    const a = c.points[0], b = c.points[c.points.length - 1];
    const da = Math.hypot(a[0] - entry[0], a[1] - entry[1]), db = Math.hypot(b[0] - entry[0], b[1] - entry[1]);
    return da > db ? a : b;
  }

  draw() {
    const ctx = this.canvas.getContext("2d");
    ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    if (!this.plan) return;
    const plan = this.plan;
    ctx.lineWidth = 1;
    ctx.setLineDash([4, 4]);
    ctx.strokeStyle = "#c9a227";
    let from = plan.start;
    plan.order.forEach((_contour, k) => {
      if (from) this.polyline(ctx, [from, plan.entries[k]], false);
      from = this.exitOf(k);
    });
    ctx.setLineDash([]);
    plan.contours.forEach((c, i) => {
      const drawn = this.position.get(i) < this.drawnUpTo;
      ctx.strokeStyle = drawn ? "#1b1f24" : "#9db4cc";
      ctx.lineWidth = drawn ? 2 : 1;
      this.polyline(ctx, c.points, c.closed);
    });
    // the tool's sampled positions (robot/joints, 10 Hz) where it was down on the plane (within
    // 1 mm of the drawing height): dots, since straight lines between samples would cut corners
    ctx.fillStyle = "#e03a3a";
    for (const [x, y, h] of this.trail) {
      if (Math.abs(h - (plan.draw_height_mm || 0)) >= 1.0) continue;
      const [u, v] = this.px(x, y);
      ctx.beginPath(); ctx.arc(u, v, 2, 0, 2 * Math.PI); ctx.fill();
    }
    if (this.tool) {
      const [u, v] = this.px(this.tool.x_mm, this.tool.y_mm);
      ctx.strokeStyle = "#e03a3a"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(u, v, 6, 0, 2 * Math.PI); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(u - 10, v); ctx.lineTo(u + 10, v); ctx.moveTo(u, v - 10); ctx.lineTo(u, v + 10); ctx.stroke();
    }
    this.scaleBar(ctx);
  }

  scaleBar(ctx) {
    this.px(0, 0);
    const target = 80 / this.scale;
    const mm = [1, 2, 5, 10, 20, 50, 100, 200, 500].find((m) => m >= target / 2) || 1000;
    const x = 10, y = this.canvas.height - 6, len = mm * this.scale;
    ctx.strokeStyle = "#333"; ctx.lineWidth = 2; ctx.setLineDash([]);
    ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + len, y); ctx.stroke();
    ctx.fillStyle = "#333"; ctx.font = "11px sans-serif"; ctx.fillText(mm + " mm", x + len + 6, y + 3);
  }
}
