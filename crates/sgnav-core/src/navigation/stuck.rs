//! Collision and no-progress detection from pose feedback: a robot (or simulator) that
//! reports no bumps still reports where it is, and a forward step that did not move it
//! means something is in the way. Turning on the spot for two full circles without a step
//! is the other way of being stuck: whatever the agent drives to, it cannot set off.

use super::decision::Action;
use crate::geom::{PlanarPose, distance_m};

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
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
    /// Consecutive forward steps without progress; the caller gives up its target past a
    /// threshold of its choosing.
    pub no_progress_steps: usize,
    /// Turns since the agent last moved.
    pub turns_in_place: usize,
}

#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct StuckDetector {
    params: StuckParams,
    no_progress_steps: usize,
    turns_in_place: usize,
}

impl StuckDetector {
    pub fn new(params: StuckParams) -> Self {
        Self {
            params,
            no_progress_steps: 0,
            turns_in_place: 0,
        }
    }

    /// Feeds one executed action with the poses before and after it. Turns neither count as
    /// progress nor reset the count: turning in place in front of a wall is not progress.
    /// Turns are counted on their own until a step moves the agent.
    pub fn update(&mut self, before: PlanarPose, action: Action, after: PlanarPose) -> StuckReport {
        let mut collision_point_m = None;
        if action == Action::MoveForward {
            if distance_m(before.xy_m, after.xy_m) < self.params.min_forward_progress_m {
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
                self.turns_in_place = 0;
            }
        } else if matches!(action, Action::TurnLeft | Action::TurnRight) {
            self.turns_in_place = self.turns_in_place.saturating_add(1);
        }
        StuckReport {
            collision_point_m,
            no_progress_steps: self.no_progress_steps,
            turns_in_place: self.turns_in_place,
        }
    }

    pub fn params(&self) -> StuckParams {
        self.params
    }

    /// Call on a new target, so a previous target's failures do not count against it.
    pub fn reset(&mut self) {
        self.no_progress_steps = 0;
        self.turns_in_place = 0;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_around_count() {
        assert_eq!(look_around_actions(30f32.to_radians()), 12);
        assert_eq!(look_around_actions(15f32.to_radians()), 24);
        assert_eq!(look_around_actions(100f32.to_radians()), 4);
        assert_eq!(look_around_actions(0.0), 0);
        assert_eq!(look_around_actions(f32::NAN), 0);
    }

    #[test]
    fn reports_collisions_and_counts() {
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
        assert_eq!(
            r.turns_in_place, 1,
            "one turn since the last step that moved"
        );
        d.reset();
        let r = d.update(at(0.27, 0.5), Action::TurnLeft, at(0.27, 0.9));
        assert_eq!(r.no_progress_steps, 0);
        assert_eq!(r.turns_in_place, 1);
        let r = d.update(at(0.27, 0.9), Action::TurnRight, at(0.27, 0.5));
        assert_eq!(r.turns_in_place, 2);
        let r = d.update(at(0.27, 0.5), Action::MoveForward, at(0.5, 0.6));
        assert_eq!(r.turns_in_place, 0, "a step that moved ends the count");
    }
}
