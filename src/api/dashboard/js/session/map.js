// The occupancy map: the PNG from GET /v1/sessions/{id}/map.png (following live: the
// latest; closed: as it ended; scrubbed to a step: the snapshot the service kept at or
// before it, `?step=`) with an SVG overlay of the selected step: the trajectory up to
// it, its path, target, goal candidate and frontiers coloured by score, and the node
// selected in the graph.

import { getMap } from '../api.js';
import { $, clear, isNum, notice, svg, throttled } from '../dom.js';

const MIN_INTERVAL_MS = 1000;
const RETRY_MS = 3000;
const MAX_SNAPSHOTS = 24;
const validPoint = (p) => Array.isArray(p) && p.length >= 2 && isNum(p[0]) && isNum(p[1]);

// Pixel box of the known part of the map: everything that differs from the colour of the
// top-left corner (unknown on any map centred on the first pose).
function knownBox(image) {
  try {
    const w = image.naturalWidth;
    const h = image.naturalHeight;
    const canvas = document.createElement('canvas');
    canvas.width = w;
    canvas.height = h;
    const c2d = canvas.getContext('2d', { willReadFrequently: true });
    c2d.drawImage(image, 0, 0);
    const px = c2d.getImageData(0, 0, w, h).data;
    const [r0, g0, b0] = [px[0], px[1], px[2]];
    let x0 = w;
    let y0 = h;
    let x1 = -1;
    let y1 = -1;
    for (let y = 0; y < h; y++) {
      let row = y * w * 4;
      for (let x = 0; x < w; x++, row += 4) {
        if (px[row] !== r0 || px[row + 1] !== g0 || px[row + 2] !== b0) {
          if (x < x0) x0 = x;
          if (x > x1) x1 = x;
          if (y < y0) y0 = y;
          if (y > y1) y1 = y;
        }
      }
    }
    return x1 < 0 ? null : { x0, y0, x1: x1 + 1, y1: y1 + 1 };
  } catch (_) {
    return null;
  }
}

