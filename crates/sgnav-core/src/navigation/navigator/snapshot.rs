//! Snapshots of a navigator's whole state, and the exact navigator restored from one.
//!
//! They exist so that a service can bring a session back (after a restart, or on another
//! node) from its latest snapshot plus the frames logged after it, instead of replaying
//! every frame of the episode. A restored navigator, given the same frames and the same
//! reasoner answers, makes the same decisions, bit for bit, as the one the snapshot was taken
//! from would have made.
//!
//! What a snapshot holds: the [`NavParams`] it was taken under, the mapper (occupancy grid
//! with its inflation layer and counters, stuck detector, last pose, action and aim), the online
//! scene graph (see `graph::persist`), the goal tracker, the frontier selector (with its
//! random generator's exact position), the chain-of-thought cache, the subgraph scores and
//! the graph version they were computed for, the trajectory, this frame's frontier
//! centroids, the step counter, the look-around turns left, `done`, the relation batches and
//! room questions waiting for settled answers, and the protocol request counter.
//!
//! What it leaves out, and why that changes nothing later:
//! - the reasoner: passed in again on restore;
//! - the fast-marching workspace: every solve resizes and refills all of its buffers before
//!   reading them (`FmmWorkspace::compute`), so a fresh one gives the same fields;
//! - the depth integrator's scratch (`Mapper`): its ray cache is a function of the camera and
//!   the pixel stride, rebuilt on the first frame, and its per-column buffers are refilled by
//!   every frame;
//! - the graph's configuration and vocabulary: rebuilt from the parameters as
//!   [`Navigator::new`] builds them.
//!
//! Layout: the format version (`u32`, little endian), an FNV-1a 64 checksum of the rest
//! (`u64`, little endian), then the state in postcard. Restoring refuses, with a
//! [`SnapshotError`], a snapshot of another format version, one whose checksum does not
//! match (corrupt or truncated bytes), one that does not decode, one taken under other
//! parameters (compared as encoded bytes, so bit for bit), and one whose parts do not fit
//! those parameters; the caller then replays the episode instead. No input makes it panic,
//! and decoding allocates with what the input holds: a collection's announced length is
//! trusted for preallocation only while the bytes left could hold it, and then only up to
//! 1 MiB (serde's cap).
//!
//! A snapshot is trusted state written by [`Navigator::snapshot`] of this build: the
//! checksum catches corruption, not forgery, and the checks after decoding cover the shape
//! of the state (parameters, grid layers), not every invariant inside the graph. Bump
//! [`SNAPSHOT_FORMAT_VERSION`] whenever a saved type changes. Take snapshots between frames:
//! an [`Ingested`](super::Ingested) frame waiting for its decision is the caller's, not the
//! navigator's.

use super::{NavParams, Navigator};
use crate::graph::{OnlineGraph, RelationBatch, RoomQuestion, SavedGraph};
use crate::navigation::frontier_select::FrontierSelector;
use crate::navigation::goal_tracker::GoalTracker;
use crate::navigation::mapper::Mapper;
use crate::reasoning::Reasoner;
use crate::reasoning::sgnav::{CotCache, SubgraphScore};
use serde::{Deserialize, Serialize};
use sgnav_codec::Fnv1a;
use std::borrow::Cow;
use std::sync::Arc;

/// Version of the snapshot layout and of every type in it; a snapshot of another version is
/// refused.
pub const SNAPSHOT_FORMAT_VERSION: u32 = 4;

/// Format version (4 bytes) and checksum (8 bytes) before the postcard payload.
const HEADER_BYTES: usize = 12;

