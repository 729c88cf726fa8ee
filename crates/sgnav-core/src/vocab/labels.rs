//! The one label table of the core (`labels.json`): object synonyms, room types and room
//! synonyms. The scene graph canonicalises detections with it and the embedded reasoner
//! looks its knowledge up with it, so the two can never disagree on what "couch" means.

use super::normalize_label;
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, OnceLock};

const BUILTIN_JSON: &str = include_str!("labels.json");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LabelsFile {
    #[allow(dead_code)]
    source: String,
    room_types: Vec<String>,
    room_synonyms: BTreeMap<String, String>,
    synonyms: BTreeMap<String, String>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Labels {
    synonyms: BTreeMap<String, String>,
    room_types: Vec<String>,
    room_type_set: BTreeSet<String>,
    room_synonyms: BTreeMap<String, String>,
}

impl Labels {
    /// The shipped table, parsed once per process.
    pub fn builtin() -> Result<Arc<Labels>, String> {
        static BUILTIN: OnceLock<Result<Arc<Labels>, String>> = OnceLock::new();
        BUILTIN
            .get_or_init(|| Labels::from_json(BUILTIN_JSON).map(Arc::new))
            .clone()
    }

    /// Parses and checks a table; every name is normalised, so the file may use any case.
    pub fn from_json(text: &str) -> Result<Labels, String> {
        let file: LabelsFile =
            serde_json::from_str(text).map_err(|e| format!("labels json: {e}"))?;
        let norm_map = |m: &BTreeMap<String, String>| -> BTreeMap<String, String> {
            m.iter()
                .map(|(k, v)| (normalize_label(k), normalize_label(v)))
                .collect()
        };
        let room_types: Vec<String> = file.room_types.iter().map(|r| normalize_label(r)).collect();
        let room_type_set: BTreeSet<String> = room_types.iter().cloned().collect();
        let room_synonyms = norm_map(&file.room_synonyms);
        if let Some(t) = room_synonyms.values().find(|t| !room_type_set.contains(*t)) {
            return Err(format!("room synonym target {t:?} is not a room type"));
        }
        Ok(Labels {
            synonyms: norm_map(&file.synonyms),
            room_types,
            room_type_set,
            room_synonyms,
        })
    }

    /// The canonical name of a normalised object label, when the table has a synonym for it.
    pub fn synonym(&self, normalized: &str) -> Option<&str> {
        self.synonyms.get(normalized).map(String::as_str)
    }

    /// Room types, in the table's order.
    pub fn room_types(&self) -> &[String] {
        &self.room_types
    }

    /// The room type a name refers to, `None` when it names no room type.
    pub fn canonical_room(&self, name: &str) -> Option<String> {
        let n = normalize_label(name);
        if self.room_type_set.contains(&n) {
            return Some(n);
        }
        self.room_synonyms.get(&n).cloned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_table_resolves_objects_and_rooms() {
        let l = Labels::builtin().unwrap();
        assert_eq!(l.synonym("couch"), Some("sofa"));
        assert_eq!(l.synonym("television"), Some("tv"));
        assert_eq!(l.synonym("sofa"), None);
        assert_eq!(
            l.canonical_room("Living_Room").as_deref(),
            Some("living room")
        );
        assert_eq!(l.canonical_room("corridor").as_deref(), Some("hallway"));
        assert_eq!(l.canonical_room("sofa"), None);
        assert!(l.room_types().iter().any(|r| r == "bathroom"));
    }

    #[test]
    fn a_room_synonym_must_name_a_room_type() {
        let bad = r#"{"source": "t", "room_types": ["kitchen"], "room_synonyms": {"hall": "hallway"}, "synonyms": {}}"#;
        assert!(Labels::from_json(bad).unwrap_err().contains("hallway"));
    }
}
