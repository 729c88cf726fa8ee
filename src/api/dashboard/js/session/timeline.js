// The session's decisions in seq order and the scrubber over them. The history comes
// from GET /v1/sessions/{id}/decisions (paged; bounded by the service), live decisions
// from the event stream are merged in by seq, and any step can be selected: the panel,
// map and graph then show that step ("following live" keeps the newest selected).

import { getDecisions } from '../api.js';
import { $, notice, throttled } from '../dom.js';

const PAGE = 1000;
const MAX_RECORDS = 5000;
// How often live decisions are read back from the history for what the event stream
// does not carry (where the agent was, the graph version).
const READ_BACK_MS = 2000;

export function createTimeline(ctx, onChange) {
  const { st } = ctx;
  let loading = null;

  // Binary search: index of the first record with seq >= `seq`.
  function lowerBound(seq) {
    let lo = 0;
    let hi = st.records.length;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (st.records[mid].decision.seq < seq) lo = mid + 1;
      else hi = mid;
    }
    return lo;
  }

  // Inserts or updates by seq; true when a new record was added.
  function merge(rec) {
    const seq = rec.decision?.seq;
    if (typeof seq !== 'number') return false;
    const i = lowerBound(seq);
    const there = st.records[i];
    if (there && there.decision.seq === seq) {
      if (rec.graph_version !== null && rec.graph_version !== undefined) there.graph_version = rec.graph_version;
      if (typeof rec.decided_at_s === 'number') there.decided_at_s = rec.decided_at_s;
      if (Array.isArray(rec.position)) there.position = rec.position;
      if (typeof rec.heading_rad === 'number') there.heading_rad = rec.heading_rad;
      return false;
    }
    st.records.splice(i, 0, rec);
    if (i <= st.index && !st.live) st.index += 1;
    if (st.records.length > MAX_RECORDS) {
      st.records.shift();
      st.dropped += 1;
      if (!st.live) st.index = Math.max(0, st.index - 1);
    }
    return true;
  }

  function render() {
    const n = st.records.length;
    const range = $('#timeline');
    range.max = String(Math.max(0, n - 1));
    range.value = String(Math.max(0, st.index));
    range.disabled = n <= 1;
    range.setAttribute('aria-valuetext', n ? `decision ${st.index + 1} of ${n}` : 'no decisions');
    $('#timeline-prev').disabled = st.index <= 0;
    $('#timeline-next').disabled = st.index >= n - 1;
    const liveBtn = $('#timeline-live');
    liveBtn.setAttribute('aria-pressed', String(st.live));
    liveBtn.classList.toggle('on', st.live);
    liveBtn.textContent = st.closed ? 'Last' : 'Live';
    const cur = ctx.current();
    const following = st.live ? (st.closed ? ' · at the last decision' : ' · following live') : '';
    $('#timeline-label').textContent = cur
      ? `decision ${st.index + 1} of ${n} · step ${cur.decision.step}${following}${st.dropped ? ` · ${st.dropped} oldest no longer kept` : ''}`
      : 'no decisions yet';
  }

  function changed() {
    render();
    onChange();
  }

  function select(index, live) {
    const n = st.records.length;
    if (n === 0) return;
    st.index = Math.max(0, Math.min(n - 1, index));
    st.live = live ?? st.index === n - 1;
    changed();
  }

  async function loadAll(from = null) {
    let after = from;
    for (;;) {
      const page = await getDecisions(ctx.id, after, PAGE);
      if (!ctx.shown()) return;
      st.dropped = Math.max(st.dropped, page.dropped || 0);
      for (const r of page.decisions || []) merge(r);
      if (page.next_after_seq === null || page.next_after_seq === undefined) break;
      after = page.next_after_seq;
    }
    notice('history', null);
    if (st.live) st.index = st.records.length - 1;
    changed();
  }

  const onRange = () => select(Number($('#timeline').value));
  const onPrev = () => select(st.index - 1, false);
  const onNext = () => select(st.index + 1);
  const onLive = () => select(st.records.length - 1, true);
  $('#timeline').addEventListener('input', onRange);
  $('#timeline-prev').addEventListener('click', onPrev);
  $('#timeline-next').addEventListener('click', onNext);
  $('#timeline-live').addEventListener('click', onLive);

  // Reads back the records the event stream delivered, from the first one without a
  // position on.
  const readBack = throttled(
    () => {
      const i = st.records.findIndex((r) => !Array.isArray(r.position));
      if (i < 0) return null;
      return api.loadHistory(i > 0 ? st.records[i - 1].decision.seq : null);
    },
    READ_BACK_MS,
    ctx.alive,
  );

  const api = {
    render,
    // A decision from the event stream (its graph version is read back when needed).
    addLive(d) {
      merge({ decision: d, graph_version: null, decided_at_s: Date.now() / 1000 });
      if (st.live) st.index = st.records.length - 1;
      changed();
      readBack();
    },
    // Reads the kept history (all of it, or after seq `from`), merging it in; one load
    // at a time.
    loadHistory(from = null) {
      if (!loading) {
        loading = loadAll(from)
          .catch((e) => {
            if (ctx.shown()) notice('history', `Cannot read the decision history: ${e.message}`);
          })
          .finally(() => {
            loading = null;
          });
      }
      return loading;
    },
    // Fills in the graph version of record `rec` from the history; null if not kept.
    async graphVersionOf(rec) {
      if (rec.graph_version !== null && rec.graph_version !== undefined) return rec.graph_version;
      const seq = rec.decision.seq;
      const page = await getDecisions(ctx.id, seq > 0 ? seq - 1 : null, 1);
      const r = (page.decisions || []).find((x) => x.decision?.seq === seq);
      if (r) merge(r);
      return rec.graph_version ?? null;
    },
    destroy() {
      readBack.cancel();
      $('#timeline').removeEventListener('input', onRange);
      $('#timeline-prev').removeEventListener('click', onPrev);
      $('#timeline-next').removeEventListener('click', onNext);
      $('#timeline-live').removeEventListener('click', onLive);
    },
  };
  return api;
}
