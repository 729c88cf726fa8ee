//! The reasoner's answers a navigator consumed, frame by frame, so that a session whose
//! answers came from an LLM can be restored exactly: asked again after a crash, the LLM
//! may answer differently, or later, and the replayed decisions would drift from the ones
//! that were sent.
//!
//! [`TapeReasoner`] sits between a navigator and its reasoner. Live, it passes every call
//! through and records the answer; after each frame the actor takes the frame's
//! [`FrameTape`] (the answers in call order, and how many times the navigator reasoned)
//! and stores it with the frame. Restoring, the actor loads a frame's tape and runs the
//! frame's step with the same number of reasoning passes; every call is answered from the
//! tape, and the LLM is not asked. A call that does not match the tape's next entry (the
//! build or the configuration changed the questions) is answered live and counted as a
//! miss, which the restore reports as a divergence.
//!
//! Only sessions with `reasoner: llm` are taped: the embedded reasoner answers the same
//! every time, so replaying it needs no tape.

use serde::{Deserialize, Serialize};
use sgnav_core::graph::{Provenance, Subgraph};
use sgnav_core::reasoning::{CotAnswer, Judged, Reasoner, sgnav::SubgraphScore};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};

/// One answered call. `input` is a fingerprint of the call's arguments (FNV-1a of their
/// `Debug` text), enough to tell that a replay asks what was asked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Call {
    Relations {
        input: u64,
        out: Vec<Option<String>>,
    },
    RelationsJudged {
        input: u64,
        out: Judged<Vec<Option<String>>>,
    },
    RoomType {
        input: u64,
        out: Option<(String, f32)>,
    },
    RoomTypeJudged {
        input: u64,
        out: Judged<Option<(String, f32)>>,
    },
    Distance {
        input: u64,
        out: f32,
    },
    RoomPrior {
        input: u64,
        out: f32,
    },
    Summary {
        input: u64,
        out: String,
    },
    ChainOfThought {
        input: u64,
        out: Judged<CotAnswer>,
    },
}

/// What one frame's step took from the reasoner.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameTape {
    /// Reasoning passes the navigator ran in the step (`Navigator::reason`): one, plus one
    /// per batch of LLM answers that landed while the step waited.
    pub reasons: u32,
    pub calls: Vec<Call>,
}

enum Mode {
    Record(Vec<Call>),
    Replay { calls: VecDeque<Call>, misses: u64 },
}

/// A reasoner that records (live) or replays (restoring) the answers of the one it wraps.
pub struct TapeReasoner {
    live: Arc<dyn Reasoner>,
    /// What the navigator's edges record as their provenance: the taped reasoner's, so a
    /// replay that answers misses with another reasoner labels them as live did.
    provenance: Provenance,
    mode: Mutex<Mode>,
}

fn fingerprint(parts: std::fmt::Arguments<'_>) -> u64 {
    let mut h = sgnav_codec::hash::Fnv1a::default();
    h.write(parts.to_string().as_bytes());
    h.finish()
}

impl TapeReasoner {
    pub fn new(live: Arc<dyn Reasoner>) -> Self {
        let provenance = live.provenance();
        Self::with_provenance(live, provenance)
    }

    /// Answers misses with `live` but reports `provenance`: an offline replay of an LLM
    /// session, whose stand-in is the embedded reasoner.
    pub fn with_provenance(live: Arc<dyn Reasoner>, provenance: Provenance) -> Self {
        Self {
            live,
            provenance,
            mode: Mutex::new(Mode::Record(Vec::new())),
        }
    }

    fn mode(&self) -> std::sync::MutexGuard<'_, Mode> {
        self.mode.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The calls recorded since the last take (live), and a fresh recording.
    pub fn take(&self, reasons: u32) -> FrameTape {
        let mut mode = self.mode();
        let calls = match &mut *mode {
            Mode::Record(calls) => std::mem::take(calls),
            Mode::Replay { .. } => Vec::new(),
        };
        FrameTape { reasons, calls }
    }

    /// Answers from `tape` until [`TapeReasoner::record`] (restoring one frame).
    pub fn replay(&self, tape: FrameTape) {
        *self.mode() = Mode::Replay {
            calls: tape.calls.into(),
            misses: 0,
        };
    }

