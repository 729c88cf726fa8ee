//! Hand-written household commonsense (`knowledge.json`): what usually stands where, on what,
//! and how far apart.
//!
//! Kept as data so that it can be read, reviewed and extended without touching code, and so
//! that the embedded reasoner answers the same thing on every machine. Everything is indexed
//! by canonical category at load time: a lookup is a normalisation plus two `BTreeMap` probes.

use std::collections::BTreeMap;
use std::sync::{Arc, OnceLock};

use serde::Deserialize;

use super::ReasoningError;
use crate::vocab::{Labels, canonical_relation, normalize_label};

const BUILTIN_JSON: &str = include_str!("knowledge.json");

/// Where two categories are known but no distance was written down, the distance is
/// estimated from how strongly they share a room type:
/// `BASE + SPAN * (1 - shared)`, where `shared` is the best over room types of the smaller of
/// the two affinities. Two strongly kitchen objects come out about 2 m apart, objects that
/// never share a room about 7.5 m.
const ESTIMATE_BASE_M: f32 = 1.5;
const ESTIMATE_SPAN_M: f32 = 6.0;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct KnowledgeFile {
    source: String,
    version: u32,
    default_relation: String,
    default_distance_m: f32,
    default_room_prior: f32,
    categories: BTreeMap<String, BTreeMap<String, f32>>,
    relations: Vec<(String, String, String)>,
    distances_m: Vec<(String, String, f32)>,
}

/// Commonsense tables, indexed by canonical category.
#[derive(Debug, Clone, PartialEq)]
pub struct Knowledge {
    source: String,
    version: u32,
    default_relation: String,
    default_distance_m: f32,
    default_room_prior: f32,
    /// Synonyms and room types, shared with the scene graph.
    labels: Arc<Labels>,
    /// category → room type → affinity in [0, 1].
    affinity: BTreeMap<String, BTreeMap<String, f32>>,
    /// a → b → "a REL b".
    relations: BTreeMap<String, BTreeMap<String, String>>,
    /// Symmetric: stored under both orders.
    distances_m: BTreeMap<String, BTreeMap<String, f32>>,
}

impl Knowledge {
    /// The knowledge shipped in the binary, parsed once per process.
    pub fn builtin() -> Result<Arc<Knowledge>, ReasoningError> {
        static BUILTIN: OnceLock<Result<Arc<Knowledge>, ReasoningError>> = OnceLock::new();
        BUILTIN
            .get_or_init(|| Knowledge::from_json(BUILTIN_JSON).map(Arc::new))
            .clone()
    }

    /// Parses and checks a knowledge file; names and values are normalised so that the
    /// file may use any capitalisation.
    pub fn from_json(text: &str) -> Result<Knowledge, ReasoningError> {
        let file: KnowledgeFile = serde_json::from_str(text)
            .map_err(|e| ReasoningError::Knowledge(format!("knowledge json: {e}")))?;
        let bad = |msg: String| Err(ReasoningError::Knowledge(msg));
        if !(file.default_distance_m.is_finite() && file.default_distance_m > 0.0) {
            return bad("default_distance_m must be finite and positive".into());
        }
        if !(0.0..=1.0).contains(&file.default_room_prior) {
            return bad("default_room_prior must be in [0, 1]".into());
        }
        let Some(default_relation) = canonical_relation(&file.default_relation) else {
            return bad(format!(
                "default_relation {:?} is not a relation",
                file.default_relation
            ));
        };
        let labels = Labels::builtin().map_err(ReasoningError::Knowledge)?;
        let mut knowledge = Knowledge {
            source: file.source,
            version: file.version,
            default_relation,
            default_distance_m: file.default_distance_m,
            default_room_prior: file.default_room_prior,
            labels,
            affinity: BTreeMap::new(),
            relations: BTreeMap::new(),
            distances_m: BTreeMap::new(),
        };
        for (category, rooms) in &file.categories {
            let category = knowledge.canonical(category);
            let mut row = BTreeMap::new();
            for (room, &a) in rooms {
                let Some(room) = knowledge.canonical_room(room) else {
                    return bad(format!("category {category:?} names unknown room {room:?}"));
                };
                if !(0.0..=1.0).contains(&a) {
                    return bad(format!("affinity of {category:?} for {room:?} is {a}"));
                }
                row.insert(room, a);
            }
            knowledge.affinity.insert(category, row);
        }
        for (a, b, r) in &file.relations {
            let (a, b) = (knowledge.canonical(a), knowledge.canonical(b));
            let Some(r) = canonical_relation(r) else {
                return bad(format!(
                    "relation {r:?} of ({a:?}, {b:?}) is not a relation"
                ));
            };
            knowledge.relations.entry(a).or_default().insert(b, r);
        }
        for (a, b, d) in &file.distances_m {
            if !(d.is_finite() && *d >= 0.0) {
                return bad(format!("distance of ({a:?}, {b:?}) is {d}"));
            }
            let (a, b) = (knowledge.canonical(a), knowledge.canonical(b));
            knowledge
                .distances_m
                .entry(a.clone())
                .or_default()
                .insert(b.clone(), *d);
            knowledge.distances_m.entry(b).or_default().insert(a, *d);
        }
        Ok(knowledge)
    }

