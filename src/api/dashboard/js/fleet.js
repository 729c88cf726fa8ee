// The fleet view: live plots of the whole service, polled every second from /metrics
// (frames/s, decision latency per stage, LLM latency and cache hit rate) and /v1/llm
// (queue depth, breakers per endpoint, each session's share of LLM dispatches).

import { ApiError, getLlm, getMetricsText } from './api.js';
import { $, DASH, clear, el, fmtCount, notice, setConn, setCrumbs, shortId, showView } from './dom.js';
import { chartsLibrary, createChart } from './charts.js';
import { counterSum, histograms, parseMetrics, quantileBetween } from './metrics.js';

const POLL_MS = 1000;
// Quantiles are over the observations of roughly the last WINDOW scrapes.
const WINDOW = 5;
const STAGES = ['decode', 'map', 'reason', 'plan', 'total'];
const BREAKER_TEXT = { closed: 'closed', half_open: 'half-open', open: 'open' };
// Plotted breaker states: 0 closed, 1 half-open, 2 open.
const BREAKER_LEVEL = { closed: 0, half_open: 1, open: 2 };
const BREAKER_NAMES = ['closed', 'half-open', 'open'];

export function fleetView() {
  showView('fleet');
  document.title = 'sgnav · fleet';
  setCrumbs([['fleet']]);
  setConn('polling');
  let stopped = false;
  let timer = null;
  const scrapes = []; // { t, samples }
  let lastLlm = null; // { t, status }
  $('#fleet-library').textContent = chartsLibrary === 'uplot' ? 'Plotted with uPlot.' : 'Plotted as plain SVG (the chart library is not bundled into this build).';

  const charts = {
    frames: createChart($('#chart-frames'), { unit: 'frames/s', series: ['accepted', 'all'] }),
    p50: createChart($('#chart-p50'), { unit: 'ms', series: STAGES }),
    p99: createChart($('#chart-p99'), { unit: 'ms', series: STAGES }),
    queue: createChart($('#chart-llm-queue'), { unit: 'questions', series: ['decision path', 'edges'] }),
    llmLatency: createChart($('#chart-llm-latency'), { unit: 'ms', series: ['p50', 'p99'] }),
    cache: createChart($('#chart-llm-cache'), { unit: '%', series: ['question cache', 'prompt cache'] }),
    breaker: createChart($('#chart-llm-breaker'), { unit: 'state', series: [], yMax: 2, format: (v) => BREAKER_NAMES[Math.round(v)] ?? String(v) }),
  };

  function fleetSample(now, samples) {
    const past = scrapes[Math.max(0, scrapes.length - WINDOW)];
    const prev = scrapes[scrapes.length - 1];
    const accepted = (m) => counterSum(m, 'sgnav_frames_total', (l) => l.outcome === 'accepted');
    const all = (m) => counterSum(m, 'sgnav_frames_total');
    const dt = prev ? now - prev.t : 0;
    charts.frames.push(now, dt > 0 ? [(accepted(samples) - accepted(prev.samples)) / dt, (all(samples) - all(prev.samples)) / dt] : [null, null]);
    const stagesNow = histograms(samples, 'sgnav_stage_duration_seconds', 'stage');
    const stagesThen = past ? histograms(past.samples, 'sgnav_stage_duration_seconds', 'stage') : new Map();
    const q = (p) => STAGES.map((s) => {
      const v = quantileBetween(stagesThen.get(s), stagesNow.get(s), p);
      return v === null ? null : 1000 * v;
    });
    charts.p50.push(now, q(0.5));
    charts.p99.push(now, q(0.99));
    const llmNow = histograms(samples, 'sgnav_llm_request_duration_seconds', null).get('');
    const llmThen = past ? histograms(past.samples, 'sgnav_llm_request_duration_seconds', null).get('') : null;
    const lq = (p) => {
      const v = quantileBetween(llmThen, llmNow, p);
      return v === null ? null : 1000 * v;
    };
    charts.llmLatency.push(now, [lq(0.5), lq(0.99)]);
  }

  function renderLlm(now, status) {
    const forbidden = !!status?.forbidden;
    const enabled = !forbidden && !!status?.enabled;
    $('#llm-forbidden').hidden = !forbidden;
    $('#llm-disabled').hidden = enabled || forbidden;
    $('#llm-body').hidden = !enabled;
    if (!enabled) return;
    const queue = status.queue || {};
    charts.queue.push(now, [queue.decision, queue.edge]);
    const prev = lastLlm?.status;
    const rate = (cache) => {
      const c = status.caches?.[cache];
      const p = prev?.caches?.[cache];
      if (!c || !p) return null;
      const hits = c.hits - p.hits;
      const lookups = hits + (c.misses - p.misses);
      return lookups > 0 ? (100 * hits) / lookups : null;
    };
    charts.cache.push(now, [rate('category'), rate('exact')]);
    const endpoints = (status.endpoints || []).filter((e) => e && typeof e.name === 'string');
    charts.breaker.setSeries(endpoints.map((e) => e.name));
    charts.breaker.push(now, endpoints.map((e) => BREAKER_LEVEL[e.breaker || 'closed'] ?? null));

    const tbody = $('#llm-endpoints tbody');
    clear(tbody);
    for (const e of status.endpoints || []) {
      const breaker = e.breaker || 'closed';
      tbody.append(
        el(
          'tr',
          { 'data-endpoint': e.name },
          el('th', { scope: 'row', text: e.name }),
          el('td', { text: e.model }),
          el('td', {}, el('span', { class: `badge breaker breaker-${breaker}`, text: BREAKER_TEXT[breaker] ?? breaker })),
          el('td', { class: 'num', text: `${fmtCount(e.in_flight)} / ${fmtCount(e.max_concurrent)}` }),
          el('td', { class: 'num', text: fmtCount(e.requests) }),
          el('td', { class: 'num', text: fmtCount(e.failures) }),
        ),
      );
    }

    const share = $('#llm-share');
    clear(share);
    const sessions = (status.sessions || []).filter((s) => s && typeof s.session_id === 'string');
    const total = sessions.reduce((a, s) => a + (s.dispatched || 0), 0);
    if (!sessions.length) share.append(el('li', { class: 'muted', text: 'No session has asked the LLM yet.' }));
    for (const s of sessions.sort((a, b) => (b.dispatched || 0) - (a.dispatched || 0))) {
      const frac = total > 0 ? (s.dispatched || 0) / total : 0;
      const bar = el('span', { class: 'share-bar' });
      bar.style.width = `${(100 * frac).toFixed(1)}%`;
      share.append(
        el(
          'li',
          { 'data-session-id': s.session_id },
          el('a', { href: `#/sessions/${encodeURIComponent(s.session_id)}`, text: shortId(s.session_id), title: s.session_id }),
          el('span', { class: 'share-track' }, bar),
          el('span', { class: 'num', text: `${(100 * frac).toFixed(0)}% (${fmtCount(s.dispatched)})` }),
        ),
      );
    }
    $('#llm-share-total').textContent = total > 0 ? `${total} dispatched in all` : DASH;
  }

  // The LLM pool's details are for admin keys; a viewer key sees a note instead.
  async function getLlmOrForbidden() {
    try {
      return await getLlm();
    } catch (e) {
      if (e instanceof ApiError && e.status === 403) return { forbidden: true };
      throw e;
    }
  }

  async function tick() {
    const now = Date.now() / 1000;
    try {
      const [text, llm] = await Promise.all([getMetricsText(), getLlmOrForbidden()]);
      if (stopped) return;
      const samples = parseMetrics(text);
      fleetSample(now, samples);
      scrapes.push({ t: now, samples });
      if (scrapes.length > WINDOW + 1) scrapes.shift();
      renderLlm(now, llm);
      lastLlm = { t: now, status: llm };
      $('#fleet-status').textContent = `${counterSum(samples, 'sgnav_active_sessions')} live sessions · updated ${new Date().toLocaleTimeString()}`;
      notice('fleet', null);
      setConn('polling');
    } catch (e) {
      if (stopped) return;
      notice('fleet', `Cannot read the service's metrics: ${e.message}. Retrying…`);
      setConn('reconnecting');
    } finally {
      if (!stopped) timer = setTimeout(tick, POLL_MS);
    }
  }
  tick();
  return () => {
    stopped = true;
    clearTimeout(timer);
    for (const c of Object.values(charts)) c.destroy();
  };
}
