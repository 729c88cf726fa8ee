// The scene graph without the graph library (a build without the npm bundle): rooms,
// groups and objects as nested boxes in a flow layout, other edges as arcs over them.
// Same interface as the cytoscape renderer in graph.js: render, edges, matches, pick.

import { clear, svg } from '../dom.js';
import { nesting } from './graph.js';

const KIND_RANK = { object: 0, group: 1, room: 2 };
const PILL_H = 28;
const HEAD_H = 22;
const PAD = 10;
const GAP = 14;
const LANE = 24;

let measureCtx = null;
function textWidth(s) {
  if (!measureCtx) {
    measureCtx = document.createElement('canvas').getContext('2d');
    if (measureCtx) measureCtx.font = '12px system-ui, sans-serif';
  }
  return measureCtx ? measureCtx.measureText(s).width : s.length * 7;
}

function truncate(s, maxW) {
  if (textWidth(s) <= maxW) return s;
  let t = s;
  while (t.length > 1 && textWidth(`${t}…`) > maxW) t = t.slice(0, -1);
  return `${t}…`;
}

// Boxes left to right, wrapping at maxW, with a lane above each row for edge arcs.
function flow(boxes, maxW) {
  let x = 0;
  let y = LANE;
  let rowH = 0;
  let w = 0;
  for (const b of boxes) {
    if (x > 0 && x + b.w > maxW) {
      x = 0;
      y += rowH + GAP + LANE;
      rowH = 0;
    }
    b.x = x;
    b.y = y;
    x += b.w + GAP;
    rowH = Math.max(rowH, b.h);
    w = Math.max(w, x - GAP);
  }
  return { w, h: boxes.length ? y + rowH : 0 };
}

function measure(node, children, maxW) {
  const kids = (children.get(node.id) || []).map((c) => measure(c, children, maxW - 2 * PAD));
  const labelW = Math.min(textWidth(node.label || node.id), Math.max(40, maxW - 2 * PAD));
  if (kids.length === 0) return { node, kids, w: Math.min(maxW, Math.max(56, labelW + 24)), h: PILL_H };
  const inner = flow(kids, maxW - 2 * PAD);
  return { node, kids, w: Math.max(inner.w, labelW) + 2 * PAD, h: HEAD_H + inner.h + PAD };
}

