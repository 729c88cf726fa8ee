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
//! Holding one thread is still holding one of the machine's cores, which on a small machine
//! is half of what everyone else has. So the pool has two lanes (`compute/queues.rs`): a
//! session whose recent compute use is far above its fair share is served by background
//! threads, one per foreground thread, that run at OS nice [`BACKGROUND_NICE`]. They take
//! whatever CPU the foreground leaves (no session is ever refused or paused for it), and
//! when they compete with the foreground for a core the kernel gives them about a tenth of
//! it. `compute.background = false` turns the lane off.
//!
//! Written here rather than taken from rayon or `tokio::task::spawn_blocking`: neither
//! schedules by key (rayon's queues are per worker, spawn_blocking's pool grows to 512
//! threads in FIFO order), and fairness between sessions is the point.

use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;
use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::Instant;
use tokio::sync::oneshot;

mod queues;

use queues::{Lane, Queues};

/// OS nice value of the background threads: CFS gives a nice-10 thread about a tenth of
/// the CPU time of a nice-0 thread it competes with, so a heavy session takes mostly what
/// the others leave.
pub const BACKGROUND_NICE: i32 = 10;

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
    background_threads: Gauge,
    queued: Gauge,
    running: Gauge,
    jobs: Counter,
    background_jobs: Counter,
    wait_seconds: Histogram,
}

