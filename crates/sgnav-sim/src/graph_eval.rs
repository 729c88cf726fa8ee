//! Scores the service's scene graph against a house's ground truth after a full
//! exploration: object-node precision and recall, and room-type accuracy.
//!
//! A node matches a ground-truth object when their labels agree (lower-case, spaces) and
//! the node's centre lies within the object's footprint grown by [`MATCH_MARGIN_M`]; each
//! object matches at most one node. Recall counts objects whose largest side is at least
//! [`MIN_OBJECT_SIZE_M`] (the authors keep objects over 0.4 m) and whose bottom is below
//! the camera, so the detector could see them. The detector keeps its misses, confusions
//! and depth noise but makes no goal false positives here: one would end the exploration.

use super::client::NavClient;
use super::episode::{Episode, HouseEnv};
use super::play::{EpisodeSettings, run_episode_with};
use serde::Serialize;
use std::fmt::Write as _;
use std::sync::Arc;

pub const MATCH_MARGIN_M: f64 = 0.5;
pub const MIN_OBJECT_SIZE_M: f64 = 0.4;
/// A goal no house has, so the agent explores until no frontier is left.
pub const EXPLORE_GOAL: &str = "unicorn";

#[derive(Debug, Clone, Serialize)]
pub struct HouseGraphScore {
    pub house_id: String,
    pub explored_steps: u32,
    pub end_reason: String,
    pub object_nodes: usize,
    pub matched_nodes: usize,
    /// Nodes within the margin of some object, whatever its label.
    pub placed_nodes: usize,
    pub gt_objects: usize,
    pub recalled_objects: usize,
    pub room_nodes: usize,
    pub rooms_correct: usize,
    pub precision: f64,
    pub recall: f64,
    pub room_accuracy: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct GraphEvalReport {
    pub houses: Vec<HouseGraphScore>,
    pub precision: f64,
    pub placement_precision: f64,
    pub recall: f64,
    pub room_accuracy: f64,
    pub min_object_size_m: f64,
    pub match_margin_m: f64,
}

fn norm(s: &str) -> String {
    s.trim().to_lowercase().replace('_', " ")
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        0.0
    } else {
        (a as f64 / b as f64 * 1e4).round() / 1e4
    }
}

pub fn score_house(
    env: &HouseEnv,
    nodes: &[(String, String, [f64; 3])],
    steps: u32,
    end_reason: String,
) -> HouseGraphScore {
    let objects: Vec<(usize, &super::scene::SceneObject)> =
        env.house.objects.iter().enumerate().collect();
    let gt: Vec<usize> = objects
        .iter()
        .filter(|(_, o)| {
            let b = o.as_box();
            let size = 2.0 * o.half_extents_m.iter().copied().fold(0.0, f64::max);
            size >= MIN_OBJECT_SIZE_M && b.bottom_m() < 0.88
        })
        .map(|(i, _)| *i)
        .collect();
    let object_nodes: Vec<&(String, String, [f64; 3])> =
        nodes.iter().filter(|n| n.0 == "object").collect();
    let mut taken = vec![false; env.house.objects.len()];
    let mut matched = 0;
    let mut placed = 0;
    for (_, label, p) in &object_nodes {
        let xy = [p[0], p[1]];
        let near: Vec<usize> = objects
            .iter()
            .filter(|(_, o)| o.as_box().footprint_distance_m(xy) <= MATCH_MARGIN_M)
            .map(|(i, _)| *i)
            .collect();
        if !near.is_empty() {
            placed += 1;
        }
        let hit = near
            .iter()
            .copied()
            .filter(|&i| !taken[i] && norm(&env.house.objects[i].category) == norm(label))
            .min_by(|&a, &b| {
                let da = env.house.objects[a].as_box().footprint_distance_m(xy);
                let db = env.house.objects[b].as_box().footprint_distance_m(xy);
                da.total_cmp(&db)
            });
        if let Some(i) = hit {
            taken[i] = true;
            matched += 1;
        }
    }
    let recalled = gt.iter().filter(|&&i| taken[i]).count();
    let mut room_nodes = 0;
    let mut rooms_correct = 0;
    for (kind, label, p) in nodes {
        if kind != "room" {
            continue;
        }
        let Some(r) = env.house.room_index_at([p[0], p[1]]) else {
            continue;
        };
        room_nodes += 1;
        if env
            .house
            .rooms
            .get(r)
            .is_some_and(|room| norm(&room.room_type) == norm(label))
        {
            rooms_correct += 1;
        }
    }
    HouseGraphScore {
        house_id: env.house.id.clone(),
        explored_steps: steps,
        end_reason,
        object_nodes: object_nodes.len(),
        matched_nodes: matched,
        placed_nodes: placed,
        gt_objects: gt.len(),
        recalled_objects: recalled,
        room_nodes,
        rooms_correct,
        precision: ratio(matched, object_nodes.len()),
        recall: ratio(recalled, gt.len()),
        room_accuracy: ratio(rooms_correct, room_nodes),
    }
}

pub async fn run(
    client: &NavClient,
    envs: &[(Arc<HouseEnv>, Vec<Episode>)],
    sim: &Arc<EpisodeSettings>,
) -> anyhow::Result<GraphEvalReport> {
    let mut houses = Vec::new();
    for (env, episodes) in envs {
        let Some(first) = episodes.first() else {
            continue;
        };
        let ep = Episode {
            id: format!("{}-explore", env.house.id),
            goal: EXPLORE_GOAL.to_string(),
            ..first.clone()
        };
        let (r, nodes) = run_episode_with(client, env.clone(), ep, "fbe", sim, true).await?;
        houses.push(score_house(
            env,
            &nodes.unwrap_or_default(),
            r.steps,
            r.end_reason,
        ));
    }
    let sum = |f: &dyn Fn(&HouseGraphScore) -> usize| houses.iter().map(f).sum::<usize>();
    Ok(GraphEvalReport {
        precision: ratio(sum(&|h| h.matched_nodes), sum(&|h| h.object_nodes)),
        placement_precision: ratio(sum(&|h| h.placed_nodes), sum(&|h| h.object_nodes)),
        recall: ratio(sum(&|h| h.recalled_objects), sum(&|h| h.gt_objects)),
        room_accuracy: ratio(sum(&|h| h.rooms_correct), sum(&|h| h.room_nodes)),
        min_object_size_m: MIN_OBJECT_SIZE_M,
        match_margin_m: MATCH_MARGIN_M,
        houses,
    })
}

pub fn markdown(r: &GraphEvalReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## Scene graph vs ground truth after full exploration (fbe)\n"
    );
    let _ = writeln!(
        s,
        "| house | steps | object nodes | precision | GT objects ≥ {} m | recall | room nodes | room accuracy |",
        r.min_object_size_m
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for h in &r.houses {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.2} | {} | {:.2} | {} | {:.2} |",
            h.house_id,
            h.explored_steps,
            h.object_nodes,
            h.precision,
            h.gt_objects,
            h.recall,
            h.room_nodes,
            h.room_accuracy
        );
    }
    let _ = writeln!(
        s,
        "\nAll houses: precision {:.3} (label and place; place only {:.3}), recall {:.3}, room-type accuracy {:.3}.",
        r.precision, r.placement_precision, r.recall, r.room_accuracy
    );
    s
}