export function createMap(ctx) {
  const { st } = ctx;
  const img = $('#map-image');
  const overlay = $('#map-overlay');
  let map = null; // { ox, oy, cell, w, h, placed }
  let latestUrl = null;
  let token = 0;
  const snaps = new Map(); // snapshot step -> { url, placement }
  const snapOf = new Map(); // step asked -> snapshot step
  let explored = null;
  let fit = true;
  img.removeAttribute('src');
  delete img.dataset.step;
  $('#map-view').classList.remove('loaded');
  $('#map-empty').hidden = false;
  $('#map-empty').textContent = 'Loading map…';

  // Shows an image: `which` is 'latest' or the step of the snapshot.
  async function show(url, placement, which) {
    await new Promise((resolve, reject) => {
      img.onload = resolve;
      img.onerror = () => reject(new Error('the map image could not be decoded'));
      img.src = url;
    });
    img.dataset.mapStep = which === 'latest' ? '' : String(which);
    $('#map-which').textContent = which === 'latest' ? (st.closed ? 'as the session ended' : 'latest') : `as at step ${which}`;
    const placed = isNum(placement.ox) && isNum(placement.oy) && isNum(placement.cell) && placement.cell > 0;
    map = { ...placement, w: img.naturalWidth, h: img.naturalHeight, placed };
    notice('map', placed ? null : 'The map has no placement headers: the overlay is hidden.');
    explored = knownBox(img);
    $('#map-empty').hidden = true;
    $('#map-view').classList.add('loaded');
    draw();
  }

  const placementOf = (resp) => {
    const header = (name) => parseFloat(resp.headers.get(name) ?? '');
    return { ox: header('x-sgnav-origin-x-m'), oy: header('x-sgnav-origin-y-m'), cell: header('x-sgnav-cell-m') };
  };

  // The step whose map the page should show, or null for the latest (following live,
  // or a closed session at its last decision).
  const wantedStep = () => (st.live || !ctx.current() ? null : ctx.current().decision.step);

  async function load(retry) {
    if (!ctx.shown() || wantedStep() !== null) return;
    const mine = ++token;
    // The newest decision this page had when asking: the image is at least that fresh.
    const newest = st.records[st.records.length - 1];
    const step = newest ? newest.decision.step : null;
    let resp;
    try {
      resp = await getMap(ctx.id);
    } catch (e) {
      if (!ctx.shown()) return;
      if (e.status === 404) {
        $('#map-empty').textContent = 'The service no longer keeps this session’s map.';
        return;
      }
      notice('map', `Cannot load the map: ${e.message}. Retrying…`);
      if (retry) ctx.later(schedule, RETRY_MS);
      return;
    }
    const placement = placementOf(resp);
    const blob = await resp.blob();
    if (!ctx.shown() || mine !== token) return;
    const url = URL.createObjectURL(blob);
    try {
      await show(url, placement, 'latest');
    } catch (e) {
      URL.revokeObjectURL(url);
      notice('map', `${e.message}. Retrying…`);
      if (retry) ctx.later(schedule, RETRY_MS);
      return;
    }
    if (latestUrl) URL.revokeObjectURL(latestUrl);
    latestUrl = url;
    if (step !== null) img.dataset.step = String(step);
  }

  // The map as it was at `step`: the newest snapshot the service keeps at or before it
  // (cached here by the snapshot's step); the latest map when none is kept that early.
  async function loadSnapshot(step) {
    const mine = ++token;
    try {
      let snapStep = snapOf.get(step);
      let entry = snapStep === undefined ? null : snaps.get(snapStep);
      if (!entry) {
        const resp = await getMap(ctx.id, step);
        const placement = placementOf(resp);
        snapStep = Number(resp.headers.get('x-sgnav-map-step'));
        if (!Number.isInteger(snapStep)) snapStep = step;
        const blob = await resp.blob();
        if (!ctx.shown() || mine !== token) return;
        entry = snaps.get(snapStep);
        if (!entry) {
          entry = { url: URL.createObjectURL(blob), placement };
          snaps.set(snapStep, entry);
          while (snaps.size > MAX_SNAPSHOTS) {
            const [oldest, e] = snaps.entries().next().value;
            snaps.delete(oldest);
            if (img.src !== e.url) URL.revokeObjectURL(e.url);
          }
        }
        snapOf.set(step, snapStep);
      }
      await show(entry.url, entry.placement, snapStep);
    } catch (e) {
      if (!ctx.shown() || mine !== token) return;
      if (e.status === 404) {
        // None kept that early (or snapshots are off): the latest map, under the overlay.
        snapOf.delete(step);
        const rec = ctx.current();
        if (latestUrl && rec) {
          await show(latestUrl, map || {}, 'latest').catch(() => {});
          $('#map-which').textContent = `latest (none kept for step ${rec.decision.step})`;
        }
        return;
      }
      notice('map', `Cannot load the map of step ${step}: ${e.message}`);
    }
  }

  // The timeline moved: the image of the selected step, and its overlay.
  function showStep() {
    const step = wantedStep();
    if (step === null) {
      if (img.dataset.mapStep) load(false);
      else draw();
    } else if (img.dataset.mapStep === String(snapOf.get(step))) {
      draw();
    } else {
      draw();
      loadSnapshot(step);
    }
  }

  const schedule = throttled(() => load(true), MIN_INTERVAL_MS, ctx.alive);

  const toPx = (p) => [(p[0] - map.ox) / map.cell, map.h - (p[1] - map.oy) / map.cell];

  function overlayPoints() {
    // Where the agent was for each decision: the frame's camera position from the history,
    // or (a live decision whose record has not been read back yet) its path's start.
    const where = (rec) => (validPoint(rec.position) ? rec.position : rec.decision.path?.[0]);
    const traj = [];
    for (let i = 0; i <= st.index && i < st.records.length; i++) {
      const p = where(st.records[i]);
      if (validPoint(p)) traj.push(toPx(p));
    }
    const rec = ctx.current();
    const d = rec?.decision;
    const here = rec ? where(rec) : null;
    const node = ctx.selectedNode?.();
    let nodeBox = null;
    if (node && validPoint(node.bbox?.min) && validPoint(node.bbox?.max)) {
      const a = toPx(node.bbox.min);
      const b = toPx(node.bbox.max);
      nodeBox = { x: Math.min(a[0], b[0]), y: Math.min(a[1], b[1]), w: Math.abs(b[0] - a[0]), h: Math.abs(b[1] - a[1]), label: node.label };
    }
    return {
      traj,
      path: (d?.path || []).filter(validPoint).map(toPx),
      target: validPoint(d?.target?.position) ? toPx(d.target.position) : null,
      goal: validPoint(d?.goal_candidate?.position) ? toPx(d.goal_candidate.position) : null,
      agent: validPoint(here) ? toPx(here) : null,
      heading: isNum(rec?.heading_rad) ? rec.heading_rad : null,
      node: node && validPoint(node.position) ? { px: toPx(node.position), box: nodeBox, label: node.label } : null,
      frontiers: (Array.isArray(d?.frontiers) ? d.frontiers : [])
        .filter((f) => validPoint(f?.position) && isNum(f?.score))
        .map((f) => ({ px: toPx(f.position), score: f.score, id: f.id, distance: f.distance_m })),
    };
  }

  // Crops the view (image and overlay together) to the explored area, as a square-ish box
  // of at least 4 m, or shows the whole map.
  function layout(points) {
    let roi = { x: 0, y: 0, w: map.w, h: map.h };
    if (fit) {
      const xs = [];
      const ys = [];
      if (explored) xs.push(explored.x0, explored.x1), ys.push(explored.y0, explored.y1);
      if (map.placed) {
        for (const p of [...points.traj, ...points.path, points.target, points.goal, points.node?.px]) {
          if (p) xs.push(p[0]), ys.push(p[1]);
        }
      }
      if (xs.length) {
        const minSize = map.placed ? 4 / map.cell : 80;
        const bw = Math.max(...xs) - Math.min(...xs);
        const bh = Math.max(...ys) - Math.min(...ys);
        const pad = Math.max(0.5 / (map.cell || 0.05), 0.08 * Math.max(bw, bh));
        const size = Math.min(Math.max(map.w, map.h), Math.max(minSize, bw + 2 * pad, bh + 2 * pad));
        const w = Math.min(map.w, size);
        const h = Math.min(map.h, size);
        const cx = (Math.max(...xs) + Math.min(...xs)) / 2;
        const cy = (Math.max(...ys) + Math.min(...ys)) / 2;
        roi = { x: Math.max(0, Math.min(map.w - w, cx - w / 2)), y: Math.max(0, Math.min(map.h - h, cy - h / 2)), w, h };
      }
    }
    const view = $('#map-view');
    const stage = $('#map-stage');
    view.style.aspectRatio = `${roi.w} / ${roi.h}`;
    stage.style.width = `${(map.w / roi.w) * 100}%`;
    stage.style.height = `${(map.h / roi.h) * 100}%`;
    stage.style.left = `${(-roi.x / roi.w) * 100}%`;
    stage.style.top = `${(-roi.y / roi.h) * 100}%`;
    return roi;
  }

  function draw() {
    clear(overlay);
    if (!map) return;
    const points = map.placed ? overlayPoints() : { traj: [], path: [], target: null, goal: null, agent: null, node: null, frontiers: [] };
    const roi = layout(points);
    overlay.setAttribute('viewBox', `0 0 ${map.w} ${map.h}`);
    overlay.setAttribute('preserveAspectRatio', 'none');
    overlay.dataset.step = String(ctx.current()?.decision.step ?? '');
    overlay.dataset.trajectoryPoints = String(points.traj.length);
    if (!map.placed) return;
    const u = roi.w / 100; // one percent of the visible width
    const nss = { 'vector-effect': 'non-scaling-stroke' };
    const line = (pts, cls) => svg('polyline', { class: cls, points: pts.map((p) => `${p[0].toFixed(2)},${p[1].toFixed(2)}`).join(' '), ...nss });
    if (points.frontiers.length) {
      // Coloured by score within this decision, blue (low) to red (high), as in the paper.
      const scores = points.frontiers.map((f) => f.score);
      const lo = Math.min(...scores);
      const hi = Math.max(...scores);
      for (const f of points.frontiers) {
        const t = hi > lo ? (f.score - lo) / (hi - lo) : 1;
        const hue = Math.round(240 * (1 - t));
        overlay.append(
          svg(
            'circle',
            { class: 'ov-frontier', 'data-frontier-id': f.id, cx: f.px[0], cy: f.px[1], r: 1.3 * u, fill: `hsl(${hue} 85% 50%)`, ...nss },
            svg('title', { text: `frontier ${f.id}: score ${f.score.toFixed(3)}, ${isNum(f.distance) ? f.distance.toFixed(1) : '?'} m` }),
          ),
        );
      }
    }
    if (points.traj.length > 1) overlay.append(line(points.traj, 'ov-traj'));
    if (points.path.length > 1) overlay.append(line(points.path, 'ov-path'));
    if (points.target) {
      const [x, y] = points.target;
      const r = 1.8 * u;
      overlay.append(
        svg(
          'g',
          { class: 'ov-target' },
          svg('circle', { cx: x, cy: y, r, ...nss }),
          svg('line', { x1: x - 1.6 * r, y1: y, x2: x + 1.6 * r, y2: y, ...nss }),
          svg('line', { x1: x, y1: y - 1.6 * r, x2: x, y2: y + 1.6 * r, ...nss }),
          svg('title', { text: 'target' }),
        ),
      );
    }
    if (points.goal) {
      const [x, y] = points.goal;
      const r = 2.2 * u;
      overlay.append(svg('polygon', { class: 'ov-goal', points: `${x},${y - r} ${x + r},${y} ${x},${y + r} ${x - r},${y}`, ...nss }, svg('title', { text: 'goal candidate' })));
    }
    if (points.node) {
      const g = svg('g', { class: 'ov-node' }, svg('title', { text: `selected: ${points.node.label}` }));
      if (points.node.box) g.append(svg('rect', { x: points.node.box.x, y: points.node.box.y, width: Math.max(points.node.box.w, 0.5 * u), height: Math.max(points.node.box.h, 0.5 * u), ...nss }));
      g.append(svg('circle', { cx: points.node.px[0], cy: points.node.px[1], r: 2.6 * u, ...nss }));
      overlay.append(g);
    }
    if (points.agent) {
      const [x, y] = points.agent;
      if (points.heading !== null) {
        // Image y grows downwards, world y upwards.
        const len = 4 * u;
        overlay.append(svg('line', { class: 'ov-heading', x1: x, y1: y, x2: x + len * Math.cos(points.heading), y2: y - len * Math.sin(points.heading), ...nss }));
      }
      overlay.append(svg('circle', { class: 'ov-agent', cx: x, cy: y, r: 1.1 * u, ...nss }, svg('title', { text: 'agent' })));
    }
  }

  const onFit = () => {
    fit = !fit;
    const b = $('#map-fit');
    b.setAttribute('aria-pressed', String(fit));
    b.textContent = fit ? 'Zoomed to explored area' : 'Whole map';
    draw();
  };
  $('#map-fit').setAttribute('aria-pressed', 'true');
  $('#map-fit').textContent = 'Zoomed to explored area';
  $('#map-fit').addEventListener('click', onFit);

  return {
    schedule,
    draw,
    showStep,
    cancel: () => schedule.cancel(),
    // One load, also for a closed session (its map as it ended).
    loadOnce: () => load(false),
    destroy() {
      $('#map-fit').removeEventListener('click', onFit);
      if (latestUrl) URL.revokeObjectURL(latestUrl);
      for (const e of snaps.values()) URL.revokeObjectURL(e.url);
    },
  };
}
