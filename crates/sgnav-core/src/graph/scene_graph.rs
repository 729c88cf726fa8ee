//! [`OnlineGraph`]: the per-session scene graph, updated once per frame.
//!
//! One update lifts and fuses the frame's detections, refreshes room segmentation when the
//! explored area has grown enough, re-judges the edges whose evidence changed, queues
//! relation questions for newly confirmed objects and room-type questions for rooms whose
//! objects changed, and recomputes groups and room labels when their inputs changed. It never
//! calls a reasoner: the caller takes the questions, answers them and applies the answers.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::GraphError;
use super::config::GraphConfig;
use super::edges::{AppliedRelations, Context, EdgeStore, RelationBatch, candidate_pairs};
use super::groups::{Group, assign_ids, group_members};
use super::objects::{ObjectStore, ObjectTrack, Observation};
use super::room_labels::{RoomLabel, RoomQuestion};
use super::rooms::{RoomMap, RoomRegion, segment_rooms};
use super::types::Provenance;
use super::vocab::{LabelKind, Vocabulary};
use crate::geom::Intrinsics;
use crate::mapping::OccupancyGrid;
use crate::perception::{Frame, lift_detection};

mod views;

/// Lifted points of a room detection kept as votes; a room-type detection spans a whole
/// view, so a few points say where it looked.
const VOTE_POINTS_PER_DETECTION: usize = 16;
/// Oldest votes are forgotten beyond this.
const MAX_VOTES: usize = 4096;
/// Objects whose box starts this close to the floor stand on it and count as floor for room
/// segmentation. Their exact footprint is used (margin 0): shrinking it would leave a ring of
/// obstacle cells around each piece of furniture that cuts rooms apart as surely as the
/// furniture did. A footprint that reaches into the wall behind the object (a mapped wall can
/// be one cell thick) does not open it: segmentation keeps obstacle lines that run on beyond
/// the footprint.
const FLOOR_OBJECT_MAX_BOTTOM_M: f32 = 0.3;
const FURNITURE_MARGIN_M: f32 = 0.0;
/// Label of a room nobody has typed yet.
pub(super) const UNTYPED_ROOM: &str = "room";

/// What one [`OnlineGraph::update`] did, and what it cost.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct UpdateReport {
    pub step: u64,
    pub detections: usize,
    /// Detections that lifted to enough 3D points to be associated.
    pub lifted: usize,
    /// Stuff labels (wall, floor) skipped.
    pub ignored: usize,
    /// Room-type detections recorded as room votes.
    pub room_detections: usize,
    pub matched: usize,
    pub new_objects: usize,
    /// Objects that became graph nodes in this frame.
    pub confirmed: usize,
    /// Unconfirmed objects forgotten.
    pub pruned: usize,
    /// Relation batches waiting for [`OnlineGraph::take_pending_relation_requests`].
    pub pending_batches: usize,
    pub rooms_recomputed: bool,
    pub rooms_duration: Option<Duration>,
    pub duration: Duration,
    pub version: u64,
}

/// Sizes and reasoner traffic, for metrics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GraphStats {
    pub nodes: usize,
    pub edges: usize,
    pub objects: usize,
    pub unconfirmed_objects: usize,
    pub groups: usize,
    pub rooms: usize,
    pub object_edges: usize,
    /// Relation batches handed out plus room-type questions asked.
    pub reasoner_requests: u64,
    pub relation_requests: u64,
    pub room_type_requests: u64,
    pub pairs_asked: u64,
    pub pending_batches: usize,
    pub in_flight_batches: usize,
    pub version: u64,
}

/// A room as the navigator sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct RoomView {
    pub region: RoomRegion,
    pub node_id: String,
    pub label: String,
    pub confidence: f32,
    /// Confirmed objects in it, sorted.
    pub objects: Vec<u32>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct RoomVote {
    pub(super) xy_m: [f32; 2],
    pub(super) room_type: String,
    pub(super) weight: f32,
}

pub(super) fn room_node_id(id: u32) -> String {
    format!("room-{id}")
}

#[derive(Debug, Clone)]
pub struct OnlineGraph {
    pub(super) cfg: GraphConfig,
    pub(super) vocab: Arc<Vocabulary>,
    pub(super) objects: ObjectStore,
    pub(super) edges: EdgeStore,
    pub(super) groups: Vec<Group>,
    pub(super) next_group_id: u32,
    pub(super) group_of: BTreeMap<u32, u32>,
    pub(super) rooms: Option<RoomMap>,
    pub(super) next_room_id: u32,
    pub(super) room_of: BTreeMap<u32, u32>,
    pub(super) room_labels: BTreeMap<u32, RoomLabel>,
    pub(super) votes: VecDeque<RoomVote>,
    pub(super) segmented_area_m2: Option<f32>,
    pub(super) room_type_requests: u64,
    /// Room questions not taken yet, and those taken whose answer is not settled, by room.
    pub(super) room_questions: BTreeMap<u32, RoomQuestion>,
    /// Which of `room_questions` have been handed out.
    pub(super) room_questions_taken: BTreeSet<u32>,
    pub(super) version: u64,
    /// Provenance recorded on edges whose relation a reasoner proposed.
    pub(super) relation_provenance: Provenance,
}

