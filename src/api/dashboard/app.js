// sgnav dashboard. Reads only the public API: GET /v1/sessions, /v1/sessions/{id},
// /v1/sessions/{id}/graph, /v1/sessions/{id}/map.png and the SSE stream
// /v1/sessions/{id}/events. No external requests, no framework.
'use strict';

(() => {
  const SVG_NS = 'http://www.w3.org/2000/svg';
  const SESSIONS_POLL_MS = 1000;
  const SESSION_POLL_MS = 2000;
  const SESSION_MIN_INTERVAL_MS = 1000;
  const MAP_MIN_INTERVAL_MS = 1000;
  const GRAPH_MIN_INTERVAL_MS = 500;
  const RETRY_MS = 3000;
  const MAX_DECISIONS = 5000;
  const CLOSE_REASONS = {
    deleted: 'It was deleted.',
    idle: 'It was closed after being idle.',
    shutdown: 'The server shut down.',
    dropped: 'The server dropped it.',
  };

  const $ = (sel) => document.querySelector(sel);

  // ---- DOM helpers (text only: nothing from the API is parsed as HTML) ----

  function el(tag, attrs, ...children) {
    const node = document.createElement(tag);
    setAttrs(node, attrs);
    append(node, children);
    return node;
  }

  function svg(tag, attrs, ...children) {
    const node = document.createElementNS(SVG_NS, tag);
    setAttrs(node, attrs);
    append(node, children);
    return node;
  }

  function setAttrs(node, attrs) {
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === undefined || v === null || v === false) continue;
      if (k === 'text') node.textContent = String(v);
      else node.setAttribute(k, v === true ? '' : String(v));
    }
  }

  function append(node, children) {
    for (const c of children.flat()) {
      if (c === undefined || c === null || c === false) continue;
      node.append(c instanceof Node ? c : document.createTextNode(String(c)));
    }
  }

  function clear(node) {
    while (node.firstChild) node.removeChild(node.firstChild);
  }

  function facts(dl, rows) {
    clear(dl);
    for (const [name, value, field] of rows) {
      dl.append(el('div', { class: 'fact' }, el('dt', { text: name }), el('dd', { text: value, 'data-field': field })));
    }
  }

  // ---- formatting ----

  const DASH = '—';
  const isNum = (x) => typeof x === 'number' && Number.isFinite(x);
  const fmt = (x, digits = 2) => (isNum(x) ? x.toFixed(digits) : DASH);
  const fmtCount = (x) => (isNum(x) ? String(x) : DASH);
  const fmtRate = (x) => (isNum(x) ? `${(100 * x).toFixed(0)}%` : DASH);
  const fmtPoint = (p) => (Array.isArray(p) && p.every(isNum) ? `(${p.map((v) => v.toFixed(2)).join(', ')}) m` : DASH);
  const shortId = (id) => (id.length > 10 ? `${id.slice(0, 8)}…` : id);

  function fmtClock(unixS) {
    if (!isNum(unixS)) return DASH;
    return new Date(unixS * 1000).toLocaleTimeString();
  }

  function fmtAgo(unixS) {
    if (!isNum(unixS)) return DASH;
    const s = Math.max(0, Date.now() / 1000 - unixS);
    if (s < 1) return 'just now';
    if (s < 90) return `${Math.round(s)} s ago`;
    if (s < 5400) return `${Math.round(s / 60)} min ago`;
    return `${Math.round(s / 3600)} h ago`;
  }

  // ---- API ----

  class ApiError extends Error {
    constructor(status, message) {
      super(message);
      this.status = status;
    }
  }

  async function problemOf(resp) {
    let detail = '';
    try {
      const body = await resp.json();
      if (body && typeof body.detail === 'string') detail = body.detail;
    } catch (_) {
      // not a problem document
    }
    return new ApiError(resp.status, detail || `HTTP ${resp.status} ${resp.statusText}`.trim());
  }

  async function request(path) {
    let resp;
    try {
      resp = await fetch(path, { cache: 'no-store', headers: { accept: 'application/json' } });
    } catch (e) {
      throw new ApiError(0, 'cannot reach the service');
    }
    if (!resp.ok) throw await problemOf(resp);
    return resp;
  }

  async function getJson(path) {
    const resp = await request(path);
    try {
      return await resp.json();
    } catch (e) {
      throw new ApiError(resp.status, 'the answer was not valid JSON');
    }
  }

  const sessionPath = (id, tail = '') => `/v1/sessions/${encodeURIComponent(id)}${tail}`;

  // ---- notices and connection state ----

  const notices = new Map();

  function notice(key, message) {
    if (message) notices.set(key, message);
    else notices.delete(key);
    const box = $('#notice');
    clear(box);
    for (const m of notices.values()) box.append(el('div', { text: m }));
    box.hidden = notices.size === 0;
  }

  function clearNotices() {
    notices.clear();
    notice('', null);
  }

  const CONN_TEXT = {
    idle: '',
    polling: 'polling',
    connecting: 'connecting…',
    live: 'live',
    reconnecting: 'reconnecting…',
    closed: 'session closed',
  };

  function setConn(state) {
    const c = $('#conn');
    c.dataset.state = state;
    c.textContent = CONN_TEXT[state] || state;
  }

  function setCrumbs(id) {
    const nav = $('#crumbs');
    clear(nav);
    nav.append(el('a', { href: '#/', text: 'sessions' }));
    if (id) nav.append(el('span', { class: 'sep', text: '/' }), el('span', { text: shortId(id), title: id }));
  }

  // Runs `fn` at most once per `interval`; calls during a run or the wait coalesce.
  function throttled(fn, interval, alive) {
    let last = 0;
    let timer = null;
    let running = false;
    let again = false;
    const schedule = (delay = 0) => {
      if (!alive()) return;
      if (running) {
        again = true;
        return;
      }
      if (timer) return;
      const wait = Math.max(delay, last + interval - Date.now(), 0);
      timer = setTimeout(run, wait);
    };
    const run = async () => {
      timer = null;
      if (!alive()) return;
      running = true;
      last = Date.now();
      try {
        await fn();
      } catch (e) {
        console.warn(e);
      } finally {
        running = false;
        if (again) {
          again = false;
          schedule();
        }
      }
    };
    schedule.cancel = () => {
      clearTimeout(timer);
      timer = null;
      again = false;
    };
    return schedule;
  }

  // ---- sessions page ----

  function sessionsView() {
    $('#sessions-view').hidden = false;
    $('#session-view').hidden = true;
    document.title = 'sgnav · sessions';
    setCrumbs(null);
    setConn('polling');
    let stopped = false;
    let timer = null;
    const rows = new Map();
    const tbody = $('#sessions-table tbody');
    clear(tbody);

    const COLS = ['Session', 'Goal', 'Mode', 'State', 'Steps', 'Frames', 'Last decision', 'LLM calls', 'Cache hit rate'];

    function rowFor(id) {
      let tr = rows.get(id);
      if (!tr) {
        tr = el('tr', { 'data-session-id': id, class: 'session-row' });
        COLS.forEach((name, i) => tr.append(el('td', { 'data-label': name, class: i >= 4 && i !== 6 ? 'num' : null })));
        const href = `#/sessions/${encodeURIComponent(id)}`;
        tr.cells[0].append(el('a', { href, class: 'session-link', title: id, text: shortId(id) }));
        tr.addEventListener('click', (ev) => {
          if (!(ev.target instanceof Element && ev.target.closest('a'))) location.hash = href;
        });
        rows.set(id, tr);
      }
      return tr;
    }

    function render(sessions) {
      const seen = new Set();
      sessions.forEach((s, i) => {
        if (!s || typeof s.session_id !== 'string') return;
        seen.add(s.session_id);
        const tr = rowFor(s.session_id);
        const c = tr.cells;
        c[1].textContent = s.goal ?? DASH;
        c[2].textContent = s.mode ?? DASH;
        c[2].className = `mode mode-${s.mode}`;
        c[3].textContent = s.state ?? DASH;
        c[3].className = `state state-${s.state}`;
        c[4].textContent = s.step ?? DASH;
        c[5].textContent = s.frames ?? DASH;
        c[6].textContent = fmtAgo(s.last_decision_at_s);
        c[6].title = fmtClock(s.last_decision_at_s);
        c[7].textContent = fmtCount(s.reasoning?.llm_calls);
        c[8].textContent = fmtRate(s.reasoning?.cache_hit_rate);
        if (tbody.children[i] !== tr) tbody.insertBefore(tr, tbody.children[i] || null);
      });
      for (const [id, tr] of rows) {
        if (!seen.has(id)) {
          tr.remove();
          rows.delete(id);
        }
      }
      $('#sessions-empty').hidden = rows.size !== 0;
      $('#sessions-table').hidden = rows.size === 0;
      $('#sessions-status').textContent = `${rows.size} live · updated ${new Date().toLocaleTimeString()}`;
    }

    async function tick() {
      try {
        const body = await getJson('/v1/sessions');
        if (stopped) return;
        render(Array.isArray(body.sessions) ? body.sessions : []);
        notice('sessions', null);
        setConn('polling');
      } catch (e) {
        if (stopped) return;
        notice('sessions', `Cannot list sessions: ${e.message}. Retrying…`);
        setConn('reconnecting');
      } finally {
        if (!stopped) timer = setTimeout(tick, SESSIONS_POLL_MS);
      }
    }
    tick();
    return () => {
      stopped = true;
      clearTimeout(timer);
    };
  }

  // ---- session page ----

  function sessionView(id) {
    $('#sessions-view').hidden = true;
    $('#session-view').hidden = false;
    document.title = `sgnav · ${shortId(id)}`;
    setCrumbs(id);

    const st = {
      id,
      stopped: false,
      closed: false,
      info: null,
      decisions: [], // { d, at } in arrival order
      dropped: 0,
      index: -1,
      live: true,
      graph: null,
      layout: null, // node id -> { x, y } anchor in graph space
      selected: null,
      map: null, // { ox, oy, cell, w, h, placed }
      mapUrl: null,
      explored: null, // pixel box of known cells
      fit: true,
      es: null,
      timers: new Set(),
      graphWidth: 0,
    };
    const alive = () => !st.stopped && !st.closed;
    const later = (fn, ms) => {
      const t = setTimeout(() => {
        st.timers.delete(t);
        if (alive()) fn();
      }, ms);
      st.timers.add(t);
    };

    resetDom();

    // -- closing --

    function markClosed(reason) {
      if (st.closed || st.stopped) return;
      st.closed = true;
      if (st.es) st.es.close();
      for (const t of st.timers) clearTimeout(t);
      st.timers.clear();
      scheduleMap.cancel();
      scheduleGraph.cancel();
      scheduleInfo.cancel();
      clearNotices();
      if (st.info) {
        st.info.state = 'closed';
        renderHeader();
      }
      setConn('closed');
      $('#closed-reason').textContent = CLOSE_REASONS[reason] || reason || 'The server no longer knows this session (deleted, idle or failed).';
      $('#closed-banner').hidden = false;
      $('#session-view').classList.add('is-closed');
    }

    function handleError(key, what, e, retry) {
      if (!alive()) return;
      if (e instanceof ApiError && e.status === 404) {
        markClosed(null);
        return;
      }
      notice(key, `${what}: ${e.message}. Retrying…`);
      if (retry) later(retry, RETRY_MS);
    }

    // -- session info --

    function applyInfo(info) {
      if (!info || typeof info !== 'object') return;
      st.info = Object.assign(st.info || {}, info);
      renderHeader();
      if (info.state === 'failed') notice('session', `This session failed: ${info.error || 'unknown error'}`);
      if (st.decisions.length === 0) renderDecision();
    }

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
        ['steps', i.step ?? DASH, 'step'],
        ['frames', i.frames ?? DASH, 'frames'],
        ['last decision', isNum(i.last_decision_at_s) ? `${fmtClock(i.last_decision_at_s)} (${fmtAgo(i.last_decision_at_s)})` : DASH, 'last_decision'],
        ['LLM calls', fmtCount(i.reasoning?.llm_calls), 'llm_calls'],
        ['LLM fallbacks', fmtCount(i.reasoning?.llm_fallbacks), 'llm_fallbacks'],
        ['uncached protocol', fmtCount(i.reasoning?.uncached_protocol_requests), 'uncached_protocol_requests'],
        ['cache hit rate', fmtRate(i.reasoning?.cache_hit_rate), 'cache_hit_rate'],
      ]);
    }

    async function fetchInfo() {
      try {
        const info = await getJson(sessionPath(id));
        if (!alive()) return;
        const framesBefore = st.info?.frames;
        applyInfo(info);
        notice('session-poll', null);
        if (framesBefore !== undefined && info.frames !== framesBefore) scheduleMap();
      } catch (e) {
        if (!alive()) return;
        if (e instanceof ApiError && e.status === 404) {
          markClosed(null);
          return;
        }
        notice('session-poll', `Cannot read the session: ${e.message}. Retrying…`);
      }
    }

    function pollInfo() {
      scheduleInfo();
      later(pollInfo, SESSION_POLL_MS);
    }

    // -- live events --

    function parse(ev) {
      try {
        return JSON.parse(ev.data);
      } catch (_) {
        return null;
      }
    }

    function connect() {
      if (!alive()) return;
      setConn(st.es ? 'reconnecting' : 'connecting');
      const es = new EventSource(sessionPath(id, '/events'));
      st.es = es;
      es.onopen = () => {
        if (!alive()) return;
        setConn('live');
        notice('sse', null);
      };
      es.addEventListener('session', (ev) => applyInfo(parse(ev)));
      es.addEventListener('decision', (ev) => {
        const d = parse(ev);
        if (d && alive()) onDecision(d);
      });
      es.addEventListener('graph', () => scheduleGraph());
      es.addEventListener('lagged', (ev) => {
        const m = parse(ev);
        notice('lagged', `The event stream fell behind and skipped ${m?.missed ?? 'some'} events: the timeline has gaps.`);
        scheduleGraph();
        scheduleMap();
      });
      es.addEventListener('closed', (ev) => markClosed(parse(ev)?.reason));
      es.onerror = async () => {
        if (!alive()) return;
        setConn('reconnecting');
        const gone = await checkGone();
        if (gone || !alive()) return;
        notice('sse', 'The live event stream was interrupted. Reconnecting…');
        if (es.readyState === EventSource.CLOSED) later(connect, RETRY_MS);
      };
    }

    async function checkGone() {
      try {
        await getJson(sessionPath(id));
        return false;
      } catch (e) {
        if (e instanceof ApiError && e.status === 404) {
          markClosed(null);
          return true;
        }
        return false;
      }
    }

    function onDecision(d) {
      st.decisions.push({ d, at: Date.now() });
      if (st.decisions.length > MAX_DECISIONS) {
        st.decisions.shift();
        st.dropped += 1;
        if (!st.live) st.index = Math.max(0, st.index - 1);
      }
      if (st.live) st.index = st.decisions.length - 1;
      st.info = Object.assign(st.info || {}, { step: d.step, mode: d.mode, last_seq: d.seq });
      renderHeader();
      renderTimeline();
      renderDecision();
      drawOverlay();
      scheduleMap();
      scheduleInfo();
    }

    // -- decision panel --

    function current() {
      return st.index >= 0 ? st.decisions[st.index] : null;
    }

    function nodeLabel(nodeId) {
      const n = st.graph?.nodes?.find((x) => x.id === nodeId);
      return n ? `${n.label} (${nodeId})` : nodeId;
    }

    function renderDecision() {
      const cur = current();
      const body = $('#decision-body');
      const empty = $('#decision-empty');
      if (!cur) {
        body.hidden = true;
        empty.hidden = false;
        const i = st.info || {};
        const parts = ['No decision received since this page opened; the API keeps no decision history, so decisions appear here as they happen.'];
        if (isNum(i.last_decision_at_s)) parts.push(`The last one was made at ${fmtClock(i.last_decision_at_s)}.`);
        if (i.mode === 'done') parts.push('This session is finished (mode done).');
        empty.textContent = parts.join(' ');
        $('#decision-when').textContent = '';
        return;
      }
      const d = cur.d;
      body.hidden = false;
      empty.hidden = true;
      body.dataset.step = String(d.step);
      body.dataset.seq = String(d.seq);
      $('#decision-when').textContent = `received ${new Date(cur.at).toLocaleTimeString()}`;
      const t = d.target || {};
      facts($('#decision-meta'), [
        ['step', d.step ?? DASH, 'step'],
        ['seq', d.seq ?? DASH, 'seq'],
        ['action', d.action ?? DASH, 'action'],
        ['mode', d.mode ?? DASH, 'mode'],
        ['target', t.kind ? `${t.kind}${t.node_id ? ` ${nodeLabel(t.node_id)}` : ''}${isNum(t.frontier_id) ? ` #${t.frontier_id}` : ''}` : DASH, 'target'],
        ['target at', fmtPoint(t.position), 'target_position'],
        ['distance', isNum(t.distance_m) ? `${t.distance_m.toFixed(2)} m` : DASH, 'distance'],
        ['waypoint', fmtPoint(d.waypoint), 'waypoint'],
        ['reason', t.reason || DASH, 'reason'],
      ]);
      const ex = d.explanation || {};
      $('#explanation-summary').textContent = ex.summary ?? '';
      const list = $('#explanation-subgraphs');
      clear(list);
      const subs = Array.isArray(ex.subgraphs) ? ex.subgraphs : [];
      if (subs.length === 0) list.append(el('li', { class: 'muted', text: 'No subgraphs in this explanation.' }));
      for (const sg of subs) {
        list.append(
          el(
            'li',
            { class: 'subgraph' },
            el('div', { class: 'sg-head' }, el('strong', { text: nodeLabel(sg.center) }), ` · ${(sg.nodes || []).length} nodes · ${(sg.edges || []).length} edges · ${fmt(sg.distance_m)} m · ${sg.provenance === 'llm' ? 'LLM' : 'embedded'}`),
            el('div', { class: 'sg-reason', text: sg.reason || '' }),
          ),
        );
      }
      renderCandidate(d.goal_candidate);
      renderTimings(d.timings_ms);
    }

    function renderCandidate(c) {
      const box = $('#goal-candidate');
      clear(box);
      if (!c) {
        box.append(el('p', { class: 'muted', text: 'No goal candidate yet.' }));
        return;
      }
      const cred = Number(c.credibility);
      const thr = Number(c.threshold);
      const above = isNum(cred) && isNum(thr) && cred >= thr;
      const scale = Math.max(1, isNum(cred) ? cred : 0, isNum(thr) ? thr : 0);
      const bar = el('div', { class: 'cred-bar', role: 'img', 'aria-label': `credibility ${fmt(cred)} against threshold ${fmt(thr)}` });
      const fill = el('div', { class: `cred-fill ${above ? 'ok' : 'below'}` });
      const mark = el('div', { class: 'cred-threshold', title: `threshold ${fmt(thr)}` });
      fill.style.width = `${Math.max(0, Math.min(100, ((isNum(cred) ? cred : 0) / scale) * 100))}%`;
      mark.style.left = `${Math.max(0, Math.min(100, ((isNum(thr) ? thr : 0) / scale) * 100))}%`;
      bar.append(fill, mark);
      box.append(
        el('div', { class: 'cand-head' }, el('strong', { text: c.label ?? DASH }), ` ${c.node_id ?? ''}`),
        bar,
        el('p', { id: 'goal-credibility', class: above ? 'ok' : 'below', text: `credibility ${fmt(cred)} ${above ? '≥' : '<'} threshold ${fmt(thr)} (${above ? 'above' : 'below'} threshold)` }),
        el('p', { class: 'muted small', text: `${c.observations ?? DASH} observations · ${isNum(c.distance_m) ? c.distance_m.toFixed(2) : DASH} m away · at ${fmtPoint(c.position)}` }),
      );
    }

    function renderTimings(t) {
      const tbody = $('#timings tbody');
      clear(tbody);
      if (!t || typeof t !== 'object') return;
      const total = isNum(t.total) && t.total > 0 ? t.total : Math.max(0, ...Object.values(t).filter(isNum));
      const keys = Object.keys(t).filter((k) => k !== 'total').concat('total' in t ? ['total'] : []);
      for (const k of keys) {
        const v = t[k];
        const bar = el('div', { class: 'tbar' });
        bar.style.width = `${total > 0 && isNum(v) ? Math.min(100, (v / total) * 100) : 0}%`;
        tbody.append(el('tr', { class: k === 'total' ? 'total' : null }, el('th', { scope: 'row', text: k }), el('td', { class: 'num', text: `${fmt(v, 3)} ms` }), el('td', { class: 'tbar-cell' }, bar)));
      }
    }

    // -- timeline --

    function renderTimeline() {
      const n = st.decisions.length;
      const range = $('#timeline');
      range.max = String(Math.max(0, n - 1));
      range.value = String(Math.max(0, st.index));
      range.disabled = n <= 1;
      $('#timeline-prev').disabled = st.index <= 0;
      $('#timeline-next').disabled = st.index >= n - 1;
      const liveBtn = $('#timeline-live');
      liveBtn.setAttribute('aria-pressed', String(st.live));
      liveBtn.classList.toggle('on', st.live);
      const cur = current();
      $('#timeline-label').textContent = cur
        ? `decision ${st.index + 1} of ${n} · step ${cur.d.step}${st.live ? ' · following live' : ''}${st.dropped ? ` · ${st.dropped} oldest dropped` : ''}`
        : 'no decisions received yet';
    }

    function select(index, live) {
      const n = st.decisions.length;
      if (n === 0) return;
      st.index = Math.max(0, Math.min(n - 1, index));
      st.live = live ?? st.index === n - 1;
      renderTimeline();
      renderDecision();
      drawOverlay();
    }

    // -- map --

    const img = $('#map-image');
    const overlay = $('#map-overlay');

    async function loadMap() {
      if (!alive()) return;
      // The newest decision this page had when asking: the image is at least that fresh.
      const step = st.decisions.length ? st.decisions[st.decisions.length - 1].d.step : null;
      let resp;
      try {
        resp = await request(sessionPath(id, '/map.png'));
      } catch (e) {
        handleError('map', 'Cannot load the map', e, scheduleMap);
        return;
      }
      const header = (name) => parseFloat(resp.headers.get(name) ?? '');
      const placement = { ox: header('x-sgnav-origin-x-m'), oy: header('x-sgnav-origin-y-m'), cell: header('x-sgnav-cell-m') };
      const blob = await resp.blob();
      if (!alive()) return;
      const url = URL.createObjectURL(blob);
      try {
        await new Promise((resolve, reject) => {
          img.onload = resolve;
          img.onerror = () => reject(new Error('the map image could not be decoded'));
          img.src = url;
        });
      } catch (e) {
        URL.revokeObjectURL(url);
        notice('map', `${e.message}. Retrying…`);
        later(scheduleMap, RETRY_MS);
        return;
      }
      if (st.mapUrl) URL.revokeObjectURL(st.mapUrl);
      st.mapUrl = url;
      if (step !== null) img.dataset.step = String(step);
      $('#map-view').dataset.loadedAt = new Date().toLocaleTimeString();
      const placed = isNum(placement.ox) && isNum(placement.oy) && isNum(placement.cell) && placement.cell > 0;
      st.map = { ...placement, w: img.naturalWidth, h: img.naturalHeight, placed };
      notice('map', placed ? null : 'The map has no placement headers: the overlay is hidden.');
      st.explored = knownBox(img);
      $('#map-empty').hidden = true;
      $('#map-view').classList.add('loaded');
      drawOverlay();
    }

    // Pixel box of the known part of the map: everything that differs from the colour of
    // the top-left corner (unknown on any map centred on the first pose).
    function knownBox(image) {
      try {
        const w = image.naturalWidth;
        const h = image.naturalHeight;
        const canvas = document.createElement('canvas');
        canvas.width = w;
        canvas.height = h;
        const ctx = canvas.getContext('2d', { willReadFrequently: true });
        ctx.drawImage(image, 0, 0);
        const px = ctx.getImageData(0, 0, w, h).data;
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

    function toPx(p) {
      const m = st.map;
      return [(p[0] - m.ox) / m.cell, m.h - (p[1] - m.oy) / m.cell];
    }

    const validPoint = (p) => Array.isArray(p) && p.length >= 2 && isNum(p[0]) && isNum(p[1]);

    function overlayPoints() {
      const upto = st.index;
      const traj = [];
      for (let i = 0; i <= upto; i++) {
        const p = st.decisions[i].d.path?.[0];
        if (validPoint(p)) traj.push(toPx(p));
      }
      const d = current()?.d;
      return {
        traj,
        path: (d?.path || []).filter(validPoint).map(toPx),
        target: validPoint(d?.target?.position) ? toPx(d.target.position) : null,
        goal: validPoint(d?.goal_candidate?.position) ? toPx(d.goal_candidate.position) : null,
        agent: validPoint(d?.path?.[0]) ? toPx(d.path[0]) : null,
        frontiers: (Array.isArray(d?.frontiers) ? d.frontiers : [])
          .filter((f) => validPoint(f?.position) && isNum(f?.score))
          .map((f) => ({ px: toPx(f.position), score: f.score, id: f.id, distance: f.distance_m })),
      };
    }

    // Crops the view (image and overlay together) to the explored area, as a square-ish
    // box of at least 4 m, or shows the whole map.
    function layoutMap(points) {
      const m = st.map;
      let roi = { x: 0, y: 0, w: m.w, h: m.h };
      if (st.fit) {
        const xs = [];
        const ys = [];
        if (st.explored) xs.push(st.explored.x0, st.explored.x1), ys.push(st.explored.y0, st.explored.y1);
        if (m.placed) {
          for (const p of [...points.traj, ...points.path, points.target, points.goal]) {
            if (p) xs.push(p[0]), ys.push(p[1]);
          }
        }
        if (xs.length) {
          const minSize = m.placed ? 4 / m.cell : 80;
          const bw = Math.max(...xs) - Math.min(...xs);
          const bh = Math.max(...ys) - Math.min(...ys);
          const pad = Math.max(0.5 / (m.cell || 0.05), 0.08 * Math.max(bw, bh));
          const size = Math.min(Math.max(m.w, m.h), Math.max(minSize, bw + 2 * pad, bh + 2 * pad));
          const w = Math.min(m.w, size);
          const h = Math.min(m.h, size);
          const cx = (Math.max(...xs) + Math.min(...xs)) / 2;
          const cy = (Math.max(...ys) + Math.min(...ys)) / 2;
          roi = {
            x: Math.max(0, Math.min(m.w - w, cx - w / 2)),
            y: Math.max(0, Math.min(m.h - h, cy - h / 2)),
            w,
            h,
          };
        }
      }
      const view = $('#map-view');
      const stage = $('#map-stage');
      view.style.aspectRatio = `${roi.w} / ${roi.h}`;
      stage.style.width = `${(m.w / roi.w) * 100}%`;
      stage.style.height = `${(m.h / roi.h) * 100}%`;
      stage.style.left = `${(-roi.x / roi.w) * 100}%`;
      stage.style.top = `${(-roi.y / roi.h) * 100}%`;
      return roi;
    }

    function drawOverlay() {
      clear(overlay);
      const m = st.map;
      if (!m) return;
      const points = m.placed ? overlayPoints() : { traj: [], path: [], target: null, goal: null, agent: null, frontiers: [] };
      const roi = layoutMap(points);
      overlay.setAttribute('viewBox', `0 0 ${m.w} ${m.h}`);
      overlay.setAttribute('preserveAspectRatio', 'none');
      if (!m.placed) return;
      const u = roi.w / 100; // one percent of the visible width
      const line = (pts, cls) => svg('polyline', { class: cls, points: pts.map((p) => `${p[0].toFixed(2)},${p[1].toFixed(2)}`).join(' '), 'vector-effect': 'non-scaling-stroke' });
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
              { class: 'ov-frontier', 'data-frontier-id': f.id, cx: f.px[0], cy: f.px[1], r: 1.3 * u, fill: `hsl(${hue} 85% 50%)`, 'vector-effect': 'non-scaling-stroke' },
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
            svg('circle', { cx: x, cy: y, r, 'vector-effect': 'non-scaling-stroke' }),
            svg('line', { x1: x - 1.6 * r, y1: y, x2: x + 1.6 * r, y2: y, 'vector-effect': 'non-scaling-stroke' }),
            svg('line', { x1: x, y1: y - 1.6 * r, x2: x, y2: y + 1.6 * r, 'vector-effect': 'non-scaling-stroke' }),
            svg('title', { text: 'target' }),
          ),
        );
      }
      if (points.goal) {
        const [x, y] = points.goal;
        const r = 2.2 * u;
        overlay.append(svg('polygon', { class: 'ov-goal', points: `${x},${y - r} ${x + r},${y} ${x},${y + r} ${x - r},${y}`, 'vector-effect': 'non-scaling-stroke' }, svg('title', { text: 'goal candidate' })));
      }
      if (points.agent) {
        overlay.append(svg('circle', { class: 'ov-agent', cx: points.agent[0], cy: points.agent[1], r: 1.1 * u, 'vector-effect': 'non-scaling-stroke' }, svg('title', { text: 'agent' })));
      }
    }

    // -- scene graph --

    const graphSvg = $('#graph-svg');
    const KIND_RANK = { object: 0, group: 1, room: 2 };
    const PILL_H = 28;
    const HEAD_H = 22;
    const PAD = 10;
    const GAP = 14;
    let measureCtx = null;

    function textWidth(s) {
      if (!measureCtx) {
        measureCtx = document.createElement('canvas').getContext('2d');
        measureCtx.font = '12px system-ui, sans-serif';
      }
      return measureCtx ? measureCtx.measureText(s).width : s.length * 7;
    }

    function truncate(s, maxW) {
      if (textWidth(s) <= maxW) return s;
      let t = s;
      while (t.length > 1 && textWidth(`${t}…`) > maxW) t = t.slice(0, -1);
      return `${t}…`;
    }

    async function loadGraph() {
      if (!alive()) return;
      try {
        const g = await getJson(sessionPath(id, '/graph'));
        if (!alive()) return;
        st.graph = g;
        notice('graph', null);
        renderGraph();
        renderDecision();
      } catch (e) {
        handleError('graph', 'Cannot load the scene graph', e, scheduleGraph);
      }
    }

    // Space above every row for the edge arcs (only when there are edges to draw).
    let lane = 0;

    // Flow layout: boxes left to right, wrapping at maxW.
    function flow(boxes, maxW) {
      let x = 0;
      let y = lane;
      let rowH = 0;
      let w = 0;
      for (const b of boxes) {
        if (x > 0 && x + b.w > maxW) {
          x = 0;
          y += rowH + GAP + lane;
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
      if (kids.length === 0) {
        return { node, kids, w: Math.min(maxW, Math.max(56, labelW + 24)), h: PILL_H };
      }
      const inner = flow(kids, maxW - 2 * PAD);
      return { node, kids, w: Math.max(inner.w, labelW) + 2 * PAD, h: HEAD_H + inner.h + PAD };
    }

    function renderGraph() {
      const g = st.graph;
      clear(graphSvg);
      const nodes = Array.isArray(g?.nodes) ? g.nodes.filter((n) => n && typeof n.id === 'string') : [];
      const edges = Array.isArray(g?.edges) ? g.edges : [];
      const byId = new Map(nodes.map((n) => [n.id, n]));
      graphSvg.dataset.version = String(g?.version ?? '');
      $('#graph-meta').textContent = g ? `version ${g.version} · ${nodes.length} nodes · ${edges.length} edges` : '';
      $('#graph-empty').hidden = nodes.length !== 0;

      // Containment from affiliation edges: the lower-ranked end sits inside the other.
      const parent = new Map();
      const nested = new Set();
      edges.forEach((e, i) => {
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
      // Guard against cycles (cannot happen with strict ranks, but data is data).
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

      const width = Math.max(260, Math.floor(graphSvg.parentElement.clientWidth || 600));
      st.graphWidth = width;
      const margin = 8;
      lane = edges.some((e, i) => !nested.has(i) && byId.has(e?.source) && byId.has(e?.target) && e.source !== e.target) ? 24 : 0;
      const boxes = roots.map((n) => measure(n, children, width - 2 * margin));
      const top = flow(boxes, width - 2 * margin);
      const height = Math.max(60, top.h + 2 * margin);
      graphSvg.setAttribute('viewBox', `0 0 ${width} ${height}`);
      graphSvg.setAttribute('width', String(width));
      graphSvg.setAttribute('height', String(height));

      const defs = svg('defs', {});
      for (const prov of ['llm', 'vlm', 'geometry', 'rule', 'other']) {
        defs.append(svg('marker', { id: `arrow-${prov}`, viewBox: '0 0 10 10', refX: 9, refY: 5, markerWidth: 7, markerHeight: 7, orient: 'auto-start-reverse', class: `arrow prov-${prov}` }, svg('path', { d: 'M0,0 L10,5 L0,10 z' })));
      }
      graphSvg.append(defs);
      const nodeLayer = svg('g', { class: 'nodes' });
      const edgeLayer = svg('g', { class: 'edges' });
      graphSvg.append(nodeLayer, edgeLayer);
      const anchors = new Map();

      const place = (b, ox, oy) => {
        const x = ox + b.x;
        const y = oy + b.y;
        const n = b.node;
        const container = b.kids.length > 0;
        const group = svg('g', {
          class: `gnode kind-${n.kind}${container ? ' container' : ''}${st.selected === n.id ? ' selected' : ''}`,
          'data-node-id': n.id,
          tabindex: 0,
          role: 'button',
          'aria-label': `${n.kind} ${n.label}`,
        });
        group.append(svg('title', { text: `${n.kind} ${n.label} · confidence ${fmt(n.confidence)}` }));
        if (container) {
          group.append(svg('rect', { class: 'gbox', x, y, width: b.w, height: b.h, rx: 8 }));
          group.append(svg('text', { class: 'glabel head', x: x + PAD, y: y + 15, text: truncate(`${n.label}`, b.w - 2 * PAD) }));
          anchors.set(n.id, [x + b.w / 2, y]);
        } else {
          group.append(svg('rect', { class: 'gbox', x, y, width: b.w, height: b.h, rx: b.h / 2 }));
          group.append(svg('text', { class: 'glabel', x: x + b.w / 2, y: y + b.h / 2 + 4, 'text-anchor': 'middle', text: truncate(n.label || n.id, b.w - 16) }));
          anchors.set(n.id, [x + b.w / 2, y]);
        }
        group.addEventListener('click', () => selectNode(n.id));
        group.addEventListener('keydown', (ev) => {
          if (ev.key === 'Enter' || ev.key === ' ') {
            ev.preventDefault();
            selectNode(n.id);
          }
        });
        nodeLayer.append(group);
        for (const k of b.kids) place(k, x + PAD, y + HEAD_H);
      };
      for (const b of boxes) place(b, margin, margin);
      st.layout = anchors;

      // Other edges: arcs over the nodes between their top-centre anchors (rows have a lane
      // of space above them), labelled with the relation at the apex.
      const pairCount = new Map();
      edges.forEach((e, i) => {
        if (nested.has(i)) return;
        const a = anchors.get(e?.source);
        const b = anchors.get(e?.target);
        if (!a || !b || e.source === e.target) return;
        const key = [e.source, e.target].sort().join('\u0000');
        const k = pairCount.get(key) || 0;
        pairCount.set(key, k + 1);
        const lift = 2 * (lane - 4) + Math.min(24, 0.05 * Math.abs(b[0] - a[0])) + 12 * k;
        const cx = (a[0] + b[0]) / 2;
        const cy = Math.min(a[1], b[1]) - lift;
        const prov = ['llm', 'vlm', 'geometry', 'rule'].includes(e.provenance) ? e.provenance : 'other';
        const range = e.range === 'long' ? 'long' : 'short';
        const cls = `gedge range-${range} prov-${prov} ekind-${e.kind}`;
        const grp = svg('g', { class: cls });
        grp.append(svg('path', { d: `M${a[0]},${a[1]} Q${cx},${cy} ${b[0]},${b[1]}`, 'marker-end': `url(#arrow-${prov})` }));
        // The curve's midpoint (t = 0.5) of a quadratic Bézier.
        const lx = 0.25 * a[0] + 0.5 * cx + 0.25 * b[0];
        const ly = 0.25 * a[1] + 0.5 * cy + 0.25 * b[1];
        grp.append(svg('text', { class: 'elabel', x: lx, y: ly + 4, 'text-anchor': 'middle', text: e.relation || e.kind || '' }));
        grp.append(svg('title', { text: `${byId.get(e.source)?.label} ${e.relation} ${byId.get(e.target)?.label} (${e.kind}, ${range} range, ${e.provenance})` }));
        edgeLayer.append(grp);
      });

      renderNodeDetails();
    }

    function selectNode(nodeId) {
      st.selected = nodeId;
      for (const g of graphSvg.querySelectorAll('.gnode')) g.classList.toggle('selected', g.dataset.nodeId === nodeId);
      renderNodeDetails();
    }

    function renderNodeDetails() {
      const box = $('#node-details');
      if (!st.selected) return;
      clear(box);
      const nodes = st.graph?.nodes || [];
      const n = nodes.find((x) => x.id === st.selected);
      if (!n) {
        box.append(el('p', { class: 'muted', text: `Node ${st.selected} is no longer in the graph (version ${st.graph?.version ?? DASH}).` }));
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
        [
          'labels',
          Array.isArray(n.label_histogram) && n.label_histogram.length
            ? n.label_histogram.map((l) => `${l.label} ×${l.count}`).join(', ')
            : DASH,
          'label_histogram',
        ],
        ['position', fmtPoint(n.position), 'position'],
        ['bbox min', fmtPoint(min), 'bbox_min'],
        ['bbox max', fmtPoint(max), 'bbox_max'],
        ['bbox size', size && size.every(isNum) ? `${size.map((v) => v.toFixed(2)).join(' × ')} m` : DASH, 'bbox_size'],
      ]);
      box.append(dl);
      const edges = (st.graph?.edges || []).filter((e) => e && (e.source === n.id || e.target === n.id));
      if (edges.length) {
        const label = (nid) => nodes.find((x) => x.id === nid)?.label ?? nid;
        box.append(
          el('h4', { text: `edges (${edges.length})` }),
          el('ul', { class: 'edge-list' }, edges.map((e) => el('li', { text: `${label(e.source)} — ${e.relation} → ${label(e.target)} · ${e.kind}, ${e.range}, ${e.provenance}` }))),
        );
      }
    }

    // -- wiring --

    const scheduleMap = throttled(loadMap, MAP_MIN_INTERVAL_MS, alive);
    const scheduleGraph = throttled(loadGraph, GRAPH_MIN_INTERVAL_MS, alive);
    const scheduleInfo = throttled(fetchInfo, SESSION_MIN_INTERVAL_MS, alive);

    const onRange = () => select(Number($('#timeline').value));
    const onPrev = () => select(st.index - 1, false);
    const onNext = () => select(st.index + 1);
    const onLive = () => select(st.decisions.length - 1, true);
    const onFit = () => {
      st.fit = !st.fit;
      const b = $('#map-fit');
      b.setAttribute('aria-pressed', String(st.fit));
      b.textContent = st.fit ? 'Zoomed to explored area' : 'Whole map';
      drawOverlay();
    };
    let resizeTimer = null;
    const onResize = () => {
      clearTimeout(resizeTimer);
      resizeTimer = setTimeout(() => {
        if (st.stopped || !st.graph) return;
        const w = Math.floor(graphSvg.parentElement.clientWidth || 0);
        if (Math.abs(w - st.graphWidth) > 8) renderGraph();
      }, 150);
    };
    $('#timeline').addEventListener('input', onRange);
    $('#timeline-prev').addEventListener('click', onPrev);
    $('#timeline-next').addEventListener('click', onNext);
    $('#timeline-live').addEventListener('click', onLive);
    $('#map-fit').addEventListener('click', onFit);
    window.addEventListener('resize', onResize);

    renderHeader();
    renderDecision();
    renderTimeline();
    (async () => {
      try {
        applyInfo(await getJson(sessionPath(id)));
      } catch (e) {
        if (e instanceof ApiError && e.status === 404) {
          markClosed('This session does not exist (any more) on the server.');
          return;
        }
        notice('session-poll', `Cannot read the session: ${e.message}. Retrying…`);
      }
      if (!alive()) return;
      connect();
      scheduleMap();
      scheduleGraph();
      later(pollInfo, SESSION_POLL_MS);
    })();

    return () => {
      st.stopped = true;
      if (st.es) st.es.close();
      for (const t of st.timers) clearTimeout(t);
      scheduleMap.cancel();
      scheduleGraph.cancel();
      scheduleInfo.cancel();
      clearTimeout(resizeTimer);
      if (st.mapUrl) URL.revokeObjectURL(st.mapUrl);
      $('#timeline').removeEventListener('input', onRange);
      $('#timeline-prev').removeEventListener('click', onPrev);
      $('#timeline-next').removeEventListener('click', onNext);
      $('#timeline-live').removeEventListener('click', onLive);
      $('#map-fit').removeEventListener('click', onFit);
      window.removeEventListener('resize', onResize);
    };
  }

  function resetDom() {
    $('#closed-banner').hidden = true;
    $('#closed-reason').textContent = '';
    $('#session-view').classList.remove('is-closed');
    for (const sel of ['#s-facts', '#decision-meta', '#explanation-subgraphs', '#goal-candidate', '#timings tbody', '#map-overlay', '#graph-svg']) clear($(sel));
    $('#explanation-summary').textContent = '';
    $('#graph-meta').textContent = '';
    $('#graph-svg').removeAttribute('data-version');
    const details = $('#node-details');
    clear(details);
    delete details.dataset.nodeId;
    details.append(el('p', { class: 'muted', text: 'Click a node to see its details.' }));
    const img = $('#map-image');
    img.removeAttribute('src');
    $('#map-view').classList.remove('loaded');
    $('#map-empty').hidden = false;
    $('#map-empty').textContent = 'Loading map…';
    $('#map-fit').setAttribute('aria-pressed', 'true');
    $('#map-fit').textContent = 'Zoomed to explored area';
  }

  // ---- routing ----

  let stopView = null;

  function route() {
    if (stopView) stopView();
    stopView = null;
    clearNotices();
    const m = /^#\/sessions\/([^/]+)\/?$/.exec(location.hash);
    if (m) {
      let id;
      try {
        id = decodeURIComponent(m[1]);
      } catch (_) {
        id = m[1];
      }
      stopView = sessionView(id);
    } else {
      stopView = sessionsView();
    }
    window.scrollTo(0, 0);
  }

  window.addEventListener('hashchange', route);
  route();
})();
