//! Room types of the scene graph: explicit room detections win; otherwise the reasoner's
//! answer for the room's object labels, asked as a [`RoomQuestion`] whenever those labels
//! change and answered by the caller (the graph never calls a reasoner).

use super::scene_graph::{OnlineGraph, UNTYPED_ROOM};
use sgnav_codec::Fnv1a;
use std::collections::{BTreeMap, BTreeSet};

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct RoomLabel {
    pub(super) label: String,
    pub(super) confidence: f32,
    /// Signature of the object labels the reasoner was asked about, so it is asked again only
    /// when the room's content changes.
    pub(super) asked_for: Option<u64>,
    pub(super) reasoner_answer: Option<(String, f32)>,
    /// The label came from room detections, which win over the reasoner.
    pub(super) voted: bool,
}

/// "Which room type holds these objects?" for one room, asked when the room's object labels
/// change. Answer it with [`OnlineGraph::apply_room_answer`].
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RoomQuestion {
    pub room_id: u32,
    /// Signature of `labels`: an answer lands only while the room still holds these.
    pub signature: u64,
    /// The room's confirmed objects' labels, sorted.
    pub labels: Vec<String>,
}

impl OnlineGraph {
    /// Room-type questions queued since the last call (one per room whose objects changed).
    /// Answer each with [`OnlineGraph::apply_room_answer`].
    pub fn take_room_questions(&mut self) -> Vec<RoomQuestion> {
        let fresh: Vec<RoomQuestion> = self
            .room_questions
            .iter()
            .filter(|(id, _)| !self.room_questions_taken.contains(id))
            .map(|(_, q)| q.clone())
            .collect();
        self.room_type_requests += fresh.len() as u64;
        self.room_questions_taken
            .extend(fresh.iter().map(|q| q.room_id));
        fresh
    }

    /// Whether `question` still waits for a settled answer (the room's objects did not
    /// change since it was asked).
    pub fn room_question_open(&self, question: &RoomQuestion) -> bool {
        self.room_questions
            .get(&question.room_id)
            .is_some_and(|q| q.signature == question.signature)
    }

    /// Lands a room-type answer. A `settled: false` answer (an LLM's stand-in while its
    /// question is open) is shown but the question stays open for a later answer. Ignored
    /// when the room's objects changed since the question (a newer one is queued). Returns
    /// whether a label changed.
    pub fn apply_room_answer(
        &mut self,
        question: &RoomQuestion,
        answer: Option<(String, f32)>,
        settled: bool,
    ) -> bool {
        if !self.room_question_open(question) {
            return false;
        }
        if settled {
            self.room_questions.remove(&question.room_id);
            self.room_questions_taken.remove(&question.room_id);
        }
        let Some(label) = self.room_labels.get_mut(&question.room_id) else {
            return false;
        };
        label.reasoner_answer = answer;
        label.asked_for = settled.then_some(question.signature);
        let before = (label.label.clone(), (label.confidence * 1000.0) as u32);
        if !label.voted {
            let (l, c) = label
                .reasoner_answer
                .clone()
                .unwrap_or_else(|| (UNTYPED_ROOM.to_string(), 0.0));
            label.label = l;
            label.confidence = c.clamp(0.0, 1.0);
        }
        let changed = before != (label.label.clone(), (label.confidence * 1000.0) as u32);
        if changed {
            self.version += 1;
        }
        changed
    }

    /// Room types: explicit room detections win (summed score per type, confidence its share);
    /// otherwise the reasoner's answer for the room's object labels. A room whose labels
    /// changed since its last settled answer gets a [`RoomQuestion`]; until it is answered the
    /// room keeps its previous answer. Returns whether any label changed.
    pub(super) fn refresh_room_labels(&mut self) -> bool {
        let Some(map) = &self.rooms else {
            return false;
        };
        let mut tallies: BTreeMap<u32, BTreeMap<String, f32>> = BTreeMap::new();
        for v in &self.votes {
            if let Some(room) = map.room_at(v.xy_m) {
                *tallies
                    .entry(room)
                    .or_default()
                    .entry(v.room_type.clone())
                    .or_default() += v.weight;
            }
        }
        let mut labels: BTreeMap<u32, RoomLabel> = BTreeMap::new();
        let mut questions: BTreeMap<u32, RoomQuestion> = BTreeMap::new();
        for r in map.rooms() {
            let mut content: Vec<String> = self
                .objects_in_room(r.id)
                .iter()
                .filter_map(|&o| self.objects.get(o).map(|t| t.label.clone()))
                .collect();
            content.sort();
            let mut h = Fnv1a::default();
            content.iter().for_each(|l| h.field(l));
            let sig = h.finish();
            let previous = self.room_labels.get(&r.id);
            let reasoner_answer = match previous {
                Some(p) if p.asked_for == Some(sig) => p.reasoner_answer.clone(),
                _ if content.is_empty() => None,
                _ => {
                    questions.insert(
                        r.id,
                        RoomQuestion {
                            room_id: r.id,
                            signature: sig,
                            labels: content.clone(),
                        },
                    );
                    previous.and_then(|p| p.reasoner_answer.clone())
                }
            };
            let asked_for = previous
                .and_then(|p| p.asked_for)
                .filter(|&a| a == sig && !content.is_empty());
            let voted = tallies.get(&r.id).and_then(|t| {
                let total: f32 = t.values().sum();
                t.iter()
                    .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(a.0)))
                    .map(|(label, w)| (label.clone(), if total > 0.0 { w / total } else { 0.0 }))
            });
            let is_voted = voted.is_some();
            let (label, confidence) = voted
                .or_else(|| reasoner_answer.clone())
                .unwrap_or_else(|| (UNTYPED_ROOM.to_string(), 0.0));
            labels.insert(
                r.id,
                RoomLabel {
                    label,
                    confidence: confidence.clamp(0.0, 1.0),
                    asked_for,
                    reasoner_answer,
                    voted: is_voted,
                },
            );
        }
        // A question already handed out for the same content stays handed out.
        let taken: BTreeSet<u32> = questions
            .iter()
            .filter(|(id, q)| {
                self.room_questions_taken.contains(id)
                    && self
                        .room_questions
                        .get(id)
                        .is_some_and(|old| old.signature == q.signature)
            })
            .map(|(id, _)| *id)
            .collect();
        self.room_questions = questions;
        self.room_questions_taken = taken;
        let shown = |m: &BTreeMap<u32, RoomLabel>| -> Vec<(u32, String, u32)> {
            m.iter()
                .map(|(id, l)| (*id, l.label.clone(), (l.confidence * 1000.0) as u32))
                .collect()
        };
        let changed = shown(&labels) != shown(&self.room_labels);
        self.room_labels = labels;
        changed
    }
}
