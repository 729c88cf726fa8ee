//! The pool's bounded, fair queue. Questions wait per session; each priority class serves
//! its sessions round-robin, so a session with a hundred questions queued delays another
//! session's next question by at most one question per other session, never by its whole
//! backlog. Decision-path questions are served before edge questions, unless the queue was
//! made without priorities (`llm.prioritize_decisions = false`, for the bench's comparison):
//! then the class whose next question arrived first is served.

use super::query::Priority;
use std::collections::{HashMap, VecDeque};

#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum QueueError {
    #[error("the LLM queue is full")]
    Full,
    #[error("this session has too many LLM questions waiting")]
    SessionFull,
}

/// A job as it leaves the queue.
#[derive(Debug)]
pub struct Dequeued<T> {
    pub session: String,
    pub priority: Priority,
    pub job: T,
    /// Jobs dispatched (from any session) between this job's arrival and its dispatch: the
    /// fairness measure, independent of how fast the endpoint is.
    pub waited_dispatches: u64,
}

struct Entry<T> {
    job: T,
    dispatch_mark: u64,
    /// Arrival order over both classes.
    arrival: u64,
}

struct Class<T> {
    ring: VecDeque<String>,
    jobs: HashMap<String, VecDeque<Entry<T>>>,
}

impl<T> Default for Class<T> {
    fn default() -> Self {
        Self {
            ring: VecDeque::new(),
            jobs: HashMap::new(),
        }
    }
}

pub struct FairQueue<T> {
    classes: [Class<T>; 2],
    per_session_len: HashMap<String, usize>,
    capacity: usize,
    per_session: usize,
    len: usize,
    dispatched: u64,
    arrived: u64,
    prioritize: bool,
}

fn class_index(p: Priority) -> usize {
    match p {
        Priority::Decision => 0,
        Priority::Edge => 1,
    }
}

