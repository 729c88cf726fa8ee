// Helpers of the dashboard's browser test (e2e.mjs): the line protocol with the Rust
// test, checks and waits, Chromium's launch, the accessibility scan, the large
// scene-graph fixture and the frame-time probe.

import { mkdtempSync, readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { createInterface } from 'node:readline';

export const STEP_TIMEOUT_MS = 20_000;
export const log = (msg) => console.error(`e2e: ${msg}`);

export class CheckFailed extends Error {}
export function check(cond, msg) {
  if (!cond) throw new CheckFailed(msg);
}

// Lines from the Rust test, one at a time.
const input = createInterface({ input: process.stdin });
const queued = [];
const waiting = [];
input.on('line', (line) => {
  const w = waiting.shift();
  if (w) w(line);
  else queued.push(line);
});
input.on('close', () => {
  for (const w of waiting.splice(0)) w(null);
});
export function closeInput() {
  input.close();
}
export function nextLine(timeoutMs) {
  if (queued.length) return Promise.resolve(queued.shift());
  return new Promise((resolve, reject) => {
    const t = setTimeout(() => reject(new CheckFailed(`no line from the test within ${timeoutMs} ms`)), timeoutMs);
    waiting.push((line) => {
      clearTimeout(t);
      if (line === null) reject(new CheckFailed('the test closed stdin'));
      else resolve(line);
    });
  });
}
// Says `word` to the test and waits for `answer`.
export async function ask(word, answer, timeoutMs = 120_000) {
  console.log(word);
  const line = await nextLine(timeoutMs);
  check(line.startsWith(answer), `expected ${answer} from the test, got ${line}`);
  return line.slice(answer.length).trim();
}

// Waits for a page condition; on timeout fails with `describe()`'s account of the page.
export async function waitFor(page, what, fn, arg, describe) {
  try {
    await page.waitForFunction(fn, arg, { timeout: STEP_TIMEOUT_MS, polling: 100 });
  } catch (e) {
    const state = describe ? await describe().catch((x) => `(cannot read the page: ${x.message})`) : '';
    throw new CheckFailed(`${what} did not happen within ${STEP_TIMEOUT_MS} ms${state ? `: ${state}` : ''}`);
  }
}

// playwright-core's chromium, or exits with how to install it.
export async function loadChromium() {
  try {
    return (await import('playwright-core')).chromium;
  } catch (e) {
    console.error(`FAIL: npm package playwright-core is not installed in tests/dashboard/node_modules (${e.message}); run scripts/test.sh`);
    process.exit(1);
  }
}

export async function launch(chromium) {
  const userDataDir = mkdtempSync(join(tmpdir(), 'sgnav-e2e-'));
  const context = await chromium.launchPersistentContext(userDataDir, {
    executablePath: '/usr/bin/chromium',
    headless: true,
    args: [
      '--headless',
      '--no-sandbox',
      '--disable-gpu',
      '--disable-quic',
      '--no-first-run',
      '--disable-background-networking',
      '--disable-component-update',
      '--disable-sync',
    ],
    viewport: { width: 1280, height: 800 },
  });
  return { context, userDataDir };
}

// axe-core's serious and critical violations on the page as it is now.
const axeSource = readFileSync(createRequire(import.meta.url).resolve('axe-core/axe.min.js'), 'utf8');
export async function accessibility(page, where) {
  // Evaluated through the debugging protocol, so the page's CSP does not apply to it.
  await page.evaluate(axeSource);
  const result = await page.evaluate(async () => {
    const r = await window.axe.run(document, { resultTypes: ['violations'] });
    return r.violations.map((v) => ({ id: v.id, impact: v.impact, help: v.help, nodes: v.nodes.slice(0, 3).map((n) => n.target.join(' ')) }));
  });
  const bad = result.filter((v) => v.impact === 'serious' || v.impact === 'critical');
  log(`axe on ${where}: ${result.length} violations, ${bad.length} serious or critical${result.length ? ` (${result.map((v) => `${v.id}:${v.impact}`).join(', ')})` : ''}`);
  check(bad.length === 0, `axe-core on ${where}: ${JSON.stringify(bad, null, 1)}`);
}

// A deterministic scene graph in the contract's shape: `rooms` rooms of `groups` groups
// holding the rest of `nodes` objects, affiliation edges for the nesting, and object
// relations up to `edges` edges in all, with every provenance and several relations.
export function bigGraph(sessionId, { nodes = 300, edges = 2000, rooms = 4, groups = 20 } = {}) {
  let seed = 12345;
  const rand = () => {
    seed = (seed * 1103515245 + 12345) % 2147483648;
    return seed / 2147483648;
  };
  const LABELS = ['chair', 'table', 'bed', 'lamp', 'sofa', 'tv', 'plant', 'shelf', 'desk', 'cabinet', 'sink', 'toilet', 'book', 'cup', 'pillow', 'towel'];
  const RELATIONS = ['near', 'on', 'next to', 'under', 'beside', 'in front of'];
  const PROVS = ['llm', 'vlm', 'geometry', 'rule'];
  const ROOMS = ['bedroom', 'kitchen', 'living room', 'bathroom', 'office', 'hallway'];
  const box = (x, y) => ({ min: [x - 0.3, y - 0.3, 0], max: [x + 0.3, y + 0.3, 0.8] });
  const out = { session_id: sessionId, version: 7, nodes: [], edges: [] };
  const objects = [];
  for (let r = 0; r < rooms; r++) {
    const rx = 6 * r;
    out.nodes.push({ id: `r${r}`, kind: 'room', label: ROOMS[r % ROOMS.length], confidence: 0.9, position: [rx, 0, 0], bbox: { min: [rx - 3, -3, 0], max: [rx + 3, 3, 2.5] } });
  }
  const perGroup = Math.floor((nodes - rooms - groups) / groups);
  let left = nodes - rooms - groups;
  for (let g = 0; g < groups; g++) {
    const r = g % rooms;
    const gx = 6 * r + (rand() - 0.5) * 4;
    const gy = (rand() - 0.5) * 4;
    out.nodes.push({ id: `g${g}`, kind: 'group', label: `${LABELS[g % LABELS.length]} group`, confidence: 0.8, position: [gx, gy, 0], bbox: box(gx, gy) });
    out.edges.push({ source: `g${g}`, target: `r${r}`, kind: 'affiliation', relation: 'in', range: 'short', provenance: 'rule' });
    const count = g === groups - 1 ? left : perGroup;
    left -= count;
    for (let o = 0; o < count; o++) {
      const id = `o${objects.length}`;
      const label = LABELS[(g + o) % LABELS.length];
      const x = gx + (rand() - 0.5);
      const y = gy + (rand() - 0.5);
      out.nodes.push({ id, kind: 'object', label, confidence: 0.5 + rand() / 2, position: [x, y, 0.4], bbox: box(x, y), observations: 1 + Math.floor(rand() * 9), label_histogram: [{ label, count: 5 }, { label: LABELS[(g + o + 1) % LABELS.length], count: 1 }] });
      out.edges.push({ source: id, target: `g${g}`, kind: 'affiliation', relation: 'in', range: 'short', provenance: 'rule' });
      objects.push({ id, room: r });
    }
  }
  const seen = new Set();
  while (out.edges.length < edges) {
    const a = objects[Math.floor(rand() * objects.length)];
    const near = rand() < 0.8;
    const pool = near ? objects.filter((o) => o.room === a.room) : objects;
    const b = pool[Math.floor(rand() * pool.length)];
    const key = `${a.id}-${b.id}`;
    if (a.id === b.id || seen.has(key)) continue;
    seen.add(key);
    const i = out.edges.length;
    out.edges.push({ source: a.id, target: b.id, kind: i % 7 === 0 ? 'functional' : 'spatial', relation: RELATIONS[i % RELATIONS.length], range: near ? 'short' : 'long', provenance: PROVS[i % PROVS.length] });
  }
  return out;
}

// Frame times (ms) of the graph view while it is zoomed a little every frame, which
// makes cytoscape redraw the whole scene each time: [mean, p95, max] over `frames`.
export async function frameTimes(page, frames = 90) {
  return page.evaluate(async (n) => {
    const cy = document.querySelector('#graph-canvas').sgnavCy;
    const box = cy.container().getBoundingClientRect();
    const at = { x: box.width / 2, y: box.height / 2 };
    const times = [];
    await new Promise((resolve) => {
      let last = null;
      let i = 0;
      const frame = (t) => {
        if (last !== null) times.push(t - last);
        last = t;
        cy.zoom({ level: cy.zoom() * (i % 2 ? 1.03 : 1 / 1.03), renderedPosition: at });
        i += 1;
        if (i <= n) requestAnimationFrame(frame);
        else resolve();
      };
      requestAnimationFrame(frame);
    });
    times.sort((a, b) => a - b);
    const mean = times.reduce((a, b) => a + b, 0) / times.length;
    return [mean, times[Math.floor(0.95 * (times.length - 1))], times[times.length - 1]];
  }, frames);
}

// Where on the page a graph node is drawn (cytoscape), for a real mouse click: the graph
// is scrolled to the middle of the window and the node centred in it; null unless that
// point is the graph's own canvas (not covered by the sticky header or off screen). After
// scrolling it waits two frames: the scroll event, which tells cytoscape its container
// moved, is dispatched in the next frame, and a click before it would miss.
export async function nodeScreenPosition(page, nodeId) {
  return page.evaluate(async (id) => {
    const box = document.querySelector('#graph-canvas');
    box.scrollIntoView({ block: 'center', inline: 'nearest' });
    await new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)));
    const cy = box.sgnavCy;
    const n = cy.getElementById(id);
    if (!n.nonempty()) return null;
    cy.center(n);
    const p = n.renderedPosition();
    const r = cy.container().getBoundingClientRect();
    const at = { x: r.left + p.x, y: r.top + p.y };
    const hit = document.elementFromPoint(at.x, at.y);
    return hit && box.contains(hit) ? at : null;
  }, nodeId);
}
