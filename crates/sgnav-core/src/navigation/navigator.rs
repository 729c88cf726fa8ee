//! The per-session navigator: map update, goal tracking and the decision for one frame.
//! It is synchronous and owned by exactly one actor, so it needs no locking.

use super::decision::{
    Action, Decision, Explanation, FrontierInfo, GoalCandidate, GoalRejection, Mode,
    SubgraphExplanation, Target, TargetKind, Timings,
};
use super::goal::{GoalObject, best_candidate};
use super::policy::Policy;
use crate::geom::{Intrinsics, wrap_angle_rad};
use crate::graph::{GraphConfig, OnlineGraph, SceneGraph};
use crate::mapping::{
    self, Cell, CellRect, ControllerParams, DepthView, DistanceField, FmmWorkspace, Frontier,
    GridGeometry, GridSpec, IntegrateParams, Integrator, OccupancyGrid, StuckDetector, StuckParams,
    TraversableMask,
};
use crate::perception::{Frame, LiftParams};
use crate::reasoning::Reasoner;
use crate::reasoning::sgnav::{CotCache, SubgraphScore, context_support, frontier_score, nearest};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;
use std::time::Instant;

/// Everything a navigator needs, resolved from the session spec and the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct NavParams {
    pub goal_label: String,
    pub policy: Policy,
    pub seed: u64,
    pub max_steps: u32,
    pub success_distance_m: f32,
    pub camera: Intrinsics,
    pub agent_radius_m: f32,
    pub camera_height_m: f32,
    pub forward_step_m: f32,
    pub turn_rad: f32,
    pub grid: GridSpec,
    pub integrate: IntegrateParams,
    pub lift: LiftParams,
    pub min_frontier_cells: usize,
    pub min_frontier_distance_m: f32,
    pub look_around: bool,
    pub lookahead_m: f32,
    pub heading_tolerance_rad: f32,
    pub collision_threshold_m: f32,
    pub goal_min_observations: u32,
    pub goal_min_score: f32,
    /// Re-perception: credibility needed (S_thres) within this many observations (N_max).
    pub credibility_threshold: f32,
    pub max_verify_observations: u32,
    pub graph: GraphConfig,
}

/// A rendered top-down map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapImage {
    pub png: Vec<u8>,
    /// World position of the image's lower-left corner.
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    pub cell_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct PlanarPose {
    xy_m: [f32; 2],
    yaw_rad: f32,
}

#[derive(Debug, Clone, PartialEq)]
struct FrontierTarget {
    point_m: [f32; 2],
    reason: String,
}

/// Forward steps without progress before the current target is given up.
const STUCK_STEPS_BEFORE_BLACKLIST: usize = 3;
/// A blacklisted target suppresses frontier cells this close to it.
const BLACKLIST_RADIUS_M: f32 = 0.5;
/// Reaching this close to a frontier target counts as arrival.
const TARGET_REACHED_M: f32 = 0.35;
/// Margin inside the success distance at which the agent stops, for pose noise.
const STOP_MARGIN_M: f32 = 0.15;
/// Steps spent at a candidate without a new sighting before it is rejected.
const VERIFY_STEPS: u32 = 6;
/// Steps an approach may go without getting closer before the candidate is rejected.
const APPROACH_PATIENCE_STEPS: u32 = 40;
/// While approaching a goal, the path end counts as reached only this close.
const APPROACH_ARRIVED_M: f32 = 0.08;
/// Obstacle disk stamped where a forward step was blocked.
const COLLISION_MARK_RADIUS_M: f32 = 0.08;

pub struct Navigator {
    p: NavParams,
    grid: Option<OccupancyGrid>,
    integrator: Integrator,
    fmm: FmmWorkspace,
    stuck: StuckDetector,
    step: u64,
    look_around_left: usize,
    last: Option<(PlanarPose, mapping::Action)>,
    target: Option<FrontierTarget>,
    blacklist: Vec<[f32; 2]>,
    graph: OnlineGraph,
    reasoner: Arc<dyn Reasoner>,
    /// The goal as the graph labels objects (synonyms folded).
    goal_canonical: String,
    /// Goal-labelled objects this frame, from the graph.
    candidates: Vec<GoalObject>,
    /// Candidates given up, with why.
    rejected: Vec<(u32, String)>,
    /// Candidates given up at the frame being decided, for its decision.
    rejected_this_frame: Vec<GoalRejection>,
    cot: CotCache,
    scores: Vec<SubgraphScore>,
    scores_version: Option<u64>,
    /// Re-perception of a candidate: (object id, observations so far, credibility sum).
    reperception: Option<(u32, u32, f32)>,
    /// Candidates whose credibility reached the threshold.
    believed: Vec<u32>,
    trajectory: Vec<[f32; 2]>,
    frontiers: Vec<[f32; 2]>,
    rng: ChaCha8Rng,
    done: Option<String>,
    /// Candidate being verified: (object id, steps spent without a new sighting).
    verify: Option<(u32, u32)>,
    /// Approach progress: (object id, best distance so far, steps since it improved).
    approach: Option<(u32, f32, u32)>,
    /// Relation batches whose answers are not all in yet.
    waiting_batches: Vec<crate::graph::RelationBatch>,
    /// Room-type questions whose answer is provisional so far.
    waiting_rooms: Vec<crate::graph::RoomQuestion>,
    uncached_protocol_requests: u64,
    /// The frame being decided registered new objects (the paper sends an edge prompt).
    new_objects_this_frame: bool,
    /// The frame being decided accumulated re-perception credibility from subgraph scores.
    reperceived_this_frame: bool,
}