impl<T> FairQueue<T> {
    /// A queue of at most `capacity` jobs, `per_session` of them per session; with
    /// `prioritize`, decision-path jobs are always served first.
    pub fn new(capacity: usize, per_session: usize, prioritize: bool) -> Self {
        Self {
            classes: [Class::default(), Class::default()],
            per_session_len: HashMap::new(),
            capacity: capacity.max(1),
            per_session: per_session.max(1),
            len: 0,
            dispatched: 0,
            arrived: 0,
            prioritize,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn len_of(&self, p: Priority) -> usize {
        self.classes[class_index(p)]
            .jobs
            .values()
            .map(VecDeque::len)
            .sum()
    }

    pub fn push(&mut self, session: &str, priority: Priority, job: T) -> Result<(), QueueError> {
        if self.len >= self.capacity {
            return Err(QueueError::Full);
        }
        let mine = self.per_session_len.get(session).copied().unwrap_or(0);
        if mine >= self.per_session {
            return Err(QueueError::SessionFull);
        }
        let class = &mut self.classes[class_index(priority)];
        let q = class.jobs.entry(session.to_string()).or_default();
        if q.is_empty() {
            class.ring.push_back(session.to_string());
        }
        q.push_back(Entry {
            job,
            dispatch_mark: self.dispatched,
            arrival: self.arrived,
        });
        self.arrived += 1;
        *self.per_session_len.entry(session.to_string()).or_default() += 1;
        self.len += 1;
        Ok(())
    }

    fn pop_class(&mut self, p: Priority) -> Option<Dequeued<T>> {
        let class = &mut self.classes[class_index(p)];
        let session = class.ring.pop_front()?;
        let q = class.jobs.get_mut(&session)?;
        let entry = q.pop_front()?;
        if q.is_empty() {
            class.jobs.remove(&session);
        } else {
            class.ring.push_back(session.clone());
        }
        self.len -= 1;
        if let Some(n) = self.per_session_len.get_mut(&session) {
            *n -= 1;
            if *n == 0 {
                self.per_session_len.remove(&session);
            }
        }
        let waited_dispatches = self.dispatched - entry.dispatch_mark;
        self.dispatched += 1;
        Some(Dequeued {
            session,
            priority: p,
            job: entry.job,
            waited_dispatches,
        })
    }

    /// Arrival number of the job `pop_class(p)` would return.
    fn next_arrival(&self, p: Priority) -> Option<u64> {
        let class = &self.classes[class_index(p)];
        let session = class.ring.front()?;
        class.jobs.get(session)?.front().map(|e| e.arrival)
    }

    /// The next job, sessions in turn within a class: decision-path first, or without
    /// priorities from the class whose next job arrived first.
    pub fn pop(&mut self) -> Option<Dequeued<T>> {
        if self.prioritize {
            return Priority::ALL.into_iter().find_map(|p| self.pop_class(p));
        }
        let first = Priority::ALL
            .into_iter()
            .filter_map(|p| self.next_arrival(p).map(|a| (a, p)))
            .min_by_key(|(a, _)| *a)?;
        self.pop_class(first.1)
    }

    /// Up to `max` more jobs of class `p`, sessions in turn (to merge into one request).
    pub fn pop_many(&mut self, p: Priority, max: usize) -> Vec<Dequeued<T>> {
        let mut out = Vec::new();
        while out.len() < max {
            match self.pop_class(p) {
                Some(d) => out.push(d),
                None => break,
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_robin_priority_and_bounds() {
        let mut q = FairQueue::new(100, 50, true);
        for i in 0..40 {
            q.push("chatty", Priority::Decision, i).unwrap();
        }
        q.push("quiet", Priority::Decision, 100).unwrap();
        q.push("quiet", Priority::Edge, 200).unwrap();
        q.push("other", Priority::Decision, 300).unwrap();
        let order: Vec<(String, i32, u64)> = (0..4)
            .filter_map(|_| q.pop())
            .map(|d| (d.session, d.job, d.waited_dispatches))
            .collect();
        assert_eq!(
            order,
            vec![
                ("chatty".to_string(), 0, 0),
                ("quiet".to_string(), 100, 1),
                ("other".to_string(), 300, 2),
                ("chatty".to_string(), 1, 3),
            ]
        );
        // The edge job waits for every decision job.
        let rest: Vec<i32> = std::iter::from_fn(|| q.pop()).map(|d| d.job).collect();
        assert_eq!(rest.last(), Some(&200));
        assert!(q.is_empty());
        let mut q = FairQueue::new(3, 2, true);
        q.push("a", Priority::Edge, 1).unwrap();
        q.push("a", Priority::Decision, 2).unwrap();
        assert_eq!(q.push("a", Priority::Edge, 3), Err(QueueError::SessionFull));
        q.push("b", Priority::Edge, 4).unwrap();
        assert_eq!(q.push("c", Priority::Edge, 5), Err(QueueError::Full));
        let batch = q.pop_many(Priority::Edge, 10);
        assert_eq!(batch.iter().map(|d| d.job).collect::<Vec<_>>(), vec![1, 4]);
        assert_eq!(q.len_of(Priority::Decision), 1);
    }

    #[test]
    fn without_priorities_classes_are_served_in_arrival_order() {
        let order = |prioritize: bool| -> Vec<i32> {
            let mut q = FairQueue::new(100, 50, prioritize);
            q.push("a", Priority::Edge, 1).unwrap();
            q.push("b", Priority::Decision, 2).unwrap();
            q.push("a", Priority::Edge, 3).unwrap();
            q.push("a", Priority::Decision, 4).unwrap();
            std::iter::from_fn(|| q.pop()).map(|d| d.job).collect()
        };
        assert_eq!(order(false), vec![1, 2, 3, 4]);
        // With priorities both decision jobs go first.
        assert_eq!(order(true), vec![2, 4, 1, 3]);
    }
}
