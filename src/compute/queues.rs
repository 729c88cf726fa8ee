//! The compute pool's queues: one queue of jobs per key (session), the keys whose next job
//! may start in round-robin order per lane, and each key's recent compute use, which picks
//! the lane.
//!
//! Two lanes, because round-robin alone cannot keep a flooding session from slowing the
//! others on a small machine: it holds one thread at most, but that thread competes for the
//! same cores as the threads running everyone else's frames. A key whose recent use is well
//! above its fair share is served by the background threads, which run at a lower OS
//! priority (see the pool's documentation), so it takes only CPU time the others leave.
//! Nothing is refused or delayed when the machine has room: the background threads run
//! whenever a core is free.
//!
//! Use is measured as run time decayed with time constant [`USE_TIME_CONSTANT_S`]: a key
//! running `u` cores' worth of jobs holds about `u × τ` of it. Its fair share is
//! foreground threads / keys active within the last few τ. A key is heavy when its use
//! exceeds both [`HEAVY_FAIR_SHARES`] fair shares and [`HEAVY_MIN_CORES`]: a lone session,
//! or a handful that together fit the pool, never is, and sessions that share an overloaded
//! pool evenly never are either (each one's use is at most its fair share).

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::time::Instant;

/// Time constant of the decayed compute use, in seconds: long enough to see through the
/// gaps between one session's frames at 2 Hz, short enough that a session that stops
/// flooding is back in the foreground within a couple of seconds.
pub const USE_TIME_CONSTANT_S: f64 = 1.0;
/// A key is heavy above this many fair shares...
pub const HEAVY_FAIR_SHARES: f64 = 2.0;
/// ...and above this many cores' worth of jobs (a quarter of one core), so that a pool
/// with many idle sessions does not push a session doing ordinary work to the background.
pub const HEAVY_MIN_CORES: f64 = 0.25;
/// A key whose decayed use falls below this (in core-seconds) is forgotten: it no longer
/// counts as active. About five time constants after a 2 Hz session stops.
const FORGET_BELOW_S: f64 = 1e-4;
/// Forgotten keys are swept once per this many finished jobs, not on every one.
const SWEEP_EVERY_JOBS: u32 = 256;

/// Which threads serve a key's next job.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lane {
    /// The pool's normal-priority threads.
    Foreground = 0,
    /// The lower-priority threads, for keys well above their fair share.
    Background = 1,
}

/// A key's compute use: run time, decayed exponentially since `at`.
#[derive(Debug, Clone, Copy)]
struct Usage {
    busy_s: f64,
    at: Instant,
}

impl Usage {
    fn at(&self, now: Instant) -> f64 {
        let dt = now.saturating_duration_since(self.at).as_secs_f64();
        self.busy_s * (-dt / USE_TIME_CONSTANT_S).exp()
    }
}

/// One key's jobs, and whether one of them is running.
struct KeyQueue<J> {
    waiting: VecDeque<J>,
    running: bool,
}

/// Every key's queue, the turn order of each lane, and the use that picks the lane.
pub struct Queues<J> {
    /// Per lane: keys with a job waiting and none running, in the order they are served.
    turn: [VecDeque<Arc<str>>; 2],
    keys: HashMap<Arc<str>, KeyQueue<J>>,
    usage: HashMap<Arc<str>, Usage>,
    /// Foreground threads: the numerator of the fair share.
    foreground_threads: usize,
    /// Whether there are background threads to send heavy keys to.
    background: bool,
    finished_since_sweep: u32,
    pub stopping: bool,
}

impl<J> Queues<J> {
    pub fn new(foreground_threads: usize, background: bool) -> Self {
        Self {
            turn: [VecDeque::new(), VecDeque::new()],
            keys: HashMap::new(),
            usage: HashMap::new(),
            foreground_threads: foreground_threads.max(1),
            background,
            finished_since_sweep: 0,
            stopping: false,
        }
    }