impl OnlineGraph {
    /// Fails on an invalid config or a broken built-in vocabulary, never later.
    pub fn new(cfg: GraphConfig) -> Result<Self, GraphError> {
        cfg.validate()?;
        let mut vocab = Vocabulary::builtin()?;
        if !cfg.groups.extra_related_pairs.is_empty() {
            let mut extended = (*vocab).clone();
            extended.extend_pairs(&cfg.groups.extra_related_pairs);
            vocab = Arc::new(extended);
        }
        Ok(Self {
            objects: ObjectStore::new(&cfg.objects),
            cfg,
            vocab,
            edges: EdgeStore::default(),
            groups: Vec::new(),
            next_group_id: 1,
            group_of: BTreeMap::new(),
            rooms: None,
            next_room_id: 1,
            room_of: BTreeMap::new(),
            room_labels: BTreeMap::new(),
            votes: VecDeque::new(),
            segmented_area_m2: None,
            room_type_requests: 0,
            room_questions: BTreeMap::new(),
            room_questions_taken: BTreeSet::new(),
            relation_provenance: Provenance::Llm,
            version: 0,
        })
    }

    pub fn config(&self) -> &GraphConfig {
        &self.cfg
    }

    /// Increases whenever anything a snapshot shows changed.
    pub fn version(&self) -> u64 {
        self.version
    }

    pub fn update(
        &mut self,
        frame: &Frame,
        camera: &Intrinsics,
        grid: &OccupancyGrid,
        step: u64,
    ) -> UpdateReport {
        let start = Instant::now();
        let mut report = UpdateReport {
            step,
            detections: frame.detections.len(),
            ..UpdateReport::default()
        };
        let ocfg = &self.cfg.objects;
        let mut observations = Vec::with_capacity(frame.detections.len());
        let mut new_votes = false;
        for det in &frame.detections {
            match self.vocab.classify(&det.label) {
                LabelKind::Ignored => report.ignored += 1,
                LabelKind::Room(room_type) => {
                    let lifted = lift_detection(det, &frame.depth, camera, &frame.pose, &ocfg.lift);
                    let n = lifted.points.len();
                    if n == 0 {
                        continue;
                    }
                    report.room_detections += 1;
                    let take = n.min(VOTE_POINTS_PER_DETECTION);
                    for i in 0..take {
                        if let Some(p) = lifted.points.get(i * n / take) {
                            self.votes.push_back(RoomVote {
                                xy_m: [p.x, p.y],
                                room_type: room_type.clone(),
                                weight: det.score / take as f32,
                            });
                        }
                    }
                    while self.votes.len() > MAX_VOTES {
                        self.votes.pop_front();
                    }
                    new_votes = true;
                }
                LabelKind::Object(label) => {
                    let lifted = lift_detection(det, &frame.depth, camera, &frame.pose, &ocfg.lift);
                    if let Some(obs) =
                        Observation::from_points(label, det.score, &lifted.points, ocfg)
                    {
                        observations.push(obs);
                    }
                }
            }
        }
        report.lifted = observations.len();
        let outcome = self.objects.integrate(
            observations,
            frame.seq,
            step,
            &self.cfg.objects,
            &self.vocab,
        );
        report.matched = outcome.matched;
        report.new_objects = outcome.created;
        report.confirmed = outcome.newly_confirmed.len();
        self.edges.mark_covisible(&outcome.touched);
        let pruned = self
            .objects
            .prune_unconfirmed(step, self.cfg.objects.unconfirmed_ttl_steps);
        report.pruned = pruned.len();
        self.edges.forget(&pruned);

        let touched_confirmed: Vec<u32> = outcome
            .touched
            .iter()
            .copied()
            .filter(|id| self.objects.get(*id).is_some_and(|t| t.confirmed))
            .collect();
        let mut changed = !touched_confirmed.is_empty();
        let mut structure =
            !outcome.newly_confirmed.is_empty() || !outcome.changed_confirmed.is_empty();

        let area = grid.explored_area_m2();
        let due = match self.segmented_area_m2 {
            None => area > 0.0,
            Some(last) => {
                let rooms = &self.cfg.rooms;
                area - last
                    >= rooms
                        .recompute_growth_m2
                        .max(rooms.recompute_growth_fraction * last)
            }
        };
        let mut to_judge: BTreeSet<(u32, u32)> = BTreeSet::new();
        if due {
            let t = Instant::now();
            let furniture = self.furniture_footprints();
            let map = segment_rooms(
                grid,
                &self.cfg.rooms,
                &furniture,
                self.rooms.as_ref(),
                &mut self.next_room_id,
            );
            let rooms_changed = self
                .rooms
                .as_ref()
                .is_none_or(|old| old.rooms() != map.rooms());
            self.rooms = Some(map);
            self.segmented_area_m2 = Some(area);
            let ids: Vec<u32> = self.objects.confirmed().map(|t| t.id).collect();
            let moved = self.assign_rooms(&ids, true);
            changed |= rooms_changed || moved;
            structure |= rooms_changed || moved;
            // The obstacles long edges are checked against changed too.
            to_judge.extend(self.edges.all_pairs());
            report.rooms_recomputed = true;
            report.rooms_duration = Some(t.elapsed());
        } else {
            let mut ids = outcome.newly_confirmed.clone();
            ids.extend(&outcome.changed_confirmed);
            if self.assign_rooms(&ids, false) {
                changed = true;
                structure = true;
            }
        }
        if !report.rooms_recomputed {
            for &id in &outcome.changed_confirmed {
                to_judge.extend(self.edges.pairs_of(id));
            }
            // Objects seen together just now may have turned a long pair into a short one.
            for (i, &a) in touched_confirmed.iter().enumerate() {
                for &b in touched_confirmed.iter().skip(i + 1) {
                    if self.edges.is_answered(a, b) {
                        to_judge.insert((a.min(b), a.max(b)));
                    }
                }
            }
        }
        if self.judge(&to_judge) {
            changed = true;
            structure = true;
        }

        if !outcome.newly_confirmed.is_empty() {
            let old: Vec<u32> = self
                .objects
                .confirmed()
                .map(|t| t.id)
                .filter(|id| outcome.newly_confirmed.binary_search(id).is_err())
                .collect();
            let pairs = candidate_pairs(&outcome.newly_confirmed, &old);
            let objects = &self.objects;
            self.edges
                .propose(&pairs, self.cfg.edges.chunk_pairs, |id| {
                    objects.get(id).map(|t| t.label.clone())
                });
        }
        if structure && self.refresh_groups() {
            changed = true;
        }
        if (structure || new_votes || report.rooms_recomputed) && self.refresh_room_labels() {
            changed = true;
        }
        if changed {
            self.version += 1;
        }
        report.pending_batches = self.edges.queued_batches();
        report.version = self.version;
        report.duration = start.elapsed();
        report
    }