/// A frame after [`Navigator::ingest`], waiting for its decision.
#[derive(Debug)]
pub struct Ingested {
    seq: u64,
    pose: PlanarPose,
    map_ok: Result<(), String>,
    map_ms: f64,
    graph_ms: f64,
    /// Time spent landing reasoner answers and waiting for them, set by the caller.
    pub reason_ms: f64,
}

impl Navigator {
    /// Fails only on a broken built-in graph configuration.
    pub fn new(p: NavParams, reasoner: Arc<dyn Reasoner>) -> Result<Self, String> {
        let look_around_left = if p.look_around {
            mapping::look_around_actions(p.turn_rad)
        } else {
            0
        };
        let stuck = StuckDetector::new(StuckParams {
            min_forward_progress_m: p.collision_threshold_m,
            forward_step_m: p.forward_step_m,
        });
        let mut graph_cfg = p.graph.clone();
        graph_cfg.objects.lift = p.lift;
        let graph = OnlineGraph::new(graph_cfg).map_err(|e| e.to_string())?;
        let goal_canonical = graph.canonical_label(&p.goal_label);
        Ok(Self {
            rng: ChaCha8Rng::seed_from_u64(p.seed),
            p,
            grid: None,
            integrator: Integrator::new(),
            fmm: FmmWorkspace::new(),
            stuck,
            step: 0,
            look_around_left,
            last: None,
            target: None,
            blacklist: Vec::new(),
            graph,
            reasoner,
            goal_canonical,
            candidates: Vec::new(),
            rejected: Vec::new(),
            rejected_this_frame: Vec::new(),
            cot: CotCache::default(),
            scores: Vec::new(),
            scores_version: None,
            reperception: None,
            believed: Vec::new(),
            trajectory: Vec::new(),
            frontiers: Vec::new(),
            done: None,
            verify: None,
            approach: None,
            waiting_batches: Vec::new(),
            waiting_rooms: Vec::new(),
            uncached_protocol_requests: 0,
            new_objects_this_frame: false,
            reperceived_this_frame: false,
        })
    }

    pub fn graph_version(&self) -> u64 {
        self.graph.version()
    }

    pub fn graph_size(&self) -> (usize, usize) {
        let s = self.graph.stats();
        (s.nodes, s.edges)
    }

    /// Chains of thought run and answered from the cache, for metrics.
    pub fn reasoning_counts(&self) -> (u64, u64) {
        (self.cot.chains_run, self.cot.cache_hits)
    }

    fn uses_scene_graph(&self) -> bool {
        matches!(self.p.policy, Policy::Sgnav | Policy::SgnavNoRp)
    }

    pub fn steps(&self) -> u64 {
        self.step
    }

    fn controller(&self) -> ControllerParams {
        ControllerParams {
            forward_step_m: self.p.forward_step_m,
            turn_rad: self.p.turn_rad,
            lookahead_m: self.p.lookahead_m,
            heading_tolerance_rad: self.p.heading_tolerance_rad,
            goal_radius_m: (self.p.forward_step_m * 0.8).min(TARGET_REACHED_M),
        }
    }

    /// Processes one validated frame and decides the next action, with whatever the
    /// reasoner knows now (the embedded reasoner always knows everything at once).
    pub fn step(&mut self, frame: &Frame) -> Decision {
        let ingested = self.ingest(frame);
        self.reason();
        self.conclude(ingested)
    }

    /// Phase 1 of a frame: map and scene-graph fusion. Relation questions it raises are
    /// queued for [`Navigator::reason`].
    pub fn ingest(&mut self, frame: &Frame) -> Ingested {
        self.step += 1;
        let pos = frame.pose.position();
        let pose = PlanarPose {
            xy_m: [pos.x, pos.y],
            yaw_rad: frame.pose.yaw_rad(),
        };
        let map_started = Instant::now();
        let map_ok = self.update_map(frame, pose);
        let map_ms = map_started.elapsed().as_secs_f64() * 1000.0;
        let graph_started = Instant::now();
        if map_ok.is_ok() {
            self.update_graph(frame);
        }
        let graph_ms = graph_started.elapsed().as_secs_f64() * 1000.0;
        Ingested {
            seq: frame.seq,
            pose,
            map_ok,
            map_ms,
            graph_ms,
            reason_ms: 0.0,
        }
    }

    /// Phase 2, repeatable: lands the reasoner's answers (relation batches, room types,
    /// chains of thought) and re-scores what changed or was provisional. A session backed
    /// by an LLM calls it again each time answers arrive, until its deadline.
    pub fn reason(&mut self) {
        let reasoner = self.reasoner.clone();
        let fresh = self.graph.take_pending_relation_requests();
        self.new_objects_this_frame |= !fresh.is_empty();
        self.waiting_batches.extend(fresh);
        let mut still_waiting = Vec::new();
        for b in std::mem::take(&mut self.waiting_batches) {
            let judged = reasoner.relations_judged(&b.request.pairs);
            if judged.settled {
                self.graph.set_relation_provenance(judged.provenance);
                // An unknown id means the batch was already applied or abandoned.
                let _ = self.graph.apply_relations(b.id, judged.value);
            } else {
                still_waiting.push(b);
            }
        }
        self.waiting_batches = still_waiting;
        let fresh_rooms = self.graph.take_room_questions();
        self.waiting_rooms.extend(fresh_rooms);
        let mut rooms_waiting = Vec::new();
        for q in std::mem::take(&mut self.waiting_rooms) {
            if !self.graph.room_question_open(&q) {
                continue;
            }
            let judged = reasoner.room_type_judged(&q.labels);
            self.graph
                .apply_room_answer(&q, judged.value, judged.settled);
            if !judged.settled {
                rooms_waiting.push(q);
            }
        }
        self.waiting_rooms = rooms_waiting;
        self.refresh_candidates();
        if self.uses_scene_graph()
            && (self.scores_version != Some(self.graph.version()) || self.cot.has_provisional())
        {
            self.scores_version = Some(self.graph.version());
            let subgraphs = self.graph.subgraphs();
            self.scores = self
                .cot
                .score(reasoner.as_ref(), &subgraphs, &self.goal_canonical);
        }
    }

