//! The goal tracker: which goal candidate the agent pursues, whether it believes it, and
//! when it gives it up or takes it back.
//!
//! Every candidate (an object whose majority label is the goal) keeps its own [`Evidence`],
//! updated once per frame by [`GoalTracker::observe`], whether it is pursued or not:
//!
//! - a frame that detects it as the goal is a *sighting*: it counts as a new *view* when the
//!   agent moved at least [`VIEW_MOVE_M`] or turned [`VIEW_TURN_RAD`] since the last view;
//! - a frame where it [should be visible](super::visibility) and is not detected as the goal,
//!   or where it is detected as another label, is a *miss*;
//! - other frames (out of view, occluded, too far) say nothing, and so does a frame that
//!   detects the goal on another candidate within [`SAME_OBJECT_GAP_M`] (the graph may have
//!   split one object in two).
//!
//! Belief, per policy:
//! - `sgnav` (re-perception): each sighting adds S = c · κ / (κ + κ₀), c the detection's
//!   score, κ the context support of the scene graph around the candidate (see
//!   [`context_support`]), κ₀ = 1/3 the support of a context that says nothing (so a neutral
//!   context halves a sighting's weight and a strong one nearly keeps it); each miss
//!   subtracts [`MISS_PENALTY`]. Believed when Σ S ≥ S_thres from at least k distinct views
//!   (k = `min_views`, 3 by default), or when seen clearly ([`CLEAR_SCORE`]) from
//!   [`CLEAR_VIEWS`] views with at least twice as many clear views as misses, whatever the
//!   context. Rejected when N_max evidence frames pass without belief, or when Σ S falls to
//!   −S_thres.
//! - `fbe`, `random-frontier`, `sgnav-no-rp`: believed after `goal_min_observations`
//!   sightings with no miss since the last one; rejected after [`STALE_MISSES`] misses in a
//!   row. The three share the rule so that they differ only in where they explore.
//!
//! All policies also reject a candidate whose approach makes no progress along the planner's
//! path for [`APPROACH_PATIENCE_STEPS`] steps (cause `unreachable`; steps while no path near
//! it is known do not count), re-open it when a later path to it is [`REOPEN_NEARER_M`]
//! shorter than any the approach had found, and reject one not seen again
//! within a few steps up close (6, or 12 for `sgnav`). A believed candidate is stopped at
//! only from within the navigator's stand-off of it with nothing mapped in between (see
//! [`Range`]), or from within the stop distance when the stand-off is not reached in
//! [`CLOSE_PATIENCE_STEPS`] steps. A candidate rejected by verification is re-opened when [`REOPEN_VIEWS`] new clear views
//! arrive with no miss between them; they become its evidence. Rejections are reported in
//! the frame's decision with their cause.

use super::decision::{GoalCandidate, GoalRejection, RejectionCause};
use super::goal::{GoalObject, best_candidate};
use super::policy::Policy;
use crate::geom::{PlanarPose, distance_m, wrap_angle_rad};
use crate::graph::OnlineGraph;
use crate::reasoning::sgnav::{SubgraphScore, context_support};
use std::collections::{BTreeMap, BTreeSet};

