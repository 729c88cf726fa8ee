//! The simulated robot body: a disk of the agent radius on the ground-truth free space,
//! moved by the service's discrete actions exactly as Habitat moves its agent (0.25 m
//! forward, 30° turns, a blocked forward step leaves the agent where it was).

use super::episode::{AGENT_RADIUS_M, HouseEnv};
use crate::camera::{Pose, wrap_angle_rad};

pub const CAMERA_HEIGHT_M: f32 = 0.88;
pub const STEP_M: f64 = 0.25;
pub const TURN_RAD: f64 = std::f64::consts::PI / 6.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agent {
    pub xy: [f64; 2],
    pub yaw: f64,
}

impl Agent {
    /// The camera pose: level, at the camera height, looking along the heading.
    pub fn pose(&self) -> Pose {
        Pose::horizontal(
            [self.xy[0] as f32, self.xy[1] as f32, CAMERA_HEIGHT_M],
            self.yaw as f32,
        )
    }

    /// Whether one forward step along `yaw` stays in free space (checked at five points).
    pub fn step_clear(&self, env: &HouseEnv, yaw: f64) -> bool {
        let (s, c) = yaw.sin_cos();
        (1..=5).all(|i| {
            let t = STEP_M * f64::from(i) / 5.0;
            env.free_at([self.xy[0] + t * c, self.xy[1] + t * s])
        })
    }

    /// Executes an action against the ground truth; true when a forward step was blocked.
    pub fn apply(&mut self, action: &str, env: &HouseEnv, path_m: &mut f64) -> bool {
        self.apply_hit(action, env, path_m).is_some()
    }

    /// Like [`Agent::apply`], naming what blocked a forward step ("wall" or a category).
    pub fn apply_hit(&mut self, action: &str, env: &HouseEnv, path_m: &mut f64) -> Option<String> {
        match action {
            "move_forward" => {
                let (s, c) = self.yaw.sin_cos();
                let next = [self.xy[0] + STEP_M * c, self.xy[1] + STEP_M * s];
                if !self.step_clear(env, self.yaw) {
                    return Some(env.what_blocks(next, AGENT_RADIUS_M));
                }
                self.xy = next;
                *path_m += STEP_M;
            }
            "turn_left" => self.yaw = f64::from(wrap_angle_rad((self.yaw + TURN_RAD) as f32)),
            "turn_right" => self.yaw = f64::from(wrap_angle_rad((self.yaw - TURN_RAD) as f32)),
            _ => {}
        }
        None
    }
}