    /// Phase 3: the decision, from the map, the graph and the scores as they stand.
    pub fn conclude(&mut self, ingested: Ingested) -> Decision {
        let plan_started = Instant::now();
        let map_ok = ingested.map_ok.is_ok();
        let mut decision = match ingested.map_ok {
            Ok(()) => self.decide(ingested.pose),
            Err(reason) => self.finish(reason),
        };
        if self.uses_scene_graph() && map_ok {
            // The paper's protocol, uncached: one batched edge prompt on a frame with new
            // objects, and the four chain-of-thought prompts for every subgraph on a frame
            // whose decision rests on subgraph scores (choosing a frontier, or accumulating
            // re-perception credibility). No room prompts; look-around, approach and done
            // frames ask nothing.
            let cot_frame = decision.mode == Mode::Explore || self.reperceived_this_frame;
            self.uncached_protocol_requests += u64::from(self.new_objects_this_frame);
            if cot_frame {
                self.uncached_protocol_requests += 4 * self.scores.len() as u64;
            }
        }
        self.new_objects_this_frame = false;
        self.reperceived_this_frame = false;
        decision.goal_rejections = std::mem::take(&mut self.rejected_this_frame);
        decision.seq = ingested.seq;
        decision.step = self.step;
        decision.timings_ms = Timings {
            decode: 0.0,
            map: ingested.map_ms,
            graph: ingested.graph_ms,
            reason: ingested.reason_ms,
            plan: plan_started.elapsed().as_secs_f64() * 1000.0,
            total: 0.0,
        };
        self.last = Some((ingested.pose, decision.action_as_mapping()));
        self.trajectory.push(ingested.pose.xy_m);
        decision
    }

    /// Scores the last decision used that were provisional (the embedded reasoner standing
    /// in for an LLM answer not back yet).
    pub fn provisional_scores_in_use(&self) -> u64 {
        self.scores.iter().filter(|s| !s.settled).count() as u64
    }

    /// Requests the paper's protocol would have sent so far without any cache: one batched
    /// edge prompt per frame that registered new objects, plus four chain-of-thought prompts
    /// per subgraph on every frame whose decision used subgraph scores (explore frames, and
    /// re-perception frames under `sgnav`). Only the scene-graph policies count.
    pub fn uncached_protocol_requests(&self) -> u64 {
        self.uncached_protocol_requests
    }

    fn update_map(&mut self, frame: &Frame, pose: PlanarPose) -> Result<(), String> {
        if self.grid.is_none() {
            let grid = OccupancyGrid::with_inflation(self.p.grid, pose.xy_m, self.p.agent_radius_m)
                .map_err(|e| format!("cannot create the map: {e}"))?;
            self.grid = Some(grid);
        }
        let Some(grid) = self.grid.as_mut() else {
            return Err("map unavailable".to_string());
        };
        if grid.world_to_cell(pose.xy_m).is_none() {
            return Err(format!(
                "the agent at ({:.2}, {:.2}) left the {:.0} m map; open a new session",
                pose.xy_m[0],
                pose.xy_m[1],
                grid.spec().size_cells as f32 * grid.cell_m()
            ));
        }
        if let Some((before, action)) = self.last {
            let report = self.stuck.update(
                mapping::controller::PlanarPose {
                    xy_m: before.xy_m,
                    yaw_rad: before.yaw_rad,
                },
                action,
                mapping::controller::PlanarPose {
                    xy_m: pose.xy_m,
                    yaw_rad: pose.yaw_rad,
                },
            );
            if let Some(p) = report.collision_point_m {
                stamp_obstacle(grid, p, COLLISION_MARK_RADIUS_M);
            }
            if report.no_progress_steps >= STUCK_STEPS_BEFORE_BLACKLIST {
                if let Some(t) = self.target.take() {
                    self.blacklist.push(t.point_m);
                }
                self.stuck.reset();
            }
        }
        let view = DepthView {
            intrinsics: self.p.camera,
            pose: frame.pose,
            depth_m: &frame.depth.depth_m,
            floor_z_m: frame.pose.position().z - self.p.camera_height_m,
        };
        self.integrator
            .integrate(grid, &view, &self.p.integrate)
            .map_err(|e| format!("depth integration failed: {e}"))?;
        grid.force_free_disk(pose.xy_m, self.p.agent_radius_m);
        Ok(())
    }

    /// Fuses the frame into the scene graph.
    fn update_graph(&mut self, frame: &Frame) {
        let Some(grid) = self.grid.as_ref() else {
            return;
        };
        self.graph.update(frame, &self.p.camera, grid, self.step);
    }

    /// Goal-labelled objects this frame, from the graph.
    fn refresh_candidates(&mut self) {
        let goal = &self.goal_canonical;
        let min_score = self.p.goal_min_score;
        let confirmed = self.graph.objects();
        let unconfirmed = self.graph.unconfirmed_objects();
        self.candidates = confirmed
            .iter()
            .map(|o| (o, true))
            .chain(unconfirmed.iter().map(|o| (o, false)))
            .filter(|(o, _)| &o.label == goal && o.confidence >= min_score)
            .map(|(o, c)| GoalObject::from_view(o, c))
            .collect();
    }

