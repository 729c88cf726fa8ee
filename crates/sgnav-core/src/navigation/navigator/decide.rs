//! How the navigator turns the state after a frame into a decision: stop when done,
//! approach and verify a goal candidate, or explore the frontier its policy picks.

use super::{APPROACH_ARRIVED_M, Navigator, STANDOFF_FRACTION, STOP_MARGIN_M};
use crate::geom::{PlanarPose, wrap_angle_rad};
use crate::graph::OnlineGraph;
use crate::mapping;
use crate::navigation::controller;
use crate::navigation::decision::{
    Action, Decision, Explanation, FrontierInfo, Mode, Target, TargetKind, Timings,
};
use crate::navigation::explainer::explain_frontier;
use crate::navigation::frontier_select::{TARGET_PATIENCE_STEPS, TARGET_REACHED_M};
use crate::navigation::goal_tracker::{Assessment, Range, Reach};
use crate::navigation::planning::{
    FrontierRoom, PlanningMask, approach_cell, clear_line_to, reachable_frontiers,
};
use crate::navigation::policy::Policy;
use crate::reasoning::Reasoner;

/// An approach drives to a spot within this fraction of the stand-off, so that it arrives
/// inside the stand-off rather than at its edge.
const APPROACH_REACH_FRACTION: f32 = 0.9;

/// The room type asked about for space in no typed room: the knowledge has no entry for it,
/// so its prior is the knowledge's default.
const UNTYPED_ROOM_TYPE: &str = "room";

impl Navigator {
    pub(super) fn finish(&mut self, reason: String) -> Decision {
        self.done = Some(reason.clone());
        decision(
            Action::Stop,
            Mode::Done,
            Target::none(reason.clone()),
            Vec::new(),
            reason,
        )
    }

    pub(super) fn decide(&mut self, pose: PlanarPose) -> Decision {
        let d = self.decide_action(pose);
        self.with_candidate(d, pose)
    }

    pub(super) fn decide_action(&mut self, pose: PlanarPose) -> Decision {
        if let Some(reason) = &self.done {
            let reason = reason.clone();
            return decision(
                Action::Stop,
                Mode::Done,
                Target::none(reason.clone()),
                Vec::new(),
                reason,
            );
        }
        if self.step > u64::from(self.p.max_steps) {
            return self.finish(format!(
                "step budget of {} exhausted; goal not found",
                self.p.max_steps
            ));
        }
        let has_candidate = self.goals.best(pose.xy_m).is_some();
        if self.look_around_left > 0 && !has_candidate {
            self.look_around_left -= 1;
            return decision(
                Action::TurnLeft,
                Mode::LookAround,
                Target::none("initial 360° look-around"),
                Vec::new(),
                format!(
                    "looking around before exploring ({} turns left)",
                    self.look_around_left
                ),
            );
        }
        self.look_around_left = 0;
        if has_candidate && let Some(d) = self.approach_goal(pose) {
            return d;
        }
        self.explore(pose)
    }

    pub(super) fn with_candidate(&self, mut d: Decision, pose: PlanarPose) -> Decision {
        d.goal_candidate = self.goals.candidate_info(pose.xy_m);
        d
    }