/// Why a snapshot cannot be taken or restored. Every restore error means "replay the
/// episode instead".
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SnapshotError {
    #[error("snapshot of {len} bytes is shorter than its {HEADER_BYTES}-byte header")]
    Truncated { len: usize },
    #[error("snapshot format version {found}; this build reads version {expected}")]
    Version { found: u32, expected: u32 },
    #[error("snapshot checksum mismatch: the bytes are corrupt or truncated")]
    Checksum,
    #[error("snapshot does not decode: {0}")]
    Decode(String),
    #[error("snapshot was taken under other navigator parameters")]
    ParamsMismatch,
    #[error("snapshot does not fit the navigator parameters: {0}")]
    Inconsistent(String),
    #[error("cannot encode the snapshot: {0}")]
    Encode(String),
    #[error("cannot build a navigator from these parameters: {0}")]
    Params(String),
}

/// Everything of a [`Navigator`] but its reasoner, FMM workspace and the parts rebuilt from
/// parameters (see the module documentation). Borrowed when taken, owned when decoded.
#[derive(Serialize, Deserialize)]
struct SavedNavigator<'a> {
    params: Cow<'a, NavParams>,
    mapper: Cow<'a, Mapper>,
    step: u64,
    look_around_left: usize,
    graph: SavedGraph<'a>,
    goal_canonical: Cow<'a, str>,
    goals: Cow<'a, GoalTracker>,
    frontiers: Cow<'a, FrontierSelector>,
    frontier_centroids: Cow<'a, [[f32; 2]]>,
    cot: Cow<'a, CotCache>,
    scores: Cow<'a, [SubgraphScore]>,
    scores_version: Option<u64>,
    trajectory: Cow<'a, [[f32; 2]]>,
    done: Option<Cow<'a, str>>,
    waiting_batches: Cow<'a, [RelationBatch]>,
    waiting_rooms: Cow<'a, [RoomQuestion]>,
    uncached_protocol_requests: u64,
    new_objects_this_frame: bool,
}

fn checksum(payload: &[u8]) -> u64 {
    let mut h = Fnv1a::default();
    h.write(payload);
    h.finish()
}

fn encode_params(p: &NavParams) -> Result<Vec<u8>, SnapshotError> {
    postcard::to_allocvec(p).map_err(|e| SnapshotError::Encode(e.to_string()))
}

impl Navigator {
    /// The navigator's whole state as bytes (see the module documentation); the navigator
    /// is not changed. Fails only if the encoder refuses a value, which the saved types do
    /// not give it cause to.
    pub fn snapshot(&self) -> Result<Vec<u8>, SnapshotError> {
        // Names every field, so a field added to `Navigator` does not compile until it is
        // saved here or said to be rebuilt.
        let Self {
            p,
            mapper,
            fmm: _,
            step,
            look_around_left,
            graph,
            reasoner: _,
            goal_canonical,
            goals,
            frontiers,
            frontier_centroids,
            cot,
            scores,
            scores_version,
            trajectory,
            done,
            waiting_batches,
            waiting_rooms,
            uncached_protocol_requests,
            new_objects_this_frame,
        } = self;
        let saved = SavedNavigator {
            params: Cow::Borrowed(p),
            mapper: Cow::Borrowed(mapper),
            step: *step,
            look_around_left: *look_around_left,
            graph: graph.saved(),
            goal_canonical: Cow::Borrowed(goal_canonical),
            goals: Cow::Borrowed(goals),
            frontiers: Cow::Borrowed(frontiers),
            frontier_centroids: Cow::Borrowed(frontier_centroids),
            cot: Cow::Borrowed(cot),
            scores: Cow::Borrowed(scores),
            scores_version: *scores_version,
            trajectory: Cow::Borrowed(trajectory),
            done: done.as_deref().map(Cow::Borrowed),
            waiting_batches: Cow::Borrowed(waiting_batches),
            waiting_rooms: Cow::Borrowed(waiting_rooms),
            uncached_protocol_requests: *uncached_protocol_requests,
            new_objects_this_frame: *new_objects_this_frame,
        };
        let mut out = Vec::with_capacity(HEADER_BYTES + 4096);
        out.extend_from_slice(&SNAPSHOT_FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&[0; 8]);
        let mut out =
            postcard::to_extend(&saved, out).map_err(|e| SnapshotError::Encode(e.to_string()))?;
        let sum = checksum(out.get(HEADER_BYTES..).unwrap_or_default());
        if let Some(slot) = out.get_mut(4..HEADER_BYTES) {
            slot.copy_from_slice(&sum.to_le_bytes());
        }
        Ok(out)
    }

