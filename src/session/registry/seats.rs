//! Places for live sessions, counted in all and per owner. A create takes its place
//! before anything else and under one lock, so `session.max_sessions` and a key's
//! `max_sessions` quota hold exactly under concurrent creates; the place is given back
//! when the session's actor ends (or the create fails), by dropping its [`Seat`].

use super::SessionError;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

#[derive(Default)]
struct Counts {
    all: usize,
    by_owner: HashMap<String, usize>,
}

#[derive(Default)]
pub(super) struct Seats {
    counts: Mutex<Counts>,
}

/// One session's place; dropping it frees the place.
pub(super) struct Seat {
    seats: Arc<Seats>,
    owner: Option<String>,
}

/// The limits a create is checked against; `None`: no limit (restores are counted, never
/// refused: the session was acknowledged before).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct SeatLimits {
    pub all: Option<usize>,
    pub owner: Option<usize>,
}

impl Seats {
    pub(super) fn take(
        self: &Arc<Self>,
        owner: Option<&str>,
        limits: SeatLimits,
    ) -> Result<Seat, SessionError> {
        let mut c = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(max) = limits.all
            && c.all >= max
        {
            return Err(SessionError::TooManySessions(max));
        }
        if let (Some(owner), Some(max)) = (owner, limits.owner) {
            let held = c.by_owner.get(owner).copied().unwrap_or(0);
            if held >= max {
                return Err(SessionError::OwnerQuota {
                    owner: owner.to_string(),
                    max,
                });
            }
        }
        c.all += 1;
        if let Some(owner) = owner {
            *c.by_owner.entry(owner.to_string()).or_insert(0) += 1;
        }
        Ok(Seat {
            seats: self.clone(),
            owner: owner.map(str::to_string),
        })
    }

    /// Sessions holding a place (live, or being created).
    #[cfg(test)]
    fn all(&self) -> usize {
        self.counts.lock().unwrap_or_else(|p| p.into_inner()).all
    }
}

impl Drop for Seat {
    fn drop(&mut self) {
        let mut c = self.seats.counts.lock().unwrap_or_else(|p| p.into_inner());
        c.all = c.all.saturating_sub(1);
        if let Some(owner) = &self.owner
            && let Some(n) = c.by_owner.get_mut(owner)
        {
            *n = n.saturating_sub(1);
            if *n == 0 {
                c.by_owner.remove(owner);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_hold_and_places_come_back() {
        let seats = Arc::new(Seats::default());
        let limits = SeatLimits {
            all: Some(3),
            owner: Some(2),
        };
        let a = seats.take(Some("r1"), limits).unwrap();
        let _b = seats.take(Some("r1"), limits).unwrap();
        assert!(matches!(
            seats.take(Some("r1"), limits),
            Err(SessionError::OwnerQuota { max: 2, .. })
        ));
        let _c = seats.take(Some("r2"), limits).unwrap();
        assert!(matches!(
            seats.take(Some("r3"), limits),
            Err(SessionError::TooManySessions(3))
        ));
        drop(a);
        assert_eq!(seats.all(), 2);
        let _d = seats.take(Some("r1"), limits).unwrap();
        // Restores are counted but never refused.
        let _e = seats.take(Some("r1"), SeatLimits::default()).unwrap();
        assert_eq!(seats.all(), 4);
    }

    #[test]
    fn concurrent_takes_never_exceed_the_limit() {
        let seats = Arc::new(Seats::default());
        let limits = SeatLimits {
            all: Some(5),
            owner: None,
        };
        let held: Vec<Seat> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..32)
                .map(|_| s.spawn(|| seats.take(None, limits).ok()))
                .collect();
            handles
                .into_iter()
                .filter_map(|h| h.join().ok().flatten())
                .collect()
        });
        assert_eq!(held.len(), 5);
        assert_eq!(seats.all(), 5);
    }
}
