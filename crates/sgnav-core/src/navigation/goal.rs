//! Goal candidates: objects of the scene graph (confirmed or not yet) whose label is the
//! goal's. A single sighting is only a candidate: the agent may drive toward it, but stops
//! only at one the policy believes (enough sightings, or enough credibility).

use crate::graph::ObjectView;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GoalObject {
    pub id: u32,
    pub node_id: String,
    pub label: String,
    pub centroid_m: [f32; 3],
    pub min_m: [f32; 3],
    pub max_m: [f32; 3],
    pub observations: u32,
    pub confidence: f32,
    pub last_step: u64,
    /// Whether the graph confirmed it as a node.
    pub confirmed: bool,
    /// The last step it was detected as the goal, and that detection's score.
    pub goal_seen_step: Option<u64>,
    pub goal_score: f32,
    /// The last step it was detected as some other label (a contradiction when it is now).
    pub other_label_step: Option<u64>,
}

impl GoalObject {
    pub fn from_view(v: &ObjectView, confirmed: bool) -> Self {
        Self {
            id: v.id,
            node_id: v.node_id.clone(),
            label: v.label.clone(),
            centroid_m: v.centroid_m,
            min_m: v.aabb_min_m,
            max_m: v.aabb_max_m,
            observations: v.observations,
            confidence: v.confidence,
            last_step: v.last_step,
            confirmed,
            goal_seen_step: v
                .labels
                .iter()
                .find(|l| l.label == v.label)
                .map(|l| l.last_step),
            goal_score: v
                .labels
                .iter()
                .find(|l| l.label == v.label)
                .map_or(0.0, |l| l.last_score),
            other_label_step: v
                .labels
                .iter()
                .filter(|l| l.label != v.label)
                .map(|l| l.last_step)
                .max(),
        }
    }

    /// Whether it was detected as the goal at `step`.
    pub fn seen_as_goal_at(&self, step: u64) -> bool {
        self.goal_seen_step == Some(step)
    }

    /// Whether it was detected as another label at `step`.
    pub fn contradicted_at(&self, step: u64) -> bool {
        self.other_label_step == Some(step)
    }

    /// Top-down distance from `xy` to the object's footprint rectangle.
    pub fn footprint_distance_m(&self, xy: [f32; 2]) -> f32 {
        let dx = (self.min_m[0] - xy[0]).max(xy[0] - self.max_m[0]).max(0.0);
        let dy = (self.min_m[1] - xy[1]).max(xy[1] - self.max_m[1]).max(0.0);
        (dx * dx + dy * dy).sqrt()
    }
}

/// The candidate to go for: most observed, then nearest; rejected ids are skipped.
pub fn best_candidate<'a>(
    candidates: &'a [GoalObject],
    rejected: &[u32],
    agent_xy: [f32; 2],
) -> Option<&'a GoalObject> {
    candidates
        .iter()
        .filter(|o| !rejected.contains(&o.id))
        .min_by(|a, b| {
            b.observations
                .cmp(&a.observations)
                .then(
                    a.footprint_distance_m(agent_xy)
                        .total_cmp(&b.footprint_distance_m(agent_xy)),
                )
                .then(a.id.cmp(&b.id))
        })
}