    /// The navigator `bytes` were taken from, under `params` (which must be, bit for bit,
    /// the parameters it ran with) and answering with `reasoner`. Any error means the
    /// snapshot cannot be used and the episode should be replayed.
    pub fn restore(
        params: NavParams,
        reasoner: Arc<dyn Reasoner>,
        bytes: &[u8],
    ) -> Result<Navigator, SnapshotError> {
        let (Some(version), Some(sum), Some(payload)) = (
            bytes.get(0..4),
            bytes.get(4..HEADER_BYTES),
            bytes.get(HEADER_BYTES..),
        ) else {
            return Err(SnapshotError::Truncated { len: bytes.len() });
        };
        let mut version_le = [0u8; 4];
        version_le.copy_from_slice(version);
        let found = u32::from_le_bytes(version_le);
        if found != SNAPSHOT_FORMAT_VERSION {
            return Err(SnapshotError::Version {
                found,
                expected: SNAPSHOT_FORMAT_VERSION,
            });
        }
        let mut sum_le = [0u8; 8];
        sum_le.copy_from_slice(sum);
        if u64::from_le_bytes(sum_le) != checksum(payload) {
            return Err(SnapshotError::Checksum);
        }
        let (saved, rest): (SavedNavigator<'_>, &[u8]) =
            postcard::take_from_bytes(payload).map_err(|e| SnapshotError::Decode(e.to_string()))?;
        if !rest.is_empty() {
            return Err(SnapshotError::Decode(format!(
                "{} bytes after the state",
                rest.len()
            )));
        }
        if encode_params(&saved.params)? != encode_params(&params)? {
            return Err(SnapshotError::ParamsMismatch);
        }
        let fresh = Navigator::new(params, reasoner).map_err(SnapshotError::Params)?;
        let inconsistent = |what: &str| SnapshotError::Inconsistent(what.to_string());
        saved
            .mapper
            .check_saved(&fresh.mapper)
            .map_err(inconsistent)?;
        if !saved.goals.same_setup(&fresh.goals) || saved.goal_canonical != fresh.goal_canonical {
            return Err(inconsistent(
                "goal tracker set up for another goal or policy",
            ));
        }
        if !saved.frontiers.same_setup(&fresh.frontiers) {
            return Err(inconsistent(
                "frontier selector set up for another policy or seed",
            ));
        }
        let graph = OnlineGraph::from_saved(fresh.graph.config().clone(), saved.graph)
            .map_err(|e| SnapshotError::Params(e.to_string()))?;
        Ok(Navigator {
            p: fresh.p,
            mapper: saved.mapper.into_owned(),
            fmm: fresh.fmm,
            step: saved.step,
            look_around_left: saved.look_around_left,
            graph,
            reasoner: fresh.reasoner,
            goal_canonical: saved.goal_canonical.into_owned(),
            goals: saved.goals.into_owned(),
            frontiers: saved.frontiers.into_owned(),
            frontier_centroids: saved.frontier_centroids.into_owned(),
            cot: saved.cot.into_owned(),
            scores: saved.scores.into_owned(),
            scores_version: saved.scores_version,
            trajectory: saved.trajectory.into_owned(),
            done: saved.done.map(Cow::into_owned),
            waiting_batches: saved.waiting_batches.into_owned(),
            waiting_rooms: saved.waiting_rooms.into_owned(),
            uncached_protocol_requests: saved.uncached_protocol_requests,
            new_objects_this_frame: saved.new_objects_this_frame,
        })
    }
}

#[cfg(test)]
mod tests;
