// The one module that talks to the service. Every request and event stream is built
// here. With authentication on, the viewer key the user typed is kept for this tab only
// (sessionStorage) and sent as `Authorization: Bearer`; an event stream, which
// EventSource cannot give headers, is opened with a short-lived ticket from
// POST /v1/sessions/{id}/events/ticket instead, so the key never appears in a URL.

export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

const KEY_ITEM = 'sgnav.api_key';

function storedKey() {
  try {
    return sessionStorage.getItem(KEY_ITEM) || '';
  } catch (_) {
    return '';
  }
}

// Shows the key form (once per page); the page reloads after a key is entered.
function askForKey(message) {
  const form = document.getElementById('key-form');
  if (!form || !form.hidden) return;
  const why = document.getElementById('key-why');
  if (why) why.textContent = message;
  form.hidden = false;
  form.onsubmit = (ev) => {
    ev.preventDefault();
    const input = document.getElementById('key-input');
    const key = input ? input.value.trim() : '';
    if (!key) return;
    try {
      sessionStorage.setItem(KEY_ITEM, key);
    } catch (_) {
      // storage refused: the key cannot be kept
    }
    location.reload();
  };
  const input = document.getElementById('key-input');
  if (input) input.focus();
}

// Headers of every request the dashboard makes.
function requestHeaders(accept) {
  const key = storedKey();
  return key ? { accept, authorization: `Bearer ${key}` } : { accept };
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

export async function request(path, accept = 'application/json', method = 'GET') {
  let resp;
  try {
    resp = await fetch(path, { method, cache: 'no-store', headers: requestHeaders(accept) });
  } catch (e) {
    throw new ApiError(0, 'cannot reach the service');
  }
  if (!resp.ok) {
    const problem = await problemOf(resp);
    if (resp.status === 401) {
      askForKey(storedKey()
        ? `The key was refused (${problem.message}). Enter a viewer key.`
        : 'This service needs an API key. Enter a viewer key; it is kept for this tab only.');
    }
    throw problem;
  }
  return resp;
}

export async function getJson(path) {
  const resp = await request(path);
  try {
    return await resp.json();
  } catch (e) {
    throw new ApiError(resp.status, 'the answer was not valid JSON');
  }
}

export const sessionPath = (id, tail = '') => `/v1/sessions/${encodeURIComponent(id)}${tail}`;

export const listSessions = (includeRecent) => getJson(`/v1/sessions${includeRecent ? '?include_recent=true' : ''}`);
export const getSession = (id) => getJson(sessionPath(id));
export const getDecisions = (id, afterSeq, limit) => {
  const q = new URLSearchParams();
  if (afterSeq !== null && afterSeq !== undefined) q.set('after_seq', String(afterSeq));
  if (limit) q.set('limit', String(limit));
  const qs = q.toString();
  return getJson(sessionPath(id, `/decisions${qs ? `?${qs}` : ''}`));
};
export const getGraph = (id, version) => getJson(sessionPath(id, `/graph${version === null || version === undefined ? '' : `?version=${version}`}`));
// The latest map, or with `step` the map as it was after that step (a kept snapshot).
export const getMap = (id, step = null) => request(sessionPath(id, `/map.png${step === null ? '' : `?step=${step}`}`), 'image/png');
export const getLlm = () => getJson('/v1/llm');
export async function getMetricsText() {
  const resp = await request('/metrics', 'application/openmetrics-text, text/plain');
  return resp.text();
}

// A session's event stream; with a key, through a ticket (EventSource sends no headers).
export async function openEvents(id) {
  const url = sessionPath(id, '/events');
  if (!storedKey()) return new EventSource(url);
  const resp = await request(sessionPath(id, '/events/ticket'), 'application/json', 'POST');
  const body = await resp.json();
  return new EventSource(`${url}?ticket=${encodeURIComponent(body.ticket)}`);
}
