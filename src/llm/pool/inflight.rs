//! Single-flight bookkeeping: every question queued or running has one [`Flight`] listing
//! the tickets waiting for it, so an identical question from another session joins it
//! instead of being sent again. Settling a flight fills every waiter's [`Ticket`], counts
//! the outcome per session, and remembers it in the caches.

use super::super::query::{Query, Reply};
use super::{Inner, LlmError};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::sync::Notify;
use tokio::time::Instant;

/// A poisoned lock only means another task panicked mid-update of plain data; the data is
/// still usable, and one session's panic must not stop the pool for all.
pub(super) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

struct Slot {
    result: Mutex<Option<Result<Reply, LlmError>>>,
    notify: Arc<Notify>,
}

/// Where one question's answer lands.
#[derive(Clone)]
pub struct Ticket(Arc<Slot>);

impl Ticket {
    /// A ticket that already holds its outcome (cache hit, refusal).
    pub(super) fn filled(result: Result<Reply, LlmError>, notify: Arc<Notify>) -> Self {
        Self(Arc::new(Slot {
            result: Mutex::new(Some(result)),
            notify,
        }))
    }

    pub(super) fn empty(notify: Arc<Notify>) -> Self {
        Self(Arc::new(Slot {
            result: Mutex::new(None),
            notify,
        }))
    }

    /// The outcome, once there is one.
    pub fn result(&self) -> Option<Result<Reply, LlmError>> {
        lock(&self.0.result).clone()
    }

    /// Stores the outcome, then wakes the session's `Notify` (a permit is stored if nobody
    /// waits yet, so a wake-up is never lost).
    pub(super) fn fill(&self, r: Result<Reply, LlmError>) {
        *lock(&self.0.result) = Some(r);
        self.0.notify.notify_one();
    }
}

pub(super) struct Waiter {
    pub session: String,
    pub ticket: Ticket,
}

/// One question queued or running, with everyone waiting for it.
pub(super) struct Flight {
    pub waiters: Vec<Waiter>,
    /// The latest deadline of its waiters: the question lives as long as someone wants it.
    pub deadline: Instant,
    pub enqueued: Instant,
}

/// The questions queued or running, by question.
#[derive(Default)]
pub(super) struct Flights(HashMap<Query, Flight>);

impl Flights {
    /// Adds a waiter to the flight of `query` and extends its deadline to `deadline` if
    /// that is later; false (and nothing changed) when no such flight exists.
    pub fn join(
        &mut self,
        query: &Query,
        session: &str,
        ticket: &Ticket,
        deadline: Instant,
    ) -> bool {
        let Some(f) = self.0.get_mut(query) else {
            return false;
        };
        f.waiters.push(Waiter {
            session: session.to_string(),
            ticket: ticket.clone(),
        });
        f.deadline = f.deadline.max(deadline);
        true
    }

    /// Records a question just queued, with its first waiter.
    pub fn start(
        &mut self,
        query: Query,
        session: &str,
        ticket: Ticket,
        deadline: Instant,
        now: Instant,
    ) {
        self.0.insert(
            query,
            Flight {
                waiters: vec![Waiter {
                    session: session.to_string(),
                    ticket,
                }],
                deadline,
                enqueued: now,
            },
        );
    }

    /// Whether `query` still has a flight whose deadline is after `now`.
    pub fn is_live(&self, query: &Query, now: Instant) -> bool {
        self.0.get(query).is_some_and(|f| f.deadline > now)
    }

    pub fn deadline(&self, query: &Query) -> Option<Instant> {
        self.0.get(query).map(|f| f.deadline)
    }

    /// How long `query` has been queued at `now`; zero for an unknown question.
    pub fn waited(&self, query: &Query, now: Instant) -> Duration {
        self.0
            .get(query)
            .map(|f| now.saturating_duration_since(f.enqueued))
            .unwrap_or_default()
    }

    /// Removes the flight of `query` and hands it over, waiters and all.
    pub fn land(&mut self, query: &Query) -> Option<Flight> {
        self.0.remove(query)
    }

    #[cfg(test)]
    pub fn waiters(&self, query: &Query) -> usize {
        self.0.get(query).map_or(0, |f| f.waiters.len())
    }
}

