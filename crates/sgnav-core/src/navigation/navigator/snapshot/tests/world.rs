//! A small deterministic world for the snapshot tests: two rooms joined by a door, with
//! furniture, rendered exactly (`scenes::render_boxes`), perfect masked detections of what
//! is in view, a room-type detection now and then, and an agent that moves as the decisions
//! say (a forward step that would hit a box is not taken).

use crate::geom::{Intrinsics, PlanarPose, Pose};
use crate::mapping::bench_support::{CAMERA_HEIGHT_M, ROOM_HFOV_RAD};
use crate::navigation::Action;
use crate::perception::{Detection, Frame, Mask};
use crate::scenes::{SceneBox, detections_from_hits, frame, render_boxes};

const WALL_HALF_M: f32 = 0.05;
const WALL_HEIGHT_M: f32 = 2.5;
/// Room A spans x in [0, 5], room B x in [5, 9]; both y in [0, 4]; the door in the wall at
/// x = 5 spans y in [1.2, 2.8].
const ROOM_B_X_M: f32 = 5.0;
const FAR_X_M: f32 = 9.0;
const SIDE_Y_M: f32 = 4.0;
const DOOR_Y_M: [f32; 2] = [1.2, 2.8];
/// Room-type detections cover the pixels nearer than this.
const ROOM_DETECTION_M: f32 = 2.5;

pub(super) struct World {
    boxes: Vec<SceneBox>,
    pub camera: Intrinsics,
    pub pose: PlanarPose,
    seq: u64,
    forward_step_m: f32,
    turn_rad: f32,
    agent_radius_m: f32,
}

fn wall(min: [f32; 2], max: [f32; 2]) -> SceneBox {
    SceneBox::new(
        "wall",
        [min[0], min[1], 0.0],
        [max[0], max[1], WALL_HEIGHT_M],
    )
}

impl World {
    pub fn new(forward_step_m: f32, turn_rad: f32, agent_radius_m: f32) -> Self {
        let w = WALL_HALF_M;
        let mut boxes = vec![
            wall([-w, -w], [FAR_X_M + w, w]),
            wall([-w, SIDE_Y_M - w], [FAR_X_M + w, SIDE_Y_M + w]),
            wall([-w, -w], [w, SIDE_Y_M + w]),
            wall([FAR_X_M - w, -w], [FAR_X_M + w, SIDE_Y_M + w]),
            wall([ROOM_B_X_M - w, -w], [ROOM_B_X_M + w, DOOR_Y_M[0]]),
            wall(
                [ROOM_B_X_M - w, DOOR_Y_M[1]],
                [ROOM_B_X_M + w, SIDE_Y_M + w],
            ),
        ];
        for (label, min, max) in [
            ("bed", [3.2, 0.3, 0.0], [4.6, 1.6, 0.55]),
            ("nightstand", [4.1, 1.8, 0.0], [4.6, 2.2, 0.6]),
            ("chair", [2.0, 3.1, 0.0], [2.5, 3.6, 0.9]),
            ("desk", [2.6, 3.2, 0.0], [3.8, 3.8, 0.75]),
            ("lamp", [0.3, 3.3, 0.0], [0.6, 3.6, 1.4]),
            ("sofa", [6.0, 3.0, 0.0], [7.8, 3.8, 0.8]),
            ("tv", [6.3, 0.2, 0.0], [7.3, 0.5, 1.1]),
            ("toilet", [8.2, 0.4, 0.0], [8.8, 1.0, 0.7]),
        ] {
            boxes.push(SceneBox::new(label, min, max));
        }
        Self {
            boxes,
            camera: Intrinsics::from_hfov(128, 96, ROOM_HFOV_RAD),
            pose: PlanarPose {
                xy_m: [1.2, 1.4],
                yaw_rad: 0.3,
            },
            seq: 0,
            forward_step_m,
            turn_rad,
            agent_radius_m,
        }
    }

    /// The frame at the current pose. Detection scores differ per box (0.6 to 0.9), and
    /// every fourth of the first twelve frames also detects "bedroom" on the pixels nearer
    /// than [`ROOM_DETECTION_M`] (room A only, from the start pose).
    pub fn frame(&mut self) -> Frame {
        self.seq += 1;
        let pose = Pose::horizontal(
            [self.pose.xy_m[0], self.pose.xy_m[1], CAMERA_HEIGHT_M],
            self.pose.yaw_rad,
        );
        let (depth, hits) = render_boxes(&self.camera, &pose, &self.boxes);
        let mut detections = detections_from_hits(&self.camera, &self.boxes, &hits, 40, 0.8);
        for d in &mut detections {
            let label_len = d.label.len() as f32;
            d.score = 0.6 + 0.3 * (label_len % 4.0) / 3.0;
        }
        if self.seq.is_multiple_of(4) && self.seq <= 12 {
            let k = &self.camera;
            let near: Vec<bool> = depth
                .iter()
                .map(|&d| d > 0.0 && d < ROOM_DETECTION_M)
                .collect();
            if let Some(mask) = Mask::from_rowmajor(&near, k.width, k.height) {
                detections.push(Detection {
                    label: "bedroom".to_string(),
                    score: 0.7,
                    bbox: [0.0, 0.0, k.width as f32, k.height as f32],
                    mask: Some(mask),
                });
            }
        }
        frame(self.seq, &self.camera, pose, depth, detections)
    }

    /// Executes `action`: turns always succeed, a forward step only when the agent's disk
    /// would touch no box there.
    pub fn apply(&mut self, action: Action) {
        match action {
            Action::TurnLeft => self.pose.yaw_rad += self.turn_rad,
            Action::TurnRight => self.pose.yaw_rad -= self.turn_rad,
            Action::MoveForward => {
                let (s, c) = self.pose.yaw_rad.sin_cos();
                let next = [
                    self.pose.xy_m[0] + c * self.forward_step_m,
                    self.pose.xy_m[1] + s * self.forward_step_m,
                ];
                if !self.blocked(next) {
                    self.pose.xy_m = next;
                }
            }
            Action::Stop => {}
        }
    }

    fn blocked(&self, xy_m: [f32; 2]) -> bool {
        let r = self.agent_radius_m;
        self.boxes.iter().any(|b| {
            let dx = (b.min[0] - xy_m[0]).max(xy_m[0] - b.max[0]).max(0.0);
            let dy = (b.min[1] - xy_m[1]).max(xy_m[1] - b.max[1]).max(0.0);
            dx * dx + dy * dy < r * r
        })
    }
}
