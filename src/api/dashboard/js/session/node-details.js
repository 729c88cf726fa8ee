// The details of the node selected in the scene graph: kind, confidence, observations,
// label histogram, position, box and its edges, from the graph as shown.

import { $, DASH, clear, el, facts, fmt, fmtCount, fmtPoint, isNum } from '../dom.js';

export function renderNodeDetails(graph, nodeId) {
  const box = $('#node-details');
  if (!nodeId) return;
  clear(box);
  const nodes = graph?.nodes || [];
  const n = nodes.find((x) => x.id === nodeId);
  if (!n) {
    delete box.dataset.nodeId;
    box.append(el('p', { class: 'muted', text: `Node ${nodeId} is not in the graph shown (version ${graph?.version ?? DASH}).` }));
    return;
  }
  const min = n.bbox?.min;
  const max = n.bbox?.max;
  const size = Array.isArray(min) && Array.isArray(max) ? max.map((v, i) => v - min[i]) : null;
  box.dataset.nodeId = n.id;
  box.append(el('h3', { class: 'node-label', text: n.label }));
  const dl = el('dl', { class: 'facts' });
  facts(dl, [
    ['id', n.id, 'id'],
    ['kind', n.kind, 'kind'],
    ['confidence', fmt(n.confidence), 'confidence'],
    ['observations', fmtCount(n.observations), 'observations'],
    ['position', fmtPoint(n.position), 'position'],
    ['bbox size', size && size.every(isNum) ? `${size.map((v) => v.toFixed(2)).join(' × ')} m` : DASH, 'bbox_size'],
  ]);
  box.append(dl);
  const hist = Array.isArray(n.label_histogram) ? n.label_histogram.filter((l) => l && isNum(l.count)) : [];
  if (hist.length) {
    const total = hist.reduce((a, l) => a + l.count, 0);
    const list = el('ul', { class: 'histogram', 'aria-label': 'label histogram' });
    for (const l of hist) {
      const bar = el('span', { class: 'hist-bar' });
      bar.style.width = `${total > 0 ? (100 * l.count) / total : 0}%`;
      list.append(el('li', {}, el('span', { class: 'hist-label', text: `${l.label} ×${l.count}` }), el('span', { class: 'hist-track' }, bar)));
    }
    box.append(el('h4', { text: 'labels detected' }), list);
  }
  const edges = (graph?.edges || []).filter((e) => e && (e.source === n.id || e.target === n.id));
  if (edges.length) {
    const label = (nid) => nodes.find((x) => x.id === nid)?.label ?? nid;
    const shown = edges.slice(0, 30);
    box.append(
      el('h4', { text: `edges (${edges.length})` }),
      el('ul', { class: 'edge-list' }, shown.map((e) => el('li', { text: `${label(e.source)} — ${e.relation} → ${label(e.target)} · ${e.kind}, ${e.range}, ${e.provenance}` }))),
      edges.length > shown.length ? el('p', { class: 'muted small', text: `and ${edges.length - shown.length} more` }) : null,
    );
  }
}