    /// Back to live answers, recording; returns the replayed frame's misses (calls that
    /// did not match the tape, and taped calls left unasked).
    pub fn record(&self) -> u64 {
        let mut mode = self.mode();
        let misses = match &*mode {
            Mode::Replay { calls, misses } => misses + calls.len() as u64,
            Mode::Record(_) => 0,
        };
        *mode = Mode::Record(Vec::new());
        misses
    }

    /// The next taped answer when replaying and it is for this call (`pick` says); `None`
    /// when live or on a miss: a call the tape does not hold next, or one past its end
    /// (counted, and the rest of the tape dropped: the calls no longer line up).
    fn taped<T>(&self, pick: impl FnOnce(Call) -> Option<T>) -> Option<T> {
        let mut mode = self.mode();
        let Mode::Replay { calls, misses } = &mut *mode else {
            return None;
        };
        let Some(next) = calls.pop_front() else {
            // Asked more than the tape holds.
            *misses += 1;
            return None;
        };
        match pick(next) {
            Some(out) => Some(out),
            None => {
                *misses += 1 + calls.len() as u64;
                calls.clear();
                None
            }
        }
    }

    /// Records a live answer (nothing while replaying).
    fn keep(&self, call: Call) {
        if let Mode::Record(calls) = &mut *self.mode() {
            calls.push(call);
        }
    }
}

/// Implements one pass-through method: the taped answer when replaying, else the live
/// one, recorded.
macro_rules! taped {
    ($self:ident, $variant:ident, $input:expr, $live:expr) => {{
        let input = $input;
        if let Some(out) = $self.taped(|c| match c {
            Call::$variant { input: i, out } if i == input => Some(out),
            _ => None,
        }) {
            return out;
        }
        let out = $live;
        $self.keep(Call::$variant {
            input,
            out: out.clone(),
        });
        out
    }};
}

impl Reasoner for TapeReasoner {
    fn relations(&self, pairs: &[(String, String)]) -> Vec<Option<String>> {
        taped!(
            self,
            Relations,
            fingerprint(format_args!("{pairs:?}")),
            self.live.relations(pairs)
        )
    }

    fn room_type(&self, object_labels: &[String]) -> Option<(String, f32)> {
        taped!(
            self,
            RoomType,
            fingerprint(format_args!("{object_labels:?}")),
            self.live.room_type(object_labels)
        )
    }

    fn distance_m(&self, object: &str, goal: &str) -> f32 {
        taped!(
            self,
            Distance,
            fingerprint(format_args!("{object:?} {goal:?}")),
            self.live.distance_m(object, goal)
        )
    }

    fn room_prior(&self, room_type: &str, goal: &str) -> f32 {
        taped!(
            self,
            RoomPrior,
            fingerprint(format_args!("{room_type:?} {goal:?}")),
            self.live.room_prior(room_type, goal)
        )
    }

    fn provenance(&self) -> Provenance {
        self.provenance
    }

    fn relations_judged(&self, pairs: &[(String, String)]) -> Judged<Vec<Option<String>>> {
        taped!(
            self,
            RelationsJudged,
            fingerprint(format_args!("{pairs:?}")),
            self.live.relations_judged(pairs)
        )
    }

    fn room_type_judged(&self, object_labels: &[String]) -> Judged<Option<(String, f32)>> {
        taped!(
            self,
            RoomTypeJudged,
            fingerprint(format_args!("{object_labels:?}")),
            self.live.room_type_judged(object_labels)
        )
    }

    fn explanation_summary(
        &self,
        headline: &str,
        goal: &str,
        nearest: &[&SubgraphScore],
        all: &[SubgraphScore],
    ) -> String {
        taped!(
            self,
            Summary,
            fingerprint(format_args!("{headline:?} {goal:?} {nearest:?} {all:?}")),
            self.live.explanation_summary(headline, goal, nearest, all)
        )
    }

    fn chain_of_thought(&self, subgraph: &Subgraph, goal: &str) -> Judged<CotAnswer> {
        taped!(
            self,
            ChainOfThought,
            fingerprint(format_args!("{subgraph:?} {goal:?}")),
            self.live.chain_of_thought(subgraph, goal)
        )
    }
}