/// Steps spent at a candidate without a new sighting before it is rejected (twice as many
/// for `sgnav`).
const VERIFY_STEPS: u32 = 6;
/// Steps an approach may go without getting closer before the candidate is rejected.
const APPROACH_PATIENCE_STEPS: u32 = 40;
/// An approach counts as progress when it gets this much closer.
const APPROACH_PROGRESS_M: f32 = 0.05;
/// Steps a believed candidate, already in sight within the stop distance, is approached
/// without progress toward the stand-off before the agent stops where it is: about two
/// half turns, time enough to find the way round a chair leg, not enough to waste.
const CLOSE_PATIENCE_STEPS: u32 = 12;
/// A sighting is a new view when the agent moved this far since the last view...
pub const VIEW_MOVE_M: f32 = 0.2;
/// ...or turned this much.
pub const VIEW_TURN_RAD: f32 = 0.25;
/// Credibility a miss takes away (`sgnav`).
pub const MISS_PENALTY: f32 = 0.25;
/// A sighting at this score or above is a clear one.
pub const CLEAR_SCORE: f32 = 0.7;
/// Clear views that make a candidate believed whatever its context (`sgnav`).
pub const CLEAR_VIEWS: u32 = 5;
/// Misses in a row that reject a candidate (`fbe`, `random-frontier`, `sgnav-no-rp`).
pub const STALE_MISSES: u32 = 3;
/// New clear views, without a miss, that re-open a candidate rejected by verification.
pub const REOPEN_VIEWS: u32 = 3;
/// How much shorter than its approach ever had a path must be to re-open a candidate given
/// up as unreachable: a few forward steps, so that the same blocked approach is not tried
/// again from where it was given up.
pub const REOPEN_NEARER_M: f32 = 1.0;
/// Candidates whose footprints are this close may be one object the graph split.
pub const SAME_OBJECT_GAP_M: f32 = 0.5;
/// The context support of a subgraph the reasoner knows nothing about (a 3 m distance).
const NEUTRAL_SUPPORT: f32 = 1.0 / 3.0;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GoalParams {
    pub policy: Policy,
    /// Sightings a candidate needs to be believed (`fbe`, `random-frontier`, `sgnav-no-rp`).
    pub goal_min_observations: u32,
    /// Detections below this confidence do not make candidates.
    pub goal_min_score: f32,
    /// Re-perception (`sgnav`): credibility needed (S_thres) within N_max evidence frames.
    pub credibility_threshold: f32,
    pub max_verify_observations: u32,
    /// Re-perception (`sgnav`): distinct views needed besides S_thres (k).
    pub min_views: u32,
}

/// What one candidate's frames have said about it so far.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
struct Evidence {
    /// Frames that saw it or should have (sightings and misses).
    frames: u32,
    sightings: u32,
    /// Σ S over sightings minus the miss penalties (`sgnav`).
    credibility: f32,
    views: u32,
    clear_views: u32,
    misses: u32,
    misses_in_row: u32,
    last_view: Option<PlanarPose>,
}

impl Evidence {
    /// Adds a sighting with weight `s`; whether it was a new view.
    fn sight(&mut self, pose: PlanarPose, s: f32, clear: bool) -> bool {
        self.frames += 1;
        self.sightings += 1;
        self.credibility += s;
        self.misses_in_row = 0;
        let new_view = self.last_view.is_none_or(|v| {
            distance_m(v.xy_m, pose.xy_m) >= VIEW_MOVE_M
                || wrap_angle_rad(v.yaw_rad - pose.yaw_rad).abs() >= VIEW_TURN_RAD
        });
        if new_view {
            self.views += 1;
            self.clear_views += u32::from(clear);
            self.last_view = Some(pose);
        }
        new_view
    }

    fn miss(&mut self, penalty: f32) {
        self.frames += 1;
        self.credibility -= penalty;
        self.misses += 1;
        self.misses_in_row += 1;
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
enum Status {
    Open,
    /// Given up; `since` gathers the evidence that may re-open it, and `best_path_m` is the
    /// shortest path to it the approach had found (cause `unreachable`), which a later
    /// position must beat to re-open it.
    Rejected {
        cause: RejectionCause,
        since: Evidence,
        best_path_m: Option<f32>,
    },
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Track {
    evidence: Evidence,
    status: Status,
}

/// Approach progress: the shortest path so far (none before a path is known) and the steps
/// since it improved.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Watchdog {
    best_m: Option<f32>,
    since: u32,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
enum State {
    Searching,
    Pursuing {
        id: u32,
        approach: Option<Watchdog>,
        /// Steps spent within stop distance without a new sighting.
        waited_close: Option<u32>,
    },
}

/// Where the agent stands relative to the pursued candidate, as the navigator measures it
/// on its map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    /// Top-down distance to the candidate's mapped footprint.
    pub distance_m: f32,
    pub range: Range,
    /// What an approach reduces: the planner's path length to the spot it drives to; `None`
    /// while nothing near the candidate is reachable on the map yet (the agent explores
    /// meanwhile, and those steps do not count against the approach). A path around a wall
    /// or a table can lengthen the straight line for many steps while it shortens, so the
    /// straight line is never the measure.
    pub progress_m: Option<f32>,
    /// Within the stop distance by the straight line, whatever is in between.
    pub within_stop: bool,
}

/// How near the candidate the agent is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Range {
    /// Within the stand-off of its footprint, with nothing mapped in between: stop here
    /// once believed.
    AtGoal,
    /// In sight (nothing mapped in between) within the stop distance, beyond the stand-off:
    /// a believed candidate is approached further, an unbelieved one verified from here.
    Close,
    /// Farther, or behind something the map shows.
    Far,
}

/// What to do about the pursued candidate this frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Assessment {
    /// Believed and close enough: stop, with why.
    Stop { reason: String },
    /// Close but not believed yet: face it and look again.
    Verify { summary: String },
    /// Drive toward it.
    Approach,
    /// It was just rejected: explore instead.
    GiveUp,
}

