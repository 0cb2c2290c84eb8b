// The SEA drawn from the simulated state: motor disk (pointer at q1), spring, link hub with its arm
// at q2, the reference as a ghost arm, an optional sponge/metal wall, and the push as an arrow.
// Angles are drawn as they are (0 = arm straight up, positive = clockwise).
import { COLORS, twinColor } from './plot-style.js';

export class SeaDrawing {
  constructor(canvas) {
    this.c = canvas;
    this.ctx = canvas.getContext('2d');
    this.rows = [];
  }

  /** Layout for `n` twins; returns nothing. Call when the number of twins changes or on resize. */
  layout(labels, colors = null) {
    this.colors = colors;
    const dpr = window.devicePixelRatio || 1;
    const w = this.c.clientWidth || 640;
    // Taller for two actuators, and on narrow screens.
    const ratio = (labels.length > 1 ? 0.56 : 0.42) * (w < 500 ? 1.25 : 1);
    const h = Math.round(w * ratio);
    this.c.style.aspectRatio = `${w} / ${h}`;
    this.c.width = Math.round(w * dpr);
    this.c.height = Math.round(h * dpr);
    this.ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    this.w = w;
    this.h = h;
    const n = labels.length;
    this.rows = labels.map((label, i) => {
      // the arm (and its tip circle) stays inside the row even pointing straight up
      const cy = (h * (i + 0.62)) / n;
      const scale = Math.min(1, 1.15 / n + 0.1);
      return {
        label,
        motor: { x: w * 0.16, y: cy },
        hub: { x: w * 0.58, y: cy },
        r: 26 * scale + 6,
        arm: h * (0.5 / n),
      };
    });
  }

  /** Arm tip of row `i` at angle `q`, canvas CSS pixels. */
  tip(i, q) {
    const r = this.rows[i];
    return { x: r.hub.x + r.arm * Math.sin(q), y: r.hub.y - r.arm * Math.cos(q) };
  }

  /** Angle of the pointer (CSS px) about the hub of row i. */
  angleAt(i, x, y) {
    const r = this.rows[i];
    return Math.atan2(x - r.hub.x, r.hub.y - y);
  }

  /** Row nearest to a point. */
  rowAt(y) {
    let best = 0,
      bd = Infinity;
    this.rows.forEach((r, i) => {
      const d = Math.abs(r.hub.y - r.arm / 2 - y);
      if (d < bd) {
        bd = d;
        best = i;
      }
    });
    return best;
  }