    /// Provenance statement of the data, shown by tools that print the knowledge.
    pub fn source(&self) -> &str {
        &self.source
    }

    pub fn version(&self) -> u32 {
        self.version
    }

    pub fn default_relation(&self) -> &str {
        &self.default_relation
    }

    pub fn default_distance_m(&self) -> f32 {
        self.default_distance_m
    }

    pub fn room_types(&self) -> &[String] {
        self.labels.room_types()
    }

    /// Categories with room affinities, in name order.
    pub fn categories(&self) -> impl Iterator<Item = &str> {
        self.affinity.keys().map(String::as_str)
    }

    /// Normalised, synonyms resolved, and a plural "s" dropped when only the singular is
    /// known ("chairs" → "chair").
    pub fn canonical(&self, label: &str) -> String {
        let n = normalize_label(label);
        if let Some(s) = self.labels.synonym(&n) {
            return s.to_string();
        }
        if self.affinity.contains_key(&n) {
            return n;
        }
        if let Some(singular) = n.strip_suffix('s') {
            if let Some(s) = self.labels.synonym(singular) {
                return s.to_string();
            }
            if self.affinity.contains_key(singular) {
                return singular.to_string();
            }
        }
        n
    }

    /// The room type a name refers to, `None` when it is not a known room type.
    pub fn canonical_room(&self, name: &str) -> Option<String> {
        self.labels.canonical_room(name)
    }

    pub fn is_known(&self, canonical: &str) -> bool {
        self.affinity.contains_key(canonical)
    }

    /// Affinity of a canonical category for a canonical room type, `None` when the category
    /// is unknown; known categories have 0.0 for rooms not listed.
    pub fn affinity(&self, canonical: &str, room: &str) -> Option<f32> {
        self.affinity
            .get(canonical)
            .map(|row| row.get(room).copied().unwrap_or(0.0))
    }

    /// "a REL b" as written in the table, without inversion or defaults.
    pub fn written_relation(&self, a: &str, b: &str) -> Option<&str> {
        self.relations.get(a)?.get(b).map(String::as_str)
    }

    /// Distance for canonical categories: the table, else the room-sharing estimate, else
    /// the default.
    pub fn distance_m(&self, a: &str, b: &str) -> f32 {
        if a == b {
            return 0.0;
        }
        if let Some(d) = self.distances_m.get(a).and_then(|row| row.get(b)) {
            return *d;
        }
        match (self.affinity.get(a), self.affinity.get(b)) {
            (Some(ra), Some(rb)) => {
                let shared = ra
                    .iter()
                    .filter_map(|(room, x)| rb.get(room).map(|y| x.min(*y)))
                    .fold(0.0f32, f32::max);
                ESTIMATE_BASE_M + ESTIMATE_SPAN_M * (1.0 - shared)
            }
            _ => self.default_distance_m,
        }
    }

    /// Prior that a room of this type holds the goal; the default when either is unknown.
    /// Rooms a known category is not listed for get a tenth of the default rather than 0, so
    /// that no room is ever ruled out entirely by hand-written data.
    pub fn room_prior(&self, room: &str, goal: &str) -> f32 {
        let goal = self.canonical(goal);
        let Some(room) = self.canonical_room(room) else {
            return self.default_room_prior;
        };
        match self.affinity(&goal, &room) {
            Some(a) => a.max(0.1 * self.default_room_prior),
            None => self.default_room_prior,
        }
    }