    fn finish(&mut self, reason: String) -> Decision {
        self.done = Some(reason.clone());
        self.decision(
            Action::Stop,
            Mode::Done,
            Target::none(reason.clone()),
            Vec::new(),
            reason,
        )
    }

    fn decision(
        &self,
        action: Action,
        mode: Mode,
        target: Target,
        path: Vec<[f32; 2]>,
        summary: String,
    ) -> Decision {
        let waypoint = path
            .get(1)
            .or(path.first())
            .map(|p| [f64::from(p[0]), f64::from(p[1])]);
        Decision {
            seq: 0,
            step: 0,
            action,
            waypoint,
            path: path
                .iter()
                .map(|p| [f64::from(p[0]), f64::from(p[1])])
                .collect(),
            mode,
            target,
            explanation: Explanation {
                summary,
                subgraphs: Vec::new(),
            },
            goal_candidate: None,
            goal_rejections: Vec::new(),
            frontiers: Vec::new(),
            timings_ms: Timings::default(),
        }
    }

    fn decide(&mut self, pose: PlanarPose) -> Decision {
        if let Some(reason) = &self.done {
            let reason = reason.clone();
            return self.with_candidate(
                self.decision(
                    Action::Stop,
                    Mode::Done,
                    Target::none(reason.clone()),
                    Vec::new(),
                    reason,
                ),
                pose,
            );
        }
        if self.step > u64::from(self.p.max_steps) {
            let d = self.finish(format!(
                "step budget of {} exhausted; goal not found",
                self.p.max_steps
            ));
            return self.with_candidate(d, pose);
        }
        let has_candidate = self.best(pose.xy_m).is_some();
        if self.look_around_left > 0 && !has_candidate {
            self.look_around_left -= 1;
            let d = self.decision(
                Action::TurnLeft,
                Mode::LookAround,
                Target::none("initial 360° look-around"),
                Vec::new(),
                format!(
                    "looking around before exploring ({} turns left)",
                    self.look_around_left
                ),
            );
            return d;
        }
        self.look_around_left = 0;
        let d = if has_candidate {
            self.approach_goal(pose)
        } else {
            None
        };
        let d = match d {
            Some(d) => d,
            None => self.explore(pose),
        };
        self.with_candidate(d, pose)
    }

    fn rejected_ids(&self) -> Vec<u32> {
        self.rejected.iter().map(|(id, _)| *id).collect()
    }

    fn best(&self, xy: [f32; 2]) -> Option<&GoalObject> {
        best_candidate(&self.candidates, &self.rejected_ids(), xy)
    }

    fn reject(&mut self, id: u32, reason: String) {
        if !self.rejected.iter().any(|(r, _)| *r == id) {
            if let Some(o) = self.candidates.iter().find(|o| o.id == id) {
                self.rejected_this_frame.push(GoalRejection {
                    node_id: o.node_id.clone(),
                    label: o.label.clone(),
                    position: [f64::from(o.centroid_m[0]), f64::from(o.centroid_m[1])],
                    reason: reason.clone(),
                });
            }
            self.rejected.push((id, reason));
        }
        if self.reperception.is_some_and(|(r, _, _)| r == id) {
            self.reperception = None;
        }
    }

    fn with_candidate(&self, mut d: Decision, pose: PlanarPose) -> Decision {
        if let Some(o) = self.best(pose.xy_m) {
            let (credibility, threshold, observations) = match self.p.policy {
                Policy::Sgnav => {
                    let (n, c) = match self.reperception {
                        Some((id, n, c)) if id == o.id => (n, c),
                        _ if self.believed.contains(&o.id) => (0, self.p.credibility_threshold),
                        _ => (0, 0.0),
                    };
                    (f64::from(c), f64::from(self.p.credibility_threshold), n)
                }
                _ => (
                    f64::from(o.observations),
                    f64::from(self.p.goal_min_observations),
                    o.observations,
                ),
            };
            d.goal_candidate = Some(GoalCandidate {
                node_id: o.node_id.clone(),
                label: o.label.clone(),
                credibility,
                threshold,
                observations,
                position: [f64::from(o.centroid_m[0]), f64::from(o.centroid_m[1])],
                distance_m: f64::from(o.footprint_distance_m(pose.xy_m)),
            });
        }
        d
    }

    /// Re-perception (policy `sgnav`): every frame spent on a candidate is one observation;
    /// a frame that sees it adds S_k = C_k · Σ_j P_sub_j / D_j. `Some(true)` once the sum
    /// reaches S_thres, `None` when N_max observations did not get there (rejected).
    fn reperceive(&mut self, obj: &GoalObject) -> Option<bool> {
        if self.believed.contains(&obj.id) {
            return Some(true);
        }
        let (n, credibility) = match self.reperception {
            Some((id, n, c)) if id == obj.id => (n, c),
            _ => (0, 0.0),
        };
        let n = n + 1;
        self.reperceived_this_frame = true;
        let seen_now = obj.last_step == self.step;
        let s_k = if seen_now {
            obj.confidence
                * context_support(
                    &self.scores,
                    [obj.centroid_m[0], obj.centroid_m[1]],
                    &obj.node_id,
                )
        } else {
            0.0
        };
        let credibility = credibility + s_k;
        if credibility >= self.p.credibility_threshold {
            self.believed.push(obj.id);
            self.reperception = None;
            return Some(true);
        }
        if n >= self.p.max_verify_observations {
            self.reject(
                obj.id,
                format!(
                    "credibility {credibility:.2} below {:.2} after {n} observations",
                    self.p.credibility_threshold
                ),
            );
            return None;
        }
        self.reperception = Some((obj.id, n, credibility));
        Some(false)
    }

