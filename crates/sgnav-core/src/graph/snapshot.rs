//! The graph as a snapshot of nodes and edges ([`SceneGraph`]), what the service serves as
//! `GET /v1/sessions/{id}/graph`: object, group and room nodes, and relation and affiliation
//! edges.

use super::groups;
use super::objects::{self, ObjectTrack};
use super::scene_graph::{OnlineGraph, room_node_id};
use super::types::{
    BBox3, EdgeKind, EdgeRange, GraphEdge, GraphNode, LabelCount, NodeKind, Provenance, SceneGraph,
};

impl OnlineGraph {
    /// The graph in its public shape: rooms, groups, objects, each by id; then affiliation
    /// edges (room → group, room → object, group → object) and object edges by id pair.
    pub fn snapshot(&self, session_id: &str) -> SceneGraph {
        let mut nodes = Vec::new();
        for r in self.rooms() {
            let h = f64::from(self.cfg.rooms.room_height_m);
            let reg = &r.region;
            nodes.push(GraphNode {
                id: r.node_id,
                kind: NodeKind::Room,
                label: r.label,
                confidence: f64::from(r.confidence),
                position: [
                    f64::from(reg.centroid_xy_m[0]),
                    f64::from(reg.centroid_xy_m[1]),
                    0.0,
                ],
                bbox: BBox3 {
                    min: [f64::from(reg.min_xy_m[0]), f64::from(reg.min_xy_m[1]), 0.0],
                    max: [f64::from(reg.max_xy_m[0]), f64::from(reg.max_xy_m[1]), h],
                },
                observations: None,
                label_histogram: Vec::new(),
            });
        }
        for g in &self.groups {
            let members: Vec<&ObjectTrack> = g
                .members
                .iter()
                .filter_map(|&m| self.objects.get(m))
                .collect();
            let n = members.len().max(1) as f64;
            let mut pos = [0f64; 3];
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            let mut conf = 0.0;
            for t in &members {
                for (((p, l), h), ((c, a), b)) in pos
                    .iter_mut()
                    .zip(lo.iter_mut())
                    .zip(hi.iter_mut())
                    .zip(t.centroid_m.iter().zip(t.aabb_min_m).zip(t.aabb_max_m))
                {
                    *p += f64::from(*c) / n;
                    *l = l.min(f64::from(a));
                    *h = h.max(f64::from(b));
                }
                conf += f64::from(t.confidence()) / n;
            }
            nodes.push(GraphNode {
                id: groups::node_id(g.id),
                kind: NodeKind::Group,
                label: g.label.clone(),
                confidence: conf,
                position: pos,
                bbox: BBox3 { min: lo, max: hi },
                observations: None,
                label_histogram: Vec::new(),
            });
        }
        for t in self.objects.confirmed() {
            nodes.push(object_node(t));
        }
        let mut edges = self.affiliation_edges();
        for e in self.edges.edges() {
            edges.push(GraphEdge {
                source: objects::node_id(e.source),
                target: objects::node_id(e.target),
                kind: e.kind,
                relation: e.relation.clone(),
                range: e.range,
                provenance: e.provenance,
            });
        }
        SceneGraph {
            session_id: session_id.to_string(),
            version: self.version,
            nodes,
            edges,
        }
    }

    pub(super) fn affiliation_edges(&self) -> Vec<GraphEdge> {
        let edge = |source: String, target: String| GraphEdge {
            source,
            target,
            kind: EdgeKind::Affiliation,
            relation: "contains".to_string(),
            range: EdgeRange::Short,
            provenance: Provenance::Rule,
        };
        let mut out = Vec::new();
        if let Some(map) = &self.rooms {
            for r in map.rooms() {
                for g in &self.groups {
                    let all_in = g.members.iter().all(|m| self.room_of.get(m) == Some(&r.id));
                    if all_in {
                        out.push(edge(room_node_id(r.id), groups::node_id(g.id)));
                    }
                }
                for o in self.objects_in_room(r.id) {
                    out.push(edge(room_node_id(r.id), objects::node_id(o)));
                }
            }
        }
        for g in &self.groups {
            for &m in &g.members {
                out.push(edge(groups::node_id(g.id), objects::node_id(m)));
            }
        }
        out
    }
}

fn object_node(t: &ObjectTrack) -> GraphNode {
    GraphNode {
        id: t.node_id(),
        kind: NodeKind::Object,
        label: t.label.clone(),
        confidence: f64::from(t.confidence()),
        position: t.centroid_m.map(f64::from),
        bbox: BBox3 {
            min: t.aabb_min_m.map(f64::from),
            max: t.aabb_max_m.map(f64::from),
        },
        observations: Some(t.observations),
        label_histogram: t
            .label_histogram()
            .into_iter()
            .map(|(label, count)| LabelCount { label, count })
            .collect(),
    }
}
