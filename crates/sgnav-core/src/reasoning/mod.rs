//! Reasoning about a scene graph: the interface every reasoner (remote LLM or embedded)
//! offers, and the embedded reasoner that answers from hand-written commonsense.
//!
//! The graph asks for relations between object categories, room types from the objects in a
//! room, and (for frontier scoring) object–goal distances and room priors. Everything is
//! keyed by category text so that a remote LLM and the embedded tables are interchangeable.

mod embedded;
mod knowledge;

pub mod sgnav;

use crate::graph::{OnlineGraph, Subgraph};
pub use embedded::EmbeddedReasoner;
pub use knowledge::Knowledge;

/// What the reasoning module can refuse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReasoningError {
    #[error("invalid knowledge: {0}")]
    Knowledge(String),
}

/// Commonsense questions the scene graph and the planner ask. Implementations must be cheap
/// to share between sessions (`Send + Sync`) and must never panic on odd labels: any text a
/// robot's detector produced can arrive here.
pub trait Reasoner: Send + Sync {
    /// Relation "a REL b" for each `(a, b)`, in order; the result has `pairs.len()` entries.
    fn relations(&self, pairs: &[(String, String)]) -> Vec<Option<String>>;
    /// Most likely room type holding these objects, with a confidence in [0, 1].
    fn room_type(&self, object_labels: &[String]) -> Option<(String, f32)>;
    /// Typical distance in metres between an object of one category and the goal.
    fn distance_m(&self, object: &str, goal: &str) -> f32;
    /// Prior in [0, 1] that a room of this type holds the goal.
    fn room_prior(&self, room_type: &str, goal: &str) -> f32;
    /// What edges proposed by this reasoner record as their provenance.
    fn provenance(&self) -> crate::graph::Provenance {
        crate::graph::Provenance::Llm
    }

    /// [`Reasoner::relations`] with whether the answers are final. A reasoner backed by a
    /// remote model answers `settled: false` while its questions are in flight; the caller
    /// keeps the batch and asks again on a later frame.
    fn relations_judged(&self, pairs: &[(String, String)]) -> Judged<Vec<Option<String>>> {
        Judged::settled(self.relations(pairs), self.provenance())
    }

    /// [`Reasoner::room_type`] with whether the answer is final.
    fn room_type_judged(&self, object_labels: &[String]) -> Judged<Option<(String, f32)>> {
        Judged::settled(self.room_type(object_labels), self.provenance())
    }

    /// The one-paragraph summary of a decision: `headline` (what was chosen), then the
    /// subgraphs nearest the choice with their predicted distances and reasons. The LLM
    /// reasoner keeps this default: the paragraph is made of its own chain-of-thought
    /// answers, so a decision costs no extra request.
    fn explanation_summary(
        &self,
        headline: &str,
        goal: &str,
        nearest: &[&sgnav::SubgraphScore],
        all: &[sgnav::SubgraphScore],
    ) -> String {
        sgnav::summary_paragraph(headline, goal, nearest, all)
    }

    /// The paper's four-step hierarchical chain of thought for one subgraph; the default
    /// answers each step from [`Reasoner::distance_m`] and [`Reasoner::room_prior`].
    fn chain_of_thought(&self, subgraph: &Subgraph, goal: &str) -> Judged<CotAnswer> {
        Judged::settled(
            sgnav::table_chain_of_thought(self, subgraph, goal),
            self.provenance(),
        )
    }
}

/// An answer, whether it is final, and who gave it. A provisional answer (the embedded
/// reasoner's, standing in while an LLM question is in flight or after it failed) is used
/// for this frame and asked again on later ones.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Judged<T> {
    pub value: T,
    pub settled: bool,
    pub provenance: crate::graph::Provenance,
}

impl<T> Judged<T> {
    pub fn settled(value: T, provenance: crate::graph::Provenance) -> Self {
        Self {
            value,
            settled: true,
            provenance,
        }
    }
}

/// What a chain of thought concludes about a subgraph.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CotAnswer {
    /// Predicted distance from the subgraph to the goal; P_sub = 1 / distance.
    pub distance_m: f32,
    /// The reasoning in one sentence, for explanations.
    pub reason: String,
    /// The chain's questions and answers, in order (four for the paper's chain).
    pub steps: Vec<CotStep>,
}

/// One step of a chain of thought: what was asked and what came back.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CotStep {
    pub question: String,
    pub answer: String,
}

/// Answers every question the graph has queued, relation batches and room types, with
/// `reasoner` and applies the answers: the whole loop for a reasoner that answers at once
/// (the embedded one). Returns the number of questions answered.
pub fn answer_graph_questions(graph: &mut OnlineGraph, reasoner: &dyn Reasoner) -> usize {
    graph.set_relation_provenance(reasoner.provenance());
    let mut done = 0;
    for b in graph.take_pending_relation_requests() {
        let answers = reasoner.relations_judged(&b.request.pairs).value;
        if graph.apply_relations(b.id, answers).is_ok() {
            done += 1;
        }
    }
    for q in graph.take_room_questions() {
        let judged = reasoner.room_type_judged(&q.labels);
        graph.apply_room_answer(&q, judged.value, judged.settled);
        done += 1;
    }
    done
}
