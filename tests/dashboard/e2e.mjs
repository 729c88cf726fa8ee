// Browser end-to-end test of the sgnav dashboard, run by tests/dashboard.rs.
//
//   node e2e.mjs BASE_URL SESSION_ID SCREENSHOT_DIR BIG_SESSION_ID
//
// Protocol with the Rust test, one line each way (see tests/dashboard.rs):
//   READY      -> (the test drives SESSION_ID to the end) LAST {summary, step, seq}
//   FLEET      -> (the test drives BIG_SESSION_ID until) PLOTTED -> DRIVEN
//   DELETE     -> (the test deletes SESSION_ID) DELETED
//   RESTART    -> (the test restarts the server on its store) RESTARTED NEW_BASE_URL
// then PASS. Exits non-zero with a message on the first failed check. BIG_SESSION_ID is
// an sgnav session reasoning with the LLM (the test's server asks a stub endpoint), so the
// fleet view has LLM traffic to plot and its real graph has explanations to mark; from
// step 10 on its graph answers are replaced in this browser by a 300-node, 2,000-edge
// fixture (lib.mjs bigGraph) for the legibility and frame-time checks, and step 13 serves
// js/vendor-absent.js as the library bundle to check the page's own fallback drawing.
// Everything else is the real server.

import { readFileSync, rmSync } from 'node:fs';
import { join } from 'node:path';
import { CheckFailed, accessibility, ask, bigGraph, check, closeInput, frameTimes, launch, loadChromium, log, nodeScreenPosition, waitFor } from './lib.mjs';

// `base` changes once, when the test restarts the server (step 12b).
let [base, sessionId, shotDir, bigId] = process.argv.slice(2);
if (!base || !sessionId || !shotDir || !bigId) {
  console.error('usage: node e2e.mjs BASE_URL SESSION_ID SCREENSHOT_DIR BIG_SESSION_ID');
  process.exit(2);
}

const chromium = await loadChromium();

const api = async (path) => (await fetch(`${base}${path}`)).json();
const pageErrors = [];
let context;
let userDataDir;
let page;
let failed = false;

const watchdog = setTimeout(() => {
  console.error('FAIL: the e2e script ran for more than 8 minutes');
  process.exit(1);
}, 480_000);

async function shots(name) {
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.screenshot({ path: join(shotDir, `${name}-1280x800.png`) });
  await page.setViewportSize({ width: 400, height: 800 });
  await page.waitForFunction(() => window.innerWidth === 400);
  const width = await page.evaluate(() => document.documentElement.scrollWidth);
  check(width <= 400, `${name} at 400 px is ${width} px wide`);
  await page.screenshot({ path: join(shotDir, `${name}-400x800.png`) });
  await page.setViewportSize({ width: 1280, height: 800 });
  await page.waitForFunction(() => window.innerWidth === 1280);
}

const graphState = () => page.evaluate(() => ({ ...document.querySelector('#graph-view').dataset }));