#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct GoalTracker {
    p: GoalParams,
    /// The goal as the graph labels objects (synonyms folded).
    goal_label: String,
    /// Goal-labelled objects this frame, from the graph.
    candidates: Vec<GoalObject>,
    tracks: BTreeMap<u32, Track>,
    /// Candidates that should be visible in the frame `visible_step`.
    visible: BTreeSet<u32>,
    visible_step: u64,
    /// Candidates given up at the frame being decided.
    rejected_this_frame: Vec<GoalRejection>,
    state: State,
    /// The frame being decided accumulated re-perception credibility.
    reperceived_this_frame: bool,
}

impl GoalTracker {
    pub fn new(p: GoalParams, goal_label: String) -> Self {
        Self {
            p,
            goal_label,
            candidates: Vec::new(),
            tracks: BTreeMap::new(),
            visible: BTreeSet::new(),
            visible_step: 0,
            rejected_this_frame: Vec::new(),
            state: State::Searching,
            reperceived_this_frame: false,
        }
    }

    /// Whether a tracker rebuilt from a snapshot has the parameters and goal label of
    /// `fresh`, a new one from the same navigator parameters.
    pub(crate) fn same_setup(&self, fresh: &GoalTracker) -> bool {
        self.p == fresh.p && self.goal_label == fresh.goal_label
    }

    /// Reads this frame's goal-labelled objects (confirmed or not) from the graph.
    pub fn refresh(&mut self, graph: &OnlineGraph) {
        let goal = &self.goal_label;
        let min_score = self.p.goal_min_score;
        let confirmed = graph.objects();
        let unconfirmed = graph.unconfirmed_objects();
        self.candidates = confirmed
            .iter()
            .map(|o| (o, true))
            .chain(unconfirmed.iter().map(|o| (o, false)))
            .filter(|(o, _)| &o.label == goal && o.confidence >= min_score)
            .map(|(o, c)| GoalObject::from_view(o, c))
            .collect();
    }

    /// Records which candidates should be visible in frame `step` (see
    /// [`super::visibility`]), for [`GoalTracker::observe`].
    pub fn note_visibility(&mut self, step: u64, visible: impl Fn(&GoalObject) -> bool) {
        self.visible = self
            .candidates
            .iter()
            .filter(|o| visible(o))
            .map(|o| o.id)
            .collect();
        self.visible_step = step;
    }

    fn is_rejected(&self, id: u32) -> bool {
        self.tracks
            .get(&id)
            .is_some_and(|t| matches!(t.status, Status::Rejected { .. }))
    }

    fn rejected_ids(&self) -> Vec<u32> {
        self.tracks
            .iter()
            .filter(|(_, t)| matches!(t.status, Status::Rejected { .. }))
            .map(|(id, _)| *id)
            .collect()
    }

    /// The candidate to go for: most observed, then nearest; rejected ones are skipped.
    pub fn best(&self, xy: [f32; 2]) -> Option<&GoalObject> {
        best_candidate(&self.candidates, &self.rejected_ids(), xy)
    }

    /// Candidates given up as unreachable, with the shortest path their approach had found
    /// (`None`: it never found one), for [`GoalTracker::reopen_nearer`].
    pub fn unreachable(&self) -> Vec<(GoalObject, Option<f32>)> {
        self.candidates
            .iter()
            .filter_map(|o| match self.tracks.get(&o.id).map(|t| &t.status) {
                Some(Status::Rejected {
                    cause: RejectionCause::Unreachable,
                    best_path_m,
                    ..
                }) => Some((o.clone(), *best_path_m)),
                _ => None,
            })
            .collect()
    }

    /// Re-opens candidate `id`, given up as unreachable, when the agent now has a path of
    /// `path_m` to a spot in sight of it that is [`REOPEN_NEARER_M`] shorter than any its
    /// approach had found (any path, when it had found none): the map has opened a way the
    /// agent did not have. Its evidence is kept. Whether it was re-opened.
    pub fn reopen_nearer(&mut self, id: u32, path_m: f32) -> bool {
        let Some(track) = self.tracks.get_mut(&id) else {
            return false;
        };
        let Status::Rejected {
            cause: RejectionCause::Unreachable,
            best_path_m,
            ..
        } = track.status
        else {
            return false;
        };
        if best_path_m.is_some_and(|best| path_m > best - REOPEN_NEARER_M) {
            return false;
        }
        track.status = Status::Open;
        true
    }

