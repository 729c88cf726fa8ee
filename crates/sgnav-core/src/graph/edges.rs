//! Object–object edges: dense proposals for newly confirmed objects, asked of the reasoner in
//! batches, then pruned.
//!
//! When m objects become nodes beside n existing ones, every pair (new, new) and (new, old)
//! is a candidate: m(m-1)/2 + m n pairs (self-pairs and the mirrored duplicate of each
//! new-new pair are left out of the paper's m(m+n)). They go out as few requests of at most
//! `chunk_pairs` pairs, never one per pair, and the answers land whenever the caller has
//! them. Each answer is kept, so an edge can be re-judged when the objects or the map change
//! without asking again.
//!
//! Pruning follows the paper. Short-range edges (the two objects were seen in one frame) are
//! checked against the objects' boxes instead of a VLM. Long-range edges survive only if
//! both objects are in the same room, the segment between their centres crosses no
//! obstacle, and it runs parallel to one of the room's walls; a long edge whose relation the
//! boxes contradict outright ("next to" three metres apart) is dropped as well.

use std::collections::{BTreeMap, BTreeSet};

use super::GraphError;
use super::config::EdgeConfig;
use super::geometry::{Aabb, BoxRelation, Verdict, box_relation, judge};
use super::objects::{ObjectStore, ObjectTrack};
use super::rooms::RoomMap;
use super::types::{EdgeKind, EdgeRange, Provenance};
use crate::vocab::{RELATIONS, canonical_relation};

/// One batched edge prompt: "predict the most likely relationships between these pairs of
/// objects". Answers come back in the same order, `None` where there is no relation.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RelationRequest {
    pub pairs: Vec<(String, String)>,
}

/// A batch of pairs handed to the caller; answer it with
/// [`OnlineGraph::apply_relations`](super::OnlineGraph::apply_relations).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RelationBatch {
    pub id: u64,
    pub request: RelationRequest,
}

/// What applying a batch did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AppliedRelations {
    pub answered: usize,
    /// Answers past the number of pairs, ignored.
    pub extra_answers: usize,
    /// Pairs without an answer (the reply was short), kept as "no relation".
    pub missing_answers: usize,
    pub edges_kept: usize,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct EdgeRecord {
    pub source: u32,
    pub target: u32,
    pub relation: String,
    pub kind: EdgeKind,
    pub range: EdgeRange,
    pub provenance: Provenance,
}

/// The reasoner's answer for a pair, in the direction it was asked.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Answer {
    source: u32,
    target: u32,
    relation: Option<String>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Pending {
    id: u64,
    pairs: Vec<(u32, u32)>,
    labels: Vec<(String, String)>,
}

/// Why a long-range edge was pruned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LongVeto {
    RoomUnknown,
    DifferentRooms,
    TooLong,
    NotParallel,
    Blocked,
}

/// What verification reads besides the answers.
pub(crate) struct Context<'a> {
    pub objects: &'a ObjectStore,
    pub room_of: &'a BTreeMap<u32, u32>,
    pub map: Option<&'a RoomMap>,
    pub cfg: &'a EdgeConfig,
    /// Who answered the relation questions (an LLM, or the embedded knowledge: rule).
    pub relation_provenance: Provenance,
}

#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub(crate) struct EdgeStore {
    answers: BTreeMap<(u32, u32), Answer>,
    /// Answered partners of each object, for re-judging an object's edges.
    partners: BTreeMap<u32, BTreeSet<u32>>,
    edges: BTreeMap<(u32, u32), EdgeRecord>,
    /// Objects seen together in at least one frame.
    covisible: BTreeMap<u32, BTreeSet<u32>>,
    queued: Vec<Pending>,
    in_flight: BTreeMap<u64, Pending>,
    next_batch: u64,
    pub requests: u64,
    pub pairs_asked: u64,
}

