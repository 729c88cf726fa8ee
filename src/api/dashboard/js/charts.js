// Live line charts for the fleet view: uPlot when the bundle is there
// (/assets/vendor/libs.js), plain SVG polylines otherwise. Each chart keeps the last
// MAX_POINTS samples; a null value is a gap. The chart's element carries `data-points`
// (non-null values plotted) and `data-max` (the largest), so a test can tell it is fed.

import * as libs from '/assets/vendor/libs.js';
import { clear, el, isNum, svg } from './dom.js';

const MAX_POINTS = 120;
const COLOURS = ['#2563eb', '#dc2626', '#16a34a', '#9333ea', '#ea580c', '#0891b2', '#4b5563', '#be185d'];

export const chartsLibrary = libs.available ? 'uplot' : 'svg';

// A chart in `box` (emptied) titled by the box's card; `unit` labels the y axis.
// `format(v)` writes a legend value (default: the number and the unit); `yMax` fixes the
// y axis to [0, yMax] (default: fitted to the data).
export function createChart(box, { unit, series, format, yMax }) {
  clear(box);
  box.classList.add('chart');
  const plot = el('div', { class: 'chart-plot' });
  const legend = el('ul', { class: 'chart-legend' });
  box.append(plot, legend);
  let names = [...series];
  let xs = [];
  let ys = names.map(() => []);
  let u = null;
  let width = 0;

  function renderLegend() {
    clear(legend);
    names.forEach((n, i) => {
      const last = ys[i][ys[i].length - 1];
      const sw = el('i', { class: 'sw' });
      sw.style.background = COLOURS[i % COLOURS.length];
      const text = !isNum(last) ? '—' : format ? format(last) : `${last.toFixed(last >= 100 ? 0 : 2)} ${unit}`;
      legend.append(el('li', {}, sw, `${n}: ${text}`));
    });
  }

  function makeUplot() {
    if (u) u.destroy();
    width = Math.max(200, plot.clientWidth || 320);
    u = new libs.uPlot(
      {
        width,
        height: 160,
        legend: { show: false },
        scales: { x: { time: true }, y: isNum(yMax) ? { range: [0, yMax] } : {} },
        axes: [{ stroke: '#475569' }, { stroke: '#475569', label: unit, size: 56 }],
        series: [{}, ...names.map((n, i) => ({ label: n, stroke: COLOURS[i % COLOURS.length], width: 2, spanGaps: false }))],
      },
      [xs, ...ys],
      plot,
    );
  }

  function drawSvg() {
    clear(plot);
    const w = Math.max(200, plot.clientWidth || 320);
    const h = 160;
    const all = ys.flat().filter(isNum);
    const hi = isNum(yMax) ? yMax : all.length ? Math.max(...all, 1e-9) : 1;
    const x0 = xs[0] ?? 0;
    const x1 = xs[xs.length - 1] ?? 1;
    const sx = (x) => (x1 > x0 ? ((x - x0) / (x1 - x0)) * (w - 50) + 45 : 45);
    const sy = (y) => h - 18 - (y / hi) * (h - 30);
    const root = svg('svg', { viewBox: `0 0 ${w} ${h}`, width: w, height: h, role: 'img', 'aria-label': `${names.join(', ')} in ${unit}` });
    root.append(svg('line', { x1: 45, y1: h - 18, x2: w - 5, y2: h - 18, class: 'axis' }));
    root.append(svg('text', { x: 2, y: 14, class: 'axis-label', text: `${hi.toPrecision(3)} ${unit}` }));
    root.append(svg('text', { x: 2, y: h - 20, class: 'axis-label', text: '0' }));
    ys.forEach((col, i) => {
      let pts = [];
      const flush = () => {
        if (pts.length > 1) root.append(svg('polyline', { points: pts.join(' '), fill: 'none', stroke: COLOURS[i % COLOURS.length], 'stroke-width': 2 }));
        else if (pts.length === 1) {
          const [x, y] = pts[0].split(',');
          root.append(svg('circle', { cx: x, cy: y, r: 2, fill: COLOURS[i % COLOURS.length] }));
        }
        pts = [];
      };
      col.forEach((y, j) => {
        if (isNum(y)) pts.push(`${sx(xs[j]).toFixed(1)},${sy(y).toFixed(1)}`);
        else flush();
      });
      flush();
    });
    plot.append(root);
  }

  function redraw() {
    const values = ys.flat().filter(isNum);
    box.dataset.points = String(values.length);
    box.dataset.max = String(values.length ? Math.max(...values) : 0);
    renderLegend();
    if (libs.available) {
      if (!u || Math.abs((plot.clientWidth || 0) - width) > 16) makeUplot();
      else u.setData([xs, ...ys]);
    } else {
      drawSvg();
    }
  }

  return {
    // Appends one sample per series at `tS` (Unix seconds).
    push(tS, values) {
      xs.push(tS);
      names.forEach((_, i) => ys[i].push(isNum(values[i]) ? values[i] : null));
      if (xs.length > MAX_POINTS) {
        xs = xs.slice(-MAX_POINTS);
        ys = ys.map((c) => c.slice(-MAX_POINTS));
      }
      redraw();
    },
    // Replaces the series names (e.g. new endpoints); keeps the columns of names kept.
    setSeries(next) {
      if (next.length === names.length && next.every((n, i) => n === names[i])) return;
      ys = next.map((n) => {
        const i = names.indexOf(n);
        return i >= 0 ? ys[i] : xs.map(() => null);
      });
      names = [...next];
      if (u) {
        u.destroy();
        u = null;
      }
      redraw();
    },
    destroy() {
      if (u) u.destroy();
      u = null;
    },
  };
}
