//! The compute pool: a fixed set of OS threads that runs every session's per-frame CPU
//! work (request JSON, image decoding, mapping, the scene graph, reasoning, planning, the
//! snapshots readers get), so the async I/O workers only move bytes and answer reads and
//! health checks, and a heavy session cannot starve them.
//!
//! Jobs are queued per key (the session id) and the workers serve the keys round-robin,
//! one job per key per turn, and never two jobs of one key at once: a session with ten
//! frames queued waits its turn like a session with one and holds at most one thread, so
//! a flooding robot cannot take the pool from the others, whose jobs wait at most for the
//! jobs already running. The queue needs no cap of its own: each
//! session has at most `session.mailbox_capacity + 1` frames admitted and its actor one
//! navigator step in flight, so the jobs waiting are bounded by the live sessions.
//!
//! Written here rather than taken from rayon or `tokio::task::spawn_blocking`: neither
//! schedules by key (rayon's queues are per worker, spawn_blocking's pool grows to 512
//! threads in FIFO order), and fairness between sessions is the point.

use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;
use std::any::Any;
use std::collections::{HashMap, VecDeque};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::Instant;
use tokio::sync::oneshot;

/// Why a job gave no value.
#[derive(Debug, thiserror::Error)]
pub enum ComputeError {
    /// The job panicked; the payload is for the log, never for a client.
    #[error("the job panicked")]
    Panicked(Box<dyn Any + Send>),
    /// The pool stopped before the job ran (only when the service is going away).
    #[error("the compute pool has stopped")]
    Stopped,
}

/// The pool's families (`sgnav_compute_*`).
#[derive(Clone)]
pub struct ComputeStats {
    threads: Gauge,
    queued: Gauge,
    running: Gauge,
    jobs: Counter,
    wait_seconds: Histogram,
}

impl Default for ComputeStats {
    fn default() -> Self {
        Self {
            threads: Gauge::default(),
            queued: Gauge::default(),
            running: Gauge::default(),
            jobs: Counter::default(),
            // 10 µs .. ~0.3 s: a queued job waits for at most a few others.
            wait_seconds: Histogram::new(exponential_buckets(1e-5, 2.0, 16)),
        }
    }
}

impl ComputeStats {
    pub fn register(&self, registry: &mut Registry) {
        registry.register(
            "compute_threads",
            "Threads of the compute pool that runs per-frame work",
            self.threads.clone(),
        );
        registry.register(
            "compute_queued_jobs",
            "Per-frame jobs waiting for a compute thread",
            self.queued.clone(),
        );
        registry.register(
            "compute_running_jobs",
            "Per-frame jobs running on a compute thread",
            self.running.clone(),
        );
        registry.register(
            "compute_jobs",
            "Per-frame jobs the compute pool has run",
            self.jobs.clone(),
        );
        registry.register(
            "compute_queue_wait_seconds",
            "Time a per-frame job waited for a compute thread",
            self.wait_seconds.clone(),
        );
    }
}

type Job = Box<dyn FnOnce() + Send>;

struct Queued {
    job: Job,
    queued_at: Instant,
}

/// One key's jobs, and whether one of them is running.
#[derive(Default)]
struct KeyQueue {
    waiting: VecDeque<Queued>,
    running: bool,
}

#[derive(Default)]
struct Queues {
    /// Keys with a job waiting and none running, in the order they are served.
    turn: VecDeque<Arc<str>>,
    keys: HashMap<Arc<str>, KeyQueue>,
    stopping: bool,
}

impl Queues {
    fn push(&mut self, key: Arc<str>, job: Queued) {
        let queue = self.keys.entry(key.clone()).or_default();
        queue.waiting.push_back(job);
        if queue.waiting.len() == 1 && !queue.running {
            self.turn.push_back(key);
        }
    }

    /// The next key's oldest job; the key is running until [`Self::finished`].
    fn next(&mut self) -> Option<(Arc<str>, Queued)> {
        let key = self.turn.pop_front()?;
        let queue = self.keys.get_mut(&key)?;
        let job = queue.waiting.pop_front()?;
        queue.running = true;
        Some((key, job))
    }

