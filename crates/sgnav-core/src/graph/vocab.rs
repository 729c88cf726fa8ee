//! Category vocabulary of the graph: canonical labels, which detections may be the same
//! object, which categories form groups, and which labels name rooms.
//!
//! All of it is data (`related_categories.json`) so the paper's dictionary can be read next
//! to the code that uses it and extended from config without a rebuild.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, OnceLock};

use serde::Deserialize;

use super::GraphError;
use crate::vocab::{Labels, normalize_label};

const BUILTIN_JSON: &str = include_str!("related_categories.json");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VocabularyFile {
    #[allow(dead_code)]
    source: String,
    pairs: Vec<(String, String)>,
    generalizations: BTreeMap<String, String>,
    confusions: Vec<Vec<String>>,
    ignored_labels: Vec<String>,
}

/// What a detection label is, once canonicalised.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LabelKind {
    /// An object category, canonical.
    Object(String),
    /// A room type ("kitchen"): votes for the room it was seen in.
    Room(String),
    /// Stuff classes (wall, floor) that never become nodes.
    Ignored,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Vocabulary {
    /// Synonyms and room types, shared with the reasoner.
    labels: Arc<Labels>,
    generalizations: BTreeMap<String, String>,
    /// Canonical pairs, stored in both orders.
    related: BTreeSet<(String, String)>,
    /// For each canonical label, the indices of the confusion sets that hold it.
    confusion_sets: BTreeMap<String, Vec<usize>>,
    ignored: BTreeSet<String>,
}

impl Vocabulary {
    /// The shipped vocabulary, parsed once per process.
    pub fn builtin() -> Result<Arc<Vocabulary>, GraphError> {
        static BUILTIN: OnceLock<Result<Arc<Vocabulary>, GraphError>> = OnceLock::new();
        BUILTIN
            .get_or_init(|| Vocabulary::from_json(BUILTIN_JSON).map(Arc::new))
            .clone()
    }

    pub fn from_json(text: &str) -> Result<Vocabulary, GraphError> {
        let file: VocabularyFile = serde_json::from_str(text)
            .map_err(|e| GraphError::Vocabulary(format!("related categories json: {e}")))?;
        let labels = Labels::builtin().map_err(GraphError::Vocabulary)?;
        let mut vocab = Vocabulary {
            labels,
            generalizations: BTreeMap::new(),
            related: BTreeSet::new(),
            confusion_sets: BTreeMap::new(),
            ignored: file
                .ignored_labels
                .iter()
                .map(|l| normalize_label(l))
                .collect(),
        };
        vocab.generalizations = file
            .generalizations
            .iter()
            .map(|(k, v)| (vocab.canonical(k), vocab.canonical(v)))
            .collect();
        for (index, set) in file.confusions.iter().enumerate() {
            for label in set {
                vocab
                    .confusion_sets
                    .entry(vocab.canonical(label))
                    .or_default()
                    .push(index);
            }
        }
        vocab.extend_pairs(&file.pairs);
        Ok(vocab)
    }

    /// Adds related pairs (any spelling; canonicalised here), e.g. from config.
    pub fn extend_pairs(&mut self, pairs: &[(String, String)]) {
        for (a, b) in pairs {
            let (a, b) = (self.canonical(a), self.canonical(b));
            if a.is_empty() || b.is_empty() {
                continue;
            }
            self.related.insert((a.clone(), b.clone()));
            self.related.insert((b, a));
        }
    }

    /// Normalised text with synonyms resolved; unknown labels stay as normalised text, so
    /// any open-vocabulary label still works, it just has no synonyms.
    pub fn canonical(&self, label: &str) -> String {
        let n = normalize_label(label);
        match self.labels.synonym(&n) {
            Some(s) => s.to_string(),
            None => n,
        }
    }

    pub fn classify(&self, label: &str) -> LabelKind {
        let n = normalize_label(label);
        if n.is_empty() || self.ignored.contains(&n) {
            return LabelKind::Ignored;
        }
        if let Some(room) = self.labels.canonical_room(&n) {
            return LabelKind::Room(room);
        }
        LabelKind::Object(self.canonical(&n))
    }

    /// Whether detections with these canonical labels may be views of one object: the same
    /// label, or two labels a detector is known to confuse.
    pub fn compatible(&self, a: &str, b: &str) -> bool {
        if a == b {
            return true;
        }
        match (self.confusion_sets.get(a), self.confusion_sets.get(b)) {
            (Some(sa), Some(sb)) => sa.iter().any(|i| sb.contains(i)),
            _ => false,
        }
    }

    /// Whether two canonical categories belong in one group, directly or through their
    /// generalisations (a "dining table" is a "table" for the (table, chair) pair).
    pub fn related(&self, a: &str, b: &str) -> bool {
        let general = |x: &str| self.generalizations.get(x).cloned();
        let (ga, gb) = (general(a), general(b));
        let left = [Some(a.to_string()), ga];
        let right = [Some(b.to_string()), gb];
        left.iter().flatten().any(|x| {
            right
                .iter()
                .flatten()
                .any(|y| self.related.contains(&(x.clone(), y.clone())))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v() -> Arc<Vocabulary> {
        Vocabulary::builtin().unwrap()
    }

    #[test]
    fn paper_dictionary_is_loaded_through_synonyms() {
        let v = v();
        assert!(v.related("bed", "nightstand"));
        assert!(v.related("nightstand", "bed"));
        assert!(v.related("sink", "mirror"), "bathroom sink is a sink");
        assert!(v.related("sofa", "pillow"), "couch / throw pillows");
        assert!(v.related("chair", "dining table"), "through table");
        assert!(v.related("rug", "coffee table"));
        assert!(!v.related("bed", "toilet"));
        assert!(!v.related("chair", "chair"));
    }

    #[test]
    fn extra_pairs_extend_the_dictionary() {
        let mut v = (*v()).clone();
        assert!(!v.related("toilet", "sink"));
        v.extend_pairs(&[("Toilet".into(), "bathroom sink".into())]);
        assert!(v.related("sink", "toilet"));
    }

    #[test]
    fn confusions_and_synonyms() {
        let v = v();
        assert_eq!(v.canonical("Potted_Plant"), "plant");
        assert_eq!(v.canonical("couch"), "sofa");
        assert!(v.compatible("shelf", "cabinet"));
        assert!(v.compatible("sofa", "armchair"));
        assert!(v.compatible(&v.canonical("television"), "laptop"));
        assert!(v.compatible("desk", "dining table"));
        assert!(!v.compatible("chair", "bed"));
        assert!(
            !v.compatible("sofa", "chair"),
            "confusion is not transitive"
        );
    }

    #[test]
    fn rooms_and_stuff_are_recognised() {
        let v = v();
        assert_eq!(v.classify("Kitchen"), LabelKind::Room("kitchen".into()));
        assert_eq!(v.classify("corridor"), LabelKind::Room("hallway".into()));
        assert_eq!(v.classify("wall"), LabelKind::Ignored);
        assert_eq!(
            v.classify("kitchen cabinet"),
            LabelKind::Object("cabinet".into())
        );
    }
}
