//! Goal-category objects seen so far, fused in 3D across frames. A single detection is
//! only a candidate: the agent may drive toward it, but it stops only at an object that
//! was seen in enough frames to be believed.

use crate::perception::LiftedDetection;

#[derive(Debug, Clone, PartialEq)]
pub struct GoalObject {
    pub id: u32,
    pub label: String,
    /// Running mean of per-frame centroids, world metres.
    pub centroid_m: [f32; 3],
    pub min_m: [f32; 3],
    pub max_m: [f32; 3],
    pub observations: u32,
    pub score_sum: f32,
    pub first_step: u64,
    pub last_step: u64,
    /// Set when the agent reached it and could not confirm it, or could not reach it.
    pub rejected: Option<String>,
}

impl GoalObject {
    pub fn mean_score(&self) -> f32 {
        if self.observations == 0 {
            0.0
        } else {
            self.score_sum / self.observations as f32
        }
    }

    /// Top-down distance from `xy` to the object's footprint rectangle.
    pub fn footprint_distance_m(&self, xy: [f32; 2]) -> f32 {
        let dx = (self.min_m[0] - xy[0]).max(xy[0] - self.max_m[0]).max(0.0);
        let dy = (self.min_m[1] - xy[1]).max(xy[1] - self.max_m[1]).max(0.0);
        (dx * dx + dy * dy).sqrt()
    }

    pub fn node_id(&self) -> String {
        format!("obj-{}", self.id)
    }
}

#[derive(Debug, Clone, Default)]
pub struct GoalTracker {
    objects: Vec<GoalObject>,
    next_id: u32,
    /// Bumped on every change, so the graph endpoint can version its answer.
    pub version: u64,
}

/// Detections whose centroid is within this of an object's footprint belong to it.
const ASSOCIATION_RADIUS_M: f32 = 0.6;
/// Keeps a noisy far-away view from stretching an object's box across the room.
const MAX_OBJECT_EXTENT_M: f32 = 4.0;

impl GoalTracker {
    pub fn objects(&self) -> &[GoalObject] {
        &self.objects
    }

    /// Fuses this frame's lifted goal detections; each object counts at most one
    /// observation per frame.
    pub fn observe(&mut self, detections: &[(LiftedDetection, f32, String)], step: u64) {
        let mut touched: Vec<u32> = Vec::new();
        for (lifted, score, label) in detections {
            if lifted.is_empty() {
                continue;
            }
            let c = [lifted.centroid.x, lifted.centroid.y, lifted.centroid.z];
            let near = self
                .objects
                .iter_mut()
                .filter(|o| o.label == *label)
                .map(|o| {
                    let d = o.footprint_distance_m([c[0], c[1]]);
                    (d, o)
                })
                .filter(|(d, _)| *d <= ASSOCIATION_RADIUS_M)
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let lo = [lifted.aabb_min.x, lifted.aabb_min.y, lifted.aabb_min.z];
            let hi = [lifted.aabb_max.x, lifted.aabb_max.y, lifted.aabb_max.z];
            match near {
                Some((_, o)) => {
                    if touched.contains(&o.id) {
                        continue;
                    }
                    touched.push(o.id);
                    let n = o.observations as f32;
                    for i in 0..3 {
                        o.centroid_m[i] = (o.centroid_m[i] * n + c[i]) / (n + 1.0);
                        o.min_m[i] = o.min_m[i]
                            .min(lo[i])
                            .max(o.centroid_m[i] - MAX_OBJECT_EXTENT_M / 2.0);
                        o.max_m[i] = o.max_m[i]
                            .max(hi[i])
                            .min(o.centroid_m[i] + MAX_OBJECT_EXTENT_M / 2.0);
                    }
                    o.observations += 1;
                    o.score_sum += score;
                    o.last_step = step;
                }
                None => {
                    let id = self.next_id;
                    self.next_id += 1;
                    touched.push(id);
                    self.objects.push(GoalObject {
                        id,
                        label: label.clone(),
                        centroid_m: c,
                        min_m: lo,
                        max_m: hi,
                        observations: 1,
                        score_sum: *score,
                        first_step: step,
                        last_step: step,
                        rejected: None,
                    });
                }
            }
        }
        if !touched.is_empty() {
            self.version += 1;
        }
    }

    /// The object to go for: most observed among the not rejected, then nearest.
    pub fn best(&self, agent_xy: [f32; 2]) -> Option<&GoalObject> {
        self.objects
            .iter()
            .filter(|o| o.rejected.is_none())
            .min_by(|a, b| {
                b.observations.cmp(&a.observations).then(
                    a.footprint_distance_m(agent_xy)
                        .total_cmp(&b.footprint_distance_m(agent_xy)),
                )
            })
    }

    pub fn reject(&mut self, id: u32, reason: String) {
        if let Some(o) = self.objects.iter_mut().find(|o| o.id == id) {
            o.rejected = Some(reason);
            self.version += 1;
        }
    }
}
