// Following a planning job: server-sent events on /jobs/{job}/events, polling
// GET /jobs/{job} when the stream fails, and a slow status poll alongside the stream as a
// watchdog (a job that ends before the stream opens is still seen). `fold` turns any of the
// shapes the server may send into {state, stages: {name: {done, total}}}.

import * as api from './api.js';

export const isTerminal = (s) => s === 'done' || s === 'failed' || s === 'cancelled';

const WATCHDOG_MS = 1500;
const POLL_MS = 300;

export class JobWatch {
  /** `onChange(job)` after every update; `onEnd(job, text)` once, at done/failed/cancelled. */
  constructor(id, { onChange, onEnd }) {
    Object.assign(this, { id, onChange, onEnd });
    this.state = 'queued';
    this.stages = {};
    this.error = null;
    this.started = performance.now();
    this.source = null;
    this.timer = null;
    this.closed = false;
    this.received = { events: 0, polls: 0 }; // updates by source (shown by the test hook)
    if (typeof EventSource === 'function') this.stream();
    else this.poll(POLL_MS);
    this.watchdog = setInterval(() => this.pollOnce(), WATCHDOG_MS);
  }

  stream() {
    const es = new EventSource(api.eventsUrl(this.id));
    this.source = es;
    const onEvent = (e) => {
      let data = {};
      try { data = JSON.parse(e.data); } catch { /* keep-alive or plain text */ }
      this.received.events += 1;
      this.update(data, e.type);
    };
    for (const t of ['message', 'progress', 'stage', 'state', 'status', 'done', 'failed', 'cancelled']) {
      es.addEventListener(t, onEvent);
    }
    es.onerror = () => {
      // Closed by the server or never opened: poll while the job is live.
      es.close();
      if (this.source === es) this.source = null;
      if (!this.closed) this.poll(POLL_MS);
    };
  }

  async pollOnce() {
    if (this.closed) return;
    try {
      const status = await api.jobStatus(this.id);
      this.received.polls += 1;
      this.update(status, 'status');
    } catch {
      // Transient: the stream or the next poll will tell.
    }
  }

  poll(ms) {
    const tick = async () => {
      await this.pollOnce();
      if (!this.closed) this.timer = setTimeout(tick, ms);
    };
    clearTimeout(this.timer);
    tick();
  }

  /** Folds one status or event in. */
  update(data, type) {
    if (this.closed) return;
    const f = fold(data, type);
    Object.assign(this.stages, f.stages);
    if (f.state) this.state = f.state;
    else if (this.state === 'queued' && Object.keys(this.stages).length) this.state = 'running';
    if (f.error) this.error = f.error;
    this.onChange(this);
    if (isTerminal(this.state)) {
      this.close();
      this.onEnd(this, this.error ?? this.state);
    }
  }

  close() {
    this.closed = true;
    this.source?.close();
    this.source = null;
    clearTimeout(this.timer);
    clearInterval(this.watchdog);
  }
}

/** -> {state?: string, stages: {name: {done, total}}, error?: string} */
export function fold(data, type) {
  let d = data && typeof data === 'object' ? data : {};
  // serde's externally tagged JobEvent: {"Progress": [...]}, {"Done": {...}}, {"Failed": {reason}}.
  for (const [tag, t] of [['Progress', null], ['Done', 'done'], ['Failed', 'failed'], ['Cancelled', 'cancelled']]) {
    if (d[tag] !== undefined) {
      const inner = d[tag];
      d = tag === 'Progress' ? { progress: inner } : { ...(inner && typeof inner === 'object' ? inner : {}), state: t };
      break;
    }
  }
  const stages = {};
  if (d.progress !== undefined) mergeProgress(stages, d.progress);
  if (d.stages !== undefined) mergeProgress(stages, d.stages);
  if (d.stage !== undefined) mergeProgress(stages, [d]);
  let state = d.state ?? d.status;
  if (isTerminal(type)) state = type;
  for (const k of [d.kind, d.type, d.event]) if (typeof k === 'string' && isTerminal(k.toLowerCase())) state = k;
  const e = d.error;
  const error = typeof e === 'string' ? e : (e?.message ?? d.reason ?? null);
  return { state: typeof state === 'string' ? state.toLowerCase() : null, stages, error };
}

function mergeProgress(stages, p) {
  const put = (stage, done, total) => {
    if (stage) stages[String(stage).toLowerCase()] = { done: Number(done) || 0, total: Number(total) || 0 };
  };
  const one = (stage, v) => {
    if (v === null || v === undefined) return;
    if (typeof v === 'number') put(stage, v <= 1 ? v * 100 : v, v <= 1 ? 100 : v);
    else if (Array.isArray(v)) put(stage, v[0], v[1]);
    else if (typeof v === 'object') {
      put(stage ?? v.stage ?? v.name, v.done ?? v.completed ?? v.finished ?? 0, v.total ?? v.tasks ?? v.of ?? 0);
    }
  };
  if (Array.isArray(p)) for (const v of p) one(v?.stage ?? v?.name, v);
  else if (p && typeof p === 'object') {
    if (p.stage !== undefined) one(p.stage, p);
    else for (const [k, v] of Object.entries(p)) one(k, v);
  }
}
