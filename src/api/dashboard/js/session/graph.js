// The scene graph card: rooms holding groups holding objects (compound nodes laid out by
// cytoscape.js with fcose when the bundle is there, the simple SVG drawing of
// graph-simple.js otherwise), the graph as it was at the selected step, and the controls
// that keep it legible: edges hidden except the current explanation's subgraphs, toggles
// per relation type and per provenance, hover for the relation, and a search by label.
//
// #graph-view carries what is shown: data-renderer, data-version, data-nodes,
// data-edges, data-visible-edges, data-matches and (cytoscape) data-layout-ms.

import * as libs from '/assets/vendor/libs.js';
import { getGraph } from '../api.js';
import { $, DASH, clear, el, notice, throttled } from '../dom.js';
import { renderNodeDetails } from './node-details.js';
import { createSimpleRenderer } from './graph-simple.js';

const MIN_INTERVAL_MS = 1000;
const RETRY_MS = 3000;
const CACHE_VERSIONS = 24;
const MAX_RESULTS = 20;
const MAX_FIT_ZOOM = 1.25;
const KIND_RANK = { object: 0, group: 1, room: 2 };
const PROVENANCES = ['llm', 'vlm', 'geometry', 'rule'];
const KIND_COLOUR = { room: '#e2e8f0', group: '#dbeafe', object: '#fde68a' };
const PROV_COLOUR = { llm: '#7c3aed', vlm: '#db2777', geometry: '#0f766e', rule: '#b45309' };

// Containment from affiliation edges: the lower-ranked end sits inside the other.
export function nesting(graph) {
  const byId = new Map((graph?.nodes || []).map((n) => [n.id, n]));
  const parent = new Map();
  const nested = new Set();
  (graph?.edges || []).forEach((e, i) => {
    if (e?.kind !== 'affiliation') return;
    const a = byId.get(e.source);
    const b = byId.get(e.target);
    if (!a || !b) return;
    const ra = KIND_RANK[a.kind] ?? 0;
    const rb = KIND_RANK[b.kind] ?? 0;
    if (ra === rb) return;
    const [child, par] = ra < rb ? [a, b] : [b, a];
    if (!parent.has(child.id)) parent.set(child.id, par.id);
    if (parent.get(child.id) === par.id) nested.add(i);
  });
  return { byId, parent, nested };
}

const CY_STYLE = [
  { selector: 'node', style: { label: 'data(label)', 'font-size': 11, 'min-zoomed-font-size': 8, 'text-valign': 'center', 'text-halign': 'center', color: '#0f172a', 'background-color': KIND_COLOUR.object, 'border-width': 1, 'border-color': '#92400e', shape: 'round-rectangle', width: 'data(w)', height: 20, padding: 6, 'text-max-width': 120, 'text-wrap': 'ellipsis' } },
  { selector: ':parent', style: { 'text-valign': 'top', 'text-halign': 'center', 'font-weight': 'bold', 'font-size': 13, 'min-zoomed-font-size': 6, 'background-opacity': 0.55, padding: 12, shape: 'round-rectangle' } },
  { selector: 'node.kind-room', style: { 'background-color': KIND_COLOUR.room, 'border-color': '#334155', 'border-width': 2 } },
  { selector: 'node.kind-group', style: { 'background-color': KIND_COLOUR.group, 'border-color': '#1d4ed8', 'border-style': 'dashed' } },
  { selector: 'node.explained', style: { 'border-width': 3, 'border-color': '#7c3aed', 'border-style': 'solid' } },
  { selector: 'node.faded', style: { opacity: 0.25 } },
  { selector: 'node.match', style: { 'border-width': 3, 'border-color': '#c2410c', 'background-color': '#fed7aa' } },
  { selector: 'node.picked', style: { 'border-width': 4, 'border-color': '#dc2626', 'underlay-color': '#dc2626', 'underlay-opacity': 0.25, 'underlay-padding': 6 } },
  { selector: 'edge', style: { width: 1.5, 'curve-style': 'bezier', 'target-arrow-shape': 'triangle', 'arrow-scale': 0.7, 'line-color': '#64748b', 'target-arrow-color': '#64748b', opacity: 0.8 } },
  ...PROVENANCES.map((p) => ({ selector: `edge.prov-${p}`, style: { 'line-color': PROV_COLOUR[p], 'target-arrow-color': PROV_COLOUR[p] } })),
  { selector: 'edge.range-long', style: { 'line-style': 'dashed' } },
  { selector: 'edge.hidden', style: { display: 'none' } },
  { selector: 'edge.hover', style: { label: 'data(relation)', width: 3, 'font-size': 11, color: '#0f172a', 'text-background-color': '#ffffff', 'text-background-opacity': 0.9, 'text-background-padding': 2, 'z-index': 10 } },
];

