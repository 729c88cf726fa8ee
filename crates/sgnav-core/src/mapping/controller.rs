//! Local policy: turns a waypoint path into the simulator's discrete actions, and notices
//! when a forward step did not move the robot.

use crate::geom::wrap_angle_rad;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Action {
    MoveForward,
    /// Counter-clockwise, i.e. positive yaw.
    TurnLeft,
    TurnRight,
    /// The path is exhausted (or empty). Whether that ends the episode is the caller's call:
    /// during exploration it means "replan", not "found it".
    Stop,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerParams {
    pub forward_step_m: f32,
    pub turn_rad: f32,
    /// Aim this far down the path, so that the staircase of grid paths and small lateral
    /// offsets do not cause a turn at every waypoint.
    pub lookahead_m: f32,
    /// Just over half a turn step, so one turn always brings the error back inside it
    /// instead of oscillating left/right.
    pub heading_tolerance_rad: f32,
    /// Closer than this to the last waypoint counts as arrived; below one forward step
    /// because a further step could only overshoot.
    pub goal_radius_m: f32,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            forward_step_m: 0.25,
            turn_rad: 30f32.to_radians(),
            lookahead_m: 0.5,
            heading_tolerance_rad: 16f32.to_radians(),
            goal_radius_m: 0.2,
        }
    }
}

