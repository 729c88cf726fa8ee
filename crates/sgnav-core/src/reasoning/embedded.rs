//! The reasoner that needs no network: table look-ups in [`Knowledge`], microseconds a call.
//!
//! It is both the reasoner of sessions configured with `reasoner: embedded` and the fallback
//! the LLM pool uses when a backend is slow or down, so it must always answer.

use std::sync::Arc;

use super::knowledge::Knowledge;
use super::{Reasoner, ReasoningError};
use crate::vocab::inverse_relation;

/// Relation assumed between two objects of the same category (two chairs, two lamps).
const SAME_CATEGORY_RELATION: &str = "next to";

#[derive(Debug, Clone)]
pub struct EmbeddedReasoner {
    knowledge: Arc<Knowledge>,
}

impl EmbeddedReasoner {
    /// Answers from the knowledge shipped in the binary.
    pub fn builtin() -> Result<Self, ReasoningError> {
        Ok(Self {
            knowledge: Knowledge::builtin()?,
        })
    }

    pub fn with_knowledge(knowledge: Arc<Knowledge>) -> Self {
        Self { knowledge }
    }

    pub fn knowledge(&self) -> &Knowledge {
        &self.knowledge
    }

    /// "a REL b": written in the table, or the inverse of "b REL a", or the default.
    pub fn relation(&self, a: &str, b: &str) -> Option<String> {
        let k = &self.knowledge;
        let (a, b) = (k.canonical(a), k.canonical(b));
        if a.is_empty() || b.is_empty() {
            return None;
        }
        if a == b {
            return Some(SAME_CATEGORY_RELATION.to_string());
        }
        if let Some(r) = k.written_relation(&a, &b) {
            return Some(r.to_string());
        }
        if let Some(inv) = k.written_relation(&b, &a).and_then(inverse_relation) {
            return Some(inv.to_string());
        }
        Some(k.default_relation().to_string())
    }
}

impl Reasoner for EmbeddedReasoner {
    /// Answers come from the hand-written knowledge base, not a language model.
    fn provenance(&self) -> crate::graph::Provenance {
        crate::graph::Provenance::Rule
    }

    fn relations(&self, pairs: &[(String, String)]) -> Vec<Option<String>> {
        pairs.iter().map(|(a, b)| self.relation(a, b)).collect()
    }

    fn room_type(&self, object_labels: &[String]) -> Option<(String, f32)> {
        self.knowledge.room_type(object_labels)
    }

    fn distance_m(&self, object: &str, goal: &str) -> f32 {
        let k = &self.knowledge;
        k.distance_m(&k.canonical(object), &k.canonical(goal))
    }

    fn room_prior(&self, room_type: &str, goal: &str) -> f32 {
        self.knowledge.room_prior(room_type, goal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r() -> EmbeddedReasoner {
        EmbeddedReasoner::builtin().unwrap()
    }

    fn pair(a: &str, b: &str) -> (String, String) {
        (a.to_string(), b.to_string())
    }

    #[test]
    fn relations_written_inverted_same_and_default() {
        let r = r();
        let answers = r.relations(&[
            pair("pillow", "bed"),
            pair("bed", "pillow"),
            pair("Couch", "television"),
            pair("chair", "chair"),
            pair("spaceship", "bed"),
            pair("  ", "bed"),
        ]);
        assert_eq!(
            answers,
            vec![
                Some("on".to_string()),
                Some("under".to_string()),
                Some("opposite to".to_string()),
                Some("next to".to_string()),
                Some("near".to_string()),
                None,
            ]
        );
    }

    #[test]
    fn distances_and_priors_through_the_trait() {
        let r: &dyn Reasoner = &r();
        assert_eq!(r.distance_m("Toilet", "bathroom sink"), 1.0);
        assert_eq!(r.distance_m("unknown thing", "bed"), 3.0);
        assert!(r.room_prior("Kitchen", "fridge") > 0.9);
        let labels = vec!["bed".to_string(), "nightstand".to_string()];
        assert_eq!(
            r.room_type(&labels).map(|(t, _)| t).as_deref(),
            Some("bedroom")
        );
    }
}