// Cytoscape renderer: positions are kept across versions, so a new version moves little.
function createCyRenderer(box, on) {
  const cy = libs.cytoscape({ container: box, style: CY_STYLE, minZoom: 0.05, maxZoom: 4, boxSelectionEnabled: false, autoungrabify: false, selectionType: 'single' });
  // For tests and the browser console.
  box.sgnavCy = cy;
  cy.on('tap', 'node', (ev) => on.select(ev.target.id()));
  cy.on('mouseover', 'edge', (ev) => {
    ev.target.addClass('hover');
    on.hover(ev.target.data('text'));
  });
  cy.on('mouseout', 'edge', (ev) => {
    ev.target.removeClass('hover');
    on.hover(null);
  });
  cy.on('mouseover', 'node', (ev) => on.hover(`${ev.target.data('kind')} ${ev.target.data('label')}`));
  cy.on('mouseout', 'node', () => on.hover(null));

  return {
    render(graph) {
      const { byId, parent, nested } = nesting(graph);
      const old = new Map();
      cy.nodes().forEach((n) => {
        if (n.isChildless()) old.set(n.id(), { ...n.position() });
      });
      const elements = [];
      for (const n of byId.values()) {
        const label = n.label || n.id;
        elements.push({ group: 'nodes', data: { id: n.id, label, kind: n.kind, parent: parent.get(n.id), w: Math.min(120, 12 + 6.5 * label.length) }, classes: `kind-${n.kind}` });
      }
      (graph.edges || []).forEach((e, i) => {
        if (nested.has(i) || !byId.has(e?.source) || !byId.has(e?.target) || e.source === e.target) return;
        const text = `${byId.get(e.source).label} ${e.relation} ${byId.get(e.target).label} (${e.provenance}, ${e.range} range)`;
        elements.push({ group: 'edges', data: { id: `e${i}`, index: i, source: e.source, target: e.target, relation: e.relation, text }, classes: `prov-${e.provenance} range-${e.range} hidden` });
      });
      const started = performance.now();
      cy.batch(() => {
        cy.elements().remove();
        cy.add(elements);
        cy.nodes().forEach((n) => {
          const p = old.get(n.id());
          if (p) n.position(p);
        });
      });
      const kept = cy.nodes().filter((n) => n.isChildless() && old.has(n.id())).length;
      const leaves = cy.nodes().filter((n) => n.isChildless()).length;
      const incremental = leaves > 0 && kept / leaves > 0.8;
      // Laid out by the nesting alone: relation edges are hidden by default, and letting
      // a few thousand of them pull the boxes together would make the rooms overlap.
      cy.nodes().layout({ name: 'fcose', quality: 'default', randomize: !incremental, animate: false, fit: true, padding: 16, nodeDimensionsIncludeLabels: true, packComponents: true, nodeRepulsion: 6000, idealEdgeLength: 60, numIter: incremental ? 800 : 2500 }).run();
      // A small graph fitted to the box would be drawn huge: cap the zoom at readable.
      if (cy.zoom() > MAX_FIT_ZOOM) {
        cy.zoom(MAX_FIT_ZOOM);
        cy.center();
      }
      return Math.round(performance.now() - started);
    },
    // `visible(index)` for each drawn edge; returns how many are shown.
    edges(visible) {
      let shown = 0;
      cy.batch(() => {
        cy.edges().forEach((e) => {
          const v = visible(e.data('index'));
          if (v) shown += 1;
          if (v === e.hasClass('hidden')) e.toggleClass('hidden', !v);
        });
      });
      return shown;
    },
    explained(ids) {
      cy.batch(() => {
        cy.nodes().forEach((n) => n.toggleClass('explained', ids.has(n.id())));
      });
    },
    matches(ids) {
      cy.batch(() => {
        cy.nodes().forEach((n) => {
          n.toggleClass('match', !!ids && ids.has(n.id()));
          n.toggleClass('faded', !!ids && ids.size > 0 && !ids.has(n.id()) && n.isChildless());
        });
      });
    },
    pick(id, focus) {
      cy.nodes('.picked').removeClass('picked');
      if (!id) return;
      const n = cy.getElementById(id);
      if (!n.nonempty()) return;
      n.addClass('picked');
      if (focus) cy.center(n);
    },
    resize() {
      cy.resize();
    },
    destroy() {
      cy.destroy();
      delete box.sgnavCy;
    },
  };
}