    /// Rejections of the frame being decided, taken for its decision.
    pub fn take_rejections(&mut self) -> Vec<GoalRejection> {
        std::mem::take(&mut self.rejected_this_frame)
    }

    /// Whether this frame's decision accumulated re-perception credibility (resets it).
    pub fn take_reperceived(&mut self) -> bool {
        std::mem::take(&mut self.reperceived_this_frame)
    }

    /// `(active, rejected)` candidate positions, for the map image.
    pub fn positions(&self) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
        let xy = |o: &GoalObject| [o.centroid_m[0], o.centroid_m[1]];
        let (gone, active): (Vec<&GoalObject>, Vec<&GoalObject>) =
            self.candidates.iter().partition(|o| self.is_rejected(o.id));
        (
            active.into_iter().map(xy).collect(),
            gone.into_iter().map(xy).collect(),
        )
    }

    /// Updates every candidate's evidence with frame `step`, taken at `pose`; rejects and
    /// re-opens candidates as the evidence says. Call once per frame, before deciding.
    pub fn observe(&mut self, step: u64, pose: PlanarPose, scores: &[SubgraphScore]) {
        let sgnav = self.p.policy == Policy::Sgnav;
        let mut rejections = Vec::new();
        let seen_now: Vec<&GoalObject> = self
            .candidates
            .iter()
            .filter(|o| o.seen_as_goal_at(step))
            .collect();
        for o in &self.candidates {
            let seen = o.seen_as_goal_at(step);
            let contradicted = o.contradicted_at(step);
            // A goal detected on a neighbouring candidate is most likely this one split in
            // two by the graph: not a miss.
            let beside_a_sighting = seen_now
                .iter()
                .any(|s| s.id != o.id && boxes_gap_m(s, o) <= SAME_OBJECT_GAP_M);
            let should_see =
                self.visible_step == step && self.visible.contains(&o.id) && !beside_a_sighting;
            if !seen && !contradicted && !should_see {
                continue;
            }
            let s = if seen && sgnav {
                let k = context_support(scores, [o.centroid_m[0], o.centroid_m[1]], &o.node_id);
                o.goal_score * k / (k + NEUTRAL_SUPPORT)
            } else {
                0.0
            };
            let clear = o.goal_score >= CLEAR_SCORE;
            let track = self.tracks.entry(o.id).or_insert(Track {
                evidence: Evidence::default(),
                status: Status::Open,
            });
            match &mut track.status {
                Status::Open => {
                    let e = &mut track.evidence;
                    if seen && !contradicted {
                        e.sight(pose, s, clear);
                    } else {
                        e.miss(MISS_PENALTY);
                    }
                    if let Some(reason) = verification_failure(&self.p, e) {
                        rejections.push((o.id, RejectionCause::Verification, reason));
                    }
                }
                Status::Rejected { cause, since, .. } => {
                    if seen && !contradicted && clear {
                        since.sight(pose, s, clear);
                    } else if !seen || contradicted {
                        *since = Evidence::default();
                    }
                    if *cause == RejectionCause::Verification && since.clear_views >= REOPEN_VIEWS {
                        track.evidence = *since;
                        track.status = Status::Open;
                    }
                }
            }
        }
        for (id, cause, reason) in rejections {
            self.reject(id, cause, reason);
        }
    }

    /// Whether the policy believes candidate `id` on its evidence.
    fn believed(&self, obj: &GoalObject) -> bool {
        let Some(Track {
            evidence: e,
            status: Status::Open,
        }) = self.tracks.get(&obj.id)
        else {
            return false;
        };
        match self.p.policy {
            Policy::Sgnav => {
                (e.views >= self.p.min_views && e.credibility >= self.p.credibility_threshold)
                    || clearly_seen(e)
            }
            _ => e.sightings >= self.p.goal_min_observations && e.misses_in_row == 0,
        }
    }

    fn reject(&mut self, id: u32, cause: RejectionCause, reason: String) {
        self.reject_with_path(id, cause, reason, None);
    }

    fn reject_with_path(
        &mut self,
        id: u32,
        cause: RejectionCause,
        reason: String,
        best_path_m: Option<f32>,
    ) {
        let track = self.tracks.entry(id).or_insert(Track {
            evidence: Evidence::default(),
            status: Status::Open,
        });
        if track.status == Status::Open {
            track.status = Status::Rejected {
                cause,
                since: Evidence::default(),
                best_path_m,
            };
            if let Some(o) = self.candidates.iter().find(|o| o.id == id) {
                self.rejected_this_frame.push(GoalRejection {
                    node_id: o.node_id.clone(),
                    label: o.label.clone(),
                    position: [f64::from(o.centroid_m[0]), f64::from(o.centroid_m[1])],
                    reason,
                    cause,
                });
            }
        }
        if matches!(self.state, State::Pursuing { id: p, .. } if p == id) {
            self.state = State::Searching;
        }
    }

    /// The pursuit state for `id`, fresh when another candidate was pursued.
    fn pursue(&mut self, id: u32) -> &mut State {
        if !matches!(self.state, State::Pursuing { id: p, .. } if p == id) {
            self.state = State::Pursuing {
                id,
                approach: None,
                waited_close: None,
            };
        }
        &mut self.state
    }

    /// Decides about `obj` (the best candidate) where the agent stands (`reach`, measured by
    /// the navigator). The evidence must already include frame `step`
    /// ([`GoalTracker::observe`]).
    pub fn assess(&mut self, obj: &GoalObject, reach: Reach, step: u64) -> Assessment {
        if self.is_rejected(obj.id) {
            return Assessment::GiveUp;
        }
        let distance_m = reach.distance_m;
        let sgnav = self.p.policy == Policy::Sgnav;
        let believed = self.believed(obj);
        self.reperceived_this_frame |= sgnav && !believed;
        let stop_reason = self.stop_reason(obj, distance_m);
        let min_obs = self.p.goal_min_observations;
        // Re-perception keeps looking longer (its evidence needs several views), but not
        // forever: a candidate that stops showing up while the agent stands by it is given
        // up whatever the policy.
        let verify_steps = if sgnav {
            2 * VERIFY_STEPS
        } else {
            VERIFY_STEPS
        };
        let State::Pursuing {
            approach,
            waited_close,
            ..
        } = self.pursue(obj.id)
        else {
            return Assessment::GiveUp;
        };
        // A believed candidate is driven up to the stand-off; an unbelieved one is looked at
        // again from wherever it is in sight within the stop distance.
        let stand_here = match reach.range {
            Range::AtGoal => true,
            Range::Close => !believed,
            Range::Far => false,
        };
        if stand_here {
            if believed {
                return Assessment::Stop {
                    reason: stop_reason,
                };
            }
            let waited = match *waited_close {
                Some(_) if obj.seen_as_goal_at(step) => 0,
                Some(n) => n + 1,
                None => 0,
            };
            *waited_close = Some(waited);
            if waited >= verify_steps {
                self.reject(
                    obj.id,
                    RejectionCause::Verification,
                    format!("not seen again in {verify_steps} steps at {distance_m:.2} m"),
                );
                return Assessment::GiveUp;
            }
            let summary = if sgnav {
                format!("re-perceiving {}: accumulating credibility", obj.label)
            } else {
                format!("re-observing {} ({min_obs} sightings needed)", obj.label)
            };
            return Assessment::Verify { summary };
        }
        let w = approach.unwrap_or(Watchdog {
            best_m: None,
            since: 0,
        });
        let w = match (reach.progress_m, w.best_m) {
            (Some(p), Some(best)) if p < best - APPROACH_PROGRESS_M => Watchdog {
                best_m: Some(p),
                since: 0,
            },
            (Some(p), None) => Watchdog {
                best_m: Some(p),
                since: 0,
            },
            (Some(_), Some(_)) => Watchdog {
                best_m: w.best_m,
                since: w.since + 1,
            },
            // No way near it is known yet: the agent explores, and only an agent already in
            // sight of it within the stop distance is waiting on the approach.
            (None, _) if reach.range == Range::Close => Watchdog {
                best_m: w.best_m,
                since: w.since + 1,
            },
            (None, _) => w,
        };
        *approach = Some(w);
        if reach.range == Range::Close && w.since > CLOSE_PATIENCE_STEPS {
            // Believed, in sight within the stop distance, and the stand-off will not come
            // nearer: this is as close as the agent gets, and close enough.
            return Assessment::Stop {
                reason: format!("{stop_reason} (no nearer spot reached)"),
            };
        }
        if w.since > APPROACH_PATIENCE_STEPS && believed && reach.within_stop {
            // The way to a spot that sees it is blocked, and it is as near by the straight
            // line as the old rule asked: better a stop here than a real goal given up.
            return Assessment::Stop {
                reason: format!("{stop_reason} (no spot in sight of it reached)"),
            };
        }
        if w.since > APPROACH_PATIENCE_STEPS {
            self.reject_with_path(
                obj.id,
                RejectionCause::Unreachable,
                format!("no progress toward it for {APPROACH_PATIENCE_STEPS} steps"),
                w.best_m,
            );
            return Assessment::GiveUp;
        }
        Assessment::Approach
    }

    fn stop_reason(&self, obj: &GoalObject, distance_m: f32) -> String {
        let e = self
            .tracks
            .get(&obj.id)
            .map(|t| t.evidence)
            .unwrap_or_default();
        match self.p.policy {
            Policy::Sgnav if e.credibility >= self.p.credibility_threshold => format!(
                "found {}: credibility reached {:.2} ({:.2} over {} views), {distance_m:.2} m away",
                obj.label, self.p.credibility_threshold, e.credibility, e.views
            ),
            Policy::Sgnav => format!(
                "found {}: seen clearly from {} views, {distance_m:.2} m away",
                obj.label, e.clear_views
            ),
            _ => format!(
                "found {}: seen in {} frames, {distance_m:.2} m away",
                obj.label, e.sightings
            ),
        }
    }

    /// The best candidate as the decision reports it, with its belief state: credibility
    /// and S_thres with the views for `sgnav`, sightings and the sightings needed otherwise.
    pub fn candidate_info(&self, xy: [f32; 2]) -> Option<GoalCandidate> {
        let o = self.best(xy)?;
        let e = self
            .tracks
            .get(&o.id)
            .map(|t| t.evidence)
            .unwrap_or_default();
        let (credibility, threshold, observations) = match self.p.policy {
            Policy::Sgnav => (
                f64::from(e.credibility),
                f64::from(self.p.credibility_threshold),
                e.views,
            ),
            _ => (
                f64::from(e.sightings),
                f64::from(self.p.goal_min_observations),
                e.sightings,
            ),
        };
        Some(GoalCandidate {
            node_id: o.node_id.clone(),
            label: o.label.clone(),
            credibility,
            threshold,
            observations,
            position: [f64::from(o.centroid_m[0]), f64::from(o.centroid_m[1])],
            distance_m: f64::from(o.footprint_distance_m(xy)),
        })
    }
}

