// The sessions page: live sessions and the recently closed ones the service still keeps
// (GET /v1/sessions?include_recent=true), polled every second, with a text search and
// filters by state and outcome.

import { listSessions } from './api.js';
import { $, DASH, OUTCOME_TEXT, clear, el, fmtAgo, fmtClock, fmtCount, fmtRate, notice, setConn, setCrumbs, shortId, showView } from './dom.js';

const POLL_MS = 1000;
const COLS = ['Session', 'Goal', 'Policy', 'State', 'Outcome', 'Steps', 'Frames', 'Last decision', 'LLM calls', 'Cache hit rate'];
const NUMERIC = new Set(['Steps', 'Frames', 'LLM calls', 'Cache hit rate']);

// Whether session `s` passes the page's filters.
function matches(s, query, state, outcome) {
  if (state === 'live' && s.state !== 'active') return false;
  if (state === 'ended' && s.state === 'active') return false;
  if (outcome !== 'all' && (s.outcome ?? 'unfinished') !== outcome) return false;
  if (!query) return true;
  const hay = [s.session_id, s.goal, s.goal_label, s.options?.policy, s.state, s.mode, OUTCOME_TEXT[s.outcome], s.close_reason]
    .filter(Boolean)
    .join(' ')
    .toLowerCase();
  return query
    .toLowerCase()
    .split(/\s+/)
    .filter(Boolean)
    .every((w) => hay.includes(w));
}

export function sessionsView() {
  showView('sessions');
  document.title = 'sgnav · sessions';
  setCrumbs([]);
  setConn('polling');
  let stopped = false;
  let timer = null;
  let last = [];
  const rows = new Map();
  const tbody = $('#sessions-table tbody');
  clear(tbody);
  const search = $('#sessions-search');
  const stateSel = $('#sessions-state');
  const outcomeSel = $('#sessions-outcome');

  function rowFor(id) {
    let tr = rows.get(id);
    if (!tr) {
      tr = el('tr', { 'data-session-id': id, class: 'session-row' });
      for (const name of COLS) tr.append(el('td', { 'data-label': name, class: NUMERIC.has(name) ? 'num' : null }));
      const href = `#/sessions/${encodeURIComponent(id)}`;
      tr.cells[0].append(el('a', { href, class: 'session-link', title: id, text: shortId(id) }));
      tr.addEventListener('click', (ev) => {
        if (!(ev.target instanceof Element && ev.target.closest('a'))) location.hash = href;
      });
      rows.set(id, tr);
    }
    return tr;
  }

  function render() {
    const query = search.value.trim();
    const shown = last.filter((s) => s && typeof s.session_id === 'string' && matches(s, query, stateSel.value, outcomeSel.value));
    const seen = new Set();
    shown.forEach((s, i) => {
      seen.add(s.session_id);
      const tr = rowFor(s.session_id);
      const c = tr.cells;
      const outcome = s.outcome ?? 'unfinished';
      c[1].textContent = s.goal ?? DASH;
      c[2].textContent = s.options?.policy ?? DASH;
      c[3].textContent = s.state === 'active' ? 'live' : s.close_reason ? `${s.state} (${s.close_reason})` : (s.state ?? DASH);
      c[3].className = `state state-${s.state}`;
      c[4].textContent = OUTCOME_TEXT[outcome] ?? outcome;
      c[4].className = `outcome outcome-${outcome}`;
      c[5].textContent = s.step ?? DASH;
      c[6].textContent = s.frames ?? DASH;
      c[7].textContent = fmtAgo(s.last_decision_at_s);
      c[7].title = fmtClock(s.last_decision_at_s);
      c[8].textContent = fmtCount(s.reasoning?.llm_calls);
      c[9].textContent = fmtRate(s.reasoning?.cache_hit_rate);
      tr.classList.toggle('ended', s.state !== 'active');
      if (tbody.children[i] !== tr) tbody.insertBefore(tr, tbody.children[i] || null);
    });
    for (const [id, tr] of rows) {
      if (!seen.has(id)) {
        tr.remove();
        rows.delete(id);
      }
    }
    const live = last.filter((s) => s?.state === 'active').length;
    $('#sessions-empty').hidden = rows.size !== 0;
    $('#sessions-empty').textContent = last.length
      ? 'No session matches the search and filters.'
      : 'No live or recent sessions. Open one with POST /v1/sessions.';
    $('#sessions-table').hidden = rows.size === 0;
    $('#sessions-status').textContent = `${live} live · ${last.length - live} recent · ${rows.size} shown · updated ${new Date().toLocaleTimeString()}`;
  }

  async function tick() {
    try {
      const body = await listSessions(true);
      if (stopped) return;
      last = Array.isArray(body.sessions) ? body.sessions : [];
      render();
      notice('sessions', null);
      setConn('polling');
    } catch (e) {
      if (stopped) return;
      notice('sessions', `Cannot list sessions: ${e.message}. Retrying…`);
      setConn('reconnecting');
    } finally {
      if (!stopped) timer = setTimeout(tick, POLL_MS);
    }
  }
  const onFilter = () => render();
  search.addEventListener('input', onFilter);
  stateSel.addEventListener('change', onFilter);
  outcomeSel.addEventListener('change', onFilter);
  tick();
  return () => {
    stopped = true;
    clearTimeout(timer);
    search.removeEventListener('input', onFilter);
    stateSel.removeEventListener('change', onFilter);
    outcomeSel.removeEventListener('change', onFilter);
  };
}
