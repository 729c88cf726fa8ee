//! Scores the service's scene graph against a house's ground truth after a full
//! exploration: object-node precision and recall, and rooms: their count against the
//! house's, which room each object is assigned to, and each room's type.
//!
//! - A node matches a ground-truth object when their labels agree (lower-case, spaces) and
//!   the node's centre lies within the object's footprint grown by [`MATCH_MARGIN_M`]; each
//!   object matches at most one node. Recall counts objects whose largest side is at least
//!   [`MIN_OBJECT_SIZE_M`] (the authors keep objects over 0.4 m) and whose bottom is below
//!   the camera, so the detector could see them.
//! - A room node stands for the ground-truth room that holds its centre. Room-type accuracy
//!   is the share of room nodes whose label is that room's type; the room count is exact when
//!   the graph has as many room nodes as the house has rooms.
//! - Object-to-room assignment: for every matched object node, whether the room node it is
//!   affiliated with stands for the room that holds the object (no affiliation counts as
//!   wrong).
//!
//! The detector keeps its misses, confusions and depth noise but makes no goal false
//! positives here: one would end the exploration.

use super::client::NavClient;
use super::episode::{Episode, HouseEnv};
use super::play::{EpisodeSettings, run_episode_with};
use serde::Serialize;
use sgnav_client::wire::{EdgeKind, NodeKind, SceneGraph};
use std::collections::BTreeMap;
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
    pub gt_rooms: usize,
    pub room_nodes: usize,
    pub rooms_correct: usize,
    /// Matched object nodes whose room node stands for the object's room.
    pub objects_assigned_correctly: usize,
    pub precision: f64,
    pub recall: f64,
    pub room_accuracy: f64,
    pub assignment_accuracy: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct GraphEvalReport {
    pub houses: Vec<HouseGraphScore>,
    pub precision: f64,
    pub placement_precision: f64,
    pub recall: f64,
    pub room_accuracy: f64,
    pub assignment_accuracy: f64,
    /// Houses whose graph has exactly as many room nodes as the house has rooms.
    pub exact_room_count_houses: usize,
    pub under_segmented_houses: usize,
    pub over_segmented_houses: usize,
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
    graph: &SceneGraph,
    steps: u32,
    end_reason: String,
) -> HouseGraphScore {
    let house = &env.house;
    let gt: Vec<usize> = house
        .objects
        .iter()
        .enumerate()
        .filter(|(_, o)| {
            let size = 2.0 * o.half_extents_m.iter().copied().fold(0.0, f64::max);
            size >= MIN_OBJECT_SIZE_M && o.as_box().bottom_m() < 0.88
        })
        .map(|(i, _)| i)
        .collect();
    // The ground-truth room each room node stands for.
    let room_of_node: BTreeMap<&str, Option<usize>> = graph
        .nodes
        .iter()
        .filter(|n| n.kind == NodeKind::Room)
        .map(|n| {
            (
                n.id.as_str(),
                house.room_index_at([n.position[0], n.position[1]]),
            )
        })
        .collect();
    let node_room: BTreeMap<&str, &str> = graph
        .edges
        .iter()
        .filter(|e| e.kind == EdgeKind::Affiliation && room_of_node.contains_key(e.source.as_str()))
        .map(|e| (e.target.as_str(), e.source.as_str()))
        .collect();
    let mut taken = vec![false; house.objects.len()];
    let (mut object_nodes, mut matched, mut placed, mut assigned) = (0, 0, 0, 0);
    for n in graph.nodes.iter().filter(|n| n.kind == NodeKind::Object) {
        object_nodes += 1;
        let xy = [n.position[0], n.position[1]];
        let near: Vec<usize> = house
            .objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.as_box().footprint_distance_m(xy) <= MATCH_MARGIN_M)
            .map(|(i, _)| i)
            .collect();
        if !near.is_empty() {
            placed += 1;
        }
        let hit = near
            .iter()
            .copied()
            .filter(|&i| !taken[i] && norm(&house.objects[i].category) == norm(&n.label))
            .min_by(|&a, &b| {
                let da = house.objects[a].as_box().footprint_distance_m(xy);
                let db = house.objects[b].as_box().footprint_distance_m(xy);
                da.total_cmp(&db)
            });
        if let Some(i) = hit {
            taken[i] = true;
            matched += 1;
            let o = &house.objects[i];
            let truth = house.room_index_at([o.center_m[0], o.center_m[1]]);
            let given = node_room
                .get(n.id.as_str())
                .and_then(|room| room_of_node.get(room).copied().flatten());
            if truth.is_some() && given == truth {
                assigned += 1;
            }
        }
    }
    let recalled = gt.iter().filter(|&&i| taken[i]).count();
    let mut rooms_correct = 0;
    for n in graph.nodes.iter().filter(|n| n.kind == NodeKind::Room) {
        let truth = room_of_node.get(n.id.as_str()).copied().flatten();
        if truth
            .and_then(|r| house.rooms.get(r))
            .is_some_and(|room| norm(&room.room_type) == norm(&n.label))
        {
            rooms_correct += 1;
        }
    }
    HouseGraphScore {
        house_id: house.id.clone(),
        explored_steps: steps,
        end_reason,
        object_nodes,
        matched_nodes: matched,
        placed_nodes: placed,
        gt_objects: gt.len(),
        recalled_objects: recalled,
        gt_rooms: house.rooms.len(),
        room_nodes: room_of_node.len(),
        rooms_correct,
        objects_assigned_correctly: assigned,
        precision: ratio(matched, object_nodes),
        recall: ratio(recalled, gt.len()),
        room_accuracy: ratio(rooms_correct, room_of_node.len()),
        assignment_accuracy: ratio(assigned, matched),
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
        let (r, graph) = run_episode_with(client, env.clone(), ep, "fbe", sim, true).await?;
        let graph = graph.unwrap_or(SceneGraph {
            session_id: String::new(),
            version: 0,
            nodes: Vec::new(),
            edges: Vec::new(),
        });
        houses.push(score_house(env, &graph, r.steps, r.end_reason));
    }
    let sum = |f: &dyn Fn(&HouseGraphScore) -> usize| houses.iter().map(f).sum::<usize>();
    let count = |f: &dyn Fn(&HouseGraphScore) -> bool| houses.iter().filter(|h| f(h)).count();
    Ok(GraphEvalReport {
        precision: ratio(sum(&|h| h.matched_nodes), sum(&|h| h.object_nodes)),
        placement_precision: ratio(sum(&|h| h.placed_nodes), sum(&|h| h.object_nodes)),
        recall: ratio(sum(&|h| h.recalled_objects), sum(&|h| h.gt_objects)),
        room_accuracy: ratio(sum(&|h| h.rooms_correct), sum(&|h| h.room_nodes)),
        assignment_accuracy: ratio(
            sum(&|h| h.objects_assigned_correctly),
            sum(&|h| h.matched_nodes),
        ),
        exact_room_count_houses: count(&|h| h.room_nodes == h.gt_rooms),
        under_segmented_houses: count(&|h| h.room_nodes < h.gt_rooms),
        over_segmented_houses: count(&|h| h.room_nodes > h.gt_rooms),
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
        "| house | steps | object nodes | precision | GT objects ≥ {} m | recall | rooms (GT) | room nodes | room-type accuracy | assignment accuracy |",
        r.min_object_size_m
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for h in &r.houses {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.2} | {} | {:.2} | {} | {} | {:.2} | {:.2} |",
            h.house_id,
            h.explored_steps,
            h.object_nodes,
            h.precision,
            h.gt_objects,
            h.recall,
            h.gt_rooms,
            h.room_nodes,
            h.room_accuracy,
            h.assignment_accuracy
        );
    }
    let n = r.houses.len().max(1) as f64;
    let _ = writeln!(
        s,
        "\nAll houses: precision {:.3} (label and place; place only {:.3}), recall {:.3}, room-type accuracy {:.3}, object-to-room assignment {:.3}; exact room count in {}/{} houses ({:.0}%; {} under-, {} over-segmented).",
        r.precision,
        r.placement_precision,
        r.recall,
        r.room_accuracy,
        r.assignment_accuracy,
        r.exact_room_count_houses,
        r.houses.len(),
        100.0 * r.exact_room_count_houses as f64 / n,
        r.under_segmented_houses,
        r.over_segmented_houses
    );
    s
}
