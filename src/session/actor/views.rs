//! What a frame's step leaves for readers and the history, built on the compute thread
//! that ran the step, right after it: the wire graph when its version changed, the map
//! sketch readers render from, and the timeline's map image when the history keeps one at
//! this step. A panic in any of them is logged and leaves that view out; unlike a panic in
//! the step itself, it does not fail the session.

use super::{Actor, caught};
use crate::session::history::HistoryStore;
use crate::session::reads::PublishedMap;
use sgnav_client::wire::{Decision, SceneGraph};
use sgnav_core::navigation::{Ingested, MapImage, MapSketch, Navigator};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;

pub(super) struct Views {
    /// The navigator's graph version when the views were built.
    pub version: u64,
    /// The wire graph at `version`, when that version had not been built before.
    pub graph: Option<Arc<SceneGraph>>,
    pub sketch: Option<MapSketch>,
    /// The map image for the history's timeline, at the step it was taken after.
    pub map: Option<(u64, MapImage)>,
}

/// What a compute job needs to build the views: owned, so the job can take it along.
pub(super) struct ViewRequest {
    pub id: Arc<str>,
    pub history: Arc<dyn HistoryStore>,
    /// The graph version the actor already holds a wire graph for.
    pub built: Option<u64>,
}

impl ViewRequest {
    /// The views after the decision at `step` (`None`: no decision, so no map image).
    pub fn build(&self, nav: &Navigator, step: Option<u64>) -> Views {
        let id = self.id.as_ref();
        let version = nav.graph_version();
        let graph = if self.built == Some(version) {
            None
        } else {
            let built = catch_unwind(AssertUnwindSafe(|| crate::contract::graph(nav.graph(id))));
            caught(id, "graph snapshot", built).map(Arc::new)
        };
        let sketch = caught(
            id,
            "map sketch",
            catch_unwind(AssertUnwindSafe(|| nav.map_sketch())),
        );
        let map = step
            .filter(|&s| self.history.wants_map(id, s))
            .and_then(|s| {
                let image = catch_unwind(AssertUnwindSafe(|| nav.map_image()));
                caught(id, "map snapshot for the history", image).map(|m| (s, m))
            });
        Views {
            version,
            graph,
            sketch,
            map,
        }
    }

    /// Plans the step's decision, then builds the views it leaves. A panic in planning
    /// is not caught here: it fails the session.
    pub fn conclude(&self, nav: &mut Navigator, ingested: Ingested) -> (Decision, Views) {
        let decision = crate::contract::decision(nav.conclude(ingested));
        let views = self.build(nav, Some(decision.step));
        (decision, views)
    }
}

impl Actor {
    /// What a job needs to build the views.
    pub(super) fn view_request(&self) -> ViewRequest {
        ViewRequest {
            id: self.id.clone(),
            history: self.history.clone(),
            built: self.graph.as_ref().map(|(v, _)| *v),
        }
    }

    /// The views of the navigator as it is now, after the decision at `step`.
    pub(super) async fn views(&self, step: Option<u64>) -> Option<Views> {
        let request = self.view_request();
        let views = self.on_pool(move |nav| request.build(nav, step)).await;
        self.logged(views, "building the views")
    }

    /// Keeps a newly built wire graph at its version; returns the graph at `version` if
    /// one was ever built.
    pub(super) fn cache_graph(
        &mut self,
        version: u64,
        graph: Option<Arc<SceneGraph>>,
    ) -> Option<Arc<SceneGraph>> {
        if let Some(g) = graph {
            self.graph = Some((version, g));
        }
        self.graph
            .as_ref()
            .filter(|(v, _)| *v == version)
            .map(|(_, g)| g.clone())
    }

    /// Publishes the snapshots readers answer from: the graph at its current version and
    /// the map's sketch (each left as it was when it could not be built).
    pub(super) fn publish_reads(&self, graph: Option<Arc<SceneGraph>>, sketch: Option<MapSketch>) {
        let map = sketch.map(|m| Arc::new(PublishedMap::new(m)));
        self.reads.send_modify(|r| {
            if let Some(g) = graph {
                r.graph = g;
            }
            if let Some(m) = map {
                r.map = m;
            }
        });
    }

    /// A failed session's snapshot says why it failed (its navigator is not asked again;
    /// readers keep the graph published last).
    pub(super) fn publish_failure(&self) {
        if let Some(reason) = &self.failed {
            let reason: Arc<str> = Arc::from(reason.as_str());
            self.reads.send_modify(|r| r.failed = Some(reason));
        }
    }
}
