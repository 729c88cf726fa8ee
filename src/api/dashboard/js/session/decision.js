// The decision panel: the selected step's action, target, frontier scores, explanation
// (the subgraphs it rests on), goal candidate with re-perception credibility, and stage
// timings.

import { $, DASH, clear, el, facts, fmt, fmtClock, fmtPoint, isNum } from '../dom.js';

const TOP_FRONTIERS = 5;

export function createDecisionPanel(ctx) {
  const { st } = ctx;

  function renderCandidate(c) {
    const box = $('#goal-candidate');
    clear(box);
    if (!c) {
      box.append(el('p', { class: 'muted', text: 'No goal candidate at this step.' }));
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

  function renderFrontiers(d) {
    const tbody = $('#frontiers tbody');
    clear(tbody);
    const fs = (Array.isArray(d.frontiers) ? d.frontiers : []).filter((f) => isNum(f?.score)).sort((a, b) => b.score - a.score);
    $('#frontiers-empty').hidden = fs.length > 0;
    $('#frontiers').hidden = fs.length === 0;
    for (const f of fs.slice(0, TOP_FRONTIERS)) {
      const chosen = d.target?.kind === 'frontier' && d.target.frontier_id === f.id;
      tbody.append(
        el('tr', { class: chosen ? 'chosen' : null, 'data-frontier-id': f.id }, el('th', { scope: 'row', text: `#${f.id}${chosen ? ' (target)' : ''}` }), el('td', { class: 'num', text: f.score.toFixed(3) }), el('td', { class: 'num', text: `${fmt(f.distance_m, 1)} m` })),
      );
    }
    $('#frontiers-caption').textContent = fs.length > TOP_FRONTIERS ? `top ${TOP_FRONTIERS} of ${fs.length}` : `${fs.length} reachable`;
  }

  function render() {
    const cur = ctx.current();
    const body = $('#decision-body');
    const empty = $('#decision-empty');
    if (!cur) {
      body.hidden = true;
      empty.hidden = false;
      const i = st.info || {};
      const parts = ['No decision yet.'];
      if (isNum(i.last_decision_at_s)) parts.push(`The last one was made at ${fmtClock(i.last_decision_at_s)}.`);
      if (i.mode === 'done') parts.push('This session is finished (mode done).');
      empty.textContent = parts.join(' ');
      $('#decision-when').textContent = '';
      return;
    }
    const d = cur.decision;
    body.hidden = false;
    empty.hidden = true;
    body.dataset.step = String(d.step);
    body.dataset.seq = String(d.seq);
    $('#decision-when').textContent = isNum(cur.decided_at_s) ? `decided ${fmtClock(cur.decided_at_s)}` : '';
    const t = d.target || {};
    facts($('#decision-meta'), [
      ['step', d.step ?? DASH, 'step'],
      ['seq', d.seq ?? DASH, 'seq'],
      ['action', d.action ?? DASH, 'action'],
      ['mode', d.mode ?? DASH, 'mode'],
      ['target', t.kind ? `${t.kind}${t.node_id ? ` ${ctx.nodeLabel(t.node_id)}` : ''}${isNum(t.frontier_id) ? ` #${t.frontier_id}` : ''}` : DASH, 'target'],
      ['target at', fmtPoint(t.position), 'target_position'],
      ['distance', isNum(t.distance_m) ? `${t.distance_m.toFixed(2)} m` : DASH, 'distance'],
      ['score', isNum(t.score) ? t.score.toFixed(3) : DASH, 'score'],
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
          el('div', { class: 'sg-head' }, el('strong', { text: ctx.nodeLabel(sg.center) }), ` · ${(sg.nodes || []).length} nodes · ${(sg.edges || []).length} edges · ${fmt(sg.distance_m)} m · ${sg.provenance === 'llm' ? 'LLM' : 'embedded'}`),
          el('div', { class: 'sg-reason', text: sg.reason || '' }),
          (sg.edges || []).length ? el('div', { class: 'sg-edges muted small', text: sg.edges.join('; ') }) : null,
        ),
      );
    }
    renderFrontiers(d);
    renderCandidate(d.goal_candidate);
    renderTimings(d.timings_ms);
  }

  return { render };
}
