// The one module that talks to the service. Every request and event stream is built
// here: `requestHeaders()` and `eventsUrl()` are the single place a viewer key would be
// added once bearer-key auth lands (a header for fetch; EventSource cannot send headers,
// so it would go in the URL or a cookie there).

export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

// Headers of every request the dashboard makes.
function requestHeaders(accept) {
  return { accept };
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

export async function request(path, accept = 'application/json') {
  let resp;
  try {
    resp = await fetch(path, { cache: 'no-store', headers: requestHeaders(accept) });
  } catch (e) {
    throw new ApiError(0, 'cannot reach the service');
  }
  if (!resp.ok) throw await problemOf(resp);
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

// The URL of a session's event stream.
function eventsUrl(id) {
  return sessionPath(id, '/events');
}

export function openEvents(id) {
  return new EventSource(eventsUrl(id));
}