#[inline]
fn key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// Candidate pairs for `new` objects against each other and against `old` ones, each
/// unordered pair once and the new object first: for each new object in order, the later new
/// objects, then every old one.
pub(crate) fn candidate_pairs(new: &[u32], old: &[u32]) -> Vec<(u32, u32)> {
    let mut out = Vec::with_capacity(new.len() * (new.len() + old.len()));
    for (i, &a) in new.iter().enumerate() {
        out.extend(new.iter().skip(i + 1).map(|&b| (a, b)));
        out.extend(old.iter().filter(|&&b| b != a).map(|&b| (a, b)));
    }
    out
}

impl EdgeStore {
    pub fn edges(&self) -> impl Iterator<Item = &EdgeRecord> {
        self.edges.values()
    }

    pub fn edge_count(&self) -> usize {
        self.edges.len()
    }

    pub fn has_edge(&self, a: u32, b: u32) -> bool {
        self.edges.contains_key(&key(a, b))
    }

    pub fn queued_batches(&self) -> usize {
        self.queued.len()
    }

    pub fn in_flight_batches(&self) -> usize {
        self.in_flight.len()
    }

    pub fn covisible(&self, a: u32, b: u32) -> bool {
        self.covisible.get(&a).is_some_and(|s| s.contains(&b))
    }

    /// Records that these objects were seen in one frame.
    pub fn mark_covisible(&mut self, ids: &[u32]) {
        for (i, &a) in ids.iter().enumerate() {
            for &b in ids.iter().skip(i + 1) {
                if a != b {
                    self.covisible.entry(a).or_default().insert(b);
                    self.covisible.entry(b).or_default().insert(a);
                }
            }
        }
    }

    /// Drops what is known about objects that no longer exist.
    pub fn forget(&mut self, ids: &[u32]) {
        for id in ids {
            if let Some(others) = self.covisible.remove(id) {
                for o in others {
                    if let Some(s) = self.covisible.get_mut(&o) {
                        s.remove(id);
                    }
                }
            }
        }
    }

    /// Queues the candidate pairs in chunks; `label` gives each object's category as sent.
    pub fn propose(
        &mut self,
        pairs: &[(u32, u32)],
        chunk: usize,
        label: impl Fn(u32) -> Option<String>,
    ) {
        for part in pairs.chunks(chunk.max(1)) {
            let mut kept = Vec::with_capacity(part.len());
            let mut labels = Vec::with_capacity(part.len());
            for &(a, b) in part {
                if let (Some(la), Some(lb)) = (label(a), label(b)) {
                    kept.push((a, b));
                    labels.push((la, lb));
                }
            }
            if kept.is_empty() {
                continue;
            }
            self.next_batch += 1;
            self.queued.push(Pending {
                id: self.next_batch,
                pairs: kept,
                labels,
            });
        }
    }

    /// Hands out every queued batch; each is one reasoner request.
    pub fn take(&mut self) -> Vec<RelationBatch> {
        let mut out = Vec::with_capacity(self.queued.len());
        for p in std::mem::take(&mut self.queued) {
            self.requests += 1;
            self.pairs_asked += p.pairs.len() as u64;
            out.push(RelationBatch {
                id: p.id,
                request: RelationRequest {
                    pairs: p.labels.clone(),
                },
            });
            self.in_flight.insert(p.id, p);
        }
        out
    }

    /// Gives up on a batch that will never be answered (its pairs stay without relation).
    pub fn abandon(&mut self, batch_id: u64) -> bool {
        self.in_flight.remove(&batch_id).is_some()
    }