    /// Queues `job` under `key`; returns the lane to wake when the key became ready.
    pub fn push(&mut self, key: Arc<str>, job: J, now: Instant) -> Option<Lane> {
        let queue = self.keys.entry(key.clone()).or_insert_with(|| KeyQueue {
            waiting: VecDeque::new(),
            running: false,
        });
        queue.waiting.push_back(job);
        if queue.waiting.len() == 1 && !queue.running {
            Some(self.enter_turn(key, now))
        } else {
            None
        }
    }

    /// The next key's oldest job in `lane`; the key is running until [`Self::finished`].
    pub fn next(&mut self, lane: Lane) -> Option<(Arc<str>, J)> {
        let turn = self.turn.get_mut(lane as usize)?;
        let key = turn.pop_front()?;
        let queue = self.keys.get_mut(&key)?;
        let job = queue.waiting.pop_front()?;
        queue.running = true;
        Some((key, job))
    }

    /// `key`'s job ended after running `run_s` seconds: that counts towards its use, and
    /// its next job, if any, takes a place at the back of its lane's turn (the lane to wake
    /// is returned).
    pub fn finished(&mut self, key: Arc<str>, run_s: f64, now: Instant) -> Option<Lane> {
        self.charge(&key, run_s, now);
        self.sweep(now);
        let queue = self.keys.get_mut(&key)?;
        queue.running = false;
        if queue.waiting.is_empty() {
            self.keys.remove(&key);
            None
        } else {
            Some(self.enter_turn(key, now))
        }
    }

    /// Whether `lane` has a key ready.
    pub fn any_ready(&self, lane: Lane) -> bool {
        self.turn.get(lane as usize).is_some_and(|t| !t.is_empty())
    }

    /// The lane `key`'s next job goes to, from its use now.
    pub fn lane_of(&self, key: &str, now: Instant) -> Lane {
        if !self.background {
            return Lane::Foreground;
        }
        let Some(used) = self.usage.get(key) else {
            return Lane::Foreground;
        };
        let cores = used.at(now) / USE_TIME_CONSTANT_S;
        let active = self.usage.len().max(1) as f64;
        let fair = self.foreground_threads as f64 / active;
        if cores > (HEAVY_FAIR_SHARES * fair).max(HEAVY_MIN_CORES) {
            Lane::Background
        } else {
            Lane::Foreground
        }
    }

    /// Adds `run_s` seconds of work to `key`'s use.
    pub fn charge(&mut self, key: &Arc<str>, run_s: f64, now: Instant) {
        let run_s = if run_s.is_finite() {
            run_s.max(0.0)
        } else {
            0.0
        };
        let entry = self.usage.entry(key.clone()).or_insert(Usage {
            busy_s: 0.0,
            at: now,
        });
        entry.busy_s = entry.at(now) + run_s;
        entry.at = now;
    }

    fn enter_turn(&mut self, key: Arc<str>, now: Instant) -> Lane {
        let lane = self.lane_of(&key, now);
        if let Some(turn) = self.turn.get_mut(lane as usize) {
            turn.push_back(key);
        }
        lane
    }