    /// `None` when the candidate was just given up and the agent should explore instead.
    fn approach_goal(&mut self, pose: PlanarPose) -> Option<Decision> {
        let obj = self.best(pose.xy_m)?.clone();
        let dist_m = obj.footprint_distance_m(pose.xy_m);
        let stop_m =
            (self.p.success_distance_m - STOP_MARGIN_M).max(self.p.success_distance_m * 0.5);
        let (confirmed, verifying) = if self.p.policy == Policy::Sgnav {
            match self.reperceive(&obj) {
                Some(believed) => (believed, !believed),
                // Given up: explore on.
                None => return None,
            }
        } else {
            (obj.observations >= self.p.goal_min_observations, false)
        };
        let target = Target {
            kind: TargetKind::Object,
            frontier_id: None,
            node_id: Some(obj.node_id.clone()),
            position: Some([f64::from(obj.centroid_m[0]), f64::from(obj.centroid_m[1])]),
            distance_m: Some(f64::from(dist_m)),
            score: Some(f64::from(obj.confidence)),
            reason: format!("{} seen {} times", obj.label, obj.observations),
        };
        if dist_m <= stop_m {
            if confirmed {
                let reason = if self.p.policy == Policy::Sgnav {
                    format!(
                        "found {}: credibility reached {:.2} (scene context), {:.2} m away",
                        obj.label, self.p.credibility_threshold, dist_m
                    )
                } else {
                    format!(
                        "found {}: seen in {} frames, {:.2} m away",
                        obj.label, obj.observations, dist_m
                    )
                };
                self.done = Some(reason.clone());
                return Some(self.decision(Action::Stop, Mode::Done, target, Vec::new(), reason));
            }
            // Close but not yet believed: face it and look again.
            let seen_at = obj.last_step;
            let waited = match self.verify {
                Some((id, _)) if id == obj.id && seen_at == self.step => 0,
                Some((id, n)) if id == obj.id => n + 1,
                _ => 0,
            };
            self.verify = Some((obj.id, waited));
            if waited >= VERIFY_STEPS && !verifying {
                self.reject(
                    obj.id,
                    format!("not seen again in {VERIFY_STEPS} steps at {:.2} m", dist_m),
                );
                self.verify = None;
                return None;
            }
            let bearing =
                (obj.centroid_m[1] - pose.xy_m[1]).atan2(obj.centroid_m[0] - pose.xy_m[0]);
            let err = wrap_angle_rad(bearing - pose.yaw_rad);
            let action = if err > 0.0 {
                Action::TurnLeft
            } else {
                Action::TurnRight
            };
            return Some(self.decision(
                action,
                Mode::Verify,
                target,
                Vec::new(),
                if verifying {
                    format!("re-perceiving {}: accumulating credibility", obj.label)
                } else {
                    format!(
                        "re-observing {} ({} of {} sightings needed)",
                        obj.label, obj.observations, self.p.goal_min_observations
                    )
                },
            ));
        }
        // Approach progress watchdog.
        let (best, since) = match self.approach {
            Some((id, best, since)) if id == obj.id => {
                if dist_m < best - 0.05 {
                    (dist_m, 0)
                } else {
                    (best, since + 1)
                }
            }
            _ => (dist_m, 0),
        };
        self.approach = Some((obj.id, best, since));
        if since > APPROACH_PATIENCE_STEPS {
            self.reject(
                obj.id,
                format!("no progress toward it for {APPROACH_PATIENCE_STEPS} steps"),
            );
            self.approach = None;
            return None;
        }
        let grid = self.grid.as_ref()?;
        let geometry = grid.geometry();
        let source = grid.world_to_cell(pose.xy_m)?;
        let mask = PlanningMask::new(grid, source, self.p.agent_radius_m);
        let field = self.fmm.compute(&mask, source, None).ok()?;
        // The reachable cell within stop distance of the footprint that is nearest by path;
        // failing that, the reachable cell nearest the footprint.
        let reach = stop_m * 0.9;
        let margin = (reach / geometry.cell_m).ceil() as usize + 1;
        let lo = geometry.world_to_cell_f([obj.min_m[0], obj.min_m[1]]);
        let hi = geometry.world_to_cell_f([obj.max_m[0], obj.max_m[1]]);
        let rect = clamp_rect(lo, hi, margin, &geometry);
        let mut best_in: Option<((usize, usize), f32)> = None;
        let mut best_near: Option<((usize, usize), f32, f32)> = None;
        for iy in rect.y0..rect.y1 {
            for ix in rect.x0..rect.x1 {
                let Some(g) = field.distance_m(ix, iy) else {
                    continue;
                };
                let c = geometry.cell_center_m(ix, iy);
                let d = obj.footprint_distance_m(c);
                if d <= reach {
                    if best_in.is_none_or(|(_, bg)| g < bg) {
                        best_in = Some(((ix, iy), g));
                    }
                } else if best_near
                    .is_none_or(|(_, bd, bg)| d < bd - 1e-3 || ((d - bd).abs() <= 1e-3 && g < bg))
                {
                    best_near = Some(((ix, iy), d, g));
                }
            }
        }
        let goal_cell = best_in.map(|(c, _)| c).or(best_near.map(|(c, _, _)| c));
        let Some(goal_cell) = goal_cell else {
            // Nothing known near it is reachable yet: explore, which also reveals the way.
            return None;
        };
        let path = mapping::plan_path(field, goal_cell, mapping::DEFAULT_WAYPOINT_SPACING_M)?;
        // The stop test above decides arrival here; the path end only says where to go.
        let action = self.follow(pose, &path, Some(obj.centroid_m), APPROACH_ARRIVED_M);
        let summary = format!(
            "approaching {} ({} sightings, {:.1} m away)",
            obj.label, obj.observations, dist_m
        );
        Some(self.decision(action, Mode::Approach, target, path, summary))
    }