impl Inner {
    /// Settles `query`: caches an answer (when `llm.cache_answers`; or marks a question whose reply was invalid
    /// twice as unanswerable), counts a failure, and fills the ticket of every waiter,
    /// counting each waiter's session as answered or failed.
    pub(super) fn resolve(&self, query: &Query, result: Result<Reply, LlmError>) {
        let mut st = lock(&self.state);
        match &result {
            Ok(reply) if self.cfg.cache_answers => st.category.insert(query.clone(), reply.clone()),
            Ok(_) => {}
            Err(LlmError::InvalidReply(_)) => st.unanswerable.insert(query.clone(), ()),
            Err(_) => {}
        }
        if let Err(e) = &result {
            self.count_failed(e);
        }
        let Some(flight) = st.flights.land(query) else {
            return;
        };
        for w in flight.waiters {
            st.sessions.note_outcome(&w.session, result.is_ok());
            w.ticket.fill(result.clone());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::config::LlmConfig;
    use super::super::test_metrics;
    use super::*;
    use tokio_util::sync::CancellationToken;

    fn relation(a: &str, b: &str) -> Query {
        Query::Relation {
            object1: a.into(),
            object2: b.into(),
        }
    }

    #[tokio::test]
    async fn a_filled_ticket_wakes_its_session_even_when_filled_before_the_wait() {
        let notify = Arc::new(Notify::new());
        let t = Ticket::empty(notify.clone());
        assert_eq!(t.result(), None);
        t.fill(Err(LlmError::Deadline));
        // The permit stored by the fill makes this return at once.
        notify.notified().await;
        assert_eq!(t.result(), Some(Err(LlmError::Deadline)));
    }

    #[test]
    fn joining_keeps_the_latest_deadline_and_landing_hands_over_every_waiter() {
        let t0 = Instant::now();
        let q = relation("bed", "pillow");
        let mut flights = Flights::default();
        let first = Ticket::empty(Arc::new(Notify::new()));
        assert!(!flights.join(&q, "a", &first, t0), "no flight to join yet");
        flights.start(q.clone(), "a", first, t0 + Duration::from_secs(5), t0);
        let second = Ticket::empty(Arc::new(Notify::new()));
        assert!(flights.join(&q, "b", &second, t0 + Duration::from_secs(9)));
        let third = Ticket::empty(Arc::new(Notify::new()));
        assert!(flights.join(&q, "c", &third, t0 + Duration::from_secs(1)));
        assert_eq!(flights.deadline(&q), Some(t0 + Duration::from_secs(9)));
        assert!(flights.is_live(&q, t0 + Duration::from_secs(8)));
        assert!(!flights.is_live(&q, t0 + Duration::from_secs(9)));
        assert_eq!(
            flights.waited(&q, t0 + Duration::from_secs(2)),
            Duration::from_secs(2)
        );
        let landed = flights.land(&q).expect("flight");
        let sessions: Vec<&str> = landed.waiters.iter().map(|w| w.session.as_str()).collect();
        assert_eq!(sessions, ["a", "b", "c"]);
        assert!(flights.land(&q).is_none());
        assert!(!flights.is_live(&q, t0));
    }

    fn inner() -> Inner {
        Inner::new(
            LlmConfig::default(),
            test_metrics(),
            CancellationToken::new(),
        )
    }

    fn waiting(inner: &Inner, q: &Query, sessions: &[&str]) -> Vec<Ticket> {
        let now = Instant::now();
        let mut st = lock(&inner.state);
        let tickets: Vec<Ticket> = sessions
            .iter()
            .map(|_| Ticket::empty(Arc::new(Notify::new())))
            .collect();
        for (i, (s, t)) in sessions.iter().zip(&tickets).enumerate() {
            if i == 0 {
                st.flights.start(q.clone(), s, t.clone(), now, now);
            } else {
                st.flights.join(q, s, t, now);
            }
        }
        tickets
    }

    #[test]
    fn resolving_fills_every_waiter_counts_each_session_and_caches_the_answer() {
        let inner = inner();
        let q = relation("chair", "table");
        let tickets = waiting(&inner, &q, &["a", "b"]);
        let reply = Reply::Relation(Some("near".into()));
        inner.resolve(&q, Ok(reply.clone()));
        for t in &tickets {
            assert_eq!(t.result(), Some(Ok(reply.clone())));
        }
        let mut st = lock(&inner.state);
        assert_eq!(st.category.get(&q), Some(reply));
        assert_eq!(st.sessions.get("a").answered, 1);
        assert_eq!(st.sessions.get("b").answered, 1);
        assert_eq!(st.flights.waiters(&q), 0, "the flight is gone");
    }

    #[test]
    fn an_invalid_reply_marks_the_question_unanswerable_other_failures_do_not() {
        let inner = inner();
        let bad = relation("sofa", "tv");
        let t = waiting(&inner, &bad, &["a"]);
        inner.resolve(&bad, Err(LlmError::InvalidReply("prose".into())));
        assert!(matches!(
            t[0].result(),
            Some(Err(LlmError::InvalidReply(_)))
        ));
        let slow = relation("bed", "lamp");
        let t = waiting(&inner, &slow, &["a"]);
        inner.resolve(&slow, Err(LlmError::Deadline));
        assert_eq!(t[0].result(), Some(Err(LlmError::Deadline)));
        let st = lock(&inner.state);
        assert!(st.unanswerable.peek(&bad).is_some());
        assert!(
            st.unanswerable.peek(&slow).is_none(),
            "a deadline may be asked again"
        );
        assert_eq!(st.sessions.get("a").failed, 2);
    }
}