    /// `None` when the candidate was just given up, or nothing near it is reachable yet, and
    /// the agent should explore instead.
    pub(super) fn approach_goal(&mut self, pose: PlanarPose) -> Option<Decision> {
        let obj = self.goals.best(pose.xy_m)?.clone();
        let dist_m = obj.footprint_distance_m(pose.xy_m);
        let (stop_m, standoff_m) = self.stop_distances_m();
        let grid = self.mapper.grid()?;
        let in_sight = clear_line_to(grid, pose.xy_m, &obj);
        // The route to the stand-off, planned unless the agent stands there already: its
        // length, whether its end sees the object, and the path.
        let route = if in_sight && dist_m <= standoff_m {
            None
        } else {
            let source = grid.world_to_cell(pose.xy_m)?;
            let mask = PlanningMask::new(grid, source, self.p.agent_radius_m);
            let field = self.fmm.compute(&mask, source, None).ok()?;
            approach_cell(grid, field, &obj, standoff_m * APPROACH_REACH_FRACTION).and_then(
                |spot| {
                    let (ix, iy) = spot.cell;
                    let path =
                        mapping::plan_path(field, spot.cell, mapping::DEFAULT_WAYPOINT_SPACING_M)?;
                    Some((field.distance_m(ix, iy)?, spot.in_sight, path))
                },
            )
        };
        // Where no reachable spot sees the object (it stands on or behind furniture the map
        // cannot tell from a wall), the straight line is all there is to go by.
        let sight_matters = route.as_ref().is_none_or(|(_, seen, _)| *seen);
        let range = if in_sight && dist_m <= standoff_m {
            Range::AtGoal
        } else if dist_m <= stop_m && (in_sight || !sight_matters) {
            Range::Close
        } else {
            Range::Far
        };
        let reach = Reach {
            distance_m: dist_m,
            range,
            progress_m: route.as_ref().map(|(d, _, _)| *d),
            within_stop: dist_m <= stop_m,
        };
        let assessment = self.goals.assess(&obj, reach, self.step);
        let target = Target {
            kind: TargetKind::Object,
            frontier_id: None,
            node_id: Some(obj.node_id.clone()),
            position: Some([f64::from(obj.centroid_m[0]), f64::from(obj.centroid_m[1])]),
            distance_m: Some(f64::from(dist_m)),
            score: Some(f64::from(obj.confidence)),
            reason: format!("{} seen {} times", obj.label, obj.observations),
        };
        match assessment {
            Assessment::GiveUp => None,
            Assessment::Stop { reason } => {
                self.done = Some(reason.clone());
                Some(decision(
                    Action::Stop,
                    Mode::Done,
                    target,
                    Vec::new(),
                    reason,
                ))
            }
            Assessment::Verify { summary } => {
                let bearing =
                    (obj.centroid_m[1] - pose.xy_m[1]).atan2(obj.centroid_m[0] - pose.xy_m[0]);
                let action = if wrap_angle_rad(bearing - pose.yaw_rad) > 0.0 {
                    Action::TurnLeft
                } else {
                    Action::TurnRight
                };
                Some(decision(action, Mode::Verify, target, Vec::new(), summary))
            }
            Assessment::Approach => {
                let (_, _, path) = route?;
                let grid = self.mapper.grid()?;
                // The stop test above decides arrival; the path end only says where to go.
                let action = controller::follow(
                    Some(grid),
                    &self.controller(),
                    pose,
                    &path,
                    Some([obj.centroid_m[0], obj.centroid_m[1]]),
                    APPROACH_ARRIVED_M,
                );
                let summary = format!(
                    "approaching {} ({} sightings, {:.1} m away)",
                    obj.label, obj.observations, dist_m
                );
                Some(decision(action, Mode::Approach, target, path, summary))
            }
        }
    }

    /// `(stop distance, stand-off)`: how near a goal's mapped footprint the agent may stop
    /// at most, and how near it drives first.
    fn stop_distances_m(&self) -> (f32, f32) {
        let stop_m =
            (self.p.success_distance_m - STOP_MARGIN_M).max(self.p.success_distance_m * 0.5);
        (
            stop_m,
            (self.p.success_distance_m * STANDOFF_FRACTION).min(stop_m),
        )
    }