    fn explore(&mut self, pose: PlanarPose) -> Decision {
        let Some(grid) = self.grid.as_ref() else {
            return self.finish("no map".to_string());
        };
        let Some(source) = grid.world_to_cell(pose.xy_m) else {
            return self.finish("the agent left the map".to_string());
        };
        let frontiers = mapping::find_frontiers(grid, self.p.min_frontier_cells);
        self.frontiers = frontiers.iter().map(|f| f.centroid_m).collect();
        let mask = PlanningMask::new(grid, source, self.p.agent_radius_m);
        let geometry = grid.geometry();
        let field = match self.fmm.compute(&mask, source, None) {
            Ok(f) => f,
            Err(e) => return self.finish(format!("planner failed: {e}")),
        };
        let candidates = reachable_frontiers(&frontiers, field, &self.blacklist, &geometry);
        if candidates.is_empty() {
            let area = grid.explored_area_m2();
            let reason = format!(
                "no reachable frontier left after exploring {area:.1} m²; {} not found",
                self.p.goal_label
            );
            self.done = Some(reason.clone());
            return self.decision(
                Action::Stop,
                Mode::Done,
                Target::none(reason.clone()),
                Vec::new(),
                reason,
            );
        }
        // Keep the current target while it is still a frontier and not reached.
        let kept = self.target.as_ref().and_then(|t| {
            candidates
                .iter()
                .filter(|c| {
                    dist(c.cell_m, t.point_m) <= 0.5 || dist(c.centroid_m, t.point_m) <= 0.5
                })
                .min_by(|a, b| dist(a.cell_m, t.point_m).total_cmp(&dist(b.cell_m, t.point_m)))
                .filter(|c| dist(c.cell_m, pose.xy_m) > TARGET_REACHED_M)
                .cloned()
        });
        let (chosen, reason) = match kept {
            Some(c) => {
                let reason = reason_for(self.p.policy, &c, &self.scores);
                (c, reason)
            }
            None => {
                let far: Vec<&Candidate> = candidates
                    .iter()
                    .filter(|c| c.distance_m >= self.p.min_frontier_distance_m)
                    .collect();
                let pool: Vec<&Candidate> = if far.is_empty() {
                    candidates.iter().collect()
                } else {
                    far
                };
                let scene_graph = matches!(self.p.policy, Policy::Sgnav | Policy::SgnavNoRp)
                    && !self.scores.is_empty();
                let pick = match self.p.policy {
                    Policy::RandomFrontier => {
                        let i = self.rng.gen_range(0..pool.len());
                        pool.get(i).copied()
                    }
                    // P_fro = Σ P_sub / D; ties (and an empty graph) fall back to distance.
                    _ if scene_graph => pool.iter().copied().max_by(|a, b| {
                        frontier_score(&self.scores, a.cell_m)
                            .total_cmp(&frontier_score(&self.scores, b.cell_m))
                            .then(b.distance_m.total_cmp(&a.distance_m))
                    }),
                    _ => pool
                        .iter()
                        .copied()
                        .min_by(|a, b| a.distance_m.total_cmp(&b.distance_m)),
                };
                let Some(pick) = pick.cloned() else {
                    return self.finish("no frontier could be chosen".to_string());
                };
                let reason = reason_for(self.p.policy, &pick, &self.scores);
                (pick, reason)
            }
        };
        self.target = Some(FrontierTarget {
            point_m: chosen.cell_m,
            reason: reason.clone(),
        });
        let Some(path) =
            mapping::plan_path(field, chosen.cell, mapping::DEFAULT_WAYPOINT_SPACING_M)
        else {
            self.blacklist.push(chosen.cell_m);
            self.target = None;
            let t = Target::none("no path to the chosen frontier; it was blacklisted");
            return self.decision(
                Action::TurnLeft,
                Mode::Explore,
                t,
                Vec::new(),
                "replanning".to_string(),
            );
        };
        let action = self.follow(pose, &path, None, self.controller().goal_radius_m);
        let scene_graph = self.uses_scene_graph() && !self.scores.is_empty();
        let score = if scene_graph {
            f64::from(frontier_score(&self.scores, chosen.cell_m))
        } else {
            1.0 / f64::from(chosen.distance_m.max(0.05))
        };
        let target = Target {
            kind: TargetKind::Frontier,
            frontier_id: Some(chosen.id),
            node_id: None,
            position: Some([f64::from(chosen.cell_m[0]), f64::from(chosen.cell_m[1])]),
            distance_m: Some(f64::from(chosen.distance_m)),
            score: Some(score),
            reason: reason.clone(),
        };
        let mut d = self.decision(action, Mode::Explore, target, path, reason);
        d.frontiers = candidates
            .iter()
            .map(|c| FrontierInfo {
                id: c.id,
                position: [f64::from(c.cell_m[0]), f64::from(c.cell_m[1])],
                distance_m: f64::from(c.distance_m),
                score: if scene_graph {
                    f64::from(frontier_score(&self.scores, c.cell_m))
                } else {
                    1.0 / f64::from(c.distance_m.max(0.05))
                },
            })
            .collect();
        if scene_graph {
            // The paper's explanation: the three subgraphs nearest the chosen frontier.
            let near = nearest(&self.scores, chosen.cell_m, 3);
            d.explanation.subgraphs = near
                .iter()
                .map(|s| SubgraphExplanation {
                    center: s.center_label.clone(),
                    nodes: s.nodes.clone(),
                    edges: s.edges.clone(),
                    distance_m: f64::from(s.distance_m),
                    reason: s.reason.clone(),
                    provenance: s.provenance.as_str().to_string(),
                })
                .collect();
            if !near.is_empty() {
                d.explanation.summary = self.reasoner.explanation_summary(
                    &d.explanation.summary,
                    &self.goal_canonical,
                    &near,
                    &self.scores,
                );
            }
        }
        d
    }

