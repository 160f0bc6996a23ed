// The insertion's plots, as in the paper's figures: TCP position (mm, relative to the first
// sample), force (N) and torque (N·m) against time, the controller's phases shaded. Samples are
// job.trace's ({"t","phase","p","q","p_cmd","wrench","force_world"}, docs/protocol.md). Drag to
// zoom on time (all three follow), double-click to zoom out. Exports PNG and CSV (the CSV has the
// columns of compliance/trace.hpp's export).
import uPlot from 'uplot';

const PHASE_COLOURS = {
  linear: 'rgba(70, 130, 180, 0.15)',
  spiral: 'rgba(255, 165, 0, 0.18)',
  impedance: 'rgba(60, 179, 113, 0.18)',
  retract: 'rgba(220, 20, 60, 0.15)',
};
const MAX_SAMPLES = 100000;  // 13 minutes at 125 Hz; a longer trace keeps its first samples (full)
const CSV_COLUMNS = ['t', 'phase', 'p_x', 'p_y', 'p_z', 'q_x', 'q_y', 'q_z', 'q_w', 'p_cmd_x', 'p_cmd_y', 'p_cmd_z',
  'wrench_fx', 'wrench_fy', 'wrench_fz', 'wrench_mx', 'wrench_my', 'wrench_mz',
  'force_world_x', 'force_world_y', 'force_world_z'];

function shadePhases(u, spans) {
  const { ctx, bbox } = u;
  ctx.save();
  for (const span of spans) {
    const colour = PHASE_COLOURS[span.phase];
    if (!colour) continue;
    const x0 = Math.max(bbox.left, u.valToPos(span.t0, 'x', true));
    const x1 = Math.min(bbox.left + bbox.width, u.valToPos(span.t1, 'x', true));
    if (x1 <= x0) continue;
    ctx.fillStyle = colour;
    ctx.fillRect(x0, bbox.top, x1 - x0, bbox.height);
  }
  ctx.restore();
}

export class TracePlots {
  constructor(container, width) {
    this.container = container;
    this.samples = [];
    this.spans = [];
    this.columns = { t: [], px: [], py: [], pz: [], fx: [], fy: [], fz: [], mx: [], my: [], mz: [] };
    this.origin = null;
    this.dirty = false;
    this.jobId = null;
    this.zoomed = false;  // a time range chosen by dragging: live redraws keep it
    const make = (title, unit, series) => {
      const el = document.createElement('div');
      container.appendChild(el);
      el.addEventListener('dblclick', () => {
        this.zoomed = false;  // uPlot zooms out on a double click
      });
      return new uPlot({
        title,
        width,
        height: 150,
        scales: { x: { time: false } },
        cursor: { sync: { key: 'trace' } },
        axes: [{ label: 't (s)' }, { label: unit, size: 55 }],
        series: [{ label: 't' }, ...series.map(([label, stroke]) => ({ label, stroke, width: 1 }))],
        hooks: {
          drawClear: [(u) => shadePhases(u, this.spans)],
          setSelect: [(u) => this.zoomAll(u)],
        },
      }, [[], ...series.map(() => [])], el);
    };
    this.position = make('TCP position', 'mm', [['x', '#c0392b'], ['y', '#27ae60'], ['z', '#2c3e50']]);
    this.force = make('Force', 'N', [['Fx', '#c0392b'], ['Fy', '#27ae60'], ['Fz', '#2c3e50']]);
    this.torque = make('Torque', 'N·m', [['Mx', '#c0392b'], ['My', '#27ae60'], ['Mz', '#2c3e50']]);
    this.plots = [this.position, this.force, this.torque];
  }

  zoomAll(source) {
    if (source.select.width < 2) return;
    const min = source.posToVal(source.select.left, 'x');
    const max = source.posToVal(source.select.left + source.select.width, 'x');
    this.zoomed = true;
    for (const u of this.plots) u.setScale('x', { min, max });
  }

  reset(jobId) {
    this.jobId = jobId;
    this.samples = [];
    this.spans = [];
    for (const key of Object.keys(this.columns)) this.columns[key] = [];
    this.origin = null;
    this.zoomed = false;
    this.dirty = true;
    this.redraw();
  }

  get full() {
    return this.samples.length >= MAX_SAMPLES;
  }

  get sampleCount() {
    return this.samples.length;
  }

  append(samples) {
    for (const s of samples) {
      if (this.samples.length >= MAX_SAMPLES) break;
      this.samples.push(s);
      if (!this.origin) this.origin = s.p;
      const c = this.columns;
      c.t.push(s.t);
      c.px.push((s.p[0] - this.origin[0]) * 1000);
      c.py.push((s.p[1] - this.origin[1]) * 1000);
      c.pz.push((s.p[2] - this.origin[2]) * 1000);
      c.fx.push(s.wrench[0]);
      c.fy.push(s.wrench[1]);
      c.fz.push(s.wrench[2]);
      c.mx.push(s.wrench[3]);
      c.my.push(s.wrench[4]);
      c.mz.push(s.wrench[5]);
      const last = this.spans[this.spans.length - 1];
      if (last && last.phase === s.phase) last.t1 = s.t;
      else this.spans.push({ phase: s.phase, t0: last ? last.t1 : s.t, t1: s.t });
    }
    this.dirty = this.dirty || samples.length > 0;
  }

  // Draws what arrived since the last call; the caller paces it (at most every 100 ms).
  redraw() {
    if (!this.dirty) return;
    this.dirty = false;
    const c = this.columns;
    const rescale = !this.zoomed;  // setData would otherwise undo the zoom at every redraw
    this.position.setData([c.t, c.px, c.py, c.pz], rescale);
    this.force.setData([c.t, c.fx, c.fy, c.fz], rescale);
    this.torque.setData([c.t, c.mx, c.my, c.mz], rescale);
    if (!rescale) for (const u of this.plots) u.redraw();
  }

  phases() {
    return this.spans.map((s) => s.phase);
  }

  csv() {
    const rows = [CSV_COLUMNS.join(',')];
    for (const s of this.samples) {
      rows.push([s.t, s.phase, ...s.p, ...s.q, ...s.p_cmd, ...s.wrench, ...s.force_world].join(','));
    }
    return rows.join('\n') + '\n';
  }

  png() {
    const canvases = this.plots.map((u) => u.ctx.canvas);
    const out = document.createElement('canvas');
    out.width = Math.max(...canvases.map((c) => c.width));
    out.height = canvases.reduce((h, c) => h + c.height, 0);
    const ctx = out.getContext('2d');
    ctx.fillStyle = '#ffffff';
    ctx.fillRect(0, 0, out.width, out.height);
    let y = 0;
    for (const c of canvases) {
      ctx.drawImage(c, 0, y);
      y += c.height;
    }
    return out.toDataURL('image/png');
  }
}