    /// `key`'s job ended: its next job, if any, takes a place at the back of the turn.
    fn finished(&mut self, key: Arc<str>) {
        let Some(queue) = self.keys.get_mut(&key) else {
            return;
        };
        queue.running = false;
        if queue.waiting.is_empty() {
            self.keys.remove(&key);
        } else {
            self.turn.push_back(key);
        }
    }
}

struct Shared {
    queues: Mutex<Queues>,
    ready: Condvar,
    stats: ComputeStats,
}

impl Shared {
    /// A job that panicked holds no lock here (jobs run outside it), so a poisoned lock
    /// cannot leave the queues half-updated; recovering it keeps the pool serving.
    fn lock(&self) -> MutexGuard<'_, Queues> {
        self.queues.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// A handle to the pool; clones share it. The threads finish the queued jobs and exit
/// when the last handle is dropped.
#[derive(Clone)]
pub struct ComputePool {
    shared: Arc<Shared>,
    _stop: Arc<StopOnDrop>,
}

/// Tells the workers to stop once every handle is gone (the workers hold `Shared`, not
/// this, so they do not keep the pool alive).
struct StopOnDrop(Arc<Shared>);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.lock().stopping = true;
        self.0.ready.notify_all();
    }
}

impl ComputePool {
    /// Starts `threads` workers (0: one per available CPU core), named `sgnav-compute-N`.
    pub fn start(threads: usize, stats: ComputeStats) -> std::io::Result<Self> {
        let threads = if threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            threads
        };
        let shared = Arc::new(Shared {
            queues: Mutex::new(Queues::default()),
            ready: Condvar::new(),
            stats,
        });
        shared.stats.threads.set(threads as i64);
        let pool = Self {
            _stop: Arc::new(StopOnDrop(shared.clone())),
            shared,
        };
        for n in 0..threads {
            let shared = pool.shared.clone();
            std::thread::Builder::new()
                .name(format!("sgnav-compute-{n}"))
                .spawn(move || work(&shared))?;
        }
        Ok(pool)
    }

    /// Runs `job` on a compute thread in `key`'s turn and waits for its value without
    /// holding an async worker. A panic in the job is caught and returned.
    pub async fn run<R, F>(&self, key: &Arc<str>, job: F) -> Result<R, ComputeError>
    where
        R: Send + 'static,
        F: FnOnce() -> R + Send + 'static,
    {
        let (tx, rx) = oneshot::channel();
        self.submit(
            key.clone(),
            Box::new(move || {
                let value = catch_unwind(AssertUnwindSafe(job));
                // The caller may have gone away; the work is done either way.
                let _ = tx.send(value);
            }),
        );
        match rx.await {
            Ok(Ok(value)) => Ok(value),
            Ok(Err(payload)) => Err(ComputeError::Panicked(payload)),
            Err(_) => Err(ComputeError::Stopped),
        }
    }

    fn submit(&self, key: Arc<str>, job: Job) {
        self.shared.lock().push(
            key,
            Queued {
                job,
                queued_at: Instant::now(),
            },
        );
        self.shared.stats.queued.inc();
        self.shared.ready.notify_one();
    }
}

