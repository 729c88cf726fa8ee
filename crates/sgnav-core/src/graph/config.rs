//! Knobs of the online scene graph, deserialisable from config (missing keys keep defaults).
//!
//! Defaults follow the paper where it gives a number and the authors' code where only the
//! code does; each deviation is explained at its field.

use serde::{Deserialize, Serialize};

use super::GraphError;
use crate::perception::LiftParams;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct GraphConfig {
    pub objects: ObjectConfig,
    pub groups: GroupConfig,
    pub rooms: RoomConfig,
    pub edges: EdgeConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObjectConfig {
    pub lift: LiftParams,
    /// Object voxel size (the authors' code: 2.5 cm).
    pub voxel_m: f32,
    /// Voxels kept per object; beyond this a uniform, merge-stable sample is kept, which
    /// bounds both memory (8 bytes a voxel) and the cost of an overlap test.
    pub max_voxels_per_object: usize,
    /// Clustering radius of the noise filter that stands in for the authors' DBSCAN
    /// (eps 0.1 m): only the largest connected cluster of a detection's points is kept.
    pub cluster_eps_m: f32,
    /// Fewer points than this (after clustering) and the detection is dropped (DBSCAN's
    /// min_samples 10 in the authors' code).
    pub min_points: usize,
    /// A detection matches an object when at least this fraction of its voxels lies within
    /// one voxel of the object's voxels.
    pub overlap_threshold: f32,
    /// Views with fewer voxels than this (far away, or a sliver at the image edge) overlap
    /// nothing reliably, so they match by centroid distance instead.
    pub sparse_view_voxels: usize,
    /// Centroid distance for the sparse-view fallback; well under the spacing of two chairs
    /// side by side.
    pub centroid_match_m: f32,
    /// Frames an object must be seen in before it becomes a graph node (the authors keep
    /// objects after "a few" detections; two already rejects single-frame hallucinations).
    pub confirm_observations: u32,
    /// Largest box side an object needs before it becomes a node. The authors' 0.4 m suits
    /// furniture but would drop cups, books and remotes, which are legitimate goals here, so
    /// the default only rejects specks.
    pub min_extent_m: f32,
    /// Detections whose lifted box is larger than this in any axis are background or stuff
    /// (a "floor" seen as an object), never one object.
    pub max_detection_extent_m: f32,
    /// Unconfirmed objects not seen for this many steps are forgotten.
    pub unconfirmed_ttl_steps: u64,
    /// Most recent frame ids remembered per object.
    pub max_frames_per_object: usize,
    /// Cell size of the coarse spatial hash of object boxes used for candidate look-up.
    pub hash_cell_m: f32,
}

impl Default for ObjectConfig {
    fn default() -> Self {
        Self {
            lift: LiftParams::default(),
            voxel_m: 0.025,
            max_voxels_per_object: 4000,
            cluster_eps_m: 0.1,
            min_points: 10,
            overlap_threshold: 0.25,
            sparse_view_voxels: 30,
            centroid_match_m: 0.3,
            confirm_observations: 2,
            min_extent_m: 0.1,
            max_detection_extent_m: 6.0,
            unconfirmed_ttl_steps: 200,
            max_frames_per_object: 256,
            hash_cell_m: 1.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GroupConfig {
    /// Related objects without an edge between them still group when their boxes are this
    /// close in the floor plane and they are in the same room (the authors cluster objects
    /// within about 0.5 m in one room). Box gap, not centre distance: a bed's centre is a
    /// metre from its nightstand's even when they touch.
    pub proximity_m: f32,
    /// Related-category pairs added to the paper's dictionary.
    pub extra_related_pairs: Vec<(String, String)>,
}

impl Default for GroupConfig {
    fn default() -> Self {
        Self {
            proximity_m: 0.5,
            extra_related_pairs: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RoomConfig {
    /// Free space whose distance to the nearest non-free cell is at most this is a possible
    /// doorway: a 1.0 m door has 0.5 m at its centre. Room seeds are the free cells beyond it.
    pub door_half_width_m: f32,
    /// Seed regions smaller than this are furniture gaps, not rooms.
    pub min_seed_area_m2: f32,
    /// Regions smaller than this after growing are merged into their best-connected
    /// neighbour (or dropped when isolated).
    pub min_room_area_m2: f32,
    /// Two regions that touch along more than this are one room split by furniture: a door
    /// is never this wide. The contact is the smaller of the two regions' counts of cells
    /// next to the other, about the boundary's length whatever its shape.
    pub merge_contact_m: f32,
    /// Room labels also spread this far into obstacle cells, so that an object (itself an
    /// obstacle on the map) is inside the room it stands in.
    pub obstacle_fill_m: f32,
    /// Segmentation runs again once the explored area grew by the larger of this and
    /// `recompute_growth_fraction` of the area at the last run. Segmentation costs about
    /// 50 ns per cell of the explored window (5 ms for 24 x 12 m), so it must not run every
    /// frame; a robot turning on the spot adds no area and pays nothing, and rooms only
    /// change when new floor is seen.
    pub recompute_growth_m2: f32,
    /// Relative part of the growth rule, so that large maps are re-segmented less often.
    pub recompute_growth_fraction: f32,
    /// Height given to room boxes in snapshots.
    pub room_height_m: f32,
}

impl Default for RoomConfig {
    fn default() -> Self {
        Self {
            door_half_width_m: 0.5,
            min_seed_area_m2: 0.25,
            min_room_area_m2: 1.0,
            merge_contact_m: 1.5,
            obstacle_fill_m: 1.0,
            recompute_growth_m2: 2.0,
            recompute_growth_fraction: 0.05,
            room_height_m: 2.5,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdgeConfig {
    /// Pairs per relation request (one prompt).
    pub chunk_pairs: usize,
    /// "on": the upper box's bottom within this of the lower box's top.
    pub contact_tolerance_m: f32,
    /// "on": at least this fraction of the upper box's footprint lies over the lower box.
    pub on_footprint_fraction: f32,
    /// Box gap up to which two objects are "next to" each other.
    pub next_to_m: f32,
    /// Box gap up to which two objects are "near" each other.
    pub near_m: f32,
    /// Long edges must be parallel (or perpendicular) to the room's wall axis:
    /// `|sin 2a|` below this, `a` the angle between the edge and the axis. The authors'
    /// code uses 0.05 (about 1.4 degrees); object centres are noisier than that allows, so
    /// the default is 0.1 (about 2.9 degrees).
    pub long_parallel_sin2a_max: f32,
    /// Long edges longer than this are dropped; the authors' code uses about 1 m, the paper
    /// names no limit, so none by default.
    pub long_max_m: Option<f32>,
}

impl Default for EdgeConfig {
    fn default() -> Self {
        Self {
            chunk_pairs: 32,
            contact_tolerance_m: 0.05,
            on_footprint_fraction: 0.5,
            next_to_m: 0.5,
            near_m: 1.5,
            long_parallel_sin2a_max: 0.1,
            long_max_m: None,
        }
    }
}

impl GraphConfig {
    /// Refuses values that would make the graph silently wrong (a zero voxel) or unbounded.
    pub fn validate(&self) -> Result<(), GraphError> {
        let bad = |what: &str| Err(GraphError::InvalidConfig(what.to_string()));
        let positive = |v: f32| v.is_finite() && v > 0.0;
        let o = &self.objects;
        if !(positive(o.voxel_m) && o.voxel_m >= 0.005) {
            return bad("objects.voxel_m must be at least 0.005");
        }
        if o.max_voxels_per_object == 0 {
            return bad("objects.max_voxels_per_object must be positive");
        }
        if !positive(o.cluster_eps_m) || o.cluster_eps_m < o.voxel_m {
            return bad("objects.cluster_eps_m must be at least voxel_m");
        }
        if !(o.overlap_threshold > 0.0 && o.overlap_threshold <= 1.0) {
            return bad("objects.overlap_threshold must be in (0, 1]");
        }
        if !(o.centroid_match_m.is_finite() && o.centroid_match_m >= 0.0) {
            return bad("objects.centroid_match_m must be finite and >= 0");
        }
        if !(o.min_extent_m.is_finite() && o.min_extent_m >= 0.0) {
            return bad("objects.min_extent_m must be finite and >= 0");
        }
        if !positive(o.max_detection_extent_m) || !positive(o.hash_cell_m) {
            return bad("objects.max_detection_extent_m and hash_cell_m must be positive");
        }
        if o.max_detection_extent_m / o.hash_cell_m > 64.0 {
            return bad("objects.max_detection_extent_m is over 64 hash cells");
        }
        if o.max_frames_per_object == 0 {
            return bad("objects.max_frames_per_object must be positive");
        }
        if !(self.groups.proximity_m.is_finite() && self.groups.proximity_m >= 0.0) {
            return bad("groups.proximity_m must be finite and >= 0");
        }
        let nonneg = |v: f32| v.is_finite() && v >= 0.0;
        let r = &self.rooms;
        let rooms_ok = positive(r.door_half_width_m)
            && positive(r.merge_contact_m)
            && nonneg(r.min_seed_area_m2)
            && nonneg(r.min_room_area_m2)
            && nonneg(r.obstacle_fill_m)
            && nonneg(r.recompute_growth_m2)
            && nonneg(r.recompute_growth_fraction)
            && nonneg(r.room_height_m);
        if !rooms_ok {
            return bad("rooms: sizes must be finite, door and contact widths positive");
        }
        let e = &self.edges;
        if e.chunk_pairs == 0 {
            return bad("edges.chunk_pairs must be positive");
        }
        let edges_ok = nonneg(e.contact_tolerance_m)
            && (0.0..=1.0).contains(&e.on_footprint_fraction)
            && nonneg(e.next_to_m)
            && nonneg(e.near_m)
            && e.near_m >= e.next_to_m
            && (0.0..=1.0).contains(&e.long_parallel_sin2a_max)
            && e.long_max_m.is_none_or(positive);
        if !edges_ok {
            return bad(
                "edges: tolerances must be finite, near_m >= next_to_m, fractions in [0, 1]",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_config_keeps_defaults_and_validates() {
        let c: GraphConfig =
            serde_json::from_str(r#"{"edges": {"chunk_pairs": 8}, "objects": {"voxel_m": 0.05}}"#)
                .unwrap();
        assert_eq!(c.edges.chunk_pairs, 8);
        assert_eq!(c.objects.voxel_m, 0.05);
        assert_eq!(c.objects.confirm_observations, 2);
        assert!(c.validate().is_ok());
        assert!(serde_json::from_str::<GraphConfig>(r#"{"edge": {}}"#).is_err());
        let mut bad = GraphConfig::default();
        bad.objects.voxel_m = f32::NAN;
        assert!(bad.validate().is_err());
        let mut bad = GraphConfig::default();
        bad.edges.chunk_pairs = 0;
        assert!(bad.validate().is_err());
    }
}
