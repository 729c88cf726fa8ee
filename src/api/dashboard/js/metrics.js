// Reads the service's Prometheus/OpenMetrics text (GET /metrics) into samples, and turns
// counters and histograms into rates and quantiles between two scrapes.

// `name{a="x",b="y"} value` lines; comments and malformed lines are skipped.
const LINE = /^([a-zA-Z_:][a-zA-Z0-9_:]*)(?:\{(.*)\})?\s+(\S+)/;
const LABEL = /([a-zA-Z_][a-zA-Z0-9_]*)="((?:[^"\\]|\\.)*)"/g;

// Map of metric name -> [{ labels, value }].
export function parseMetrics(text) {
  const out = new Map();
  for (const line of text.split('\n')) {
    if (!line || line.startsWith('#')) continue;
    const m = LINE.exec(line);
    if (!m) continue;
    const value = Number(m[3]);
    if (!Number.isFinite(value) && m[3] !== '+Inf') continue;
    const labels = {};
    if (m[2]) {
      for (const l of m[2].matchAll(LABEL)) labels[l[1]] = l[2].replace(/\\(.)/g, '$1');
    }
    if (!out.has(m[1])) out.set(m[1], []);
    out.get(m[1]).push({ labels, value });
  }
  return out;
}

// Sum of a counter's samples whose labels pass `filter`.
export function counterSum(samples, name, filter = () => true) {
  let total = 0;
  for (const s of samples.get(name) || []) if (filter(s.labels)) total += s.value;
  return total;
}

// A histogram family grouped by one label: Map of label value -> { le: [bounds], counts:
// [cumulative counts], count, sum }, summing series that share the label value.
export function histograms(samples, base, groupBy) {
  const groups = new Map();
  const group = (labels) => {
    const key = groupBy ? labels[groupBy] ?? '' : '';
    if (!groups.has(key)) groups.set(key, { buckets: new Map(), count: 0, sum: 0 });
    return groups.get(key);
  };
  for (const s of samples.get(`${base}_bucket`) || []) {
    const le = s.labels.le === '+Inf' ? Infinity : Number(s.labels.le);
    if (Number.isNaN(le)) continue;
    const g = group(s.labels);
    g.buckets.set(le, (g.buckets.get(le) || 0) + s.value);
  }
  for (const s of samples.get(`${base}_count`) || []) group(s.labels).count += s.value;
  for (const s of samples.get(`${base}_sum`) || []) group(s.labels).sum += s.value;
  const out = new Map();
  for (const [key, g] of groups) {
    const le = [...g.buckets.keys()].sort((a, b) => a - b);
    out.set(key, { le, counts: le.map((b) => g.buckets.get(b)), count: g.count, sum: g.sum });
  }
  return out;
}

// The q-quantile of the observations made between histogram snapshots `before` and
// `after` (same buckets), interpolated linearly inside its bucket; null without any.
export function quantileBetween(before, after, q) {
  if (!after) return null;
  const counts = after.counts.map((c, i) => c - (before?.le?.length === after.le.length ? before.counts[i] : 0));
  const total = counts[counts.length - 1] ?? 0;
  if (!(total > 0)) return null;
  const rank = q * total;
  let prevBound = 0;
  let prevCount = 0;
  for (let i = 0; i < after.le.length; i++) {
    const bound = after.le[i];
    if (counts[i] >= rank) {
      if (!Number.isFinite(bound)) return prevBound;
      const inBucket = counts[i] - prevCount;
      const frac = inBucket > 0 ? (rank - prevCount) / inBucket : 1;
      return prevBound + frac * (bound - prevBound);
    }
    prevBound = Number.isFinite(bound) ? bound : prevBound;
    prevCount = counts[i];
  }
  return prevBound;
}