    pub(super) fn explore(&mut self, pose: PlanarPose) -> Decision {
        let Some(grid) = self.mapper.grid() else {
            return self.finish("no map".to_string());
        };
        let Some(source) = grid.world_to_cell(pose.xy_m) else {
            return self.finish("the agent left the map".to_string());
        };
        let found = mapping::find_frontiers(grid, self.p.min_frontier_cells);
        self.frontier_centroids = found.iter().map(|f| f.centroid_m).collect();
        let mask = PlanningMask::new(grid, source, self.p.agent_radius_m);
        let geometry = grid.geometry();
        let (_, standoff_m) = self.stop_distances_m();
        let field = match self.fmm.compute(&mask, source, None) {
            Ok(f) => f,
            Err(e) => {
                let reason = format!("planner failed: {e}");
                return self.finish(reason);
            }
        };
        // A goal given up as unreachable is taken back once the map offers a way to it
        // shorter than any its approach had found.
        for (obj, _) in self.goals.unreachable() {
            let spot = approach_cell(grid, field, &obj, standoff_m * APPROACH_REACH_FRACTION)
                .filter(|s| s.in_sight);
            if let Some(path_m) = spot.and_then(|s| field.distance_m(s.cell.0, s.cell.1)) {
                self.goals.reopen_nearer(obj.id, path_m);
            }
        }
        let mut candidates =
            reachable_frontiers(&found, field, self.frontiers.blacklist(), &geometry);
        if matches!(self.p.policy, Policy::Sgnav | Policy::SgnavNoRp) {
            for c in &mut candidates {
                c.room = Some(frontier_room(
                    &self.graph,
                    self.reasoner.as_ref(),
                    &self.goal_canonical,
                    c.cell_m,
                    c.centroid_m,
                ));
            }
        }
        if candidates.is_empty() {
            let reason = format!(
                "no reachable frontier left after exploring {:.1} m²; {} not found",
                grid.explored_area_m2(),
                self.p.goal_label
            );
            return self.finish(reason);
        }
        let Some((chosen, reason)) = self.frontiers.choose(&candidates, pose.xy_m, &self.scores)
        else {
            // `choose` refuses only when it has just given up the kept target and every
            // frontier left lies beside it.
            let reason = format!(
                "gave up the frontier at ({:.2}, {:.2}) m after {TARGET_PATIENCE_STEPS} choices \
                 without coming nearer, and every reachable frontier lies beside it; {} not \
                 found after exploring {:.1} m²",
                self.frontiers.blacklist().last().map_or(f32::NAN, |p| p[0]),
                self.frontiers.blacklist().last().map_or(f32::NAN, |p| p[1]),
                self.p.goal_label,
                grid.explored_area_m2(),
            );
            return self.finish(reason);
        };
        let Some(path) =
            mapping::plan_path(field, chosen.cell, mapping::DEFAULT_WAYPOINT_SPACING_M)
        else {
            self.frontiers.blacklist_unreachable(chosen.cell_m);
            let t = Target::none("no path to the chosen frontier; it was blacklisted");
            return decision(
                Action::TurnLeft,
                Mode::Explore,
                t,
                Vec::new(),
                "replanning".to_string(),
            );
        };
        let arrived_m = (self.p.forward_step_m * 0.8).min(TARGET_REACHED_M);
        let action =
            controller::follow(Some(grid), &self.controller(), pose, &path, None, arrived_m);
        let target = Target {
            kind: TargetKind::Frontier,
            frontier_id: Some(chosen.id),
            node_id: None,
            position: Some([f64::from(chosen.cell_m[0]), f64::from(chosen.cell_m[1])]),
            distance_m: Some(f64::from(chosen.distance_m)),
            score: Some(self.frontiers.score(&self.scores, &candidates, &chosen)),
            reason: reason.clone(),
        };
        let mut d = decision(action, Mode::Explore, target, path, reason.clone());
        let ranked = self.frontiers.scores(&self.scores, &candidates);
        d.frontiers = candidates
            .iter()
            .zip(ranked)
            .map(|(c, score)| FrontierInfo {
                id: c.id,
                position: [f64::from(c.cell_m[0]), f64::from(c.cell_m[1])],
                distance_m: f64::from(c.distance_m),
                score,
            })
            .collect();
        if self.uses_scene_graph() && !self.scores.is_empty() {
            d.explanation = explain_frontier(
                self.reasoner.as_ref(),
                &self.goal_canonical,
                reason,
                &self.scores,
                chosen.cell_m,
            );
        }
        d
    }
}

/// A decision with no candidate, frontiers or timings filled in yet.
pub(super) fn decision(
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

/// The room term's view of a frontier: of the rooms holding its reachable cell and its
/// centroid (the frontier lies in the one and may border the other), the one whose
/// blended goal prior is highest; untyped space where neither is in a room.
fn frontier_room(
    graph: &OnlineGraph,
    reasoner: &dyn Reasoner,
    goal: &str,
    cell_m: [f32; 2],
    centroid_m: [f32; 2],
) -> FrontierRoom {
    let untyped = reasoner.room_prior(UNTYPED_ROOM_TYPE, goal).clamp(0.0, 1.0);
    let mut best = FrontierRoom {
        label: None,
        goal_prior: untyped,
    };
    let mut first = true;
    for xy in [cell_m, centroid_m] {
        let Some((label, confidence)) = graph.room_type_at(xy) else {
            continue;
        };
        let c = confidence.clamp(0.0, 1.0);
        let prior = reasoner.room_prior(&label, goal).clamp(0.0, 1.0);
        let blended = c * prior + (1.0 - c) * untyped;
        if first || blended > best.goal_prior {
            best = FrontierRoom {
                label: (c > 0.0).then_some(label),
                goal_prior: blended,
            };
            first = false;
        }
    }
    best
}
