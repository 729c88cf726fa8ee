// DOM and formatting helpers shared by every view. Text only: nothing from the API is
// ever parsed as HTML.

const SVG_NS = 'http://www.w3.org/2000/svg';

export const $ = (sel) => document.querySelector(sel);

export function setAttrs(node, attrs) {
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'text') node.textContent = String(v);
    else node.setAttribute(k, v === true ? '' : String(v));
  }
}

export function append(node, children) {
  for (const c of children.flat()) {
    if (c === undefined || c === null || c === false) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
}

export function el(tag, attrs, ...children) {
  const node = document.createElement(tag);
  setAttrs(node, attrs);
  append(node, children);
  return node;
}

export function svg(tag, attrs, ...children) {
  const node = document.createElementNS(SVG_NS, tag);
  setAttrs(node, attrs);
  append(node, children);
  return node;
}

export function clear(node) {
  while (node.firstChild) node.removeChild(node.firstChild);
}

// Fills a <dl> with [name, value, field] rows.
export function facts(dl, rows) {
  clear(dl);
  for (const [name, value, field] of rows) {
    dl.append(el('div', { class: 'fact' }, el('dt', { text: name }), el('dd', { text: value, 'data-field': field })));
  }
}

// ---- formatting ----

export const DASH = '—';
export const isNum = (x) => typeof x === 'number' && Number.isFinite(x);
export const fmt = (x, digits = 2) => (isNum(x) ? x.toFixed(digits) : DASH);
export const fmtCount = (x) => (isNum(x) ? String(x) : DASH);
export const fmtRate = (x) => (isNum(x) ? `${(100 * x).toFixed(0)}%` : DASH);
export const fmtPoint = (p) => (Array.isArray(p) && p.every(isNum) ? `(${p.map((v) => v.toFixed(2)).join(', ')}) m` : DASH);
export const shortId = (id) => (id.length > 10 ? `${id.slice(0, 8)}…` : id);

export function fmtClock(unixS) {
  if (!isNum(unixS)) return DASH;
  return new Date(unixS * 1000).toLocaleTimeString();
}

export function fmtAgo(unixS) {
  if (!isNum(unixS)) return DASH;
  const s = Math.max(0, Date.now() / 1000 - unixS);
  if (s < 1) return 'just now';
  if (s < 90) return `${Math.round(s)} s ago`;
  if (s < 5400) return `${Math.round(s / 60)} min ago`;
  return `${Math.round(s / 3600)} h ago`;
}

export const OUTCOME_TEXT = { unfinished: 'in progress', found: 'found', gave_up: 'gave up', budget: 'budget' };

// ---- notices and connection state ----

const notices = new Map();

export function notice(key, message) {
  if (message) notices.set(key, message);
  else notices.delete(key);
  const box = $('#notice');
  clear(box);
  for (const m of notices.values()) box.append(el('div', { text: m }));
  box.hidden = notices.size === 0;
}

export function clearNotices() {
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

export function setConn(state) {
  const c = $('#conn');
  c.dataset.state = state;
  c.textContent = CONN_TEXT[state] || state;
}

// Breadcrumbs: [text, href?] parts after the home link.
export function setCrumbs(parts) {
  const nav = $('#crumbs');
  clear(nav);
  for (const [text, href, title] of parts) {
    if (nav.firstChild) nav.append(el('span', { class: 'sep', text: '/' }));
    nav.append(href ? el('a', { href, text }) : el('span', { text, title }));
  }
}

export function showView(name) {
  for (const v of ['sessions', 'session', 'fleet']) $(`#${v}-view`).hidden = v !== name;
  for (const a of document.querySelectorAll('.tabs a')) {
    if (a.dataset.view === name || (name === 'session' && a.dataset.view === 'sessions')) a.setAttribute('aria-current', 'page');
    else a.removeAttribute('aria-current');
  }
}

// Runs `fn` at most once per `interval`; calls during a run or the wait coalesce.
export function throttled(fn, interval, alive) {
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