    /// The room type best explained by the labels and the mean affinity of the known labels
    /// for it; `None` when no label is known or none has any affinity. Ties go to the room
    /// type listed first.
    pub fn room_type(&self, labels: &[String]) -> Option<(String, f32)> {
        let known: Vec<&BTreeMap<String, f32>> = labels
            .iter()
            .filter_map(|l| self.affinity.get(&self.canonical(l)))
            .collect();
        if known.is_empty() {
            return None;
        }
        let mut best: Option<(&String, f32)> = None;
        for room in self.labels.room_types() {
            let sum: f32 = known.iter().filter_map(|row| row.get(room)).sum();
            if sum > 0.0 && best.is_none_or(|(_, b)| sum > b) {
                best = Some((room, sum));
            }
        }
        best.map(|(room, sum)| (room.clone(), sum / known.len() as f32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vocab::inverse_relation;

    fn k() -> Arc<Knowledge> {
        Knowledge::builtin().unwrap()
    }

    #[test]
    fn builtin_parses_and_covers_the_required_categories() {
        let k = k();
        assert!(k.source().contains("common knowledge"), "{}", k.source());
        assert!(k.categories().count() >= 60);
        for c in [
            "chair",
            "bed",
            "plant",
            "toilet",
            "tv",
            "sofa",
            "cabinet",
            "shelf",
            "counter",
            "sink",
            "refrigerator",
            "stove",
            "microwave",
            "dining table",
            "coffee table",
            "side table",
            "desk",
            "armchair",
            "dresser",
            "lamp",
            "floor lamp",
            "painting",
            "mirror",
            "bathtub",
            "towel",
            "laptop",
            "trash can",
            "bowl",
            "book",
            "pillow",
        ] {
            assert!(k.is_known(c), "{c}");
        }
    }

    #[test]
    fn synonyms_and_plurals_resolve() {
        let k = k();
        assert_eq!(k.canonical("Couch"), "sofa");
        assert_eq!(k.canonical("TV_Monitor"), "tv");
        assert_eq!(k.canonical("fridge"), "refrigerator");
        assert_eq!(k.canonical("GarbageCan"), "trash can");
        assert_eq!(k.canonical("chairs"), "chair");
        assert_eq!(k.canonical("potted plant"), "plant");
        assert_eq!(k.canonical("spaceship"), "spaceship");
        assert_eq!(
            k.canonical_room("Living_Room").as_deref(),
            Some("living room")
        );
        assert_eq!(k.canonical_room("corridor").as_deref(), Some("hallway"));
        assert_eq!(k.canonical_room("garden"), None);
    }

    #[test]
    fn tables_are_consistent() {
        let k = k();
        // Every written pair in both orders must agree through the inverse.
        for (a, row) in &k.relations {
            for (b, r) in row {
                if let Some(back) = k.written_relation(b, a) {
                    assert_eq!(inverse_relation(r), Some(back), "({a}, {b})");
                }
                assert!(k.is_known(a) && k.is_known(b), "({a}, {b})");
            }
        }
        for (a, row) in &k.distances_m {
            for b in row.keys() {
                assert!(k.is_known(a) && k.is_known(b), "({a}, {b})");
            }
        }
    }

    #[test]
    fn distances_from_table_estimate_and_default() {
        let k = k();
        assert_eq!(k.distance_m("toilet", "sink"), 1.0);
        assert_eq!(k.distance_m("sink", "toilet"), 1.0);
        assert_eq!(k.distance_m("bed", "nightstand"), 0.5);
        assert_eq!(k.distance_m("tv", "sofa"), 2.5);
        assert_eq!(k.distance_m("bed", "bed"), 0.0);
        let kitchen = k.distance_m("toaster", "kettle");
        let apart = k.distance_m("toaster", "bathtub");
        assert!(kitchen < 2.5 && apart > 6.0, "{kitchen} {apart}");
        assert_eq!(k.distance_m("spaceship", "bed"), 3.0);
    }

    #[test]
    fn room_type_votes() {
        let k = k();
        let labels = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let (room, conf) = k.room_type(&labels(&["toilet", "towel", "sink"])).unwrap();
        assert_eq!(room, "bathroom");
        assert!(conf > 0.8, "{conf}");
        let (room, _) = k
            .room_type(&labels(&["stove", "refrigerator", "chair"]))
            .unwrap();
        assert_eq!(room, "kitchen");
        assert_eq!(k.room_type(&labels(&["spaceship"])), None);
        assert_eq!(k.room_type(&[]), None);
    }

    #[test]
    fn room_priors() {
        let k = k();
        assert!(k.room_prior("bedroom", "bed") > 0.9);
        assert!(k.room_prior("kitchen", "bed") < 0.05);
        assert!(k.room_prior("kitchen", "bed") > 0.0);
        assert_eq!(k.room_prior("garden", "bed"), 0.1);
        assert_eq!(k.room_prior("kitchen", "spaceship"), 0.1);
    }

    #[test]
    fn bad_files_are_errors() {
        assert!(Knowledge::from_json("{").is_err());
        let good: serde_json::Value = serde_json::from_str(BUILTIN_JSON).unwrap();
        let mut bad = good.clone();
        bad["default_distance_m"] = serde_json::json!(-1.0);
        assert!(Knowledge::from_json(&bad.to_string()).is_err());
        let mut bad = good.clone();
        bad["categories"]["bed"]["garden"] = serde_json::json!(0.5);
        assert!(Knowledge::from_json(&bad.to_string()).is_err());
        let mut bad = good;
        bad["relations"][0][2] = serde_json::json!("42");
        assert!(Knowledge::from_json(&bad.to_string()).is_err());
    }
}
