//! The graph's state as navigator snapshots save it ([`SavedGraph`]), and the graph rebuilt
//! from it: everything [`OnlineGraph::update`] and the answer paths read later (objects with
//! their voxels and spatial index, edges, answers and batches, groups, rooms, room labels,
//! votes, questions, counters and the version), so a restored graph behaves exactly like
//! the saved one. The configuration and the vocabulary are not saved: the caller passes the
//! configuration again, and the vocabulary is rebuilt from it as [`OnlineGraph::new`] does.
//!
//! Not to be confused with [`OnlineGraph::snapshot`], the public view of nodes and edges.

use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet, VecDeque};

use serde::{Deserialize, Serialize};

use super::GraphError;
use super::config::GraphConfig;
use super::edges::EdgeStore;
use super::groups::Group;
use super::objects::ObjectStore;
use super::room_labels::{RoomLabel, RoomQuestion};
use super::rooms::RoomMap;
use super::scene_graph::{OnlineGraph, RoomVote};
use super::types::Provenance;

/// Every field of [`OnlineGraph`] but its configuration and vocabulary. Borrowed when taken
/// with [`OnlineGraph::saved`], owned when deserialised.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct SavedGraph<'a> {
    objects: Cow<'a, ObjectStore>,
    edges: Cow<'a, EdgeStore>,
    groups: Cow<'a, [Group]>,
    next_group_id: u32,
    group_of: Cow<'a, BTreeMap<u32, u32>>,
    rooms: Cow<'a, Option<RoomMap>>,
    next_room_id: u32,
    room_of: Cow<'a, BTreeMap<u32, u32>>,
    room_labels: Cow<'a, BTreeMap<u32, RoomLabel>>,
    votes: Cow<'a, VecDeque<RoomVote>>,
    segmented_area_m2: Option<f32>,
    room_type_requests: u64,
    room_questions: Cow<'a, BTreeMap<u32, RoomQuestion>>,
    room_questions_taken: Cow<'a, BTreeSet<u32>>,
    version: u64,
    relation_provenance: Provenance,
}

impl OnlineGraph {
    /// The graph's state, borrowed, for a snapshot. The destructuring names every field, so
    /// a field added to [`OnlineGraph`] does not compile until it is saved here or said not
    /// to be.
    pub(crate) fn saved(&self) -> SavedGraph<'_> {
        let Self {
            cfg: _,
            vocab: _,
            objects,
            edges,
            groups,
            next_group_id,
            group_of,
            rooms,
            next_room_id,
            room_of,
            room_labels,
            votes,
            segmented_area_m2,
            room_type_requests,
            room_questions,
            room_questions_taken,
            version,
            relation_provenance,
        } = self;
        SavedGraph {
            objects: Cow::Borrowed(objects),
            edges: Cow::Borrowed(edges),
            groups: Cow::Borrowed(groups),
            next_group_id: *next_group_id,
            group_of: Cow::Borrowed(group_of),
            rooms: Cow::Borrowed(rooms),
            next_room_id: *next_room_id,
            room_of: Cow::Borrowed(room_of),
            room_labels: Cow::Borrowed(room_labels),
            votes: Cow::Borrowed(votes),
            segmented_area_m2: *segmented_area_m2,
            room_type_requests: *room_type_requests,
            room_questions: Cow::Borrowed(room_questions),
            room_questions_taken: Cow::Borrowed(room_questions_taken),
            version: *version,
            relation_provenance: *relation_provenance,
        }
    }

    /// The graph `saved` was taken from, under `cfg` (which must be the configuration it
    /// ran with); the vocabulary is built from `cfg` as [`OnlineGraph::new`] builds it.
    /// Fails only where [`OnlineGraph::new`] would.
    pub(crate) fn from_saved(cfg: GraphConfig, saved: SavedGraph<'_>) -> Result<Self, GraphError> {
        let fresh = Self::new(cfg)?;
        Ok(Self {
            cfg: fresh.cfg,
            vocab: fresh.vocab,
            objects: saved.objects.into_owned(),
            edges: saved.edges.into_owned(),
            groups: saved.groups.into_owned(),
            next_group_id: saved.next_group_id,
            group_of: saved.group_of.into_owned(),
            rooms: saved.rooms.into_owned(),
            next_room_id: saved.next_room_id,
            room_of: saved.room_of.into_owned(),
            room_labels: saved.room_labels.into_owned(),
            votes: saved.votes.into_owned(),
            segmented_area_m2: saved.segmented_area_m2,
            room_type_requests: saved.room_type_requests,
            room_questions: saved.room_questions.into_owned(),
            room_questions_taken: saved.room_questions_taken.into_owned(),
            version: saved.version,
            relation_provenance: saved.relation_provenance,
        })
    }
}