    /// The next discrete action along `path`. Among the headings reachable by whole turns,
    /// the one closest to the path direction whose forward step is free is chosen; turning
    /// toward it, or stepping when already on it. Because the choice depends only on the
    /// position and the path, it cannot oscillate between a planner's heading and a
    /// blocked step. At the end of the path the agent turns to face `face` (or on the spot).
    fn follow(
        &self,
        pose: PlanarPose,
        path: &[[f32; 2]],
        face: Option<[f32; 3]>,
        arrived_m: f32,
    ) -> Action {
        let ctl = self.controller();
        let turn_toward = |xy: [f32; 2]| {
            let bearing = (xy[1] - pose.xy_m[1]).atan2(xy[0] - pose.xy_m[0]);
            if wrap_angle_rad(bearing - pose.yaw_rad) > 0.0 {
                Action::TurnLeft
            } else {
                Action::TurnRight
            }
        };
        let Some(&goal) = path.last() else {
            return Action::TurnLeft;
        };
        if dist(pose.xy_m, goal) < arrived_m {
            return match face {
                Some(c) => turn_toward([c[0], c[1]]),
                None => Action::TurnLeft,
            };
        }
        let aim = path
            .iter()
            .find(|p| dist(**p, pose.xy_m) >= ctl.lookahead_m)
            .copied()
            .unwrap_or(goal);
        let desired = (aim[1] - pose.xy_m[1]).atan2(aim[0] - pose.xy_m[0]);
        // Within tolerance of the path direction, keep going: with turns of 30° the best
        // heading can sit 15° off, and hesitating between two equal ones goes nowhere.
        if wrap_angle_rad(pose.yaw_rad - desired).abs() <= ctl.heading_tolerance_rad
            && !self.forward_blocked(pose.xy_m, pose.yaw_rad)
        {
            return Action::MoveForward;
        }
        let turns = (std::f32::consts::PI / ctl.turn_rad).floor() as i32;
        let mut best: Option<(i32, f32)> = None;
        for k in -turns..=turns {
            let heading = pose.yaw_rad + k as f32 * ctl.turn_rad;
            let err = wrap_angle_rad(heading - desired).abs();
            // Never step more than a right angle away from where the path goes.
            if err > std::f32::consts::FRAC_PI_2 + 1e-3 || self.forward_blocked(pose.xy_m, heading)
            {
                continue;
            }
            // Prefer fewer turns among near-equal headings, so the choice is stable.
            let cost = err + 1e-3 * k.unsigned_abs() as f32;
            if best.is_none_or(|(_, c)| cost < c) {
                best = Some((k, cost));
            }
        }
        match best {
            Some((0, _)) => Action::MoveForward,
            Some((k, _)) if k > 0 => Action::TurnLeft,
            Some(_) => Action::TurnRight,
            None => turn_toward(aim),
        }
    }

    /// Whether the agent's footprint (a disk of its radius) meets a mapped obstacle
    /// anywhere along one forward step at `yaw_rad`.
    fn forward_blocked(&self, xy_m: [f32; 2], yaw_rad: f32) -> bool {
        let Some(grid) = self.grid.as_ref() else {
            return true;
        };
        let cell_m = grid.cell_m();
        let radius_m = self.p.agent_radius_m + 0.5 * cell_m;
        let r_cells = (radius_m / cell_m).ceil() as i64;
        let (s, c) = yaw_rad.sin_cos();
        let samples = 3;
        for i in 1..=samples {
            let along = self.p.forward_step_m * i as f32 / samples as f32;
            let center = [xy_m[0] + c * along, xy_m[1] + s * along];
            let Some((cx, cy)) = grid.world_to_cell(center) else {
                return true;
            };
            for dy in -r_cells..=r_cells {
                for dx in -r_cells..=r_cells {
                    let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                    if x < 0 || y < 0 {
                        return true;
                    }
                    let cell_center = grid.cell_center_m(x as usize, y as usize);
                    // Distance from the disk centre to the nearest point of the cell.
                    let ex = ((cell_center[0] - center[0]).abs() - 0.5 * cell_m).max(0.0);
                    let ey = ((cell_center[1] - center[1]).abs() - 0.5 * cell_m).max(0.0);
                    if ex * ex + ey * ey > self.p.agent_radius_m * self.p.agent_radius_m {
                        continue;
                    }
                    match grid.get(x as usize, y as usize) {
                        Some(Cell::Obstacle) | None => return true,
                        _ => {}
                    }
                }
            }
        }
        false
    }

    pub fn graph(&self, session_id: &str) -> SceneGraph {
        self.graph.snapshot(session_id)
    }

