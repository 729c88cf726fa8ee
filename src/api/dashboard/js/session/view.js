// One session's page, live or closed: wires the feed (stream.js), the decision history
// and scrubbing (timeline.js), the decision panel, the map and the scene graph. A live
// session follows its event stream; a closed or failed one (still kept by the service)
// is read from its history, and a live one that closes stays scrubbable.

import { ApiError, getDecisions, getSession } from '../api.js';
import { $, DASH, OUTCOME_TEXT, clear, clearNotices, el, facts, fmtAgo, fmtClock, fmtCount, fmtRate, isNum, notice, setConn, setCrumbs, shortId, showView } from '../dom.js';
import { createStream } from './stream.js';
import { createTimeline } from './timeline.js';
import { createDecisionPanel } from './decision.js';
import { createMap } from './map.js';
import { createGraph } from './graph.js';

const CLOSE_REASONS = {
  deleted: 'It was deleted.',
  idle: 'It was closed after being idle.',
  shutdown: 'The server shut down.',
  dropped: 'The server dropped it.',
};

function resetDom() {
  $('#closed-banner').hidden = true;
  $('#closed-reason').textContent = '';
  $('#session-view').classList.remove('is-closed');
  for (const sel of ['#s-facts', '#decision-meta', '#explanation-subgraphs', '#goal-candidate', '#timings tbody', '#map-overlay']) clear($(sel));
  $('#explanation-summary').textContent = '';
  const details = $('#node-details');
  clear(details);
  delete details.dataset.nodeId;
  details.append(el('p', { class: 'muted', text: 'Click a node, or find one by its label, to see its details.' }));
}