    /// Relation questions queued since the last call, each one reasoner request. Answer each
    /// with [`OnlineGraph::apply_relations`] (or give up with
    /// [`OnlineGraph::abandon_relations`]).
    pub fn take_pending_relation_requests(&mut self) -> Vec<RelationBatch> {
        self.edges.take()
    }

    /// Lands a batch's answers, in the order of its pairs; `None` (or text meaning "none")
    /// is no relation. Unknown ids (already applied or abandoned) are refused.
    pub fn apply_relations(
        &mut self,
        batch_id: u64,
        answers: Vec<Option<String>>,
    ) -> Result<AppliedRelations, GraphError> {
        let (pairs, mut report) = self.edges.record(batch_id, &answers)?;
        let judged: BTreeSet<(u32, u32)> = pairs.iter().copied().collect();
        let changed = self.judge(&judged);
        report.edges_kept = pairs
            .iter()
            .filter(|(a, b)| self.edges.has_edge(*a, *b))
            .count();
        if changed {
            self.refresh_groups();
            self.version += 1;
        }
        Ok(report)
    }

    /// Who proposed the relations applied next (an LLM, or the embedded rules).
    pub fn set_relation_provenance(&mut self, provenance: Provenance) {
        self.relation_provenance = provenance;
    }

    /// Forgets a batch that will never be answered; `false` if it was not in flight.
    pub fn abandon_relations(&mut self, batch_id: u64) -> bool {
        self.edges.abandon(batch_id)
    }

    /// The label objects carry for `label` (synonyms folded), to match a goal against them.
    pub fn canonical_label(&self, label: &str) -> String {
        self.vocab.canonical(label)
    }

    /// Inserts confirmed objects from world points without rendering frames (benchmarks and
    /// tests that need a large graph). Relation batches are queued for them as for objects
    /// confirmed in one frame, but they do not count as seen together (see
    /// [`OnlineGraph::mark_seen_together`]). Returns their ids.
    pub fn seed_objects(
        &mut self,
        objects: &[(String, Vec<nalgebra::Point3<f32>>)],
        step: u64,
    ) -> Vec<u32> {
        let mut ids = Vec::new();
        for (label, points) in objects {
            let label = self.vocab.canonical(label);
            if let Some(id) =
                self.objects
                    .seed_confirmed(&label, 0.9, points, &[step], step, &self.cfg.objects)
            {
                ids.push(id);
            }
        }
        let old: Vec<u32> = self
            .objects
            .confirmed()
            .map(|t| t.id)
            .filter(|id| !ids.contains(id))
            .collect();
        let pairs = candidate_pairs(&ids, &old);
        let objects = &self.objects;
        self.edges
            .propose(&pairs, self.cfg.edges.chunk_pairs, |id| {
                objects.get(id).map(|t| t.label.clone())
            });
        self.assign_rooms(&ids, false);
        self.refresh_groups();
        self.version += 1;
        ids
    }

