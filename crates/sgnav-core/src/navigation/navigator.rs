//! The per-session navigator: one frame in, one decision out. It orchestrates the parts
//! named for their jobs (the [`Mapper`], the scene graph and its questions, the
//! [`GoalTracker`], the [`FrontierSelector`], the local [`controller`](super::controller)
//! and the [`explainer`](super::explainer)) and owns no logic of its own beyond the order in
//! which they run. It is synchronous and owned by exactly one actor, so it needs no locking.

use super::controller::ControllerParams;
use super::decision::{Decision, Mode, Timings};
use super::frontier_select::FrontierSelector;
use super::goal_tracker::{GoalParams, GoalTracker};
use super::map_render::MapSketch;
use super::mapper::{Mapper, MapperParams};
use super::policy::Policy;
use super::stuck::look_around_actions;
use super::visibility;
use crate::geom::{Intrinsics, PlanarPose};
use crate::graph::{GraphConfig, OnlineGraph, RelationBatch, RoomQuestion, SceneGraph};
use crate::mapping::{FmmSolver, FmmWorkspace, GridSpec, IntegrateParams};
use crate::perception::{Frame, LiftParams};
use crate::reasoning::Reasoner;
use crate::reasoning::sgnav::{CotCache, SubgraphScore};
use std::sync::Arc;
use std::time::Instant;

mod decide;
mod snapshot;

pub use snapshot::{SNAPSHOT_FORMAT_VERSION, SnapshotError};

/// Everything a navigator needs, resolved from the session spec and the configuration.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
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
    /// Re-perception (`sgnav`): distinct views a candidate needs besides S_thres.
    pub reperception_min_views: u32,
    /// Weight of the travel term in the scene-graph policies' frontier utility (0: the
    /// paper's P_fro alone).
    pub frontier_travel_weight: f32,
    /// Weight of the room term in the frontier utility (configuration
    /// `navigation.frontier_room_weight`; 0 turns room-level choice off).
    pub frontier_room_weight: f32,
    pub graph: GraphConfig,
    /// Fast-marching solver of the planner (configuration `map.planner`).
    pub fmm_solver: FmmSolver,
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

/// Margin inside the success distance at which the agent stops, for pose noise.
const STOP_MARGIN_M: f32 = 0.15;
/// A believed goal is approached to this fraction of the success distance from its mapped
/// footprint before the agent stops (it stops farther, up to the stop distance, when no
/// nearer spot is reached; see the goal tracker). The mapped box of an object is where its
/// lifted points lie, not where the object is: a sofa's box, say, can stand tens of
/// centimetres off the real one, and a stop at the very edge of the success distance from
/// the box then misses the object.
const STANDOFF_FRACTION: f32 = 0.5;
/// While approaching a goal, the path end counts as reached only this close.
const APPROACH_ARRIVED_M: f32 = 0.08;

