//! What readers of a live session see without asking its actor: the actor publishes its
//! latest graph and map as immutable snapshots in a `watch`, so `GET` graph and map (HTTP
//! and gRPC) never queue behind a frame, however long that frame waits on an LLM.
//!
//! The graph is published as the wire `SceneGraph` in an `Arc`, rebuilt only when the
//! graph version changed (the same `Arc` the history keeps). The map is published as a
//! [`MapSketch`]: a copy of the explored rows of the grid and the overlay points, taken
//! after every frame. Painting the 800×800 canvas and encoding the PNG is what costs, so
//! that is not done by the actor: the first reader of a sketch renders it on the blocking
//! pool and the image is kept with the sketch, so each published map is rendered at most
//! once, and only if someone asks for it. Copying the sketch is a memcpy of the explored
//! rectangle (at most 640 KB for the default grid) plus the overlay points. Measured on
//! this crate's dev profile (optimized) for a 20×20 m explored area and 500 trajectory
//! points: about 20 µs to take the sketch against about 3.5 ms to paint and encode it,
//! which rendering in the actor would cost on every frame whether or not anyone looks.
//!
//! Session info and events were already readable without the actor (its `watch` and its
//! broadcast); a failed session's snapshot carries its failure, so the map answers
//! `failed` as it did when the actor answered.

use sgnav_client::wire::SceneGraph;
use sgnav_core::navigation::{MapImage, MapSketch};
use std::sync::{Arc, OnceLock};

/// One map as published after a frame, and its image once a reader has rendered it.
#[derive(Debug)]
pub(crate) struct PublishedMap {
    sketch: MapSketch,
    image: OnceLock<MapImage>,
}

impl PublishedMap {
    pub fn new(sketch: MapSketch) -> Self {
        Self {
            sketch,
            image: OnceLock::new(),
        }
    }

    /// The rendered image: rendered by the first caller, then the kept copy. Blocks for
    /// the render, so async callers run it on the blocking pool.
    pub fn image(&self) -> MapImage {
        self.image.get_or_init(|| self.sketch.render()).clone()
    }
}

/// The latest state of a live session as its readers see it.
#[derive(Debug, Clone)]
pub(crate) struct Reads {
    /// The scene graph at the navigator's current graph version.
    pub graph: Arc<SceneGraph>,
    /// The map after the last frame the actor handled.
    pub map: Arc<PublishedMap>,
    /// Why the session failed, once it has: its map is then refused as `failed`.
    pub failed: Option<Arc<str>>,
}