export function createSimpleRenderer(box, on) {
  const root = svg('svg', { class: 'graph-svg', role: 'group', 'aria-label': 'scene graph' });
  box.append(root);
  let edgeEls = new Map(); // edge index -> <g>
  let width = 0;

  function render(graph) {
    clear(root);
    edgeEls = new Map();
    const { byId, parent, nested } = nesting(graph);
    const nodes = [...byId.values()];
    const children = new Map();
    for (const n of nodes) {
      const p = parent.get(n.id);
      if (p) {
        if (!children.has(p)) children.set(p, []);
        children.get(p).push(n);
      }
    }
    const rankOrder = (a, b) => (KIND_RANK[b.kind] ?? 0) - (KIND_RANK[a.kind] ?? 0);
    const roots = nodes.filter((n) => !parent.has(n.id)).sort(rankOrder);
    width = Math.max(260, Math.floor(box.clientWidth || 600));
    const margin = 8;
    const boxes = roots.map((n) => measure(n, children, width - 2 * margin));
    const top = flow(boxes, width - 2 * margin);
    const height = Math.max(60, top.h + 2 * margin);
    root.setAttribute('viewBox', `0 0 ${width} ${height}`);
    root.setAttribute('width', String(width));
    root.setAttribute('height', String(height));
    const nodeLayer = svg('g', { class: 'nodes' });
    const edgeLayer = svg('g', { class: 'edges' });
    root.append(nodeLayer, edgeLayer);
    const anchors = new Map();
    const place = (b, ox, oy) => {
      const x = ox + b.x;
      const y = oy + b.y;
      const n = b.node;
      const container = b.kids.length > 0;
      const g = svg('g', { class: `gnode kind-${n.kind}${container ? ' container' : ''}`, 'data-node-id': n.id, tabindex: 0, role: 'button', 'aria-label': `${n.kind} ${n.label}` });
      g.append(svg('title', { text: `${n.kind} ${n.label}` }));
      if (container) {
        g.append(svg('rect', { class: 'gbox', x, y, width: b.w, height: b.h, rx: 8 }));
        g.append(svg('text', { class: 'glabel head', x: x + PAD, y: y + 15, text: truncate(`${n.label}`, b.w - 2 * PAD) }));
      } else {
        g.append(svg('rect', { class: 'gbox', x, y, width: b.w, height: b.h, rx: b.h / 2 }));
        g.append(svg('text', { class: 'glabel', x: x + b.w / 2, y: y + b.h / 2 + 4, 'text-anchor': 'middle', text: truncate(n.label || n.id, b.w - 16) }));
      }
      anchors.set(n.id, [x + b.w / 2, y]);
      g.addEventListener('click', () => on.select(n.id));
      g.addEventListener('keydown', (ev) => {
        if (ev.key === 'Enter' || ev.key === ' ') {
          ev.preventDefault();
          on.select(n.id);
        }
      });
      nodeLayer.append(g);
      for (const k of b.kids) place(k, x + PAD, y + HEAD_H);
    };
    for (const b of boxes) place(b, margin, margin);
    const pairCount = new Map();
    (graph.edges || []).forEach((e, i) => {
      if (nested.has(i)) return;
      const a = anchors.get(e?.source);
      const b = anchors.get(e?.target);
      if (!a || !b || e.source === e.target) return;
      const key = [e.source, e.target].sort().join('\u0000');
      const k = pairCount.get(key) || 0;
      pairCount.set(key, k + 1);
      const lift = 2 * (LANE - 4) + Math.min(24, 0.05 * Math.abs(b[0] - a[0])) + 12 * k;
      const cx = (a[0] + b[0]) / 2;
      const cy = Math.min(a[1], b[1]) - lift;
      const text = `${byId.get(e.source)?.label} ${e.relation} ${byId.get(e.target)?.label} (${e.provenance}, ${e.range} range)`;
      const g = svg('g', { class: `gedge hidden range-${e.range === 'long' ? 'long' : 'short'} prov-${e.provenance}` });
      g.append(svg('path', { d: `M${a[0]},${a[1]} Q${cx},${cy} ${b[0]},${b[1]}` }));
      const lx = 0.25 * a[0] + 0.5 * cx + 0.25 * b[0];
      const ly = 0.25 * a[1] + 0.5 * cy + 0.25 * b[1];
      g.append(svg('text', { class: 'elabel', x: lx, y: ly + 4, 'text-anchor': 'middle', text: e.relation || '' }));
      g.append(svg('title', { text }));
      g.addEventListener('mouseenter', () => on.hover(text));
      g.addEventListener('mouseleave', () => on.hover(null));
      edgeLayer.append(g);
      edgeEls.set(i, g);
    });
  }

  let lastGraph = null;
  return {
    render(graph) {
      lastGraph = graph;
      render(graph);
    },
    edges(visible) {
      let shown = 0;
      for (const [i, g] of edgeEls) {
        const v = visible(i);
        if (v) shown += 1;
        g.classList.toggle('hidden', !v);
      }
      return shown;
    },
    explained(ids) {
      for (const g of root.querySelectorAll('.gnode')) g.classList.toggle('explained', ids.has(g.dataset.nodeId));
    },
    matches(ids) {
      for (const g of root.querySelectorAll('.gnode')) {
        g.classList.toggle('match', !!ids && ids.has(g.dataset.nodeId));
        g.classList.toggle('faded', !!ids && ids.size > 0 && !ids.has(g.dataset.nodeId) && !g.classList.contains('container'));
      }
    },
    pick(id, focus) {
      for (const g of root.querySelectorAll('.gnode')) g.classList.toggle('selected', g.dataset.nodeId === id);
      if (focus && id) root.querySelector(`[data-node-id="${CSS.escape(id)}"]`)?.scrollIntoView({ block: 'nearest' });
    },
    resize() {
      if (lastGraph && Math.abs(Math.floor(box.clientWidth || 0) - width) > 8) render(lastGraph);
    },
    destroy() {
      root.remove();
    },
  };
}