/// One worker: takes the next job in turn, runs it outside the lock, until the pool
/// stops and nothing is queued.
fn work(shared: &Shared) {
    loop {
        let next = {
            let mut q = shared.lock();
            loop {
                if let Some(job) = q.next() {
                    break Some(job);
                }
                if q.stopping {
                    break None;
                }
                q = shared.ready.wait(q).unwrap_or_else(PoisonError::into_inner);
            }
        };
        let Some((key, Queued { job, queued_at })) = next else {
            return;
        };
        let stats = &shared.stats;
        stats.queued.dec();
        stats
            .wait_seconds
            .observe(queued_at.elapsed().as_secs_f64());
        stats.running.inc();
        // `run` catches the job's panics itself; this keeps the worker alive regardless.
        let _ = catch_unwind(AssertUnwindSafe(job));
        stats.running.dec();
        stats.jobs.inc();
        let more = {
            let mut q = shared.lock();
            q.finished(key);
            !q.turn.is_empty()
        };
        if more {
            shared.ready.notify_one();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc;

    fn key(s: &str) -> Arc<str> {
        Arc::from(s)
    }

    /// With one thread held busy, ten jobs of a flooding key and one of a quiet key are
    /// queued, flood first: the quiet job runs second, not eleventh.
    #[test]
    fn keys_take_turns() {
        let pool = ComputePool::start(1, ComputeStats::default()).unwrap();
        let (release_tx, release_rx) = mpsc::channel::<()>();
        let (started_tx, started_rx) = mpsc::channel::<()>();
        pool.submit(
            key("blocker"),
            Box::new(move || {
                started_tx.send(()).unwrap();
                release_rx.recv().unwrap();
            }),
        );
        started_rx.recv().unwrap();
        let (order_tx, order_rx) = mpsc::channel::<String>();
        for i in 0..10 {
            let tx = order_tx.clone();
            pool.submit(
                key("flood"),
                Box::new(move || tx.send(format!("flood-{i}")).unwrap()),
            );
        }
        let tx = order_tx.clone();
        pool.submit(
            key("quiet"),
            Box::new(move || tx.send("quiet".into()).unwrap()),
        );
        drop(order_tx);
        release_tx.send(()).unwrap();
        let order: Vec<String> = order_rx.iter().collect();
        assert_eq!(order.len(), 11);
        assert_eq!(order[0], "flood-0");
        assert_eq!(order[1], "quiet");
        // One key's jobs keep their order.
        let flood: Vec<&String> = order.iter().filter(|s| s.starts_with("flood")).collect();
        let expected: Vec<String> = (0..10).map(|i| format!("flood-{i}")).collect();
        assert_eq!(flood, expected.iter().collect::<Vec<_>>());
    }

    /// Two threads, one key with two jobs: the second does not start while the first
    /// runs, though a thread is free; another key's job does.
    #[test]
    fn a_key_holds_at_most_one_thread() {
        let pool = ComputePool::start(2, ComputeStats::default()).unwrap();
        let (release_tx, release_rx) = mpsc::channel::<()>();
        let (event_tx, event_rx) = mpsc::channel::<&'static str>();
        let tx = event_tx.clone();
        pool.submit(
            key("flood"),
            Box::new(move || {
                tx.send("flood-0 started").unwrap();
                release_rx.recv().unwrap();
                tx.send("flood-0 ended").unwrap();
            }),
        );
        assert_eq!(event_rx.recv().unwrap(), "flood-0 started");
        let tx = event_tx.clone();
        pool.submit(key("flood"), Box::new(move || tx.send("flood-1").unwrap()));
        let tx = event_tx.clone();
        pool.submit(key("quiet"), Box::new(move || tx.send("quiet").unwrap()));
        // The free thread takes the quiet job, not flood-1.
        assert_eq!(event_rx.recv().unwrap(), "quiet");
        release_tx.send(()).unwrap();
        drop(event_tx);
        let rest: Vec<&str> = event_rx.iter().collect();
        assert_eq!(rest, ["flood-0 ended", "flood-1"]);
    }

    #[tokio::test]
    async fn run_returns_values_and_panics_without_losing_the_worker() {
        let pool = ComputePool::start(1, ComputeStats::default()).unwrap();
        let k = key("s");
        assert_eq!(pool.run(&k, || 6 * 7).await.unwrap(), 42);
        let panicked = pool.run(&k, || -> u32 { panic!("boom") }).await;
        match panicked {
            Err(ComputeError::Panicked(p)) => {
                assert_eq!(p.downcast_ref::<&str>().copied(), Some("boom"));
            }
            other => panic!("expected a caught panic, got {other:?}"),
        }
        // The single worker survived the panic.
        assert_eq!(pool.run(&k, || 1).await.unwrap(), 1);
    }

    #[tokio::test]
    async fn jobs_run_off_the_async_workers() {
        let pool = ComputePool::start(2, ComputeStats::default()).unwrap();
        let name = pool
            .run(&key("s"), || {
                std::thread::current().name().map(str::to_string)
            })
            .await
            .unwrap();
        assert!(
            name.as_deref()
                .is_some_and(|n| n.starts_with("sgnav-compute-")),
            "{name:?}"
        );
    }
}