    /// Forgets keys whose use has decayed away, so they stop counting as active.
    fn sweep(&mut self, now: Instant) {
        self.finished_since_sweep += 1;
        if self.finished_since_sweep < SWEEP_EVERY_JOBS {
            return;
        }
        self.finished_since_sweep = 0;
        self.usage.retain(|_, u| u.at(now) >= FORGET_BELOW_S);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn key(s: &str) -> Arc<str> {
        Arc::from(s)
    }

    /// Charges `jobs` jobs of `job_s` seconds to `k`, one every `every_ms` from `t0`.
    fn run_jobs(
        q: &mut Queues<u32>,
        k: &Arc<str>,
        job_s: f64,
        every_ms: u64,
        jobs: u64,
        t0: Instant,
    ) {
        for j in 0..jobs {
            q.charge(k, job_s, t0 + Duration::from_millis(every_ms * j));
        }
    }

    /// Twenty sessions at 2 Hz with 10 ms frames, and one running 0.5 cores' worth: only
    /// the latter is heavy.
    #[test]
    fn a_session_far_above_its_share_goes_to_the_background() {
        let t0 = Instant::now();
        let mut q: Queues<u32> = Queues::new(2, true);
        for i in 0..20 {
            let k = key(&format!("robot-{i}"));
            run_jobs(&mut q, &k, 0.010, 500, 4, t0);
        }
        let flood = key("flood");
        run_jobs(&mut q, &flood, 0.010, 20, 100, t0);
        let now = t0 + Duration::from_secs(2);
        assert_eq!(q.lane_of("flood", now), Lane::Background);
        assert_eq!(q.lane_of("robot-3", now), Lane::Foreground);
        assert_eq!(q.lane_of("never-seen", now), Lane::Foreground);
        // Its jobs wait in the background lane's turn.
        assert_eq!(q.push(flood.clone(), 1, now), Some(Lane::Background));
        assert!(q.next(Lane::Foreground).is_none());
        assert_eq!(q.next(Lane::Background), Some((flood.clone(), 1)));
        // Once it stops, its use decays and it is back in the foreground.
        let later = now + Duration::from_secs(3);
        assert_eq!(q.lane_of("flood", later), Lane::Foreground);
    }

    /// A session alone, or a few that fit the pool, are never heavy however much they use.
    #[test]
    fn a_lone_or_fitting_session_stays_in_the_foreground() {
        let t0 = Instant::now();
        let mut q: Queues<u32> = Queues::new(2, true);
        let flood = key("flood");
        run_jobs(&mut q, &flood, 0.020, 20, 100, t0);
        let now = t0 + Duration::from_secs(2);
        assert_eq!(q.lane_of("flood", now), Lane::Foreground);
        let other = key("other");
        q.charge(&other, 0.5, now);
        assert_eq!(q.lane_of("flood", now), Lane::Foreground);
    }

    /// Sessions sharing an overloaded pool evenly are all in the foreground.
    #[test]
    fn even_overload_is_not_heavy() {
        let t0 = Instant::now();
        let mut q: Queues<u32> = Queues::new(2, true);
        for i in 0..8 {
            let k = key(&format!("robot-{i}"));
            // Eight sessions sharing two cores: a quarter core each, for two seconds.
            run_jobs(&mut q, &k, 0.0125, 50, 40, t0);
        }
        let now = t0 + Duration::from_secs(2);
        for i in 0..8 {
            assert_eq!(q.lane_of(&format!("robot-{i}"), now), Lane::Foreground);
        }
    }

    #[test]
    fn without_background_threads_everything_is_foreground() {
        let t0 = Instant::now();
        let mut q: Queues<u32> = Queues::new(2, false);
        for i in 0..20 {
            q.charge(&key(&format!("robot-{i}")), 0.01, t0);
        }
        let flood = key("flood");
        q.charge(&flood, 5.0, t0);
        assert_eq!(q.lane_of("flood", t0), Lane::Foreground);
    }

    /// Keys that went quiet stop counting as active once swept, which raises the others'
    /// fair share.
    #[test]
    fn quiet_keys_are_forgotten() {
        let t0 = Instant::now();
        let mut q: Queues<u32> = Queues::new(2, true);
        for i in 0..20 {
            q.charge(&key(&format!("gone-{i}")), 0.01, t0);
        }
        let k = key("busy");
        let later = t0 + Duration::from_secs(30);
        for _ in 0..SWEEP_EVERY_JOBS {
            q.push(k.clone(), 0, later);
            q.next(Lane::Foreground);
            q.finished(k.clone(), 0.01, later);
        }
        assert_eq!(q.usage.len(), 1);
    }
}
