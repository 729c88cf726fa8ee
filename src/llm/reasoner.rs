//! The reasoner backed by the shared LLM pool: the paper's prompts for edges, the four
//! chain-of-thought steps and room types, with the embedded reasoner standing in for any
//! answer that is not there yet.
//!
//! One per session. It never blocks: a question not answered yet is submitted to the pool
//! and the embedded answer is returned marked provisional; the session's actor decides how
//! long a frame may wait ([`LlmReasoner::wait_progress`]) and asks again afterwards.

use crate::llm::{LlmPool, Priority, Query, Reply, SubgraphText, Ticket};
use sgnav_core::graph::{Provenance, Subgraph};
use sgnav_core::reasoning::EmbeddedReasoner;
use sgnav_core::reasoning::sgnav::{clamp_distance_m, describe_edges, table_chain_of_thought};
use sgnav_core::reasoning::{CotAnswer, CotStep, Judged, Reasoner};
use sgnav_core::vocab::canonical_relation;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::Notify;

/// One question's state for this session.
enum Step {
    Ready(Reply),
    Pending,
    Failed,
}

/// Distinct answers kept per session before the memo is cleared (the pool's cache still
/// has them).
const MEMO_CAPACITY: usize = 4096;

#[derive(Default)]
struct State {
    outstanding: HashMap<Query, Ticket>,
    /// Answers this session already read, so re-reading a chain's early steps on later
    /// frames is not counted (or queued) as a new question.
    memo: HashMap<Query, Reply>,
    /// Questions that failed, and when; answered by the embedded reasoner until the retry
    /// window passes.
    failed: HashMap<Query, Instant>,
    traffic: LlmTraffic,
}

/// What a session is still waiting for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Outstanding {
    pub decision_path: usize,
    pub all: usize,
    /// Answers in, not yet read by the navigator.
    pub landed: usize,
}

/// What this session asked of the LLM.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LlmTraffic {
    /// Distinct questions handed to the pool (answered by a request, a cache or a shared
    /// flight).
    pub questions: u64,
    pub answered: u64,
    pub failed: u64,
    /// Questions the embedded reasoner answered because the LLM's failed (deadline,
    /// breaker, endpoint error, invalid reply, full queue).
    pub fallbacks: u64,
    /// Subgraph scores in decisions that were the embedded reasoner's stand-in for an LLM
    /// answer not (or not successfully) back, summed over decisions.
    pub deadline_stand_ins: u64,
    /// Questions not asked because the session's LLM budget (its key's
    /// `llm_questions_per_session`) was spent; also counted in `fallbacks`.
    pub over_budget: u64,
}

pub struct LlmReasoner {
    pool: LlmPool,
    session: String,
    fallback: EmbeddedReasoner,
    notify: Arc<Notify>,
    retry_failed_after: Duration,
    /// Question lifetime for `sync_llm` sessions (their sync timeout); `None`: the pool's.
    lifetime: Option<Duration>,
    /// Questions this session may hand to the pool (its key's quota); past it the
    /// embedded reasoner answers. `None`: no limit.
    budget: Option<u64>,
    state: Mutex<State>,
}