export function sessionView(id) {
  showView('session');
  document.title = `sgnav · ${shortId(id)}`;
  setCrumbs([['sessions', '#/'], [shortId(id), null, id]]);
  resetDom();

  const st = {
    stopped: false,
    closed: false,
    info: null,
    records: [], // { decision, graph_version (null until known), decided_at_s }, by seq
    dropped: 0,
    index: -1,
    live: true,
    selected: null,
    timers: new Set(),
  };
  const ctx = {
    id,
    st,
    // Still following the live session.
    alive: () => !st.stopped && !st.closed,
    // The page is still this session's (closed or not).
    shown: () => !st.stopped,
    later(fn, ms) {
      const t = setTimeout(() => {
        st.timers.delete(t);
        if (ctx.alive()) fn();
      }, ms);
      st.timers.add(t);
    },
    current: () => (st.index >= 0 ? st.records[st.index] ?? null : null),
    selectNode(nodeId) {
      st.selected = nodeId;
      graph.selected();
      map.draw();
    },
    nodeLabel: (nodeId) => graph.nodeLabel(nodeId),
  };

  const decision = createDecisionPanel(ctx);
  const map = createMap(ctx);
  const graph = createGraph(ctx);
  const timeline = createTimeline(ctx, () => {
    decision.render();
    map.showStep();
    graph.showStep();
  });
  ctx.graphVersionOf = (rec) => timeline.graphVersionOf(rec);

  function renderHeader() {
    const i = st.info || {};
    $('#s-goal').textContent = i.goal ?? DASH;
    const mode = $('#s-mode');
    mode.textContent = i.mode ?? '';
    mode.className = `badge mode-${i.mode}`;
    const state = $('#s-state');
    state.textContent = i.state ?? '';
    state.className = `badge state state-${i.state}`;
    facts($('#s-facts'), [
      ['session', id, 'session_id'],
      ['goal label', i.goal_label ?? DASH, 'goal_label'],
      ['policy', i.options?.policy ?? DASH, 'policy'],
      ['outcome', OUTCOME_TEXT[i.outcome] ?? i.outcome ?? DASH, 'outcome'],
      ['steps', i.step ?? DASH, 'step'],
      ['frames', i.frames ?? DASH, 'frames'],
      ['last decision', isNum(i.last_decision_at_s) ? `${fmtClock(i.last_decision_at_s)} (${fmtAgo(i.last_decision_at_s)})` : DASH, 'last_decision'],
      ['LLM calls', fmtCount(i.reasoning?.llm_calls), 'llm_calls'],
      ['LLM fallbacks', fmtCount(i.reasoning?.llm_fallbacks), 'llm_fallbacks'],
      ['uncached protocol', fmtCount(i.reasoning?.uncached_protocol_requests), 'uncached_protocol_requests'],
      ['cache hit rate', fmtRate(i.reasoning?.cache_hit_rate), 'cache_hit_rate'],
    ]);
  }

  function applyInfo(info) {
    if (!info || typeof info !== 'object') return;
    const framesBefore = st.info?.frames;
    st.info = Object.assign(st.info || {}, info);
    renderHeader();
    if (info.state === 'failed') notice('session', `This session failed: ${info.error || 'unknown error'}`);
    if (!st.records.length) decision.render();
    if (framesBefore !== undefined && info.frames !== framesBefore) map.schedule();
  }

  // The session is no longer live: stop following it; its history stays on the page.
  function markClosed(reason) {
    if (st.closed || st.stopped) return;
    st.closed = true;
    stream.stop();
    for (const t of st.timers) clearTimeout(t);
    st.timers.clear();
    map.cancel();
    graph.cancel();
    clearNotices();
    if (st.info && st.info.state === 'active') st.info.state = 'closed';
    renderHeader();
    setConn('closed');
    const sayReason = (r) => {
      $('#closed-reason').textContent = CLOSE_REASONS[r] || r || 'The server no longer has this session live (deleted, idle or failed).';
    };
    sayReason(reason);
    $('#closed-banner').hidden = false;
    $('#session-view').classList.add('is-closed');
    // What the service kept of it: the rest of the history, the final map and graph.
    (async () => {
      try {
        const page = await getDecisions(id, null, 1);
        if (!ctx.shown()) return;
        applyInfo(page.session);
        // The history knows why it closed even when this page only saw it disappear.
        if (page.session?.close_reason) sayReason(page.session.close_reason);
        await timeline.loadHistory();
        await map.loadOnce();
        await graph.loadLatest();
      } catch (e) {
        if (ctx.shown() && !(e instanceof ApiError && e.status === 404)) notice('history', `Cannot read the session's history: ${e.message}`);
      }
    })();
  }

  const stream = createStream(ctx, {
    info: applyInfo,
    decision(d) {
      timeline.addLive(d);
      st.info = Object.assign(st.info || {}, { step: d.step, mode: d.mode, last_seq: d.seq });
      renderHeader();
      map.schedule();
    },
    graph: (g) => graph.onVersion(g.version),
    lagged(missed) {
      notice('lagged', `The event stream fell behind and skipped ${missed ?? 'some'} events; they are read back from the history.`);
      timeline.loadHistory();
      graph.schedule();
      map.schedule();
    },
    closed: markClosed,
  });

  renderHeader();
  decision.render();
  timeline.render();
  (async () => {
    let live = null;
    try {
      live = await getSession(id);
    } catch (e) {
      if (!(e instanceof ApiError && e.status === 404)) notice('session-poll', `Cannot read the session: ${e.message}. Retrying…`);
    }
    if (st.stopped) return;
    if (live) {
      applyInfo(live);
      stream.start();
      map.schedule();
      graph.schedule();
      await timeline.loadHistory();
      return;
    }
    // Not live: a recently closed session the service still keeps, or none.
    try {
      const page = await getDecisions(id, null, 1);
      if (st.stopped) return;
      applyInfo(page.session);
      markClosed(page.session?.close_reason ?? null);
    } catch (e) {
      if (st.stopped) return;
      if (e instanceof ApiError && e.status === 404) markClosed('This session does not exist (any more) on the server.');
      else notice('session-poll', `Cannot read the session: ${e.message}`);
    }
  })();

  return () => {
    st.stopped = true;
    stream.stop();
    for (const t of st.timers) clearTimeout(t);
    map.cancel();
    graph.cancel();
    timeline.destroy();
    map.destroy();
    graph.destroy();
  };
}
