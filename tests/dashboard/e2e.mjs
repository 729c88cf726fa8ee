// Browser end-to-end test of the sgnav dashboard, run by tests/dashboard.rs.
//
//   node e2e.mjs BASE_URL SESSION_ID SCREENSHOT_DIR
//
// Protocol with the Rust test, one line each way: this script prints READY once the
// session page is live; the test drives the robot to the end and writes
// `LAST {"summary", "step", "seq", "received"}`; this script checks the page, prints
// DELETE; the test deletes the session and writes DELETED; this script checks the closed
// banner. Exits non-zero with a message on the first failed check.

import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { createInterface } from 'node:readline';

const [base, sessionId, shotDir] = process.argv.slice(2);
if (!base || !sessionId || !shotDir) {
  console.error('usage: node e2e.mjs BASE_URL SESSION_ID SCREENSHOT_DIR');
  process.exit(2);
}

let chromium;
try {
  ({ chromium } = await import('playwright-core'));
} catch (e) {
  console.error(`FAIL: npm package playwright-core is not installed in tests/dashboard/node_modules (${e.message}); run scripts/test.sh`);
  process.exit(1);
}

const STEP_TIMEOUT_MS = 20_000;
const log = (msg) => console.error(`e2e: ${msg}`);

class CheckFailed extends Error {}
function check(cond, msg) {
  if (!cond) throw new CheckFailed(msg);
}

