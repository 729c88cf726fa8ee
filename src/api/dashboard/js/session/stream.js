// A live session's feed: the server-sent event stream (session, decision, graph,
// lagged, closed) and a slow poll of GET /v1/sessions/{id} for the counters the stream
// does not carry. Reports to the view through `on`; ends when the view closes it.

import { ApiError, getSession, openEvents } from '../api.js';
import { notice, setConn, throttled } from '../dom.js';

const POLL_MS = 2000;
const MIN_INTERVAL_MS = 1000;
const RETRY_MS = 3000;

function parse(ev) {
  try {
    return JSON.parse(ev.data);
  } catch (_) {
    return null;
  }
}

// `on`: { info(info), decision(d), graph({version}), lagged(missed), closed(reason|null) }.
export function createStream(ctx, on) {
  const { id } = ctx;
  let es = null;

  async function fetchInfo() {
    try {
      const info = await getSession(id);
      if (ctx.alive()) {
        on.info(info);
        notice('session-poll', null);
      }
    } catch (e) {
      if (!ctx.alive()) return;
      if (e instanceof ApiError && e.status === 404) on.closed(null);
      else notice('session-poll', `Cannot read the session: ${e.message}. Retrying…`);
    }
  }
  const scheduleInfo = throttled(fetchInfo, MIN_INTERVAL_MS, ctx.alive);

  function poll() {
    scheduleInfo();
    ctx.later(poll, POLL_MS);
  }

  // True when the session turned out to be gone (and the view was told).
  async function checkGone() {
    try {
      await getSession(id);
      return false;
    } catch (e) {
      if (e instanceof ApiError && e.status === 404) {
        on.closed(null);
        return true;
      }
      return false;
    }
  }

  async function connect() {
    if (!ctx.alive()) return;
    setConn(es ? 'reconnecting' : 'connecting');
    let source;
    try {
      source = await openEvents(id);
    } catch (e) {
      if (!ctx.alive()) return;
      if (e instanceof ApiError && e.status === 404) {
        on.closed(null);
        return;
      }
      notice('sse', `Cannot open the live event stream: ${e.message}. Retrying…`);
      ctx.later(connect, RETRY_MS);
      return;
    }
    if (!ctx.alive()) {
      source.close();
      return;
    }
    es = source;
    source.onopen = () => {
      if (!ctx.alive()) return;
      setConn('live');
      notice('sse', null);
    };
    source.addEventListener('session', (ev) => on.info(parse(ev)));
    source.addEventListener('decision', (ev) => {
      const d = parse(ev);
      if (d && ctx.alive()) {
        on.decision(d);
        scheduleInfo();
      }
    });
    source.addEventListener('graph', (ev) => on.graph(parse(ev) || {}));
    source.addEventListener('lagged', (ev) => on.lagged(parse(ev)?.missed));
    source.addEventListener('closed', (ev) => on.closed(parse(ev)?.reason ?? null));
    source.onerror = async () => {
      if (!ctx.alive()) return;
      setConn('reconnecting');
      const gone = await checkGone();
      if (gone || !ctx.alive()) return;
      notice('sse', 'The live event stream was interrupted. Reconnecting…');
      // A ticket is good for one connection: reconnect with a new one rather than let
      // EventSource retry the old URL.
      source.close();
      ctx.later(connect, RETRY_MS);
    };
  }

  return {
    start() {
      connect();
      ctx.later(poll, POLL_MS);
    },
    stop() {
      if (es) es.close();
      scheduleInfo.cancel();
    },
  };
}