fn dist_m(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Next discrete action to follow `path` (world waypoints, first = start, last = goal).
pub fn next_action(
    agent_xy_m: [f32; 2],
    agent_yaw_rad: f32,
    path: &[[f32; 2]],
    params: &ControllerParams,
) -> Action {
    let Some(&goal) = path.last() else {
        return Action::Stop;
    };
    if !(agent_xy_m[0].is_finite() && agent_xy_m[1].is_finite() && agent_yaw_rad.is_finite()) {
        return Action::Stop;
    }
    if dist_m(agent_xy_m, goal) <= params.goal_radius_m {
        return Action::Stop;
    }
    // Search ahead of the closest waypoint only: the path was planned from where the robot
    // was, and points it already passed may still be lookahead away behind it.
    let closest = path
        .iter()
        .enumerate()
        .min_by(|a, b| dist_m(agent_xy_m, *a.1).total_cmp(&dist_m(agent_xy_m, *b.1)))
        .map(|(i, _)| i)
        .unwrap_or(0);
    let aim = path
        .iter()
        .skip(closest)
        .find(|&&p| dist_m(agent_xy_m, p) >= params.lookahead_m)
        .copied()
        .unwrap_or(goal);
    let heading_rad = (aim[1] - agent_xy_m[1]).atan2(aim[0] - agent_xy_m[0]);
    let error_rad = wrap_angle_rad(heading_rad - agent_yaw_rad);
    if error_rad > params.heading_tolerance_rad {
        Action::TurnLeft
    } else if error_rad < -params.heading_tolerance_rad {
        Action::TurnRight
    } else {
        Action::MoveForward
    }
}

/// Turns needed to sweep a full circle in place; 0 for a non-positive or non-finite turn.
pub fn look_around_actions(turn_rad: f32) -> usize {
    if !(turn_rad.is_finite() && turn_rad > 0.0) {
        return 0;
    }
    // The small slack keeps 12 x 30 degrees at 12 despite rounding in the division.
    (std::f32::consts::TAU / turn_rad - 1e-4).ceil().max(1.0) as usize
}

/// Position and heading on the floor plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarPose {
    pub xy_m: [f32; 2],
    pub yaw_rad: f32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StuckParams {
    /// A forward step that moved less than this hit something.
    pub min_forward_progress_m: f32,
    /// How far ahead of the robot the blocking obstacle is assumed to be.
    pub forward_step_m: f32,
}

impl Default for StuckParams {
    fn default() -> Self {
        Self {
            min_forward_progress_m: 0.08,
            forward_step_m: 0.25,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StuckReport {
    /// World point to mark as an obstacle when the step was a collision.
    pub collision_point_m: Option<[f32; 2]>,
    /// Consecutive forward steps without progress; the caller blacklists its goal past a
    /// threshold of its choosing.
    pub no_progress_steps: usize,
}

/// Detects collisions from pose feedback, since the simulator reports none.
#[derive(Debug, Clone, Default)]
pub struct StuckDetector {
    params: StuckParams,
    no_progress_steps: usize,
}

impl StuckDetector {
    pub fn new(params: StuckParams) -> Self {
        Self {
            params,
            no_progress_steps: 0,
        }
    }

    /// Feeds one executed action with the poses before and after it. Turns neither count as
    /// progress nor reset the count: turning in place in front of a wall is not progress.
    pub fn update(&mut self, before: PlanarPose, action: Action, after: PlanarPose) -> StuckReport {
        let mut collision_point_m = None;
        if action == Action::MoveForward {
            if dist_m(before.xy_m, after.xy_m) < self.params.min_forward_progress_m {
                self.no_progress_steps = self.no_progress_steps.saturating_add(1);
                let (s, c) = after.yaw_rad.sin_cos();
                let p = [
                    after.xy_m[0] + c * self.params.forward_step_m,
                    after.xy_m[1] + s * self.params.forward_step_m,
                ];
                if p[0].is_finite() && p[1].is_finite() {
                    collision_point_m = Some(p);
                }
            } else {
                self.no_progress_steps = 0;
            }
        }
        StuckReport {
            collision_point_m,
            no_progress_steps: self.no_progress_steps,
        }
    }

    pub fn no_progress_steps(&self) -> usize {
        self.no_progress_steps
    }

    /// Call on a new goal, so a previous goal's failures do not count against it.
    pub fn reset(&mut self) {
        self.no_progress_steps = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    fn p() -> ControllerParams {
        ControllerParams::default()
    }

    #[test]
    fn forward_when_aligned_turns_toward_target() {
        let path = [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [2.0, 0.0]];
        assert_eq!(
            next_action([0.0, 0.0], 0.0, &path, &p()),
            Action::MoveForward
        );
        assert_eq!(
            next_action([0.0, 0.0], 0.2, &path, &p()),
            Action::MoveForward
        );
        // Facing +y, the path is to the right (clockwise).
        assert_eq!(
            next_action([0.0, 0.0], FRAC_PI_2, &path, &p()),
            Action::TurnRight
        );
        assert_eq!(
            next_action([0.0, 0.0], -FRAC_PI_2, &path, &p()),
            Action::TurnLeft
        );
        // Facing away: wrap-around picks a consistent direction.
        let a = next_action([0.0, 0.0], 3.1, &path, &p());
        assert!(matches!(a, Action::TurnLeft | Action::TurnRight));
    }

    #[test]
    fn stops_at_goal_or_without_path() {
        assert_eq!(next_action([0.0, 0.0], 0.0, &[], &p()), Action::Stop);
        let path = [[0.0, 0.0], [1.0, 0.0]];
        assert_eq!(next_action([0.9, 0.05], 2.0, &path, &p()), Action::Stop);
        assert_eq!(next_action([f32::NAN, 0.0], 0.0, &path, &p()), Action::Stop);
    }

    #[test]
    fn ignores_waypoints_already_passed() {
        // The agent went past the start; an early point behind it is still >= lookahead away.
        let path = [
            [0.0, 0.0],
            [0.25, 0.0],
            [0.5, 0.0],
            [0.75, 0.0],
            [1.0, 0.0],
            [1.25, 0.0],
            [1.5, 0.0],
        ];
        assert_eq!(
            next_action([0.6, 0.0], 0.0, &path, &p()),
            Action::MoveForward
        );
        // Aims at the lookahead point, not the first, when the path turns.
        let bend = [
            [0.0, 0.0],
            [0.25, 0.0],
            [0.5, 0.0],
            [0.5, 0.25],
            [0.5, 0.5],
            [0.5, 0.75],
        ];
        assert_eq!(
            next_action([0.0, 0.0], 0.0, &bend, &p()),
            Action::MoveForward
        );
        assert_eq!(next_action([0.45, 0.0], 0.0, &bend, &p()), Action::TurnLeft);
    }

    #[test]
    fn look_around_count() {
        assert_eq!(look_around_actions(30f32.to_radians()), 12);
        assert_eq!(look_around_actions(15f32.to_radians()), 24);
        assert_eq!(look_around_actions(100f32.to_radians()), 4);
        assert_eq!(look_around_actions(0.0), 0);
        assert_eq!(look_around_actions(f32::NAN), 0);
    }

    #[test]
    fn stuck_detector_reports_collisions_and_counts() {
        let mut d = StuckDetector::new(StuckParams::default());
        let at = |x: f32, yaw: f32| PlanarPose {
            xy_m: [x, 0.0],
            yaw_rad: yaw,
        };
        let r = d.update(at(0.0, 0.0), Action::MoveForward, at(0.25, 0.0));
        assert_eq!(r.collision_point_m, None);
        assert_eq!(r.no_progress_steps, 0);
        let r = d.update(at(0.25, 0.0), Action::MoveForward, at(0.27, 0.0));
        let c = r.collision_point_m.unwrap();
        assert!((c[0] - 0.52).abs() < 1e-5 && c[1].abs() < 1e-5);
        assert_eq!(r.no_progress_steps, 1);
        let r = d.update(at(0.27, 0.0), Action::TurnLeft, at(0.27, 0.5));
        assert_eq!(r.collision_point_m, None);
        assert_eq!(r.no_progress_steps, 1);
        let r = d.update(at(0.27, 0.5), Action::MoveForward, at(0.27, 0.5));
        assert_eq!(r.no_progress_steps, 2);
        let c = r.collision_point_m.unwrap();
        assert!((c[1] - 0.25 * 0.5f32.sin()).abs() < 1e-5);
        d.reset();
        assert_eq!(d.no_progress_steps(), 0);
    }
}