    /// Stores a batch's answers (normalised) and returns the pairs to judge.
    pub fn record(
        &mut self,
        batch_id: u64,
        answers: &[Option<String>],
    ) -> Result<(Vec<(u32, u32)>, AppliedRelations), GraphError> {
        let pending = self
            .in_flight
            .remove(&batch_id)
            .ok_or(GraphError::UnknownBatch(batch_id))?;
        let mut report = AppliedRelations {
            extra_answers: answers.len().saturating_sub(pending.pairs.len()),
            missing_answers: pending.pairs.len().saturating_sub(answers.len()),
            ..AppliedRelations::default()
        };
        let mut judged = Vec::with_capacity(pending.pairs.len());
        for (i, &(a, b)) in pending.pairs.iter().enumerate() {
            let relation = answers
                .get(i)
                .cloned()
                .flatten()
                .and_then(|r| canonical_relation(&r));
            if answers.get(i).is_some() {
                report.answered += 1;
            }
            self.answers.insert(
                key(a, b),
                Answer {
                    source: a,
                    target: b,
                    relation,
                },
            );
            self.partners.entry(a).or_default().insert(b);
            self.partners.entry(b).or_default().insert(a);
            judged.push(key(a, b));
        }
        Ok((judged, report))
    }

    /// Answered pairs that involve `id`.
    pub fn pairs_of(&self, id: u32) -> Vec<(u32, u32)> {
        self.partners
            .get(&id)
            .map(|s| s.iter().map(|&o| key(id, o)).collect())
            .unwrap_or_default()
    }

    pub fn is_answered(&self, a: u32, b: u32) -> bool {
        self.answers.contains_key(&key(a, b))
    }

    pub fn all_pairs(&self) -> Vec<(u32, u32)> {
        self.answers.keys().copied().collect()
    }

    /// Re-judges one answered pair; returns whether its edge appeared, changed or vanished.
    pub fn judge_pair(&mut self, pair: (u32, u32), ctx: &Context<'_>) -> bool {
        let record = self
            .answers
            .get(&pair)
            .and_then(|ans| self.judge_answer(ans, ctx));
        match record {
            Some(r) => {
                if self.edges.get(&pair) == Some(&r) {
                    return false;
                }
                self.edges.insert(pair, r);
                true
            }
            None => self.edges.remove(&pair).is_some(),
        }
    }

    fn judge_answer(&self, ans: &Answer, ctx: &Context<'_>) -> Option<EdgeRecord> {
        let a = ctx.objects.get(ans.source).filter(|t| t.confirmed)?;
        let b = ctx.objects.get(ans.target).filter(|t| t.confirmed)?;
        let record = |relation: String, range, provenance| EdgeRecord {
            source: ans.source,
            target: ans.target,
            kind: kind_of(&relation),
            relation,
            range,
            provenance,
        };
        if self.covisible(ans.source, ans.target) {
            let (relation, provenance) = judge_short(
                a,
                b,
                ans.relation.as_deref(),
                ctx.cfg,
                ctx.relation_provenance,
            )?;
            Some(record(relation, EdgeRange::Short, provenance))
        } else {
            let relation = ans.relation.clone()?;
            check_long(a, b, ctx).ok()?;
            // The boxes are known even for objects never seen together: "next to" across a
            // room, or "on" between side-by-side objects, is contradicted all the same.
            let g = box_relation(&aabb(a), &aabb(b), ctx.cfg);
            if judge(&relation, g) == Verdict::Contradicted {
                return None;
            }
            Some(record(relation, EdgeRange::Long, ctx.relation_provenance))
        }
    }
}

fn aabb(t: &ObjectTrack) -> Aabb {
    Aabb {
        min: t.aabb_min_m,
        max: t.aabb_max_m,
    }
}

/// Functional edges relate objects by use rather than place ("opposite to" a TV, "used
/// with"); everything in the spatial vocabulary but "opposite to" is spatial.
fn kind_of(relation: &str) -> EdgeKind {
    if relation != "opposite to" && RELATIONS.contains(&relation) {
        EdgeKind::Spatial
    } else {
        EdgeKind::Functional
    }
}

