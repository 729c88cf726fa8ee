//! sgnav-core: SG-Nav object-goal navigation for one robot, as plain synchronous Rust.
//!
//! Layers, each depending only on those before it:
//! `geom` → `vocab` → `perception` (decode and validate frames, lift detections to 3D) →
//! `mapping` (occupancy grid, frontiers, fast marching) → `graph` (the online hierarchical
//! scene graph; it emits relation and room-type questions instead of answering them) →
//! `reasoning` (the `Reasoner` interface, the embedded commonsense reasoner, SG-Nav's
//! subgraph and frontier scoring) → `navigation` (the per-session navigator that turns a
//! frame into a decision).
//!
//! No async runtime, no web or wire types: the service crate owns transport, sessions and
//! the LLM pool, and converts these types to the public contract.

pub mod geom;
pub mod graph;
pub mod mapping;
pub mod navigation;
pub mod perception;
pub mod reasoning;
pub mod scenes;
pub mod vocab;