    pub fn map_image(&self) -> MapImage {
        let rejected_ids = self.rejected_ids();
        let (rejected, active): (Vec<&GoalObject>, Vec<&GoalObject>) = self
            .candidates
            .iter()
            .partition(|o| rejected_ids.contains(&o.id));
        let rejected: Vec<[f32; 2]> = rejected
            .iter()
            .map(|o| [o.centroid_m[0], o.centroid_m[1]])
            .collect();
        let active: Vec<[f32; 2]> = active
            .iter()
            .map(|o| [o.centroid_m[0], o.centroid_m[1]])
            .collect();
        super::map_render::render(
            self.grid.as_ref(),
            self.p.grid,
            &super::map_render::Overlay {
                trajectory: &self.trajectory,
                frontiers: &self.frontiers,
                target: self.target.as_ref().map(|t| t.point_m),
                goals: &active,
                rejected: &rejected,
            },
        )
    }
}

impl Decision {
    fn action_as_mapping(&self) -> mapping::Action {
        match self.action {
            Action::MoveForward => mapping::Action::MoveForward,
            Action::TurnLeft => mapping::Action::TurnLeft,
            Action::TurnRight => mapping::Action::TurnRight,
            Action::Stop => mapping::Action::Stop,
        }
    }
}

fn reason_for(policy: Policy, c: &Candidate, scores: &[SubgraphScore]) -> String {
    match policy {
        Policy::RandomFrontier => format!("random frontier, {:.1} m", c.distance_m),
        Policy::Sgnav | Policy::SgnavNoRp if !scores.is_empty() => format!(
            "frontier scored {:.2} by the scene graph, {:.1} m",
            frontier_score(scores, c.cell_m),
            c.distance_m
        ),
        _ => format!("nearest frontier, {:.1} m", c.distance_m),
    }
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn stamp_obstacle(grid: &mut OccupancyGrid, center_m: [f32; 2], radius_m: f32) {
    let cell_m = grid.cell_m();
    let r = (radius_m / cell_m).ceil() as i64;
    for dy in -r..=r {
        for dx in -r..=r {
            let p = [
                center_m[0] + dx as f32 * cell_m,
                center_m[1] + dy as f32 * cell_m,
            ];
            if dist(p, center_m) <= radius_m + 1e-4 {
                grid.mark_obstacle_at(p);
            }
        }
    }
}

fn clamp_rect(lo: [f32; 2], hi: [f32; 2], margin: usize, g: &GridGeometry) -> CellRect {
    let w = g.width_cells as f32;
    let h = g.height_cells as f32;
    let m = margin as f32;
    CellRect {
        x0: (lo[0] - m).floor().clamp(0.0, w) as usize,
        y0: (lo[1] - m).floor().clamp(0.0, h) as usize,
        x1: (hi[0] + m).ceil().clamp(0.0, w) as usize,
        y1: (hi[1] + m).ceil().clamp(0.0, h) as usize,
    }
}

#[derive(Debug, Clone)]
struct Candidate {
    id: u32,
    cell: (usize, usize),
    cell_m: [f32; 2],
    centroid_m: [f32; 2],
    distance_m: f32,
}

/// For every frontier, its member cell nearest by path; unreachable and blacklisted
/// frontiers are dropped.
fn reachable_frontiers(
    frontiers: &[Frontier],
    field: &DistanceField,
    blacklist: &[[f32; 2]],
    geometry: &GridGeometry,
) -> Vec<Candidate> {
    let mut out = Vec::new();
    for f in frontiers {
        let mut best: Option<((usize, usize), f32)> = None;
        for &(ix, iy) in &f.cells {
            let Some(d) = field.distance_m(ix, iy) else {
                continue;
            };
            let c = geometry.cell_center_m(ix, iy);
            if blacklist.iter().any(|b| dist(*b, c) <= BLACKLIST_RADIUS_M) {
                continue;
            }
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some(((ix, iy), d));
            }
        }
        if let Some((cell, d)) = best {
            out.push(Candidate {
                id: f.id,
                cell,
                cell_m: geometry.cell_center_m(cell.0, cell.1),
                centroid_m: f.centroid_m,
                distance_m: d,
            });
        }
    }
    out
}

/// The grid's traversability, except that the agent may always leave the disk it stands
/// in: after a bump it can be closer to a wall than its inflation radius, and must still
/// be able to plan out.
struct PlanningMask<'a> {
    grid: &'a OccupancyGrid,
    source: (usize, usize),
    escape_cells: usize,
}

impl<'a> PlanningMask<'a> {
    fn new(grid: &'a OccupancyGrid, source: (usize, usize), radius_m: f32) -> Self {
        Self {
            grid,
            source,
            escape_cells: (radius_m / grid.cell_m()).ceil() as usize,
        }
    }
}

impl TraversableMask for PlanningMask<'_> {
    fn geometry(&self) -> GridGeometry {
        self.grid.geometry()
    }

    fn is_traversable(&self, ix: usize, iy: usize) -> bool {
        if self.grid.traversable(ix, iy) {
            return true;
        }
        let near = ix.abs_diff(self.source.0) <= self.escape_cells
            && iy.abs_diff(self.source.1) <= self.escape_cells;
        near && matches!(self.grid.get(ix, iy), Some(Cell::Free))
    }

    fn active_region(&self) -> CellRect {
        let g = self.grid.geometry();
        self.grid
            .explored_bbox()
            .map(|b| {
                b.expanded(1, g.width_cells, g.height_cells)
                    .including(self.source.0, self.source.1)
            })
            .unwrap_or(CellRect {
                x0: self.source.0,
                y0: self.source.1,
                x1: self.source.0 + 1,
                y1: self.source.1 + 1,
            })
    }
}
