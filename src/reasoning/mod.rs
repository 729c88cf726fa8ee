//! Reasoning about a scene graph: the interface every reasoner (remote LLM or embedded)
//! offers, and the embedded reasoner that answers from hand-written commonsense.
//!
//! The graph asks for relations between object categories, room types from the objects in a
//! room, and (for frontier scoring) object–goal distances and room priors. Everything is
//! keyed by category text so that a remote LLM and the embedded tables are interchangeable.

mod embedded;
mod knowledge;
mod relation;
pub mod sgnav;

pub use embedded::EmbeddedReasoner;
pub use knowledge::{Knowledge, normalize_label};
pub use relation::{RELATIONS, canonical_relation, inverse_relation};

/// What the reasoning module can refuse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReasoningError {
    #[error("invalid knowledge: {0}")]
    Knowledge(String),
}

/// One batched edge prompt: "predict the most likely relationships between these pairs of
/// objects". Answers come back in the same order, `None` where there is no relation.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RelationRequest {
    pub pairs: Vec<(String, String)>,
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
}
