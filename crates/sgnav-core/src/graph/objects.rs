//! Object nodes: detections lifted to 3D, associated with the objects seen before, merged.
//!
//! A detection joins an existing object when its labels are compatible (same category, a
//! synonym, or a known detector confusion) and, in 3D, enough of its voxels lie within one
//! voxel of the object's (the authors' overlap test); views too sparse for that test match
//! by centroid distance. Everything else starts a new, unconfirmed object. Objects become
//! graph nodes only once seen in enough frames and large enough, which keeps one-frame
//! hallucinations out of the graph and out of the LLM's prompts.

use std::collections::BTreeMap;

use nalgebra::Point3;

use super::config::ObjectConfig;
use super::spatial::{CellSpan, SpatialHash};
use super::vocab::Vocabulary;
use super::voxel::{VoxelBounds, VoxelSet, largest_cluster};

/// A confirmed object as the navigator sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectView {
    pub id: u32,
    /// `obj-<id>`, as in snapshots.
    pub node_id: String,
    /// Majority label over all merged detections, canonical.
    pub label: String,
    pub centroid_m: [f32; 3],
    pub aabb_min_m: [f32; 3],
    pub aabb_max_m: [f32; 3],
    /// Mean detector score of the merged detections.
    pub confidence: f32,
    /// Frames the object was seen in.
    pub observations: u32,
    pub first_step: u64,
    pub last_step: u64,
    pub room: Option<u32>,
    pub group: Option<u32>,
    /// Every label the object was detected as, with how often, the last step and that
    /// detection's score: what re-perception reads to tell a steady goal from a look-alike.
    pub labels: Vec<LabelSeen>,
}

/// How one label was seen on an object.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelSeen {
    pub label: String,
    pub count: u32,
    pub last_step: u64,
    pub last_score: f32,
}

impl ObjectView {
    /// The score of this object's detection as `label` at `step`, if it was detected so then.
    pub fn seen_as_at(&self, label: &str, step: u64) -> Option<f32> {
        self.labels
            .iter()
            .find(|l| l.label == label && l.last_step == step)
            .map(|l| l.last_score)
    }

    /// Whether it was detected at `step` with a label other than `label`.
    pub fn seen_otherwise_at(&self, label: &str, step: u64) -> bool {
        self.labels
            .iter()
            .any(|l| l.label != label && l.last_step == step)
    }
}

/// One detection, lifted and cleaned, ready for association.
#[derive(Debug, Clone)]
pub(crate) struct Observation {
    pub label: String,
    pub score: f32,
    pub voxels: VoxelSet,
    pub bounds: VoxelBounds,
    pub centroid_m: [f32; 3],
}