export function createGraph(ctx) {
  const { st } = ctx;
  const view = $('#graph-view');
  const canvas = $('#graph-canvas');
  const cache = new Map(); // version -> graph
  let latest = null;
  let shown = null;
  let token = 0;
  let query = '';
  const relOn = new Set();
  const provOn = new Set(PROVENANCES);
  const on = {
    select: (id) => ctx.selectNode(id),
    hover: (text) => {
      $('#graph-tip').textContent = text || 'Hover an edge for its relation, a node for its label.';
    },
  };
  clear(canvas);
  view.dataset.renderer = libs.available ? 'cytoscape' : 'svg';
  $('#graph-library').textContent = libs.available ? '' : libs.note || 'The graph library is not bundled: simple drawing.';
  $('#graph-library').hidden = libs.available;
  if (libs.available) {
    canvas.setAttribute('role', 'img');
    canvas.setAttribute('aria-label', 'scene graph: rooms contain groups, groups contain objects; use the search to reach a node');
  } else {
    canvas.removeAttribute('role');
    canvas.removeAttribute('aria-label');
  }
  const renderer = libs.available ? createCyRenderer(canvas, on) : createSimpleRenderer(canvas, on);
  on.hover(null);

  function remember(g) {
    if (!g || typeof g.version !== 'number') return;
    cache.set(g.version, g);
    while (cache.size > CACHE_VERSIONS) cache.delete(cache.keys().next().value);
  }

  // What the current step's explanation names: each subgraph gives its centre and nodes
  // (labels, as the prompts saw them) and its edges as "a REL b" sentences. Returns the
  // indices of the graph's edges those sentences name and the ids of their nodes and of
  // the centres' nodes.
  function explanation(graph) {
    const edgesOut = new Set();
    const nodesOut = new Set();
    const subs = ctx.current()?.decision?.explanation?.subgraphs;
    if (!Array.isArray(subs) || !graph) return { edges: edgesOut, nodes: nodesOut };
    const nodes = graph.nodes || [];
    const label = new Map(nodes.map((n) => [n.id, n.label]));
    for (const sg of subs) {
      const names = new Set([sg.center, ...(Array.isArray(sg.nodes) ? sg.nodes : [])]);
      const sentences = new Set(Array.isArray(sg.edges) ? sg.edges : []);
      for (const n of nodes) if (n.label === sg.center || n.id === sg.center) nodesOut.add(n.id);
      (graph.edges || []).forEach((e, i) => {
        const a = label.get(e?.source);
        const b = label.get(e?.target);
        if (!names.has(a) || !names.has(b) || !sentences.has(`${a} ${e.relation} ${b}`)) return;
        nodesOut.add(e.source);
        nodesOut.add(e.target);
        // Affiliation edges are drawn as nesting: their nodes are marked instead.
        if (e.kind !== 'affiliation') edgesOut.add(i);
      });
    }
    return { edges: edgesOut, nodes: nodesOut };
  }

  function buildRelationToggles(graph) {
    const counts = new Map();
    for (const e of graph?.edges || []) if (e && e.kind !== 'affiliation') counts.set(e.relation, (counts.get(e.relation) || 0) + 1);
    const box = $('#graph-relations');
    const names = [...counts.keys()].sort();
    if (box.dataset.names === names.join('\u0000')) {
      for (const input of box.querySelectorAll('input')) input.nextSibling.textContent = ` ${input.dataset.relation} (${counts.get(input.dataset.relation)})`;
      return;
    }
    box.dataset.names = names.join('\u0000');
    clear(box);
    if (!names.length) box.append(el('span', { class: 'muted small', text: 'no relations yet' }));
    for (const r of names) {
      const input = el('input', { type: 'checkbox', 'data-relation': r });
      input.checked = relOn.has(r);
      input.addEventListener('change', () => {
        if (input.checked) relOn.add(r);
        else relOn.delete(r);
        applyEdges();
      });
      box.append(el('label', { class: 'toggle' }, input, ` ${r} (${counts.get(r)})`));
    }
  }

  function applyEdges() {
    if (!shown) return;
    const { edges: explained, nodes: explainedNodes } = explanation(shown);
    renderer.explained?.(explainedNodes);
    view.dataset.explainedNodes = String(explainedNodes.size);
    const edges = shown.edges || [];
    const visible = (i) => {
      const e = edges[i];
      return !!e && provOn.has(e.provenance) && (explained.has(i) || relOn.has(e.relation));
    };
    const n = renderer.edges(visible);
    view.dataset.visibleEdges = String(n);
    view.dataset.explanationEdges = String(explained.size);
    const drawable = edges.filter((e) => e && e.kind !== 'affiliation').length;
    $('#graph-edge-count').textContent = `${n} of ${drawable} edges shown (${explained.size} from this step's explanation)`;
  }

  function applySearch() {
    const list = $('#graph-results');
    clear(list);
    const q = query.trim().toLowerCase();
    if (!q || !shown) {
      renderer.matches(null);
      view.dataset.matches = '0';
      list.hidden = true;
      return;
    }
    const found = (shown.nodes || []).filter((n) => (n.label || '').toLowerCase().includes(q) || n.id.toLowerCase() === q);
    renderer.matches(new Set(found.map((n) => n.id)));
    view.dataset.matches = String(found.length);
    list.hidden = false;
    if (!found.length) list.append(el('li', { class: 'muted', text: `no node labelled “${query.trim()}”` }));
    for (const n of found.slice(0, MAX_RESULTS)) {
      const b = el('button', { type: 'button', class: 'result', 'data-node-id': n.id, text: `${n.label} · ${n.kind} ${n.id}` });
      b.addEventListener('click', () => {
        ctx.selectNode(n.id);
        renderer.pick(n.id, true);
      });
      list.append(el('li', {}, b));
    }
    if (found.length > MAX_RESULTS) list.append(el('li', { class: 'muted small', text: `and ${found.length - MAX_RESULTS} more` }));
  }

  // Same session and version: the same graph (a refetch must not lay it out again).
  const sameGraph = (a, b) => a === b || (!!a && !!b && a.version === b.version && a.session_id === b.session_id);

  function display(g) {
    if (!g) return;
    if (!sameGraph(g, shown)) {
      shown = g;
      const nodes = Array.isArray(g.nodes) ? g.nodes : [];
      view.dataset.version = String(g.version ?? '');
      view.dataset.nodes = String(nodes.length);
      view.dataset.edges = String((g.edges || []).length);
      $('#graph-meta').textContent = `version ${g.version} · ${nodes.length} nodes · ${(g.edges || []).length} edges${st.live && !st.closed ? '' : ' · as at the selected step'}`;
      $('#graph-empty').hidden = nodes.length !== 0;
      buildRelationToggles(g);
      const layoutMs = renderer.render(g);
      if (typeof layoutMs === 'number') view.dataset.layoutMs = String(layoutMs);
      applySearch();
    }
    applyEdges();
    renderer.pick(st.selected, false);
    renderNodeDetails(shown, st.selected);
  }

  async function loadLatest() {
    try {
      const g = await getGraph(ctx.id, null);
      if (!ctx.shown()) return;
      latest = g;
      remember(g);
      notice('graph', null);
      if (st.live) display(g);
    } catch (e) {
      if (!ctx.shown()) return;
      if (e.status === 404 && st.closed) return;
      notice('graph', `Cannot load the scene graph: ${e.message}. Retrying…`);
      ctx.later(schedule, RETRY_MS);
    }
  }
  const schedule = throttled(loadLatest, MIN_INTERVAL_MS, ctx.alive);

  // Shows the graph of the selected step: the latest while following live, else the
  // snapshot at that step's graph version.
  async function showStep() {
    const mine = ++token;
    const rec = ctx.current();
    if (!rec || (st.live && !st.closed)) {
      if (latest) display(latest);
      return;
    }
    try {
      const version = await ctx.graphVersionOf(rec);
      if (mine !== token || !ctx.shown()) return;
      if (version === null) {
        if (latest) display(latest);
        return;
      }
      let g = cache.get(version);
      if (!g) {
        g = await getGraph(ctx.id, version);
        if (mine !== token || !ctx.shown()) return;
        remember(g);
        cache.set(version, g);
      }
      notice('graph', null);
      display(g);
    } catch (e) {
      if (mine !== token || !ctx.shown()) return;
      notice('graph', `Cannot load the graph of step ${rec.decision.step}: ${e.message}`);
    }
  }

  const onSearch = () => {
    query = $('#graph-search').value;
    applySearch();
  };
  const onProv = (ev) => {
    const p = ev.target?.dataset?.provenance;
    if (!p) return;
    if (ev.target.checked) provOn.add(p);
    else provOn.delete(p);
    applyEdges();
  };
  const onAll = () => {
    const inputs = [...$('#graph-relations').querySelectorAll('input')];
    const all = inputs.length > 0 && inputs.every((i) => i.checked);
    for (const i of inputs) {
      i.checked = !all;
      if (i.checked) relOn.add(i.dataset.relation);
      else relOn.delete(i.dataset.relation);
    }
    $('#graph-all-relations').setAttribute('aria-pressed', String(!all));
    applyEdges();
  };
  let resizeTimer = null;
  const onResize = () => {
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(() => {
      renderer.resize();
      applySearch();
      applyEdges();
      renderer.pick(st.selected, false);
    }, 150);
  };
  $('#graph-search').value = '';
  for (const i of $('#graph-provenance').querySelectorAll('input')) i.checked = true;
  $('#graph-all-relations').setAttribute('aria-pressed', 'false');
  $('#graph-search').addEventListener('input', onSearch);
  $('#graph-provenance').addEventListener('change', onProv);
  $('#graph-all-relations').addEventListener('click', onAll);
  window.addEventListener('resize', onResize);
  ctx.selectedNode = () => (shown?.nodes || []).find((n) => n.id === st.selected) ?? null;

  return {
    schedule,
    cancel: () => schedule.cancel(),
    loadLatest,
    showStep,
    onVersion: () => schedule(),
    selected() {
      renderer.pick(st.selected, false);
      renderNodeDetails(shown, st.selected);
    },
    nodeLabel(nodeId) {
      const n = (shown || latest)?.nodes?.find((x) => x.id === nodeId);
      return n ? `${n.label} (${nodeId})` : nodeId ?? DASH;
    },
    destroy() {
      clearTimeout(resizeTimer);
      $('#graph-search').removeEventListener('input', onSearch);
      $('#graph-provenance').removeEventListener('change', onProv);
      $('#graph-all-relations').removeEventListener('click', onAll);
      window.removeEventListener('resize', onResize);
      renderer.destroy();
    },
  };
}