/// Top-down gap between two candidates' footprints (0 when they overlap).
fn boxes_gap_m(a: &GoalObject, b: &GoalObject) -> f32 {
    let dx = (a.min_m[0] - b.max_m[0])
        .max(b.min_m[0] - a.max_m[0])
        .max(0.0);
    let dy = (a.min_m[1] - b.max_m[1])
        .max(b.min_m[1] - a.max_m[1])
        .max(0.0);
    (dx * dx + dy * dy).sqrt()
}

/// Seen clearly from enough views, with few misses: believed whatever the context.
fn clearly_seen(e: &Evidence) -> bool {
    e.clear_views >= CLEAR_VIEWS && e.clear_views >= 2 * e.misses
}

/// Why the evidence rejects a candidate now, if it does.
fn verification_failure(p: &GoalParams, e: &Evidence) -> Option<String> {
    match p.policy {
        Policy::Sgnav => {
            let believed = (e.views >= p.min_views && e.credibility >= p.credibility_threshold)
                || clearly_seen(e);
            if e.credibility <= -p.credibility_threshold {
                Some(format!(
                    "credibility fell to {:.2}: {} misses against {} sightings",
                    e.credibility, e.misses, e.sightings
                ))
            } else if !believed && e.frames >= p.max_verify_observations {
                Some(format!(
                    "credibility {:.2} below {:.2} ({} views) after {} observations",
                    e.credibility, p.credibility_threshold, e.views, e.frames
                ))
            } else {
                None
            }
        }
        _ if e.misses_in_row >= STALE_MISSES => Some(format!(
            "not detected in {STALE_MISSES} frames in a row where it should be visible"
        )),
        _ => None,
    }
}

#[cfg(test)]
mod tests;