  /**
   * states: per row {q1, q2, r (reference angle or null), force, ext (N m), contact (cfg or null),
   * diverged}; push: {active, torque}.
   */
  draw(states, push) {
    const { ctx, w, h } = this;
    ctx.clearRect(0, 0, w, h);
    ctx.font = '12px system-ui, sans-serif';
    this.rows.forEach((row, i) => {
      const s = states[i];
      if (!s) return;
      const col = this.colors ? this.colors[i] : twinColor(row.label, i);
      const { motor, hub, r, arm } = row;
      // contact environment: angles >= position_rad are the sponge, >= wall_rad metal
      if (s.contact) {
        const c = s.contact;
        const a0 = -Math.PI / 2 + c.position_rad,
          a1 = -Math.PI / 2 + c.wall_rad,
          a2 = -Math.PI / 2 + Math.min(c.wall_rad + 0.5, Math.PI / 2);
        if (c.wall_rad > c.position_rad) {
          ctx.fillStyle = 'rgba(240, 196, 25, .35)';
          ctx.beginPath();
          ctx.moveTo(hub.x, hub.y);
          ctx.arc(hub.x, hub.y, arm * 1.08, a0, a1);
          ctx.closePath();
          ctx.fill();
        }
        ctx.fillStyle = 'rgba(120, 130, 145, .45)';
        ctx.beginPath();
        ctx.moveTo(hub.x, hub.y);
        ctx.arc(hub.x, hub.y, arm * 1.08, a1, a2);
        ctx.closePath();
        ctx.fill();
        ctx.strokeStyle = '#59606b';
        ctx.lineWidth = 2;
        ctx.beginPath();
        ctx.moveTo(hub.x, hub.y);
        ctx.lineTo(hub.x + arm * 1.08 * Math.cos(a1), hub.y + arm * 1.08 * Math.sin(a1));
        ctx.stroke();
        // name the environment where it is drawn
        ctx.fillStyle = '#59606b';
        ctx.font = '11px system-ui, sans-serif';
        const am = (a1 + a2) / 2;
        ctx.fillText(
          c.wall_rad > c.position_rad ? 'sponge, then wall' : 'wall',
          hub.x + arm * 1.1 * Math.cos(am) + 4,
          hub.y + arm * 1.1 * Math.sin(am),
        );
      }
      // spring between motor and hub: zigzag, stretched by the deflection, coloured by force
      const defl = s.q1 - s.q2;
      const x0 = motor.x + r,
        x1 = hub.x - r * 0.6;
      const coils = 9,
        amp = 7 + Math.max(-5, Math.min(5, -defl * 40));
      ctx.strokeStyle = `hsl(${Math.max(0, 200 - Math.min(200, Math.abs(s.force) * 2e4))}, 70%, 40%)`;
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(x0, motor.y);
      for (let k = 1; k < coils * 2; k++) {
        const x = x0 + ((x1 - x0) * k) / (coils * 2);
        ctx.lineTo(x, motor.y + (k % 2 ? -amp : amp));
      }
      ctx.lineTo(x1, hub.y);
      ctx.stroke();
      // motor
      ctx.fillStyle = '#e9edf3';
      ctx.strokeStyle = '#3b4452';
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.arc(motor.x, motor.y, r, 0, 2 * Math.PI);
      ctx.fill();
      ctx.stroke();
      ctx.strokeStyle = col;
      ctx.lineWidth = 3;
      ctx.beginPath();
      ctx.moveTo(motor.x, motor.y);
      ctx.lineTo(motor.x + r * 0.9 * Math.sin(s.q1), motor.y - r * 0.9 * Math.cos(s.q1));
      ctx.stroke();
      ctx.fillStyle = '#3b4452';
      ctx.fillText('motor q1', motor.x - r, motor.y + r + 14);
      // reference ghost arm
      if (s.r !== null && Number.isFinite(s.r)) {
        ctx.setLineDash([5, 4]);
        ctx.strokeStyle = '#777';
        ctx.lineWidth = 1.5;
        ctx.beginPath();
        ctx.moveTo(hub.x, hub.y);
        ctx.lineTo(hub.x + arm * Math.sin(s.r), hub.y - arm * Math.cos(s.r));
        ctx.stroke();
        ctx.setLineDash([]);
      }
      // link arm
      const t = this.tip(i, s.q2);
      ctx.strokeStyle = s.diverged ? '#b3261e' : col;
      ctx.lineWidth = 7;
      ctx.lineCap = 'round';
      ctx.beginPath();
      ctx.moveTo(hub.x, hub.y);
      ctx.lineTo(t.x, t.y);
      ctx.stroke();
      ctx.lineCap = 'butt';
      ctx.fillStyle = '#3b4452';
      ctx.beginPath();
      ctx.arc(hub.x, hub.y, r * 0.45, 0, 2 * Math.PI);
      ctx.fill();
      ctx.beginPath();
      ctx.arc(t.x, t.y, 7, 0, 2 * Math.PI);
      ctx.fillStyle = '#fff';
      ctx.fill();
      ctx.strokeStyle = col;
      ctx.lineWidth = 2;
      ctx.stroke();
      // external torque on the link (push, load) as an arrow at the tip, perpendicular to the arm
      if (Math.abs(s.ext) > 1e-6) {
        const len = Math.max(-90, Math.min(90, s.ext * 1.5e4));
        const ux = Math.cos(s.q2),
          uy = Math.sin(s.q2);
        const ax = t.x + ux * len,
          ay = t.y + uy * len;
        ctx.strokeStyle = COLORS.push;
        ctx.fillStyle = COLORS.push;
        ctx.lineWidth = 3;
        ctx.beginPath();
        ctx.moveTo(t.x, t.y);
        ctx.lineTo(ax, ay);
        ctx.stroke();
        const hx = Math.sign(len) * ux,
          hy = Math.sign(len) * uy;
        ctx.beginPath();
        ctx.moveTo(ax + hx * 8, ay + hy * 8);
        ctx.lineTo(ax - hy * 6, ay + hx * 6);
        ctx.lineTo(ax + hy * 6, ay - hx * 6);
        ctx.closePath();
        ctx.fill();
        ctx.fillText(`${(s.ext * 1e3).toFixed(2)} mN m`, ax + 10, ay - 6);
      }
      // labels
      ctx.fillStyle = col;
      ctx.font = 'bold 13px system-ui, sans-serif';
      ctx.fillText(row.label.toUpperCase() + (s.diverged ? ' – diverged' : ''), 8, hub.y - arm + 6);
      ctx.font = '12px system-ui, sans-serif';
      ctx.fillStyle = '#3b4452';
      ctx.fillText(`q2 ${s.q2.toFixed(3)} rad`, hub.x + 22, hub.y + 4);
      ctx.fillText(`spring ${(s.force * 1e3).toFixed(2)} mN m`, (x0 + x1) / 2 - 40, motor.y + 22);
    });
    // the push, top centre: clear of the twin labels (left), the motor labels and the wall (right)
    if (push && push.active) {
      ctx.fillStyle = COLORS.push;
      ctx.font = 'bold 12px system-ui, sans-serif';
      ctx.fillText(`pushing ${(push.torque * 1e3).toFixed(2)} mN m`, w * 0.24, 14);
    }
  }
}
