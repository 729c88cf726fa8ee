//! A circuit breaker per endpoint: after `failures` consecutive endpoint failures it opens
//! and refuses requests for `cooldown`, then lets a single probe through (half-open); the
//! probe's outcome closes or re-opens it. While open, questions fall back to the embedded
//! reasoner at once instead of waiting out their deadlines against a dead server.
//!
//! Times are tokio's clock, like the rest of the pool, and always passed in: the breaker
//! never reads a clock itself.

use std::time::Duration;
use tokio::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BreakerState {
    Closed,
    Open,
    HalfOpen,
}

impl BreakerState {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Closed => "closed",
            Self::Open => "open",
            Self::HalfOpen => "half_open",
        }
    }
}

#[derive(Debug)]
pub struct Breaker {
    failures_to_open: u32,
    cooldown: Duration,
    consecutive_failures: u32,
    open_until: Option<Instant>,
    probe_in_flight: bool,
    pub times_opened: u64,
}

impl Breaker {
    pub fn new(failures_to_open: u32, cooldown: Duration) -> Self {
        Self {
            failures_to_open: failures_to_open.max(1),
            cooldown,
            consecutive_failures: 0,
            open_until: None,
            probe_in_flight: false,
            times_opened: 0,
        }
    }

    pub fn state(&self, now: Instant) -> BreakerState {
        match self.open_until {
            None => BreakerState::Closed,
            Some(t) if now < t => BreakerState::Open,
            Some(_) => BreakerState::HalfOpen,
        }
    }

    /// Whether a request may go now; a half-open breaker admits one probe at a time.
    pub fn try_acquire(&mut self, now: Instant) -> bool {
        match self.state(now) {
            BreakerState::Closed => true,
            BreakerState::Open => false,
            BreakerState::HalfOpen if self.probe_in_flight => false,
            BreakerState::HalfOpen => {
                self.probe_in_flight = true;
                true
            }
        }
    }

    pub fn on_success(&mut self) {
        self.consecutive_failures = 0;
        self.open_until = None;
        self.probe_in_flight = false;
    }

    pub fn on_failure(&mut self, now: Instant) {
        self.consecutive_failures = self.consecutive_failures.saturating_add(1);
        let was_probe = self.probe_in_flight;
        self.probe_in_flight = false;
        if was_probe || self.consecutive_failures >= self.failures_to_open {
            if self.state(now) == BreakerState::Closed {
                self.times_opened += 1;
            }
            self.open_until = Some(now + self.cooldown);
        }
    }

    /// A request that ended without telling anything about the endpoint (an invalid reply,
    /// a cancelled call): frees the probe slot.
    pub fn on_neutral(&mut self) {
        self.probe_in_flight = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opens_probes_and_closes() {
        let t0 = Instant::now();
        let mut b = Breaker::new(2, Duration::from_secs(5));
        assert!(b.try_acquire(t0));
        b.on_failure(t0);
        assert_eq!(b.state(t0), BreakerState::Closed);
        b.on_failure(t0);
        assert_eq!(b.state(t0), BreakerState::Open);
        assert!(!b.try_acquire(t0 + Duration::from_secs(1)));
        let later = t0 + Duration::from_secs(6);
        assert_eq!(b.state(later), BreakerState::HalfOpen);
        assert!(b.try_acquire(later));
        assert!(!b.try_acquire(later), "one probe at a time");
        b.on_failure(later);
        assert_eq!(b.state(later), BreakerState::Open);
        let much_later = later + Duration::from_secs(6);
        assert!(b.try_acquire(much_later));
        b.on_success();
        assert_eq!(b.state(much_later), BreakerState::Closed);
        assert_eq!(b.times_opened, 1);
    }
}