try {
  ({ context, userDataDir } = await launch(chromium));
  page = context.pages()[0] ?? (await context.newPage());
  page.on('pageerror', (e) => pageErrors.push(`uncaught: ${e.message}`));
  page.on('console', (m) => {
    const text = m.text();
    if (m.type() === 'error' || m.type() === 'warning') log(`console ${m.type()}: ${text} (at ${m.location().url}:${m.location().lineNumber}:${m.location().columnNumber})`);
    if (/Content Security Policy|Refused to/i.test(text)) pageErrors.push(`CSP: ${text}`);
  });
  // The server's origin (it changes with `base` at the restart): nothing else is asked.
  page.on('request', (r) => {
    const u = r.url();
    if (!u.startsWith(new URL(base).origin) && !u.startsWith('blob:') && !u.startsWith('data:')) pageErrors.push(`external request: ${u}`);
  });
  const fixture = bigGraph(bigId);

  // 1. The sessions list: the session, the search and the filters.
  await page.goto(`${base}/`, { waitUntil: 'domcontentloaded' });
  const row = `#sessions-table tr[data-session-id="${sessionId}"]`;
  await waitFor(page, 'the session row', (sel) => !!document.querySelector(sel), row, async () => `sessions table: ${await page.locator('#sessions-table tbody').innerText()}`);
  const cell = (name) => page.locator(`${row} td[data-label="${name}"]`).innerText();
  check((await cell('Goal')) === 'bed', `the row's goal is "bed", got "${await cell('Goal')}"`);
  check((await cell('Policy')) === 'fbe' && (await cell('State')) === 'live', `policy and state: ${await cell('Policy')}, ${await cell('State')}`);
  const info = await api(`/v1/sessions/${encodeURIComponent(sessionId)}`);
  const rate = info.reasoning?.cache_hit_rate;
  const wantRate = typeof rate === 'number' ? `${(100 * rate).toFixed(0)}%` : '—';
  check((await cell('LLM calls')) === String(info.reasoning?.llm_calls) && (await cell('Cache hit rate')) === wantRate, `LLM calls and cache hit rate show the API's ${info.reasoning?.llm_calls} and ${wantRate}`);
  await page.locator('#sessions-search').fill('no such goal');
  await waitFor(page, 'the search hiding every row', () => document.querySelectorAll('#sessions-table tbody tr').length === 0 && !document.querySelector('#sessions-empty').hidden);
  await page.locator('#sessions-search').fill('bed fbe');
  await waitFor(page, 'the search finding the session', (sel) => !!document.querySelector(sel), row);
  await page.locator('#sessions-outcome').selectOption('found');
  await waitFor(page, 'the outcome filter hiding the unfinished session', (sel) => !document.querySelector(sel), row);
  await page.locator('#sessions-outcome').selectOption('all');
  await page.locator('#sessions-search').fill('');
  await waitFor(page, 'both sessions listed', (ids) => ids.every((id) => document.querySelector(`#sessions-table tr[data-session-id="${id}"]`)), [sessionId, bigId]);
  await accessibility(page, 'the sessions list');
  await shots('sessions');

  // 2. Open it; wait for the live stream.
  await page.locator(`${row} a.session-link`).click();
  await waitFor(page, 'the session page', (id) => location.hash === `#/sessions/${encodeURIComponent(id)}`, sessionId);
  await waitFor(page, 'the live event stream', () => document.querySelector('#conn')?.dataset.state === 'live', null, async () => `connection state "${await page.locator('#conn').getAttribute('data-state')}"`);
  const last = JSON.parse(await ask('READY', 'LAST ', 120_000));

  // 3. The page's latest decision is the test's last one; the timeline holds them all.
  await waitFor(page, `the page showing step ${last.step}`, (want) => document.querySelector('#decision-body')?.dataset.step === String(want.step), last, async () => `page shows step ${await page.locator('#decision-body').getAttribute('data-step')}`);
  const summary = await page.locator('#explanation-summary').innerText();
  check(summary === last.summary, `#explanation-summary is "${summary}", the last decision's is "${last.summary}"`);
  await waitFor(page, `all ${last.step} decisions in the timeline`, (n) => Number(document.querySelector('#timeline').max) + 1 === n, last.step, async () => `timeline max ${await page.locator('#timeline').getAttribute('max')}`);
  log(`latest decision on the page: step ${last.step}, "${summary}"`);

  // 4. The map image and overlay.
  await waitFor(page, `a map image fetched after step ${last.step}`, (step) => {
    const img = document.querySelector('#map-image');
    return img.complete && img.naturalWidth > 0 && Number(img.dataset.step) >= step;
  }, last.step);
  check((await page.locator('#map-overlay .ov-traj').count()) === 1, 'the overlay draws the trajectory');
  check((await page.locator('#map-overlay .ov-goal').count()) === 1, 'the overlay draws the goal candidate');

  // 5. The real graph: as many nodes as the API has, drawn by cytoscape.
  const graph = await api(`/v1/sessions/${encodeURIComponent(sessionId)}/graph`);
  check(Array.isArray(graph.nodes) && graph.nodes.length > 0, `GET /graph answered ${JSON.stringify(graph).slice(0, 200)}`);
  await waitFor(page, `graph version ${graph.version} with ${graph.nodes.length} nodes`, (want) => {
    const v = document.querySelector('#graph-view').dataset;
    return v.version === String(want.version) && v.nodes === String(want.count);
  }, { version: graph.version, count: graph.nodes.length }, async () => JSON.stringify(await graphState()));
  check((await graphState()).renderer === 'cytoscape', 'the graph library is bundled (run scripts/dashboard_libs.sh before building)');
  const drawn = await page.evaluate(() => document.querySelector('#graph-canvas').sgnavCy.nodes().length);
  check(drawn === graph.nodes.length, `cytoscape draws ${drawn} nodes, the API has ${graph.nodes.length}`);

  // 6. Clicking a node shows its observations and label histogram and marks it on the map.
  const node = graph.nodes.find((n) => n.label === 'bed') ?? graph.nodes[0];
  const at = await nodeScreenPosition(page, node.id);
  check(at, `node ${node.id} is drawn where a click reaches it`);
  await page.mouse.click(at.x, at.y);
  await waitFor(page, `details of node ${node.id}`, (label) => document.querySelector('#node-details .node-label')?.textContent === label, node.label, async () => JSON.stringify({
    clickedAt: at,
    details: await page.locator('#node-details').innerText(),
    now: await page.evaluate((id) => {
      const box = document.querySelector('#graph-canvas');
      const n = box.sgnavCy.getElementById(id);
      const r = box.getBoundingClientRect();
      const p = n.renderedPosition();
      const hit = document.elementFromPoint(r.left + p.x, r.top + p.y);
      return { x: r.left + p.x, y: r.top + p.y, hit: hit?.tagName, zoom: box.sgnavCy.zoom(), scrollY: window.scrollY, version: document.querySelector('#graph-view').dataset.version };
    }, node.id),
  }));
  const details = await page.locator('#node-details').innerText();
  check(details.includes(node.kind) && details.includes(node.id), `#node-details names the kind and id: ${details}`);
  if (node.kind === 'object') {
    const top = node.label_histogram?.[0];
    check(!!top && details.includes(`${top.label} ×${top.count}`), `#node-details shows the label histogram ${JSON.stringify(node.label_histogram)}: ${details}`);
    check(details.includes(String(node.observations)), `#node-details shows ${node.observations} observations: ${details}`);
  }
  await waitFor(page, 'the node highlighted on the map', () => document.querySelectorAll('#map-overlay .ov-node').length === 1);
  await accessibility(page, 'a live session');
  await shots('session');

  // 7. The timeline steps back (map, panel and graph of that step) and returns to live.
  await page.locator('#timeline').fill('0');
  await waitFor(page, 'the timeline at the first decision, with the map of step 1', () => document.querySelector('#decision-body')?.dataset.step === '1' && document.querySelector('#timeline-live').getAttribute('aria-pressed') === 'false' && document.querySelector('#map-image').dataset.mapStep === '1', null, async () => `map step "${await page.locator('#map-image').getAttribute('data-map-step')}"`);
  check((await page.locator('#map-which').innerText()) === 'as at step 1', `the map says which step it is: ${await page.locator('#map-which').innerText()}`);
  await page.locator('#timeline-live').click();
  await waitFor(page, 'the timeline following live again, with the latest map', (step) => document.querySelector('#decision-body')?.dataset.step === String(step) && document.querySelector('#map-image').dataset.mapStep === '', last.step);

  // 8. The fleet view plots the traffic the test sends now.
  await page.locator('.tabs a[data-view="fleet"]').click();
  await waitFor(page, 'the fleet view polling', () => !document.querySelector('#fleet-view').hidden && Number(document.querySelector('#chart-frames').dataset.points || 0) > 0);
  // The test drives the other session until this page says it has plotted the traffic.
  console.log('FLEET');
  const fed = (sel) => page.evaluate((s) => Number(document.querySelector(s).dataset.points || 0), sel);
  await waitFor(page, 'frames/s and latency plotted', () => {
    const d = (s) => document.querySelector(s).dataset;
    return Number(d('#chart-frames').max) > 0 && Number(d('#chart-p50').points) > 0 && Number(d('#chart-p99').points) > 0 && Number(d('#chart-p50').max) > 0;
  }, null, async () => `frames ${await fed('#chart-frames')} points, p50 ${await fed('#chart-p50')}, legend "${await page.locator('#chart-frames .chart-legend').innerText()}"`);
  // The LLM pool (the test's server asks a stub endpoint for BIG_SESSION_ID): latency
  // plotted, the endpoint's breaker, and that session's share of the dispatches.
  await waitFor(page, 'the LLM pool plotted', (big) => {
    const d = (s) => document.querySelector(s).dataset;
    return !document.querySelector('#llm-body').hidden && Number(d('#chart-llm-latency').points) > 0 && Number(d('#chart-llm-queue').points) > 0 && Number(d('#chart-llm-breaker').points) > 0 && !!document.querySelector(`#llm-share li[data-session-id="${big}"]`);
  }, bigId, async () => `llm body hidden ${await page.locator('#llm-body').getAttribute('hidden')}, latency ${await fed('#chart-llm-latency')} points, share "${await page.locator('#llm-share').innerText()}"`);
  await ask('PLOTTED', 'DRIVEN');
  const endpoint = await page.locator('#llm-endpoints tbody tr[data-endpoint="stub"]').innerText();
  check(/closed/.test(endpoint), `the stub endpoint's breaker is shown closed: ${endpoint}`);
  const breakerLegend = await page.locator('#chart-llm-breaker .chart-legend').innerText();
  check(breakerLegend.trim() === 'stub: closed', `the breaker plot's legend: ${breakerLegend}`);
  const share = await page.locator(`#llm-share li[data-session-id="${bigId}"]`).innerText();
  check(/100%/.test(share), `the only LLM session has all the dispatches: ${share}`);
  log(`fleet: frames ${await fed('#chart-frames')} points, p50 ${await fed('#chart-p50')} points, p99 ${await fed('#chart-p99')} points; LLM latency ${await fed('#chart-llm-latency')} points, queue ${await fed('#chart-llm-queue')} points, endpoint "${endpoint.replace(/\s+/g, ' ')}", share "${share.replace(/\s+/g, ' ')}"`);
  await accessibility(page, 'the fleet view');
  await shots('fleet');

  // 9. The LLM session's real graph at a step whose explanation names edges: its
  // subgraph's nodes are marked and exactly its edges are shown by default.
  {
    const hist = await api(`/v1/sessions/${encodeURIComponent(bigId)}/decisions?limit=1000`);
    const k = hist.decisions.findIndex((r) => (r.decision.explanation.subgraphs || []).some((sg) => (sg.edges || []).length > 0));
    check(k >= 0, `a decision of the LLM session explains itself with subgraph edges (${hist.decisions.length} decisions)`);
    const rec = hist.decisions[k];
    const g = await api(`/v1/sessions/${encodeURIComponent(bigId)}/graph?version=${rec.graph_version}`);
    // What the explanation names, as the page should mark it (subgraph labels and "a REL b").
    const label = new Map(g.nodes.map((n) => [n.id, n.label]));
    const nodes = new Set();
    let edges = 0;
    for (const sg of rec.decision.explanation.subgraphs) {
      const names = new Set([sg.center, ...sg.nodes]);
      for (const n of g.nodes) if (n.label === sg.center) nodes.add(n.id);
      for (const e of g.edges) {
        const [a, b] = [label.get(e.source), label.get(e.target)];
        if (!names.has(a) || !names.has(b) || !sg.edges.includes(`${a} ${e.relation} ${b}`)) continue;
        nodes.add(e.source);
        nodes.add(e.target);
        if (e.kind !== 'affiliation') edges += 1;
      }
    }
    check(nodes.size > 0, `the explanation of step ${rec.decision.step} (${JSON.stringify(rec.decision.explanation.subgraphs)}) names nodes of its graph (version ${g.version} for ${rec.graph_version}: ${JSON.stringify(g.nodes.map((n) => [n.id, n.kind, n.label]))}, edges ${JSON.stringify(g.edges)})`);
    await page.goto(`${base}/#/sessions/${encodeURIComponent(bigId)}`);
    await waitFor(page, 'the LLM session\'s history on the timeline', (n) => Number(document.querySelector('#timeline').max) + 1 >= n, hist.decisions.length);
    await page.locator('#timeline').fill(String(k));
    const want = { step: String(rec.decision.step), version: String(g.version), nodes: String(nodes.size), edges: String(edges) };
    await waitFor(page, `step ${rec.decision.step}'s explanation marked on its graph`, (w) => {
      const v = document.querySelector('#graph-view').dataset;
      return document.querySelector('#decision-body')?.dataset.step === w.step && v.version === w.version && v.explainedNodes === w.nodes && v.explanationEdges === w.edges && v.visibleEdges === w.edges;
    }, want, async () => JSON.stringify({ want, page: await graphState(), step: await page.locator('#decision-body').getAttribute('data-step') }));
    const marked = await page.evaluate(() => document.querySelector('#graph-canvas').sgnavCy.nodes('.explained').map((n) => n.id()).sort());
    check(JSON.stringify(marked) === JSON.stringify([...nodes].sort()), `the explained nodes are marked: ${marked} vs ${[...nodes]}`);
    await page.locator('#graph-canvas').scrollIntoViewIfNeeded();
    await page.screenshot({ path: join(shotDir, 'graph-explained-1280x800.png') });
    log(`LLM session: ${hist.decisions.length} decision records kept, ${Math.round(JSON.stringify(hist.decisions).length / hist.decisions.length)} bytes each as JSON on average`);
    log(`LLM session: step ${rec.decision.step} explains with ${JSON.stringify(rec.decision.explanation.subgraphs.map((sg) => sg.edges))}: ${nodes.size} nodes marked, ${edges} edges shown of ${g.edges.length}`);
  }

  // 10. A 300-node, 2,000-edge graph stays legible and fast (a fixture answers this
  // page's graph requests for the LLM session from here on).
  await page.route((url) => url.pathname === `/v1/sessions/${bigId}/graph`, (route) => route.fulfill({ json: fixture }));
  await page.goto(`${base}/#/`);
  await page.goto(`${base}/#/sessions/${encodeURIComponent(bigId)}`);
  await waitFor(page, 'the 300-node graph', (want) => document.querySelector('#graph-view').dataset.nodes === String(want), fixture.nodes.length, async () => JSON.stringify(await graphState()));
  let g = await graphState();
  const drawable = fixture.edges.filter((e) => e.kind !== 'affiliation').length;
  log(`big graph: ${fixture.nodes.length} nodes, ${fixture.edges.length} edges (${drawable} drawn as lines), layout ${g.layoutMs} ms, ${g.visibleEdges} edges visible by default`);
  check(Number(g.visibleEdges) === Number(g.explanationEdges), `by default only the explanation's edges show: ${g.visibleEdges} visible, ${g.explanationEdges} explained`);
  const [mean0, p950] = await frameTimes(page);
  await page.locator('#graph-all-relations').click();
  await waitFor(page, 'every relation shown', (n) => document.querySelector('#graph-view').dataset.visibleEdges === String(n), drawable);
  const [mean, p95, max] = await frameTimes(page);
  log(`frame time at ${fixture.nodes.length} nodes: ${mean0.toFixed(1)} ms mean, ${p950.toFixed(1)} ms p95 with the default edges; ${mean.toFixed(1)} ms mean, ${p95.toFixed(1)} ms p95, ${max.toFixed(1)} ms max with all ${drawable} edges`);
  check(p95 < 250, `frame time p95 ${p95.toFixed(1)} ms with every edge shown`);
  await page.locator('#graph-provenance input[data-provenance="llm"]').uncheck();
  const llmEdges = fixture.edges.filter((e) => e.kind !== 'affiliation' && e.provenance === 'llm').length;
  await waitFor(page, 'llm edges hidden', (n) => document.querySelector('#graph-view').dataset.visibleEdges === String(n), drawable - llmEdges);
  await page.locator('#graph-all-relations').click();
  await page.locator('#graph-relations input[data-relation="near"]').check();
  const nearEdges = fixture.edges.filter((e) => e.kind !== 'affiliation' && e.relation === 'near' && e.provenance !== 'llm').length;
  g = await graphState();
  check(Number(g.visibleEdges) >= nearEdges && Number(g.visibleEdges) <= nearEdges + Number(g.explanationEdges), `"near" alone shows its ${nearEdges} edges (plus the explanation's): ${g.visibleEdges}`);
  await page.locator('#graph-search').fill('lamp');
  const lamps = fixture.nodes.filter((n) => n.label.includes('lamp')).length;
  await waitFor(page, `${lamps} nodes found for "lamp"`, (n) => document.querySelector('#graph-view').dataset.matches === String(n), lamps);
  await page.locator('#graph-results button.result').first().click();
  await waitFor(page, 'a found node selected', () => /lamp/.test(document.querySelector('#node-details .node-label')?.textContent || ''));
  await accessibility(page, 'the 300-node graph');
  await page.locator('#graph-canvas').scrollIntoViewIfNeeded();
  await page.screenshot({ path: join(shotDir, 'graph-300-1280x800.png') });

  // 11. Deleted while open: the closed banner, and the history stays scrubbable.
  await page.goto(`${base}/#/sessions/${encodeURIComponent(sessionId)}`);
  await waitFor(page, 'the live stream again', () => document.querySelector('#conn')?.dataset.state === 'live');
  await ask('DELETE', 'DELETED', 60_000);
  await waitFor(page, 'the "session closed" banner', () => {
    const b = document.querySelector('#closed-banner');
    return b && !b.hidden && b.getBoundingClientRect().height > 0;
  });
  const banner = await page.locator('#closed-banner').innerText();
  await waitFor(page, 'the banner saying why it closed', () => document.querySelector('#closed-reason').textContent === 'It was deleted.', null, async () => `banner: ${await page.locator('#closed-banner').innerText()}`);
  check(/session closed/i.test(banner), `banner text: ${banner}`);
  check(!(await page.locator('#notice').isVisible()), `no error notice next to the banner: ${await page.locator('#notice').innerText()}`);
  await checkClosedTimeline('after it closed');
  await shots('session-closed');

  // 12. Opened afresh: a closed session is read from its history; listed as recent.
  await page.goto(`${base}/#/`);
  await page.reload();
  await waitFor(page, 'the closed session listed with its outcome', (sel) => document.querySelector(`${sel} td[data-label="Outcome"]`)?.textContent === 'found' && /closed/.test(document.querySelector(`${sel} td[data-label="State"]`)?.textContent || ''), row);
  await page.locator(`${row} a.session-link`).click();
  await waitFor(page, 'the closed session page, saying why it closed', () => !document.querySelector('#closed-banner').hidden && document.querySelector('#closed-reason').textContent === 'It was deleted.');
  await waitFor(page, `its ${last.step} decisions`, (n) => Number(document.querySelector('#timeline').max) + 1 === n, last.step);
  await checkClosedTimeline('opened closed');
  await accessibility(page, 'a closed session');

  // 12b. The server restarted on its store: the closed session is listed from the store,
  // and its page and timeline are read back from its stored frames.
  base = await ask('RESTART', 'RESTARTED', 120_000);
  await page.goto(`${base}/#/`);
  await waitFor(page, 'the closed session listed after a restart', (sel) => document.querySelector(`${sel} td[data-label="Outcome"]`)?.textContent === 'found' && /closed/.test(document.querySelector(`${sel} td[data-label="State"]`)?.textContent || ''), row);
  await page.locator(`${row} a.session-link`).click();
  await waitFor(page, 'the closed session page after a restart', () => !document.querySelector('#closed-banner').hidden && document.querySelector('#closed-reason').textContent === 'It was deleted.');
  await waitFor(page, `its ${last.step} decisions after a restart`, (n) => Number(document.querySelector('#timeline').max) + 1 === n, last.step);
  await checkClosedTimeline('after a restart');
  await shots('session-closed-restarted');

  // 13. A build without the npm libraries (no npm on the build machine) serves
  // js/vendor-absent.js as libs.js: the page draws the graph and the plots itself.
  const absent = readFileSync(new URL('../../src/api/dashboard/js/vendor-absent.js', import.meta.url), 'utf8');
  await page.route((url) => url.pathname === '/assets/vendor/libs.js', (route) => route.fulfill({ body: absent, contentType: 'text/javascript; charset=utf-8' }));
  await page.goto(`${base}/#/sessions/${encodeURIComponent(bigId)}`);
  await page.reload();
  await waitFor(page, 'the fallback drawing of the 300-node graph', (n) => {
    const v = document.querySelector('#graph-view').dataset;
    return v.renderer === 'svg' && v.nodes === String(n) && document.querySelectorAll('#graph-canvas .gnode').length === n;
  }, fixture.nodes.length, async () => JSON.stringify(await graphState()));
  check(await page.locator('#graph-library').isVisible(), 'the page says the libraries are not bundled');
  await page.locator('#graph-search').fill('lamp');
  await waitFor(page, 'the search in the fallback drawing', (n) => document.querySelector('#graph-view').dataset.matches === String(n), fixture.nodes.filter((n) => n.label.includes('lamp')).length);
  await page.locator('#graph-all-relations').click();
  await waitFor(page, 'every relation shown in the fallback drawing', (n) => document.querySelector('#graph-view').dataset.visibleEdges === String(n), fixture.edges.filter((e) => e.kind !== 'affiliation').length);
  await page.locator('.tabs a[data-view="fleet"]').click();
  await waitFor(page, 'the fallback plots fed', () => document.querySelector('#chart-frames svg') && Number(document.querySelector('#chart-frames').dataset.points || 0) > 0);
  log('without the bundled libraries: the SVG graph drawing (300 nodes, search, toggles) and SVG plots work');

  check(pageErrors.length === 0, `errors in the page:\n  ${pageErrors.join('\n  ')}`);
  console.log('PASS');

  // Scrubs a closed session to an early step: the panel, the overlay's trajectory and the
  // graph are those of that step.
  async function checkClosedTimeline(when) {
    const page0 = await api(`/v1/sessions/${encodeURIComponent(sessionId)}/decisions?limit=1000`);
    const records = page0.decisions;
    const k = Math.max(1, Math.floor(records.length / 3));
    const rec = records[k];
    const old = await api(`/v1/sessions/${encodeURIComponent(sessionId)}/graph?version=${rec.graph_version}`);
    const mapResp = await fetch(`${base}/v1/sessions/${encodeURIComponent(sessionId)}/map.png?step=${rec.decision.step}`);
    check(mapResp.ok, `GET map.png?step=${rec.decision.step}: ${mapResp.status}`);
    const mapStep = mapResp.headers.get('x-sgnav-map-step');
    const mapBytes = (await mapResp.arrayBuffer()).byteLength;
    check(Number(mapStep) <= rec.decision.step && Number(mapStep) >= 1, `the map snapshot for step ${rec.decision.step} is of step ${mapStep}`);
    await page.locator('#timeline').fill(String(k));
    await waitFor(page, `step ${rec.decision.step} shown (${when})`, (want) => {
      const v = document.querySelector('#graph-view').dataset;
      return document.querySelector('#decision-body')?.dataset.step === String(want.step) && document.querySelector('#map-overlay')?.dataset.step === String(want.step) && v.version === String(want.version) && document.querySelector('#map-image').dataset.mapStep === want.mapStep;
    }, { step: rec.decision.step, version: old.version, mapStep }, async () => JSON.stringify({ graph: await graphState(), overlay: await page.locator('#map-overlay').getAttribute('data-step'), mapStep: await page.locator('#map-image').getAttribute('data-map-step') }));
    // The trajectory: where the agent was for every decision up to that one.
    const traj = Number(await page.locator('#map-overlay').getAttribute('data-trajectory-points'));
    check(records.every((r) => Array.isArray(r.position) && r.position.length === 3), 'every record says where the agent was');
    check(traj === k + 1, `the trajectory ends at step ${rec.decision.step}: ${traj} points, ${k + 1} expected`);
    const nodes = Number((await graphState()).nodes);
    check(nodes === old.nodes.length, `the graph of that step (version ${old.version}, ${old.nodes.length} nodes) is shown: ${nodes} nodes`);
    check(await page.locator('#map-image').evaluate((img) => img.complete && img.naturalWidth > 0), 'the map image is there');
    const summary = await page.locator('#explanation-summary').innerText();
    check(summary === rec.decision.explanation.summary, `the explanation of that step: "${summary}"`);
    log(`closed timeline (${when}): step ${rec.decision.step}, graph version ${old.version} (${nodes} nodes), map of step ${mapStep} (${mapBytes} bytes), ${traj} trajectory points`);
  }
} catch (e) {
  failed = true;
  console.error(e instanceof CheckFailed ? `FAIL: ${e.message}` : `FAIL: ${e.stack || e}`);
  if (pageErrors.length) console.error(`errors in the page:\n  ${pageErrors.join('\n  ')}`);
  if (page) await page.screenshot({ path: join(shotDir, 'failure.png'), fullPage: true }).catch(() => {});
} finally {
  clearTimeout(watchdog);
  closeInput();
  if (context) await context.close().catch(() => {});
  if (userDataDir) rmSync(userDataDir, { recursive: true, force: true });
}
process.exit(failed ? 1 : 0);
