//! The online hierarchical 3D scene graph of SG-Nav: objects fused from posed detections,
//! groups of related objects, rooms segmented from the occupancy map, and the edges between
//! them, built incrementally as frames arrive.
//!
//! [`OnlineGraph::update`] does the per-frame work and never calls a reasoner: relation
//! questions for newly confirmed objects are queued as [`RelationBatch`]es, and room-type
//! questions for rooms whose objects changed as [`RoomQuestion`]s; the caller takes them,
//! answers them (remote LLM or embedded reasoner) and applies the answers whenever it can.
//! So the graph depends on no reasoner, and reasoning depends on the graph. The snapshot
//! types are in [`types`].

pub mod box_bench;
mod config;
mod edges;
mod geometry;
mod groups;
mod objects;
mod persist;
mod room_labels;
mod rooms;
mod scene_graph;
mod snapshot;
mod spatial;
mod subgraph;
#[cfg(test)]
mod tests;
pub mod types;
mod union_find;
mod vocab;
mod voxel;

pub use config::{EdgeConfig, GraphConfig, GroupConfig, ObjectConfig, RoomConfig};
pub use edges::{AppliedRelations, RelationBatch, RelationRequest};
pub use objects::{LabelSeen, ObjectView};
pub(crate) use persist::SavedGraph;
pub use room_labels::RoomQuestion;
pub use rooms::RoomRegion;
pub use scene_graph::{GraphStats, OnlineGraph, RoomView, UpdateReport};
pub use subgraph::{Subgraph, subgraphs_of};
pub use types::{
    BBox3, EdgeKind, EdgeRange, GraphEdge, GraphNode, LabelCount, NodeKind, Provenance, SceneGraph,
};
pub use vocab::{LabelKind, Vocabulary};

/// What the graph refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphError {
    #[error("invalid graph config: {0}")]
    InvalidConfig(String),
    #[error("invalid category vocabulary: {0}")]
    Vocabulary(String),
    #[error("no relation batch {0} is awaiting answers")]
    UnknownBatch(u64),
}
