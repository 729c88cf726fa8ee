//! Per-key quotas: how many sessions a key may hold at once, how fast it may send frames
//! (a token bucket over all its sessions), and how many LLM questions each of its
//! sessions may ask. The session count and the LLM budget are enforced by the session
//! registry (it owns the sessions); the frame bucket lives here, one per key.

use serde::{Deserialize, Serialize};
use std::sync::Mutex;
use std::time::Instant;

/// A key's limits; 0 means no limit.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Quota {
    /// Live sessions the key may hold at once; creates beyond it get 429.
    pub max_sessions: usize,
    /// Frames per second the key may send, summed over its sessions; frames beyond it get
    /// 429 with the seconds until the next one is allowed.
    pub frames_per_s: f64,
    /// Frames the key may send back to back before the rate applies (the bucket's size);
    /// 0 means one second's worth (at least 1).
    pub frame_burst: u32,
    /// LLM questions each of the key's sessions may ask; past it the embedded reasoner
    /// answers that session's questions (the frames keep being served).
    pub llm_questions_per_session: u64,
}

impl Quota {
    pub fn problems(&self, at: &str) -> Vec<String> {
        let mut bad = Vec::new();
        if !(self.frames_per_s.is_finite() && self.frames_per_s >= 0.0) {
            bad.push(format!(
                "{at}.frames_per_s must be >= 0, got {}",
                self.frames_per_s
            ));
        }
        bad
    }

    fn burst(&self) -> f64 {
        if self.frame_burst > 0 {
            f64::from(self.frame_burst)
        } else {
            self.frames_per_s.max(1.0)
        }
    }
}

/// A token bucket for one key's frames.
pub struct FrameBucket {
    rate_per_s: f64,
    burst: f64,
    state: Mutex<(f64, Option<Instant>)>,
}

impl FrameBucket {
    /// `None` when the quota sets no frame rate.
    pub fn new(quota: &Quota) -> Option<Self> {
        (quota.frames_per_s > 0.0).then(|| Self {
            rate_per_s: quota.frames_per_s,
            burst: quota.burst(),
            state: Mutex::new((quota.burst(), None)),
        })
    }

    /// Takes one frame's token at `now`, or says how many seconds until one is there.
    pub fn take(&self, now: Instant) -> Result<(), f64> {
        let mut st = self.state.lock().unwrap_or_else(|p| p.into_inner());
        let (tokens, last) = *st;
        let elapsed_s = last.map_or(0.0, |l| now.saturating_duration_since(l).as_secs_f64());
        let tokens = (tokens + elapsed_s * self.rate_per_s).min(self.burst);
        if tokens >= 1.0 {
            *st = (tokens - 1.0, Some(now));
            Ok(())
        } else {
            *st = (tokens, Some(now));
            Err((1.0 - tokens) / self.rate_per_s)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn the_bucket_allows_the_burst_then_the_rate() {
        let q = Quota {
            frames_per_s: 2.0,
            frame_burst: 3,
            ..Quota::default()
        };
        let b = FrameBucket::new(&q).unwrap();
        let t0 = Instant::now();
        for _ in 0..3 {
            assert!(b.take(t0).is_ok());
        }
        let wait_s = b.take(t0).unwrap_err();
        assert!((wait_s - 0.5).abs() < 1e-9, "{wait_s}");
        // Half a second later one token is back, and only one.
        let t1 = t0 + Duration::from_millis(500);
        assert!(b.take(t1).is_ok());
        assert!(b.take(t1).is_err());
        // A long pause refills to the burst, not beyond.
        let t2 = t1 + Duration::from_secs(60);
        for _ in 0..3 {
            assert!(b.take(t2).is_ok());
        }
        assert!(b.take(t2).is_err());
    }

    #[test]
    fn no_rate_no_bucket_and_default_burst_is_a_second() {
        assert!(FrameBucket::new(&Quota::default()).is_none());
        let b = FrameBucket::new(&Quota {
            frames_per_s: 5.0,
            ..Quota::default()
        })
        .unwrap();
        let t = Instant::now();
        assert_eq!((0..10).filter(|_| b.take(t).is_ok()).count(), 5);
    }
}