fn lock(m: &Mutex<State>) -> MutexGuard<'_, State> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl LlmReasoner {
    /// `sync` sessions give their questions the sync timeout as lifetime, since their
    /// frames wait for the answers anyway.
    pub fn new(
        pool: LlmPool,
        session: &str,
        fallback: EmbeddedReasoner,
        sync: bool,
        budget: Option<u64>,
    ) -> Self {
        let retry_failed_after = Duration::from_millis(pool.config().retry_failed_after_ms);
        let lifetime = sync.then(|| Duration::from_millis(pool.config().sync_timeout_ms));
        Self {
            lifetime,
            budget,
            pool,
            session: session.to_string(),
            fallback,
            notify: Arc::new(Notify::new()),
            retry_failed_after,
            state: Mutex::new(State::default()),
        }
    }

    pub fn pool(&self) -> &LlmPool {
        &self.pool
    }

    pub fn traffic(&self) -> LlmTraffic {
        lock(&self.state).traffic.clone()
    }

    /// Questions still in flight (decision-path ones, and all of them), and answers that
    /// landed but were not read back yet.
    pub fn outstanding(&self) -> Outstanding {
        let st = lock(&self.state);
        let mut o = Outstanding::default();
        for (q, t) in &st.outstanding {
            if t.result().is_some() {
                o.landed += 1;
            } else {
                o.all += 1;
                if q.priority() == Priority::Decision {
                    o.decision_path += 1;
                }
            }
        }
        o
    }

    /// Drops answers that landed but were not asked for again in the last pass (their
    /// subgraph changed, say): they are in the pool's cache if ever asked again.
    pub fn prune_landed(&self) {
        lock(&self.state)
            .outstanding
            .retain(|_, t| t.result().is_none());
    }

    /// Waits until some answer lands or `deadline` passes; `false` on the deadline.
    pub async fn wait_progress(&self, deadline: tokio::time::Instant) -> bool {
        tokio::time::timeout_at(deadline, self.notify.notified())
            .await
            .is_ok()
    }

    fn resolve(&self, query: Query) -> Step {
        let now = Instant::now();
        let mut st = lock(&self.state);
        if let Some(r) = st.memo.get(&query) {
            return Step::Ready(r.clone());
        }
        if let Some(t) = st.outstanding.get(&query) {
            return match t.result() {
                None => Step::Pending,
                Some(r) => {
                    st.outstanding.remove(&query);
                    self.settle(&mut st, query, r, now)
                }
            };
        }
        if let Some(at) = st.failed.get(&query) {
            if now.duration_since(*at) < self.retry_failed_after {
                return Step::Failed;
            }
            st.failed.remove(&query);
        }
        if let Some(budget) = self.budget
            && st.traffic.questions >= budget
        {
            // The key's LLM budget for this session is spent: the embedded reasoner
            // answers from now on, and the frames keep being served.
            st.traffic.fallbacks += 1;
            st.traffic.over_budget += 1;
            self.pool.record_fallback(&self.session, "budget");
            return Step::Failed;
        }
        st.traffic.questions += 1;
        let ticket = self.pool.submit_with_lifetime(
            &self.session,
            query.clone(),
            self.notify.clone(),
            self.lifetime,
        );
        match ticket.result() {
            Some(r) => self.settle(&mut st, query, r, now),
            None => {
                st.outstanding.insert(query, ticket);
                Step::Pending
            }
        }
    }

    fn settle(
        &self,
        st: &mut State,
        query: Query,
        r: Result<Reply, crate::llm::LlmError>,
        now: Instant,
    ) -> Step {
        match r {
            Ok(reply) => {
                st.traffic.answered += 1;
                if st.memo.len() >= MEMO_CAPACITY {
                    st.memo.clear();
                }
                st.memo.insert(query, reply.clone());
                Step::Ready(reply)
            }
            Err(e) => {
                tracing::debug!(session_id = %self.session, kind = query.kind(), error = %e, "LLM question failed; the embedded reasoner answers");
                st.traffic.failed += 1;
                st.traffic.fallbacks += 1;
                self.pool.record_fallback(&self.session, e.label());
                st.failed.insert(query, now);
                Step::Failed
            }
        }
    }

    /// Counts stand-in answers a decision used because the LLM's were not back by the
    /// deadline.
    pub fn count_deadline_stand_ins(&self, n: u64) {
        if n == 0 {
            return;
        }
        lock(&self.state).traffic.deadline_stand_ins += n;
        self.pool.record_stand_ins(n);
    }

    /// Runs the chain as far as the answers go; `None` while a step is pending or after one
    /// failed (the embedded reasoner stands in either way).
    fn llm_chain(&self, sg: &Subgraph, goal: &str) -> Option<CotAnswer> {
        let object = sg.center_label.clone();
        let subgraph = SubgraphText {
            nodes: sg.nodes.iter().map(|n| n.label.clone()).collect(),
            edges: describe_edges(sg),
        };
        let step1 = self.resolve(Query::ObjectDistance {
            object: object.clone(),
            goal: goal.to_string(),
        });
        let step2 = self.resolve(Query::Question {
            object: object.clone(),
            goal: goal.to_string(),
        });
        let (d1, reason1) = match step1 {
            Step::Ready(Reply::Distance { distance_m, reason }) => (distance_m, reason),
            Step::Failed | Step::Ready(_) => return None,
            Step::Pending => return None,
        };
        let question = match step2 {
            Step::Ready(Reply::Question(q)) => q,
            Step::Failed | Step::Ready(_) => return None,
            Step::Pending => return None,
        };
        let answer = match self.resolve(Query::Answer {
            subgraph: subgraph.clone(),
            question: question.clone(),
        }) {
            Step::Ready(Reply::Answer(a)) => a,
            Step::Failed | Step::Ready(_) => return None,
            Step::Pending => return None,
        };
        let (d4, reason4) = match self.resolve(Query::SubgraphDistance {
            subgraph,
            goal: goal.to_string(),
            object: object.clone(),
            object_distance: format!("{d1:.1}"),
            question: question.clone(),
            answer: answer.clone(),
        }) {
            Step::Ready(Reply::Distance { distance_m, reason }) => (distance_m, reason),
            Step::Failed | Step::Ready(_) => return None,
            Step::Pending => return None,
        };
        let steps = vec![
            CotStep {
                question: format!("Predict the most likely distance between {object} and {goal}."),
                answer: format!("{d1:.1} m: {reason1}"),
            },
            CotStep {
                question: format!(
                    "Ask questions about the {object} and {goal} for predicting their distance."
                ),
                answer: question.clone(),
            },
            CotStep {
                question: format!("Given the subgraph's nodes and edges, answer: {question}"),
                answer: answer.clone(),
            },
            CotStep {
                question: format!(
                    "Based on the above conversation, determine the most likely distance between this subgraph and {goal}."
                ),
                answer: format!("{d4:.1} m: {reason4}"),
            },
        ];
        Some(CotAnswer {
            distance_m: clamp_distance_m(d4),
            reason: format!(
                "(1) a {goal} is about {d1:.1} m from a {object}: {reason1} (2) asked: \
                 {question} (3) answered: {answer} (4) {d4:.1} m: {reason4}"
            ),
            steps,
        })
    }
}