// Lines from the Rust test.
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
function nextLine(timeoutMs) {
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

// Waits for a page condition; on timeout fails with `describe()`'s account of the page.
async function waitFor(page, what, fn, arg, describe) {
  try {
    await page.waitForFunction(fn, arg, { timeout: STEP_TIMEOUT_MS, polling: 100 });
  } catch (e) {
    const state = describe ? await describe().catch((x) => `(cannot read the page: ${x.message})`) : '';
    throw new CheckFailed(`${what} did not happen within ${STEP_TIMEOUT_MS} ms${state ? `: ${state}` : ''}`);
  }
}

const userDataDir = mkdtempSync(join(tmpdir(), 'sgnav-e2e-'));
const pageErrors = [];
let context;
let page;
let failed = false;

const watchdog = setTimeout(() => {
  console.error('FAIL: the e2e script ran for more than 5 minutes');
  process.exit(1);
}, 300_000);

try {
  context = await chromium.launchPersistentContext(userDataDir, {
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
  page = context.pages()[0] ?? (await context.newPage());
  page.on('pageerror', (e) => pageErrors.push(`uncaught: ${e.message}`));
  page.on('console', (m) => {
    const text = m.text();
    if (m.type() === 'error' || m.type() === 'warning') log(`console ${m.type()}: ${text}`);
    if (/Content Security Policy|Refused to/i.test(text)) pageErrors.push(`CSP: ${text}`);
  });
  // The page may only talk to the service itself.
  const origin = new URL(base).origin;
  page.on('request', (r) => {
    const u = r.url();
    if (!u.startsWith(origin) && !u.startsWith('blob:') && !u.startsWith('data:')) pageErrors.push(`external request: ${u}`);
  });

  // 1. The sessions table lists the session.
  await page.goto(`${base}/`, { waitUntil: 'domcontentloaded' });
  const row = `#sessions-table tr[data-session-id="${sessionId}"]`;
  await waitFor(page, 'the session row', (sel) => !!document.querySelector(sel), row, async () =>
    `sessions table: ${await page.locator('#sessions-table tbody').innerText()}`,
  );
  const cells = await page.locator(`${row} td`).allInnerTexts();
  log(`sessions row: ${cells.join(' | ')}`);
  check(cells[1] === 'bed', `the row's goal is "bed", got "${cells[1]}"`);
  const info = await (await fetch(`${base}/v1/sessions/${encodeURIComponent(sessionId)}`)).json();
  const rate = info.reasoning?.cache_hit_rate;
  const wantRate = typeof rate === 'number' ? `${(100 * rate).toFixed(0)}%` : '—';
  check(
    cells[7] === String(info.reasoning?.llm_calls) && cells[8] === wantRate,
    `LLM calls and cache hit rate show the API's ${info.reasoning?.llm_calls} and ${wantRate}, got "${cells[7]}", "${cells[8]}"`,
  );
  await page.screenshot({ path: join(shotDir, 'sessions-1280x800.png') });
  await page.setViewportSize({ width: 400, height: 800 });
  await page.screenshot({ path: join(shotDir, 'sessions-400x800.png') });
  await page.setViewportSize({ width: 1280, height: 800 });

  // 2. Open it; wait for the live stream.
  await page.locator(`${row} a.session-link`).click();
  await waitFor(page, 'the session page', (id) => location.hash === `#/sessions/${encodeURIComponent(id)}`, sessionId);
  await waitFor(page, 'the live event stream', () => document.querySelector('#conn')?.dataset.state === 'live', null, async () =>
    `connection state "${await page.locator('#conn').getAttribute('data-state')}"`,
  );
  console.log('READY');

  // 3. The robot finishes; the page's latest decision is the test's last one.
  const lastLine = await nextLine(120_000);
  check(lastLine.startsWith('LAST '), `expected LAST from the test, got ${lastLine}`);
  const last = JSON.parse(lastLine.slice(5));
  await waitFor(
    page,
    `the page showing step ${last.step}`,
    (want) => {
      const body = document.querySelector('#decision-body');
      return body && !body.hidden && body.dataset.step === String(want.step);
    },
    last,
    async () => `page shows step ${await page.locator('#decision-body').getAttribute('data-step')}`,
  );
  const summary = await page.locator('#explanation-summary').innerText();
  check(summary === last.summary, `#explanation-summary is "${summary}", the last decision's is "${last.summary}"`);
  const received = await page.evaluate(() => Number(document.querySelector('#timeline').max) + 1);
  check(received === last.received, `the timeline holds ${received} decisions, the page was sent ${last.received}`);
  log(`latest decision on the page: step ${last.step}, "${summary}", ${received} in the timeline`);

  // 4. The map image loads.
  await waitFor(page, 'the map image', () => {
    const img = document.querySelector('#map-image');
    return img && img.complete && img.naturalWidth > 0;
  });
  const mapSize = await page.evaluate(() => {
    const img = document.querySelector('#map-image');
    return [img.naturalWidth, img.naturalHeight];
  });
  log(`map image ${mapSize[0]}x${mapSize[1]}`);
  await waitFor(
    page,
    `a map image fetched after step ${last.step}`,
    (step) => Number(document.querySelector('#map-image')?.dataset.step) >= step,
    last.step,
    async () => `the image is from step ${await page.locator('#map-image').getAttribute('data-step')}`,
  );
  const trajectory = await page.locator('#map-overlay .ov-traj').count();
  check(trajectory === 1, 'the overlay draws the trajectory');
  check((await page.locator('#map-overlay .ov-goal').count()) === 1, 'the overlay draws the goal candidate');

  // 5. As many graph nodes drawn as the API has.
  const graph = await (await fetch(`${base}/v1/sessions/${encodeURIComponent(sessionId)}/graph`)).json();
  check(Array.isArray(graph.nodes), `GET /graph answered ${JSON.stringify(graph)}`);
  check(graph.nodes.length > 0, 'the API graph has nodes (the bed was seen)');
  await waitFor(
    page,
    `graph version ${graph.version} with ${graph.nodes.length} nodes`,
    (want) => {
      const g = document.querySelector('#graph-svg');
      return g && g.dataset.version === String(want.version) && g.querySelectorAll('[data-node-id]').length === want.count;
    },
    { version: graph.version, count: graph.nodes.length },
    async () => {
      const v = await page.locator('#graph-svg').getAttribute('data-version');
      const n = await page.locator('#graph-svg [data-node-id]').count();
      return `page has version ${v} with ${n} nodes`;
    },
  );
  log(`graph: ${graph.nodes.length} nodes, ${graph.edges.length} edges, version ${graph.version}`);

  // 6. Clicking a node shows its details.
  const node = graph.nodes.find((n) => n.label === 'bed') ?? graph.nodes[0];
  await page.locator(`#graph-svg [data-node-id="${node.id}"]`).click();
  await waitFor(page, `details of node ${node.id}`, (label) => document.querySelector('#node-details .node-label')?.textContent === label, node.label);
  const details = await page.locator('#node-details').innerText();
  check(details.includes(node.kind) && details.includes(node.id), `#node-details names the kind and id: ${details}`);
  if (node.kind === 'object') {
    const top = node.label_histogram?.[0];
    check(!!top && details.includes(`${top.label} ×${top.count}`), `#node-details shows the label histogram ${JSON.stringify(node.label_histogram)}: ${details}`);
    check(details.includes(String(node.observations)), `#node-details shows ${node.observations} observations: ${details}`);
  }

  // 7. Readable at 1280x800 and 400x800 (no sideways scrolling on the narrow one).
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.screenshot({ path: join(shotDir, 'session-1280x800.png') });
  await page.screenshot({ path: join(shotDir, 'session-1280-full.png'), fullPage: true });
  await page.setViewportSize({ width: 400, height: 800 });
  await page.waitForTimeout(400);
  const overflow = await page.evaluate(() => document.documentElement.scrollWidth);
  check(overflow <= 400, `at 400 px the page is ${overflow} px wide`);
  await page.screenshot({ path: join(shotDir, 'session-400x800.png') });
  await page.screenshot({ path: join(shotDir, 'session-400-full.png'), fullPage: true });
  await page.setViewportSize({ width: 1280, height: 800 });

  // 8. Stepping back through the timeline changes the shown decision; Live returns.
  if (received > 1) {
    await page.locator('#timeline').fill('0');
    await waitFor(page, 'the timeline to step back', () => document.querySelector('#timeline-live')?.getAttribute('aria-pressed') === 'false');
    await page.locator('#timeline-live').click();
    await waitFor(page, 'the timeline to follow live again', (step) => document.querySelector('#decision-body')?.dataset.step === String(step), last.step);
  }

  // 9. Deleted while open: the closed banner.
  console.log('DELETE');
  const deleted = await nextLine(60_000);
  check(deleted === 'DELETED', `expected DELETED from the test, got ${deleted}`);
  await waitFor(page, 'the "session closed" banner', () => {
    const b = document.querySelector('#closed-banner');
    return b && !b.hidden && b.getBoundingClientRect().height > 0;
  });
  const banner = await page.locator('#closed-banner').innerText();
  check(/session closed/i.test(banner), `banner text: ${banner}`);
  const notice = await page.locator('#notice').isVisible();
  check(!notice, `no error notice next to the banner: ${notice ? await page.locator('#notice').innerText() : ''}`);
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.screenshot({ path: join(shotDir, 'session-closed-1280x800.png') });
  log(`banner: ${banner.replace(/\s+/g, ' ')}`);

  check(pageErrors.length === 0, `errors in the page:\n  ${pageErrors.join('\n  ')}`);
  console.log('PASS');
} catch (e) {
  failed = true;
  console.error(e instanceof CheckFailed ? `FAIL: ${e.message}` : `FAIL: ${e.stack || e}`);
  if (pageErrors.length) console.error(`errors in the page:\n  ${pageErrors.join('\n  ')}`);
  if (page) await page.screenshot({ path: join(shotDir, 'failure.png'), fullPage: true }).catch(() => {});
} finally {
  clearTimeout(watchdog);
  input.close();
  if (context) await context.close().catch(() => {});
  rmSync(userDataDir, { recursive: true, force: true });
}
process.exit(failed ? 1 : 0);