/// The reasoner's relation if the boxes allow it, else what the boxes say, else no edge.
pub(crate) fn judge_short(
    a: &ObjectTrack,
    b: &ObjectTrack,
    relation: Option<&str>,
    cfg: &EdgeConfig,
    answered_by: Provenance,
) -> Option<(String, Provenance)> {
    let g = box_relation(&aabb(a), &aabb(b), cfg);
    if let Some(r) = relation
        && judge(r, g) != Verdict::Contradicted
    {
        return Some((r.to_string(), answered_by));
    }
    match g {
        BoxRelation::Far => None,
        other => other
            .as_relation()
            .map(|r| (r.to_string(), Provenance::Geometry)),
    }
}

/// The paper's two standards for long-range edges, cheapest test first.
pub(crate) fn check_long(
    a: &ObjectTrack,
    b: &ObjectTrack,
    ctx: &Context<'_>,
) -> Result<(), LongVeto> {
    let map = ctx.map.ok_or(LongVeto::RoomUnknown)?;
    let (Some(ra), Some(rb)) = (ctx.room_of.get(&a.id), ctx.room_of.get(&b.id)) else {
        return Err(LongVeto::RoomUnknown);
    };
    if ra != rb {
        return Err(LongVeto::DifferentRooms);
    }
    let (pa, pb) = (
        [a.centroid_m[0], a.centroid_m[1]],
        [b.centroid_m[0], b.centroid_m[1]],
    );
    let (dx, dy) = (pb[0] - pa[0], pb[1] - pa[1]);
    let length = (dx * dx + dy * dy).sqrt();
    if ctx.cfg.long_max_m.is_some_and(|m| length > m) {
        return Err(LongVeto::TooLong);
    }
    let axis = map.room(*ra).map_or(0.0, |r| r.wall_axis_rad);
    let angle = dy.atan2(dx) - axis;
    if length > 0.0 && (2.0 * angle).sin().abs() >= ctx.cfg.long_parallel_sin2a_max {
        return Err(LongVeto::NotParallel);
    }
    let footprints = [aabb(a), aabb(b)];
    if segment_blocked(map, pa, pb, &footprints) {
        return Err(LongVeto::Blocked);
    }
    Ok(())
}

/// Bresenham from cell to cell; an obstacle cell blocks unless it lies under one of the two
/// objects (which are obstacles on the map themselves) or within a cell of them.
fn segment_blocked(map: &RoomMap, a: [f32; 2], b: [f32; 2], skip: &[Aabb]) -> bool {
    let g = map.geometry();
    let [ax, ay] = g.world_to_cell_f(a);
    let [bx, by] = g.world_to_cell_f(b);
    if !(ax.is_finite() && ay.is_finite() && bx.is_finite() && by.is_finite()) {
        return true;
    }
    let (mut x, mut y) = (ax.floor() as i64, ay.floor() as i64);
    let (x1, y1) = (bx.floor() as i64, by.floor() as i64);
    let (dx, dy) = ((x1 - x).abs(), -(y1 - y).abs());
    let (sx, sy) = (if x < x1 { 1 } else { -1 }, if y < y1 { 1 } else { -1 });
    let mut err = dx + dy;
    let margin = g.cell_m;
    let under_object = |x: i64, y: i64| {
        let c = [
            g.origin_xy_m[0] + (x as f32 + 0.5) * g.cell_m,
            g.origin_xy_m[1] + (y as f32 + 0.5) * g.cell_m,
        ];
        skip.iter().any(|f| {
            c[0] >= f.min[0] - margin
                && c[0] <= f.max[0] + margin
                && c[1] >= f.min[1] - margin
                && c[1] <= f.max[1] + margin
        })
    };
    // Bounded by the segment's length in cells, so a corrupt input cannot loop for long.
    for _ in 0..=(dx - dy).max(0) {
        if map.obstacle_at_cell(x, y) && !under_object(x, y) {
            return true;
        }
        if x == x1 && y == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
    false
}

#[cfg(test)]
mod tests;