impl Reasoner for LlmReasoner {
    fn relations(&self, pairs: &[(String, String)]) -> Vec<Option<String>> {
        self.relations_judged(pairs).value
    }

    fn room_type(&self, object_labels: &[String]) -> Option<(String, f32)> {
        self.room_type_judged(object_labels).value
    }

    fn distance_m(&self, object: &str, goal: &str) -> f32 {
        self.fallback.distance_m(object, goal)
    }

    fn room_prior(&self, room_type: &str, goal: &str) -> f32 {
        self.fallback.room_prior(room_type, goal)
    }

    fn provenance(&self) -> Provenance {
        Provenance::Llm
    }

    /// Settled once every pair has an LLM answer or has failed (failed pairs take the
    /// embedded relation, and the batch is then labelled `rule`).
    fn relations_judged(&self, pairs: &[(String, String)]) -> Judged<Vec<Option<String>>> {
        let mut out = Vec::with_capacity(pairs.len());
        let (mut pending, mut fell_back) = (false, false);
        for (a, b) in pairs {
            match self.resolve(Query::Relation {
                object1: a.clone(),
                object2: b.clone(),
            }) {
                Step::Ready(Reply::Relation(r)) => {
                    out.push(r.as_deref().and_then(canonical_relation));
                }
                Step::Pending => {
                    pending = true;
                    out.push(self.fallback.relation(a, b));
                }
                Step::Failed | Step::Ready(_) => {
                    fell_back = true;
                    out.push(self.fallback.relation(a, b));
                }
            }
        }
        if pending {
            return Judged {
                value: out,
                settled: false,
                provenance: Provenance::Rule,
            };
        }
        Judged::settled(
            out,
            if fell_back {
                Provenance::Rule
            } else {
                Provenance::Llm
            },
        )
    }

    fn room_type_judged(&self, object_labels: &[String]) -> Judged<Option<(String, f32)>> {
        let mut objects: Vec<String> = object_labels.to_vec();
        objects.sort();
        objects.dedup();
        let choices = self.fallback.knowledge().room_types().to_vec();
        let stand_in = || self.fallback.room_type(object_labels);
        match self.resolve(Query::RoomType { objects, choices }) {
            Step::Ready(Reply::RoomType { room, confidence }) => {
                Judged::settled(Some((room, confidence)), Provenance::Llm)
            }
            Step::Pending => Judged {
                value: stand_in(),
                settled: false,
                provenance: Provenance::Rule,
            },
            Step::Failed | Step::Ready(_) => Judged {
                value: stand_in(),
                settled: false,
                provenance: Provenance::Rule,
            },
        }
    }

    fn chain_of_thought(&self, subgraph: &Subgraph, goal: &str) -> Judged<CotAnswer> {
        match self.llm_chain(subgraph, goal) {
            Some(answer) => Judged::settled(answer, Provenance::Llm),
            None => Judged {
                value: table_chain_of_thought(&self.fallback, subgraph, goal),
                settled: false,
                provenance: Provenance::Rule,
            },
        }
    }
}