impl Observation {
    /// `None` when too few points survive clustering or the view is too large to be one
    /// object.
    pub fn from_points(
        label: String,
        score: f32,
        points: &[Point3<f32>],
        cfg: &ObjectConfig,
    ) -> Option<Self> {
        let kept = largest_cluster(points, cfg.cluster_eps_m, cfg.min_points);
        if kept.is_empty() {
            return None;
        }
        let voxels = VoxelSet::from_points(&kept, cfg.voxel_m);
        let bounds = voxels.bounds()?;
        let (lo, hi) = bounds.aabb_m(cfg.voxel_m);
        if (0..3).any(|a| {
            hi.get(a)
                .zip(lo.get(a))
                .is_none_or(|(h, l)| h - l > cfg.max_detection_extent_m)
        }) {
            return None;
        }
        let centroid_m = voxels.centroid_m(cfg.voxel_m);
        Some(Self {
            label,
            score,
            voxels,
            bounds,
            centroid_m,
        })
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
struct LabelStat {
    count: u32,
    score_sum: f32,
    last_step: u64,
    last_score: f32,
}

impl ObjectTrack {
    /// Detected labels with their counts, most frequent first (ties by label).
    pub fn label_histogram(&self) -> Vec<(String, u32)> {
        let mut v: Vec<(String, u32)> = self
            .labels
            .iter()
            .map(|(l, s)| (l.clone(), s.count))
            .collect();
        v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        v
    }
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub(crate) struct ObjectTrack {
    pub id: u32,
    labels: BTreeMap<String, LabelStat>,
    /// Cached majority of `labels`.
    pub label: String,
    detections: u32,
    score_sum: f32,
    pub observations: u32,
    pub voxels: VoxelSet,
    pub bounds: VoxelBounds,
    pub aabb_min_m: [f32; 3],
    pub aabb_max_m: [f32; 3],
    pub centroid_m: [f32; 3],
    pub first_step: u64,
    pub last_step: u64,
    /// Most recent frame ids that saw it, oldest first.
    pub frames: Vec<u64>,
    pub confirmed: bool,
    span: Option<CellSpan>,
}

impl ObjectTrack {
    pub fn confidence(&self) -> f32 {
        if self.detections == 0 {
            0.0
        } else {
            self.score_sum / self.detections as f32
        }
    }

    pub fn extent_m(&self) -> f32 {
        (0..3)
            .filter_map(|a| Some(self.aabb_max_m.get(a)? - self.aabb_min_m.get(a)?))
            .fold(0.0, f32::max)
    }

    pub fn node_id(&self) -> String {
        node_id(self.id)
    }

    pub fn view(&self, room: Option<u32>, group: Option<u32>) -> ObjectView {
        ObjectView {
            id: self.id,
            node_id: self.node_id(),
            label: self.label.clone(),
            centroid_m: self.centroid_m,
            aabb_min_m: self.aabb_min_m,
            aabb_max_m: self.aabb_max_m,
            confidence: self.confidence(),
            observations: self.observations,
            first_step: self.first_step,
            last_step: self.last_step,
            room,
            group,
            labels: self
                .labels
                .iter()
                .map(|(label, s)| LabelSeen {
                    label: label.clone(),
                    count: s.count,
                    last_step: s.last_step,
                    last_score: s.last_score,
                })
                .collect(),
        }
    }

    fn refresh_geometry(&mut self, voxel_m: f32) {
        if let Some(b) = self.voxels.bounds() {
            self.bounds = b;
            let (lo, hi) = b.aabb_m(voxel_m);
            self.aabb_min_m = lo;
            self.aabb_max_m = hi;
            self.centroid_m = self.voxels.centroid_m(voxel_m);
        }
    }

    /// Most detections wins; then the higher score sum; then the name, for determinism.
    fn refresh_label(&mut self) {
        let best = self.labels.iter().max_by(|(la, a), (lb, b)| {
            a.count
                .cmp(&b.count)
                .then(a.score_sum.total_cmp(&b.score_sum))
                .then(lb.cmp(la))
        });
        if let Some((label, _)) = best {
            self.label.clone_from(label);
        }
    }
}

pub(crate) fn node_id(id: u32) -> String {
    format!("obj-{id}")
}

/// What one frame did to the objects.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct FrameOutcome {
    /// Objects this frame's detections merged into or created, sorted.
    pub touched: Vec<u32>,
    pub created: usize,
    pub matched: usize,
    /// Objects that became graph nodes in this frame, sorted.
    pub newly_confirmed: Vec<u32>,
    /// Already-confirmed objects whose box or label changed.
    pub changed_confirmed: Vec<u32>,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub(crate) struct ObjectStore {
    tracks: BTreeMap<u32, ObjectTrack>,
    hash: SpatialHash,
    next_id: u32,
}

impl ObjectStore {
    pub fn new(cfg: &ObjectConfig) -> Self {
        Self {
            tracks: BTreeMap::new(),
            hash: SpatialHash::new(cfg.hash_cell_m, cfg.max_detection_extent_m),
            next_id: 1,
        }
    }

    pub fn get(&self, id: u32) -> Option<&ObjectTrack> {
        self.tracks.get(&id)
    }

    pub fn confirmed(&self) -> impl Iterator<Item = &ObjectTrack> {
        self.tracks.values().filter(|t| t.confirmed)
    }

    pub fn unconfirmed(&self) -> impl Iterator<Item = &ObjectTrack> {
        self.tracks.values().filter(|t| !t.confirmed)
    }

    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    /// Objects whose footprint cell meets `[min, max]` grown by `margin_m`, sorted.
    pub fn near(&self, min: [f32; 3], max: [f32; 3], margin_m: f32) -> Vec<u32> {
        self.hash.query(
            [min[0] - margin_m, min[1] - margin_m],
            [max[0] + margin_m, max[1] + margin_m],
        )
    }

    /// Merges one frame's observations. Each object counts at most one observation per
    /// frame, however many detections landed on it.
    pub fn integrate(
        &mut self,
        observations: Vec<Observation>,
        frame_id: u64,
        step: u64,
        cfg: &ObjectConfig,
        vocab: &Vocabulary,
    ) -> FrameOutcome {
        let mut out = FrameOutcome::default();
        for obs in observations {
            match self.best_match(&obs, cfg, vocab) {
                Some(id) => {
                    out.matched += 1;
                    let was_confirmed = self.tracks.get(&id).is_some_and(|t| t.confirmed);
                    if self.merge(id, obs, frame_id, step, cfg) && was_confirmed {
                        out.changed_confirmed.push(id);
                    }
                    out.touched.push(id);
                }
                None => {
                    out.created += 1;
                    out.touched.push(self.create(obs, frame_id, step, cfg));
                }
            }
        }
        out.touched.sort_unstable();
        out.touched.dedup();
        out.changed_confirmed.sort_unstable();
        out.changed_confirmed.dedup();
        for &id in &out.touched {
            if let Some(t) = self.tracks.get_mut(&id)
                && !t.confirmed
                && t.observations >= cfg.confirm_observations
                && t.extent_m() >= cfg.min_extent_m
            {
                t.confirmed = true;
                out.newly_confirmed.push(id);
            }
        }
        out
    }

    /// Forgets unconfirmed objects not seen for `ttl_steps`; returns their ids.
    pub fn prune_unconfirmed(&mut self, step: u64, ttl_steps: u64) -> Vec<u32> {
        let stale: Vec<u32> = self
            .tracks
            .values()
            .filter(|t| !t.confirmed && step.saturating_sub(t.last_step) > ttl_steps)
            .map(|t| t.id)
            .collect();
        for id in &stale {
            if let Some(t) = self.tracks.remove(id)
                && let Some(span) = t.span
            {
                self.hash.remove(*id, span);
            }
        }
        stale
    }

    /// Best compatible object by overlap, then (sparse views only) by centroid distance;
    /// ties go to the older object.
    fn best_match(&self, obs: &Observation, cfg: &ObjectConfig, vocab: &Vocabulary) -> Option<u32> {
        let (lo, hi) = obs.bounds.aabb_m(cfg.voxel_m);
        let margin = cfg.voxel_m.max(cfg.centroid_match_m);
        let mut best: Option<(f32, u32)> = None;
        for id in self.near(lo, hi, margin) {
            let Some(t) = self.tracks.get(&id) else {
                continue;
            };
            if !vocab.compatible(&obs.label, &t.label) {
                continue;
            }
            let Some(score) = match_score(obs, t, cfg) else {
                continue;
            };
            if best.is_none_or(|(b, _)| score > b) {
                best = Some((score, id));
            }
        }
        best.map(|(_, id)| id)
    }

    fn create(&mut self, obs: Observation, frame_id: u64, step: u64, cfg: &ObjectConfig) -> u32 {
        let id = self.next_id;
        self.next_id = self.next_id.saturating_add(1);
        let mut labels = BTreeMap::new();
        labels.insert(
            obs.label.clone(),
            LabelStat {
                count: 1,
                score_sum: obs.score,
                last_step: step,
                last_score: obs.score,
            },
        );
        let (lo, hi) = obs.bounds.aabb_m(cfg.voxel_m);
        let mut voxels = VoxelSet::default();
        voxels.union_capped(&obs.voxels, cfg.max_voxels_per_object);
        let mut track = ObjectTrack {
            id,
            labels,
            label: obs.label,
            detections: 1,
            score_sum: obs.score,
            observations: 1,
            voxels,
            bounds: obs.bounds,
            aabb_min_m: lo,
            aabb_max_m: hi,
            centroid_m: obs.centroid_m,
            first_step: step,
            last_step: step,
            frames: vec![frame_id],
            confirmed: false,
            span: None,
        };
        track.refresh_geometry(cfg.voxel_m);
        self.reindex(&mut track);
        self.tracks.insert(id, track);
        id
    }

    /// Returns whether the box or the label changed (what edge geometry and groups read).
    fn merge(
        &mut self,
        id: u32,
        obs: Observation,
        frame_id: u64,
        step: u64,
        cfg: &ObjectConfig,
    ) -> bool {
        let Some(mut t) = self.tracks.remove(&id) else {
            return false;
        };
        let before = (t.aabb_min_m, t.aabb_max_m, t.label.clone());
        let stat = t.labels.entry(obs.label).or_default();
        stat.count += 1;
        stat.score_sum += obs.score;
        if step >= stat.last_step {
            // Two detections of one frame: the better one speaks for the frame.
            stat.last_score = if step == stat.last_step && stat.count > 1 {
                stat.last_score.max(obs.score)
            } else {
                obs.score
            };
            stat.last_step = step;
        }
        t.detections += 1;
        t.score_sum += obs.score;
        if t.frames.last() != Some(&frame_id) {
            t.observations += 1;
            t.frames.push(frame_id);
            if t.frames.len() > cfg.max_frames_per_object {
                let excess = t.frames.len() - cfg.max_frames_per_object;
                t.frames.drain(..excess);
            }
        }
        t.last_step = t.last_step.max(step);
        t.voxels
            .union_capped(&obs.voxels, cfg.max_voxels_per_object);
        t.refresh_geometry(cfg.voxel_m);
        t.refresh_label();
        self.reindex(&mut t);
        let changed = before != (t.aabb_min_m, t.aabb_max_m, t.label.clone());
        self.tracks.insert(id, t);
        changed
    }

    fn reindex(&mut self, t: &mut ObjectTrack) {
        let span = self.hash.span(
            [t.aabb_min_m[0], t.aabb_min_m[1]],
            [t.aabb_max_m[0], t.aabb_max_m[1]],
        );
        if span == t.span {
            return;
        }
        if let Some(old) = t.span {
            self.hash.remove(t.id, old);
        }
        if let Some(new) = span {
            self.hash.insert(t.id, new);
        }
        t.span = span;
    }

    /// Inserts a confirmed object directly, for benchmarks and tests that need a large graph
    /// without rendering hundreds of frames.
    pub fn seed_confirmed(
        &mut self,
        label: &str,
        score: f32,
        points: &[Point3<f32>],
        frame_ids: &[u64],
        step: u64,
        cfg: &ObjectConfig,
    ) -> Option<u32> {
        let obs = Observation::from_points(label.to_string(), score, points, cfg)?;
        let first = frame_ids.first().copied().unwrap_or(0);
        let id = self.create(obs, first, step, cfg);
        let t = self.tracks.get_mut(&id)?;
        t.frames = frame_ids.to_vec();
        t.observations = frame_ids.len().max(1) as u32;
        t.confirmed = true;
        Some(id)
    }
}

/// Overlap wins over proximity: a match by overlap scores above 1, a centroid match below.
fn match_score(obs: &Observation, t: &ObjectTrack, cfg: &ObjectConfig) -> Option<f32> {
    let overlap = obs.voxels.overlap_fraction(&t.voxels, &t.bounds);
    if overlap >= cfg.overlap_threshold {
        return Some(1.0 + overlap);
    }
    let sparse =
        obs.voxels.len() < cfg.sparse_view_voxels || t.voxels.len() < cfg.sparse_view_voxels;
    if !sparse {
        return None;
    }
    let d2: f32 = obs
        .centroid_m
        .iter()
        .zip(t.centroid_m)
        .map(|(a, b)| (a - b) * (a - b))
        .sum();
    let d = d2.sqrt();
    (d <= cfg.centroid_match_m).then(|| 1.0 - d / cfg.centroid_match_m.max(1e-6) * 0.999)
}

#[cfg(test)]
pub(crate) mod tests;