    /// Records that objects were seen together in one frame, as a frame would (tests and
    /// benchmarks that seed objects).
    pub fn mark_seen_together(&mut self, ids: &[u32]) {
        self.edges.mark_covisible(ids);
        let pairs: BTreeSet<(u32, u32)> = ids
            .iter()
            .flat_map(|&a| ids.iter().map(move |&b| (a.min(b), a.max(b))))
            .filter(|(a, b)| a != b)
            .collect();
        if self.judge(&pairs) {
            self.refresh_groups();
            self.version += 1;
        }
    }

    pub(super) fn objects_in_room(&self, room: u32) -> Vec<u32> {
        self.room_of
            .iter()
            .filter(|(_, r)| **r == room)
            .map(|(o, _)| *o)
            .collect()
    }

    fn judge(&mut self, pairs: &BTreeSet<(u32, u32)>) -> bool {
        let ctx = Context {
            objects: &self.objects,
            room_of: &self.room_of,
            map: self.rooms.as_ref(),
            cfg: &self.cfg.edges,
            relation_provenance: self.relation_provenance,
        };
        let mut changed = false;
        for &p in pairs {
            changed |= self.edges.judge_pair(p, &ctx);
        }
        changed
    }

    /// Room of each object: the room at its centre, else the most common room under its
    /// footprint's corners and edge midpoints. `all` replaces the whole assignment. Returns
    /// whether any object changed room.
    fn assign_rooms(&mut self, ids: &[u32], all: bool) -> bool {
        let Some(map) = &self.rooms else {
            return false;
        };
        let mut next = if all {
            BTreeMap::new()
        } else {
            self.room_of.clone()
        };
        for &id in ids {
            let Some(t) = self.objects.get(id).filter(|t| t.confirmed) else {
                continue;
            };
            match room_for(map, t) {
                Some(r) => {
                    next.insert(id, r);
                }
                None => {
                    next.remove(&id);
                }
            }
        }
        let changed = next != self.room_of;
        self.room_of = next;
        changed
    }

    fn furniture_footprints(&self) -> Vec<([f32; 2], [f32; 2])> {
        self.objects
            .confirmed()
            .filter(|t| t.aabb_min_m[2] <= FLOOR_OBJECT_MAX_BOTTOM_M)
            .filter_map(|t| {
                let lo = [
                    t.aabb_min_m[0] + FURNITURE_MARGIN_M,
                    t.aabb_min_m[1] + FURNITURE_MARGIN_M,
                ];
                let hi = [
                    t.aabb_max_m[0] - FURNITURE_MARGIN_M,
                    t.aabb_max_m[1] - FURNITURE_MARGIN_M,
                ];
                (lo[0] < hi[0] && lo[1] < hi[1]).then_some((lo, hi))
            })
            .collect()
    }

    fn refresh_groups(&mut self) -> bool {
        let members = group_members(
            &self.objects,
            &self.edges,
            &self.room_of,
            &self.vocab,
            &self.cfg.groups,
        );
        let objects = &self.objects;
        let groups = assign_ids(members, &self.groups, &mut self.next_group_id, |id| {
            objects.get(id).map(|t| t.label.clone())
        });
        if groups == self.groups {
            return false;
        }
        self.group_of = groups
            .iter()
            .flat_map(|g| g.members.iter().map(move |&m| (m, g.id)))
            .collect();
        self.groups = groups;
        true
    }
}

fn room_for(map: &RoomMap, t: &ObjectTrack) -> Option<u32> {
    if let Some(r) = map.room_at([t.centroid_m[0], t.centroid_m[1]]) {
        return Some(r);
    }
    let (lo, hi) = (t.aabb_min_m, t.aabb_max_m);
    let xs = [lo[0], 0.5 * (lo[0] + hi[0]), hi[0]];
    let ys = [lo[1], 0.5 * (lo[1] + hi[1]), hi[1]];
    let mut votes: BTreeMap<u32, usize> = BTreeMap::new();
    for x in xs {
        for y in ys {
            if let Some(r) = map.room_at([x, y]) {
                *votes.entry(r).or_default() += 1;
            }
        }
    }
    votes
        .into_iter()
        .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
        .map(|(r, _)| r)
}
