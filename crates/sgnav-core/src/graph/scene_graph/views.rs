//! What [`OnlineGraph`] shows of itself: its confirmed and unconfirmed objects, rooms,
//! counts and subgraphs, as plain views for the navigator, the snapshot and the tests.

use super::{GraphStats, OnlineGraph, RoomView, UNTYPED_ROOM, room_node_id};
use crate::graph::objects::ObjectView;
use crate::graph::subgraph::{Subgraph, subgraphs_of};

impl OnlineGraph {
    /// Confirmed objects, in id order.
    pub fn objects(&self) -> Vec<ObjectView> {
        self.objects
            .confirmed()
            .map(|t| {
                t.view(
                    self.room_of.get(&t.id).copied(),
                    self.group_of.get(&t.id).copied(),
                )
            })
            .collect()
    }

    /// Objects seen but not (yet) confirmed: candidates a navigator may look at again, never
    /// part of the graph.
    pub fn unconfirmed_objects(&self) -> Vec<ObjectView> {
        self.objects
            .unconfirmed()
            .map(|t| t.view(None, None))
            .collect()
    }

    pub fn rooms(&self) -> Vec<RoomView> {
        let Some(map) = &self.rooms else {
            return Vec::new();
        };
        map.rooms()
            .iter()
            .map(|r| {
                let label = self.room_labels.get(&r.id);
                RoomView {
                    region: r.clone(),
                    node_id: room_node_id(r.id),
                    label: label.map_or_else(|| UNTYPED_ROOM.to_string(), |l| l.label.clone()),
                    confidence: label.map_or(0.0, |l| l.confidence),
                    objects: self.objects_in_room(r.id),
                }
            })
            .collect()
    }

    /// The type and its confidence of the segmented room holding `xy_m` (an untyped room has
    /// confidence 0); `None` outside every room.
    pub fn room_type_at(&self, xy_m: [f32; 2]) -> Option<(String, f32)> {
        let id = self.rooms.as_ref()?.room_at(xy_m)?;
        Some(match self.room_labels.get(&id) {
            Some(l) => (l.label.clone(), l.confidence),
            None => (UNTYPED_ROOM.to_string(), 0.0),
        })
    }

    pub fn stats(&self) -> GraphStats {
        let rooms = self.rooms.as_ref().map_or(0, |m| m.rooms().len());
        let objects = self.objects.confirmed().count();
        let affiliations = self.affiliation_edges().len();
        GraphStats {
            nodes: objects + self.groups.len() + rooms,
            edges: affiliations + self.edges.edge_count(),
            objects,
            unconfirmed_objects: self.objects.len() - objects,
            groups: self.groups.len(),
            rooms,
            object_edges: self.edges.edge_count(),
            reasoner_requests: self.edges.requests + self.room_type_requests,
            relation_requests: self.edges.requests,
            room_type_requests: self.room_type_requests,
            pairs_asked: self.edges.pairs_asked,
            pending_batches: self.edges.queued_batches(),
            in_flight_batches: self.edges.in_flight_batches(),
            version: self.version,
        }
    }

    /// One subgraph per confirmed object, in id order.
    pub fn subgraphs(&self) -> Vec<Subgraph> {
        subgraphs_of(&self.snapshot(""))
    }
}