impl Default for ComputeStats {
    fn default() -> Self {
        Self {
            threads: Gauge::default(),
            background_threads: Gauge::default(),
            queued: Gauge::default(),
            running: Gauge::default(),
            jobs: Counter::default(),
            background_jobs: Counter::default(),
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
            "compute_background_threads",
            "Compute threads running at lowered OS priority for sessions far above their share",
            self.background_threads.clone(),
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
            "compute_background_jobs",
            "Per-frame jobs run on a background compute thread",
            self.background_jobs.clone(),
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

struct Shared {
    queues: Mutex<Queues<Queued>>,
    /// One per lane: wakes that lane's threads.
    ready: [Condvar; 2],
    stats: ComputeStats,
}

impl Shared {
    /// A job that panicked holds no lock here (jobs run outside it), so a poisoned lock
    /// cannot leave the queues half-updated; recovering it keeps the pool serving.
    fn lock(&self) -> MutexGuard<'_, Queues<Queued>> {
        self.queues.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn wake(&self, lane: Option<Lane>) {
        if let Some(cv) = lane.and_then(|l| self.ready.get(l as usize)) {
            cv.notify_one();
        }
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
        for cv in &self.0.ready {
            cv.notify_all();
        }
    }
}

impl ComputePool {
    /// Starts `threads` foreground workers (0: one per available CPU core), named
    /// `sgnav-compute-N`, and with `background` as many background workers
    /// (`sgnav-compute-bg-N`) at nice [`BACKGROUND_NICE`].
    pub fn start(threads: usize, background: bool, stats: ComputeStats) -> std::io::Result<Self> {
        let threads = if threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            threads
        };
        let shared = Arc::new(Shared {
            queues: Mutex::new(Queues::new(threads, background)),
            ready: [Condvar::new(), Condvar::new()],
            stats,
        });
        shared.stats.threads.set(threads as i64);
        let pool = Self {
            _stop: Arc::new(StopOnDrop(shared.clone())),
            shared,
        };
        let lanes = std::iter::repeat_n(Lane::Foreground, threads)
            .enumerate()
            .chain(
                std::iter::repeat_n(Lane::Background, if background { threads } else { 0 })
                    .enumerate(),
            );
        for (n, lane) in lanes {
            let shared = pool.shared.clone();
            let name = match lane {
                Lane::Foreground => format!("sgnav-compute-{n}"),
                Lane::Background => format!("sgnav-compute-bg-{n}"),
            };
            std::thread::Builder::new().name(name).spawn(move || {
                if lane == Lane::Background {
                    lower_priority(&shared.stats);
                }
                work(&shared, lane)
            })?;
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

    /// Counts `run_s` seconds of work against `key` now, as if a job of that length had
    /// just ended (tests set up a heavy session this way).
    #[cfg(test)]
    fn charge(&self, key: &Arc<str>, run_s: f64) {
        self.shared.lock().charge(key, run_s, Instant::now());
    }

    fn submit(&self, key: Arc<str>, job: Job) {
        let now = Instant::now();
        let lane = self.shared.lock().push(
            key,
            Queued {
                job,
                queued_at: now,
            },
            now,
        );
        self.shared.stats.queued.inc();
        self.shared.wake(lane);
    }
}

/// Lowers the calling thread's OS priority to [`BACKGROUND_NICE`]. On Linux nice values
/// are per thread, so this leaves the other threads of the process as they are. Where it
/// fails, the lane still keeps heavy sessions off the foreground threads, without the
/// priority.
fn lower_priority(stats: &ComputeStats) {
    #[cfg(target_os = "linux")]
    {
        match rustix::process::setpriority_process(Some(rustix::thread::gettid()), BACKGROUND_NICE)
        {
            Ok(()) => {
                stats.background_threads.inc();
            }
            Err(e) => tracing::warn!(error = %e, "background compute thread keeps normal priority"),
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = stats;
        tracing::warn!("background compute threads keep normal priority on this OS");
    }
}

/// One worker of `lane`: takes the lane's next job in turn, runs it outside the lock,
/// until the pool stops and nothing is queued.
fn work(shared: &Shared, lane: Lane) {
    let Some(ready) = shared.ready.get(lane as usize) else {
        return;
    };
    loop {
        let next = {
            let mut q = shared.lock();
            loop {
                if let Some(job) = q.next(lane) {
                    break Some(job);
                }
                if q.stopping {
                    break None;
                }
                q = ready.wait(q).unwrap_or_else(PoisonError::into_inner);
            }
        };
        let Some((key, Queued { job, queued_at })) = next else {
            return;
        };
        let stats = &shared.stats;
        stats.queued.dec();
        let started = Instant::now();
        stats
            .wait_seconds
            .observe(started.saturating_duration_since(queued_at).as_secs_f64());
        stats.running.inc();
        // `run` catches the job's panics itself; this keeps the worker alive regardless.
        let _ = catch_unwind(AssertUnwindSafe(job));
        stats.running.dec();
        stats.jobs.inc();
        if lane == Lane::Background {
            stats.background_jobs.inc();
        }
        let ended = Instant::now();
        let (woken, more_here) = {
            let mut q = shared.lock();
            let woken = q.finished(
                key,
                ended.saturating_duration_since(started).as_secs_f64(),
                ended,
            );
            (woken, q.any_ready(lane))
        };
        if woken != Some(lane) {
            shared.wake(woken);
        }
        if more_here {
            ready.notify_one();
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
        let pool = ComputePool::start(1, false, ComputeStats::default()).unwrap();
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
        let pool = ComputePool::start(2, false, ComputeStats::default()).unwrap();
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
        let pool = ComputePool::start(1, false, ComputeStats::default()).unwrap();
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

    /// With twenty sessions active, one that has used a core for the last second runs on
    /// a background thread at the lowered priority; the others stay on the foreground.
    #[tokio::test]
    async fn a_heavy_session_runs_on_a_lower_priority_thread() {
        let pool = ComputePool::start(2, true, ComputeStats::default()).unwrap();
        for i in 0..20 {
            pool.charge(&key(&format!("robot-{i}")), 0.01);
        }
        pool.charge(&key("flood"), 1.0);
        let where_run = || {
            let name = std::thread::current().name().map(str::to_string);
            #[cfg(target_os = "linux")]
            let nice = rustix::process::getpriority_process(Some(rustix::thread::gettid())).ok();
            #[cfg(not(target_os = "linux"))]
            let nice: Option<i32> = None;
            (name, nice)
        };
        let (name, nice) = pool.run(&key("flood"), where_run).await.unwrap();
        assert!(
            name.as_deref()
                .is_some_and(|n| n.starts_with("sgnav-compute-bg-")),
            "{name:?}"
        );
        #[cfg(target_os = "linux")]
        assert_eq!(nice, Some(BACKGROUND_NICE));
        let (name, nice) = pool.run(&key("robot-3"), where_run).await.unwrap();
        assert!(
            name.as_deref().is_some_and(
                |n| n.starts_with("sgnav-compute-") && !n.starts_with("sgnav-compute-bg-")
            ),
            "{name:?}"
        );
        #[cfg(target_os = "linux")]
        assert_eq!(nice, Some(0));
        // Without the lane the heavy session runs on the foreground.
        let plain = ComputePool::start(2, false, ComputeStats::default()).unwrap();
        for i in 0..20 {
            plain.charge(&key(&format!("robot-{i}")), 0.01);
        }
        plain.charge(&key("flood"), 1.0);
        let (name, _) = plain.run(&key("flood"), where_run).await.unwrap();
        assert!(
            name.as_deref()
                .is_some_and(|n| !n.starts_with("sgnav-compute-bg-")),
            "{name:?}"
        );
    }

    #[tokio::test]
    async fn jobs_run_off_the_async_workers() {
        let pool = ComputePool::start(2, false, ComputeStats::default()).unwrap();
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