pub struct Navigator {
    p: NavParams,
    mapper: Mapper,
    fmm: FmmWorkspace,
    step: u64,
    look_around_left: usize,
    graph: OnlineGraph,
    reasoner: Arc<dyn Reasoner>,
    /// The goal as the graph labels objects (synonyms folded).
    goal_canonical: String,
    goals: GoalTracker,
    frontiers: FrontierSelector,
    /// Centroids of this frame's frontiers, for the map image.
    frontier_centroids: Vec<[f32; 2]>,
    cot: CotCache,
    scores: Vec<SubgraphScore>,
    scores_version: Option<u64>,
    trajectory: Vec<[f32; 2]>,
    done: Option<String>,
    /// Relation batches whose answers are not all in yet.
    waiting_batches: Vec<RelationBatch>,
    /// Room-type questions whose answer is provisional so far.
    waiting_rooms: Vec<RoomQuestion>,
    uncached_protocol_requests: u64,
    /// The frame being decided registered new objects (the paper sends an edge prompt).
    new_objects_this_frame: bool,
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
            look_around_actions(p.turn_rad)
        } else {
            0
        };
        let mut graph_cfg = p.graph.clone();
        graph_cfg.objects.lift = p.lift;
        let graph = OnlineGraph::new(graph_cfg).map_err(|e| e.to_string())?;
        let goal_canonical = graph.canonical_label(&p.goal_label);
        let mapper = Mapper::new(MapperParams {
            grid: p.grid,
            integrate: p.integrate,
            camera: p.camera,
            agent_radius_m: p.agent_radius_m,
            camera_height_m: p.camera_height_m,
            forward_step_m: p.forward_step_m,
            collision_threshold_m: p.collision_threshold_m,
        });
        let goals = GoalTracker::new(
            GoalParams {
                policy: p.policy,
                goal_min_observations: p.goal_min_observations,
                goal_min_score: p.goal_min_score,
                credibility_threshold: p.credibility_threshold,
                max_verify_observations: p.max_verify_observations,
                min_views: p.reperception_min_views,
            },
            goal_canonical.clone(),
        );
        let frontiers = FrontierSelector::new(
            p.policy,
            p.seed,
            p.min_frontier_distance_m,
            p.frontier_travel_weight,
            p.frontier_room_weight,
        );
        let fmm = FmmWorkspace::with_solver(p.fmm_solver);
        Ok(Self {
            p,
            mapper,
            fmm,
            step: 0,
            look_around_left,
            graph,
            reasoner,
            goal_canonical,
            goals,
            frontiers,
            frontier_centroids: Vec::new(),
            cot: CotCache::default(),
            scores: Vec::new(),
            scores_version: None,
            trajectory: Vec::new(),
            done: None,
            waiting_batches: Vec::new(),
            waiting_rooms: Vec::new(),
            uncached_protocol_requests: 0,
            new_objects_this_frame: false,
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
            agent_radius_m: self.p.agent_radius_m,
        }
    }

    /// Processes one validated frame and decides the next action, with whatever the
    /// reasoner knows now (the embedded reasoner always knows everything at once).
    pub fn step(&mut self, frame: &Frame) -> Decision {
        let ingested = self.ingest(frame);
        self.reason();
        self.conclude(ingested)
    }

    /// Phase 1 of a frame: map and scene-graph fusion. The questions the graph raises are
    /// queued for [`Navigator::reason`].
    pub fn ingest(&mut self, frame: &Frame) -> Ingested {
        self.step += 1;
        let pos = frame.pose.position();
        let pose = PlanarPose {
            xy_m: [pos.x, pos.y],
            yaw_rad: frame.pose.yaw_rad(),
        };
        let map_started = Instant::now();
        let map_ok = match self.mapper.update(frame, pose) {
            Ok(update) => {
                if update.stuck {
                    self.frontiers.give_up_target();
                }
                Ok(())
            }
            Err(e) => Err(e),
        };
        let map_ms = map_started.elapsed().as_secs_f64() * 1000.0;
        let graph_started = Instant::now();
        if map_ok.is_ok()
            && let Some(grid) = self.mapper.grid()
        {
            self.graph.update(frame, &self.p.camera, grid, self.step);
            self.goals.refresh(&self.graph);
            let camera = self.p.camera;
            self.goals.note_visibility(self.step, |o| {
                visibility::should_be_visible(
                    &camera,
                    &frame.pose,
                    &frame.depth,
                    o.centroid_m,
                    o.min_m,
                    o.max_m,
                )
            });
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
        self.goals.refresh(&self.graph);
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
        if map_ok {
            self.goals.observe(self.step, ingested.pose, &self.scores);
        }
        let mut decision = match ingested.map_ok {
            Ok(()) => self.decide(ingested.pose),
            Err(reason) => self.finish(reason),
        };
        let reperceived = self.goals.take_reperceived();
        if self.uses_scene_graph() && map_ok {
            // The paper's protocol, uncached: one batched edge prompt on a frame with new
            // objects, and the four chain-of-thought prompts for every subgraph on a frame
            // whose decision rests on subgraph scores (choosing a frontier, or accumulating
            // re-perception credibility). No room prompts; look-around, approach and done
            // frames ask nothing.
            let cot_frame = decision.mode == Mode::Explore || reperceived;
            self.uncached_protocol_requests += u64::from(self.new_objects_this_frame);
            if cot_frame {
                self.uncached_protocol_requests += 4 * self.scores.len() as u64;
            }
        }
        self.new_objects_this_frame = false;
        decision.goal_rejections = self.goals.take_rejections();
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
        self.mapper
            .record_action(ingested.pose, decision.action, &decision.path);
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

    pub fn graph(&self, session_id: &str) -> SceneGraph {
        self.graph.snapshot(session_id)
    }

    pub fn map_image(&self) -> MapImage {
        self.map_sketch().render()
    }

    /// What [`Navigator::map_image`] draws, copied out so it can be rendered elsewhere.
    pub fn map_sketch(&self) -> MapSketch {
        let (active, rejected) = self.goals.positions();
        super::map_render::sketch(
            self.mapper.grid(),
            self.p.grid,
            &super::map_render::Overlay {
                trajectory: &self.trajectory,
                frontiers: &self.frontier_centroids,
                target: self.frontiers.target().map(|t| t.point_m),
                goals: &active,
                rejected: &rejected,
            },
        )
    }
}
