//! The pool's endpoints: which one takes the next request (the least busy with a free slot
//! whose breaker admits it) and what a finished request tells its breaker. A slot is taken
//! by [`choose`] and given back by [`Inner::release_slot`], exactly once per request.

use super::super::breaker::{Breaker, BreakerState};
use super::super::config::{EndpointConfig, LlmConfig};
use super::super::metrics::EndpointLabels;
use super::Inner;
use super::inflight::lock;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tokio::time::Instant;

pub(super) struct Endpoint {
    pub cfg: EndpointConfig,
    pub name: String,
    pub breaker: Mutex<Breaker>,
    pub in_flight: AtomicU64,
    /// HTTP attempts sent, retries included.
    pub requests: AtomicU64,
    /// Attempts that failed in a way that counts against the endpoint's health.
    pub failures: AtomicU64,
}

impl Endpoint {
    pub fn new(cfg: &EndpointConfig, pool: &LlmConfig) -> Self {
        Self {
            name: cfg.display_name(),
            cfg: cfg.clone(),
            breaker: Mutex::new(Breaker::new(
                pool.breaker_failures,
                Duration::from_millis(pool.breaker_cooldown_ms),
            )),
            in_flight: AtomicU64::new(0),
            requests: AtomicU64::new(0),
            failures: AtomicU64::new(0),
        }
    }
}

/// Where the next request goes.
#[derive(Debug, PartialEq, Eq)]
pub(super) enum Choice {
    /// Endpoint `i`, whose slot is now taken.
    Use(usize),
    /// Every admissible endpoint is at its `max_concurrent` (or probing): wait for a slot.
    Busy,
    /// Every breaker is open (or there is no endpoint): nothing can be asked.
    AllOpen,
}

/// What a finished request tells the endpoint's breaker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Release {
    Success,
    Failure,
    /// Nothing about the endpoint's health (an invalid reply, a cancelled call).
    Neutral,
}

/// The least busy endpoint with a free slot whose breaker admits a request at `now`; takes
/// that slot (and the half-open probe, if that is what the breaker admitted).
pub(super) fn choose(endpoints: &[Endpoint], now: Instant) -> Choice {
    let mut any_admissible = false;
    let mut order: Vec<usize> = (0..endpoints.len()).collect();
    order.sort_by_key(|&i| endpoints[i].in_flight.load(Ordering::Relaxed));
    for i in order {
        let e = &endpoints[i];
        let mut b = lock(&e.breaker);
        if b.state(now) == BreakerState::Open {
            continue;
        }
        any_admissible = true;
        let busy = e.in_flight.load(Ordering::Relaxed) >= e.cfg.max_concurrent as u64;
        if !busy && b.try_acquire(now) {
            e.in_flight.fetch_add(1, Ordering::Relaxed);
            return Choice::Use(i);
        }
    }
    if any_admissible {
        Choice::Busy
    } else {
        Choice::AllOpen
    }
}

/// Gives the slot back and tells the breaker how the request went; true when that opened
/// the breaker.
fn release(e: &Endpoint, how: Release, now: Instant) -> bool {
    let opened = {
        let mut b = lock(&e.breaker);
        let before = b.times_opened;
        match how {
            Release::Success => b.on_success(),
            Release::Failure => b.on_failure(now),
            Release::Neutral => b.on_neutral(),
        }
        b.times_opened > before
    };
    e.in_flight.fetch_sub(1, Ordering::Relaxed);
    opened
}

impl Inner {
    /// Gives endpoint `i`'s slot back (see [`release`]), counts and logs a breaker that
    /// opened, publishes the breaker gauge, and wakes the dispatcher for the free slot.
    pub(super) fn release_slot(&self, i: usize, how: Release) {
        let Some(e) = self.endpoints.get(i) else {
            return;
        };
        let now = Instant::now();
        if release(e, how, now) {
            self.metrics
                .breaker_opened
                .get_or_create(&EndpointLabels {
                    endpoint: e.name.clone(),
                })
                .inc();
            tracing::warn!(endpoint = %e.name, "LLM endpoint breaker opened");
        }
        self.publish_breaker(e, now);
        self.wake.notify_one();
    }

    /// Sets the endpoint's breaker gauge: 0 closed, 1 half-open, 2 open.
    fn publish_breaker(&self, e: &Endpoint, now: Instant) {
        let v = match lock(&e.breaker).state(now) {
            BreakerState::Closed => 0,
            BreakerState::HalfOpen => 1,
            BreakerState::Open => 2,
        };
        self.metrics
            .breaker_state
            .get_or_create(&EndpointLabels {
                endpoint: e.name.clone(),
            })
            .set(v);
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::config::Dialect;
    use super::*;

    fn endpoints(max_concurrent: &[usize]) -> Vec<Endpoint> {
        let pool = LlmConfig {
            breaker_failures: 2,
            breaker_cooldown_ms: 1_000,
            ..LlmConfig::default()
        };
        max_concurrent
            .iter()
            .enumerate()
            .map(|(i, &m)| {
                let cfg = EndpointConfig {
                    name: Some(format!("e{i}")),
                    base_url: "http://127.0.0.1:1/v1".into(),
                    model: "m".into(),
                    api_key: None,
                    dialect: Dialect::None,
                    max_concurrent: m,
                };
                Endpoint::new(&cfg, &pool)
            })
            .collect()
    }

    fn in_flight(e: &[Endpoint]) -> Vec<u64> {
        e.iter()
            .map(|e| e.in_flight.load(Ordering::Relaxed))
            .collect()
    }

    #[test]
    fn the_least_busy_endpoint_with_a_free_slot_is_chosen() {
        let e = endpoints(&[2, 1]);
        let now = Instant::now();
        assert_eq!(choose(&e, now), Choice::Use(0));
        assert_eq!(choose(&e, now), Choice::Use(1), "the idle one next");
        assert_eq!(choose(&e, now), Choice::Use(0));
        assert_eq!(in_flight(&e), [2, 1]);
        assert_eq!(choose(&e, now), Choice::Busy, "every slot taken");
        assert!(!release(&e[1], Release::Success, now));
        assert_eq!(in_flight(&e), [2, 0]);
        assert_eq!(choose(&e, now), Choice::Use(1));
        assert_eq!(choose(&[], now), Choice::AllOpen, "no endpoint at all");
    }

    #[test]
    fn failures_open_the_breaker_and_after_the_cooldown_one_probe_goes() {
        let e = endpoints(&[4]);
        let t0 = Instant::now();
        assert_eq!(choose(&e, t0), Choice::Use(0));
        assert!(!release(&e[0], Release::Failure, t0), "one failure of two");
        assert_eq!(choose(&e, t0), Choice::Use(0));
        assert!(release(&e[0], Release::Failure, t0), "the second opens it");
        assert_eq!(choose(&e, t0), Choice::AllOpen);
        let later = t0 + Duration::from_millis(1_000);
        assert_eq!(choose(&e, later), Choice::Use(0), "the probe");
        assert_eq!(choose(&e, later), Choice::Busy, "one probe at a time");
        assert!(!release(&e[0], Release::Neutral, later));
        assert_eq!(
            choose(&e, later),
            Choice::Use(0),
            "a neutral end frees the probe"
        );
        assert!(!release(&e[0], Release::Success, later));
        assert_eq!(lock(&e[0].breaker).state(later), BreakerState::Closed);
        assert_eq!(in_flight(&e), [0]);
    }
}
