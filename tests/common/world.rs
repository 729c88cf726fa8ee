//! A small analytic world for the integration tests: one rectangular room with walls and
//! axis-aligned boxes, a pinhole depth camera, and a robot that executes discrete actions
//! and refuses to move into walls or boxes (so a collision is observable).

#![allow(dead_code)]

use sgnav_core::geom::{Intrinsics, Pose};

#[derive(Debug, Clone)]
pub struct Box3 {
    pub label: String,
    pub min: [f32; 3],
    pub max: [f32; 3],
}

#[derive(Debug, Clone)]
pub struct Room {
    pub min_xy: [f32; 2],
    pub max_xy: [f32; 2],
    pub wall_height_m: f32,
    pub boxes: Vec<Box3>,
}

pub struct View {
    pub depth_m: Vec<f32>,
    /// Index into `room.boxes` + 1 for each pixel; 0 for floor, walls and nothing.
    pub instance: Vec<u32>,
}

impl Room {
    /// 6 x 5 m room with a table in the middle and a bed against the east wall.
    pub fn simple() -> Self {
        Self {
            min_xy: [-3.0, -2.5],
            max_xy: [3.0, 2.5],
            wall_height_m: 2.5,
            boxes: vec![
                Box3 {
                    label: "table".into(),
                    min: [-0.6, -0.4, 0.0],
                    max: [0.6, 0.4, 0.75],
                },
                Box3 {
                    label: "bed".into(),
                    min: [1.8, 0.8, 0.0],
                    max: [3.0, 2.5, 0.6],
                },
            ],
        }
    }

    /// Ray from `o` along `d`: distance parameter of the nearest hit, and what was hit.
    fn cast(&self, o: [f32; 3], d: [f32; 3]) -> Option<(f32, u32)> {
        let mut best: Option<(f32, u32)> = None;
        let mut consider = |t: f32, id: u32| {
            if t > 1e-4 && best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, id));
            }
        };
        if d[2] < 0.0 {
            consider(-o[2] / d[2], 0);
        }
        // Walls: the inside of the room's box; the ray leaves through one of them.
        for axis in 0..2 {
            if d[axis] != 0.0 {
                for plane in [self.min_xy[axis], self.max_xy[axis]] {
                    let t = (plane - o[axis]) / d[axis];
                    let z = o[2] + t * d[2];
                    if t > 0.0 && (0.0..=self.wall_height_m).contains(&z) {
                        consider(t, 0);
                    }
                }
            }
        }
        for (i, b) in self.boxes.iter().enumerate() {
            let mut t0 = f32::NEG_INFINITY;
            let mut t1 = f32::INFINITY;
            let mut hit = true;
            for a in 0..3 {
                if d[a].abs() < 1e-9 {
                    if o[a] < b.min[a] || o[a] > b.max[a] {
                        hit = false;
                        break;
                    }
                } else {
                    let ta = (b.min[a] - o[a]) / d[a];
                    let tb = (b.max[a] - o[a]) / d[a];
                    t0 = t0.max(ta.min(tb));
                    t1 = t1.min(ta.max(tb));
                }
            }
            if hit && t0 <= t1 && t1 > 0.0 {
                consider(t0.max(0.0), i as u32 + 1);
            }
        }
        best
    }

    pub fn render(&self, k: &Intrinsics, pose: &Pose) -> View {
        let o = pose.iso.translation.vector;
        let n = (k.width * k.height) as usize;
        let mut depth_m = Vec::with_capacity(n);
        let mut instance = Vec::with_capacity(n);
        for v in 0..k.height {
            for u in 0..k.width {
                let r = k.ray(u as f32, v as f32);
                let d = pose.iso.rotation * r;
                match self.cast([o.x, o.y, o.z], [d.x, d.y, d.z]) {
                    // r has z = 1 in the camera frame, so t is the optical-axis depth.
                    Some((t, id)) if t <= 10.0 => {
                        depth_m.push(t);
                        instance.push(id);
                    }
                    _ => {
                        depth_m.push(0.0);
                        instance.push(0);
                    }
                }
            }
        }
        View { depth_m, instance }
    }

    /// Whether a disk robot of `radius_m` at `xy` overlaps a wall or a box.
    pub fn collides(&self, xy: [f32; 2], radius_m: f32) -> bool {
        if xy[0] - radius_m < self.min_xy[0]
            || xy[0] + radius_m > self.max_xy[0]
            || xy[1] - radius_m < self.min_xy[1]
            || xy[1] + radius_m > self.max_xy[1]
        {
            return true;
        }
        self.boxes.iter().any(|b| {
            let dx = (b.min[0] - xy[0]).max(xy[0] - b.max[0]).max(0.0);
            let dy = (b.min[1] - xy[1]).max(xy[1] - b.max[1]).max(0.0);
            dx * dx + dy * dy < radius_m * radius_m
        })
    }

    /// Top-down distance from `xy` to the footprint of box `i`.
    pub fn footprint_distance_m(&self, i: usize, xy: [f32; 2]) -> f32 {
        let b = &self.boxes[i];
        let dx = (b.min[0] - xy[0]).max(xy[0] - b.max[0]).max(0.0);
        let dy = (b.min[1] - xy[1]).max(xy[1] - b.max[1]).max(0.0);
        (dx * dx + dy * dy).sqrt()
    }

    pub fn floor_area_m2(&self) -> f32 {
        (self.max_xy[0] - self.min_xy[0]) * (self.max_xy[1] - self.min_xy[1])
    }
}

/// A robot driven by the service's discrete actions.
#[derive(Debug, Clone, Copy)]
pub struct Robot {
    pub xy: [f32; 2],
    pub yaw_rad: f32,
    pub camera_height_m: f32,
    pub radius_m: f32,
    pub step_m: f32,
    pub turn_rad: f32,
}

impl Robot {
    pub fn new(xy: [f32; 2], yaw_rad: f32) -> Self {
        Self {
            xy,
            yaw_rad,
            camera_height_m: 0.88,
            radius_m: 0.18,
            step_m: 0.25,
            turn_rad: 30f32.to_radians(),
        }
    }

    pub fn pose(&self) -> Pose {
        Pose::horizontal([self.xy[0], self.xy[1], self.camera_height_m], self.yaw_rad)
    }

    /// Applies an action; returns true when a forward step was blocked.
    pub fn apply(&mut self, action: &str, room: &Room) -> bool {
        match action {
            "move_forward" => {
                let next = [
                    self.xy[0] + self.step_m * self.yaw_rad.cos(),
                    self.xy[1] + self.step_m * self.yaw_rad.sin(),
                ];
                if room.collides(next, self.radius_m) {
                    return true;
                }
                self.xy = next;
            }
            "turn_left" => self.yaw_rad += self.turn_rad,
            "turn_right" => self.yaw_rad -= self.turn_rad,
            _ => {}
        }
        false
    }
}
