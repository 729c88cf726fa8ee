//! SG-Nav's decision reasoning over subgraphs: the four-step hierarchical chain of thought
//! gives each subgraph a predicted distance d to the goal and P_sub = 1/d; a frontier
//! scores P_fro = Σ_j P_sub_j / D_ij, and a goal candidate's credibility accumulates
//! S_k = C_k · Σ_j P_sub_j / D_j over observations (the paper's re-perception).
//!
//! Answers are cached by subgraph signature, so only subgraphs whose content changed are
//! asked again.

use super::{CotAnswer, Reasoner};
use crate::geom::distance_m;
use crate::graph::{EdgeKind, NodeKind, Provenance, Subgraph};
use std::collections::BTreeMap;

/// Predicted distances are clamped here: a zero would make P_sub infinite.
const MIN_DISTANCE_M: f32 = 0.3;
/// Distances between a frontier (or candidate) and a subgraph centre are clamped here, so
/// one subgraph right at a frontier cannot drown all the others.
const MIN_SPATIAL_M: f32 = 0.5;

/// Clamps a predicted distance so P_sub stays finite.
pub fn clamp_distance_m(d: f32) -> f32 {
    if d.is_finite() {
        d.max(MIN_DISTANCE_M)
    } else {
        MIN_DISTANCE_M
    }
}

/// The outcome of the chain of thought for one subgraph.
#[derive(Debug, Clone, PartialEq)]
pub struct SubgraphScore {
    pub center: String,
    pub center_label: String,
    pub center_xy_m: [f32; 2],
    /// Predicted distance from this subgraph to the goal.
    pub distance_m: f32,
    pub p_sub: f32,
    pub reason: String,
    pub nodes: Vec<String>,
    pub edges: Vec<String>,
    pub signature: u64,
    /// Who answered: `llm`, or `rule` for the embedded reasoner (also when it stood in).
    pub provenance: Provenance,
    /// False while the answer is the embedded reasoner's stand-in for an LLM answer.
    pub settled: bool,
}

/// Per-session cache of chain-of-thought answers and the count of reasoner questions.
#[derive(Debug, Clone, Default)]
pub struct CotCache {
    answers: BTreeMap<u64, super::Judged<CotAnswer>>,
    /// Chains of thought run for a new signature (each is four questions in the paper's
    /// protocol).
    pub chains_run: u64,
    pub cache_hits: u64,
    /// Chains re-asked because their last answer was provisional.
    pub chains_resumed: u64,
    /// Scores that used a provisional answer (the embedded reasoner standing in).
    pub provisional_scores: u64,
}

/// "a REL b" sentences for a subgraph's edges, as the prompts and explanations show them.
pub fn describe_edges(sg: &Subgraph) -> Vec<String> {
    let label = |id: &str| {
        sg.nodes
            .iter()
            .find(|n| n.id == id)
            .map(|n| n.label.clone())
            .unwrap_or_else(|| id.to_string())
    };
    sg.edges
        .iter()
        .map(|e| format!("{} {} {}", label(&e.source), e.relation, label(&e.target)))
        .collect()
}

/// The four steps of the paper's hierarchical chain of thought, answered by `reasoner`:
/// (1) the typical distance between the centre object and the goal; (2) a question about
/// the subgraph, naming its object most tied to the goal; (3) the answer read off the
/// subgraph's nodes and edges (and its room); (4) the subgraph's distance to the goal.
pub fn table_chain_of_thought<R: Reasoner + ?Sized>(
    reasoner: &R,
    sg: &Subgraph,
    goal: &str,
) -> CotAnswer {
    let center = sg.center_label.as_str();
    let d_center = reasoner.distance_m(center, goal).max(MIN_DISTANCE_M);
    let center_xy = sg
        .nodes
        .first()
        .map(|n| [n.position[0], n.position[1]])
        .unwrap_or([0.0, 0.0]);
    // Step 2: the neighbour that would bring the goal closest is what to ask about.
    let mut best_neighbor: Option<(f32, &str, Option<&str>)> = None;
    for n in sg
        .nodes
        .iter()
        .skip(1)
        .filter(|n| n.kind == NodeKind::Object)
    {
        let gap = ((n.position[0] - center_xy[0]).powi(2) + (n.position[1] - center_xy[1]).powi(2))
            .sqrt() as f32;
        let via = reasoner.distance_m(&n.label, goal) + gap;
        let relation = sg
            .edges
            .iter()
            .find(|e| {
                e.kind != EdgeKind::Affiliation
                    && ((e.source == sg.center && e.target == n.id)
                        || (e.target == sg.center && e.source == n.id))
            })
            .map(|e| e.relation.as_str());
        if best_neighbor.is_none_or(|(d, _, _)| via < d) {
            best_neighbor = Some((via, n.label.as_str(), relation));
        }
    }
    let room = sg.nodes.iter().find(|n| n.kind == NodeKind::Room);
    let mut distance_m = d_center;
    let mut reason = format!("a {goal} is typically {d_center:.1} m from a {center}");
    // Step 3: answers from the subgraph.
    if let Some((via, label, relation)) = best_neighbor {
        match relation {
            Some(rel) => reason.push_str(&format!("; the {center} has a {label} {rel} it")),
            None => reason.push_str(&format!("; a {label} is nearby")),
        }
        if via < distance_m {
            distance_m = via;
            reason.push_str(&format!(", which puts the {goal} about {via:.1} m away"));
        }
    }
    if let Some(room) = room {
        let prior = reasoner.room_prior(&room.label, goal).clamp(0.0, 1.0);
        // Step 4: a room that usually holds the goal pulls the estimate in, one that
        // rarely does pushes it out (x0.5 .. x1.5).
        distance_m *= 1.5 - prior;
        reason.push_str(&format!(
            "; it is in a {} (prior {prior:.2} for a {goal})",
            room.label
        ));
    }
    CotAnswer {
        distance_m: distance_m.max(MIN_DISTANCE_M),
        reason,
    }
}

impl CotCache {
    /// Scores every subgraph, asking the reasoner only for signatures not seen before.
    /// Subgraphs centred on a goal-labelled object are left out: they are candidates, not
    /// context.
    /// Whether some answer is provisional, so scoring should run again on a later frame
    /// even if the graph did not change.
    pub fn has_provisional(&self) -> bool {
        self.answers.values().any(|a| !a.settled)
    }

    pub fn score(
        &mut self,
        reasoner: &dyn Reasoner,
        subgraphs: &[Subgraph],
        goal: &str,
    ) -> Vec<SubgraphScore> {
        let mut out = Vec::with_capacity(subgraphs.len());
        for sg in subgraphs.iter().filter(|s| s.center_label != goal) {
            let answer = match self.answers.get(&sg.signature) {
                Some(a) if a.settled => {
                    self.cache_hits += 1;
                    a.clone()
                }
                previous => {
                    if previous.is_some() {
                        self.chains_resumed += 1;
                    } else {
                        self.chains_run += 1;
                    }
                    let a = reasoner.chain_of_thought(sg, goal);
                    self.answers.insert(sg.signature, a.clone());
                    a
                }
            };
            if !answer.settled {
                self.provisional_scores += 1;
            }
            let center_xy_m = sg
                .nodes
                .first()
                .map(|n| [n.position[0] as f32, n.position[1] as f32])
                .unwrap_or([0.0, 0.0]);
            out.push(SubgraphScore {
                center: sg.center.clone(),
                center_label: sg.center_label.clone(),
                center_xy_m,
                distance_m: clamp_distance_m(answer.value.distance_m),
                p_sub: 1.0 / clamp_distance_m(answer.value.distance_m),
                reason: answer.value.reason,
                nodes: sg.nodes.iter().map(|n| n.label.clone()).collect(),
                edges: describe_edges(sg),
                signature: sg.signature,
                provenance: answer.provenance,
                settled: answer.settled,
            });
        }
        out
    }
}

/// P_fro = Σ_j P_sub_j / D_ij for a frontier at `xy`.
pub fn frontier_score(scores: &[SubgraphScore], xy: [f32; 2]) -> f32 {
    scores
        .iter()
        .map(|s| s.p_sub / distance_m(s.center_xy_m, xy).max(MIN_SPATIAL_M))
        .sum()
}

/// P_sub of a subgraph the reasoner knows nothing about (the 3 m default distance): the
/// support a candidate gets when there is no scene context around it yet.
const NEUTRAL_P_SUB: f32 = 1.0 / 3.0;

/// Σ_j P_sub_j / D_j around a goal candidate at `xy`, excluding the candidate's own node,
/// normalised by Σ_j 1 / D_j. The paper's raw sum grows with the number of objects in the
/// graph, so with a fixed S_thres a cluttered house would accept any candidate at first
/// sight; normalised, it is the distance-weighted mean P_sub of the context: how strongly
/// the surroundings predict the goal, independent of how many objects there are.
pub fn context_support(scores: &[SubgraphScore], xy: [f32; 2], candidate_node: &str) -> f32 {
    let (weighted, weights) = scores
        .iter()
        .filter(|s| s.center != candidate_node)
        .map(|s| {
            let w = 1.0 / distance_m(s.center_xy_m, xy).max(MIN_SPATIAL_M);
            (s.p_sub * w, w)
        })
        .fold((0.0, 0.0), |(a, b), (x, w)| (a + x, b + w));
    if weights <= 0.0 {
        NEUTRAL_P_SUB
    } else {
        weighted / weights
    }
}

/// "frontier scored 0.42, 3.1 m. Toward the toilet: the sink subgraph puts it 1.0 m away
/// (reason); the towel subgraph 1.5 m; ... 12 subgraphs scored, 9 by the LLM."
pub fn summary_paragraph(
    headline: &str,
    goal: &str,
    nearest: &[&SubgraphScore],
    all: &[SubgraphScore],
) -> String {
    let mut s = format!("{headline}.");
    for (i, sg) in nearest.iter().enumerate() {
        if i == 0 {
            s.push_str(&format!(
                " Toward the {goal}: the {} subgraph puts it {:.1} m away ({})",
                sg.center_label, sg.distance_m, sg.reason
            ));
        } else {
            s.push_str(&format!(
                "; the {} subgraph {:.1} m",
                sg.center_label, sg.distance_m
            ));
        }
    }
    let by_llm = all
        .iter()
        .filter(|s| s.provenance == Provenance::Llm)
        .count();
    s.push_str(&format!(
        ". {} subgraphs scored, {by_llm} by the LLM.",
        all.len()
    ));
    s
}

/// The `n` subgraphs nearest to `xy`, for explanations.
pub fn nearest(scores: &[SubgraphScore], xy: [f32; 2], n: usize) -> Vec<&SubgraphScore> {
    let mut v: Vec<&SubgraphScore> = scores.iter().collect();
    v.sort_by(|a, b| {
        distance_m(a.center_xy_m, xy)
            .total_cmp(&distance_m(b.center_xy_m, xy))
            .then(a.center.cmp(&b.center))
    });
    v.truncate(n);
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{BBox3, GraphEdge, GraphNode, Provenance};
    use crate::reasoning::EmbeddedReasoner;

    fn node(id: &str, kind: NodeKind, label: &str, xy: [f64; 2]) -> GraphNode {
        GraphNode {
            id: id.into(),
            kind,
            label: label.into(),
            confidence: 0.9,
            position: [xy[0], xy[1], 0.5],
            bbox: BBox3 {
                min: [xy[0] - 0.3, xy[1] - 0.3, 0.0],
                max: [xy[0] + 0.3, xy[1] + 0.3, 1.0],
            },
            observations: None,
            label_histogram: Vec::new(),
        }
    }

    fn subgraph(center: &str, label: &str, xy: [f64; 2], room: Option<&str>, sig: u64) -> Subgraph {
        let mut nodes = vec![node(center, NodeKind::Object, label, xy)];
        let mut edges = Vec::new();
        if let Some(r) = room {
            nodes.push(node("room-1", NodeKind::Room, r, xy));
            edges.push(GraphEdge {
                source: "room-1".into(),
                target: center.into(),
                kind: EdgeKind::Affiliation,
                relation: "contains".into(),
                range: crate::graph::EdgeRange::Short,
                provenance: Provenance::Rule,
            });
        }
        Subgraph {
            center: center.into(),
            center_label: label.into(),
            nodes,
            edges,
            signature: sig,
        }
    }

    #[test]
    fn context_near_the_goal_scores_higher_and_is_cached() {
        let r = EmbeddedReasoner::builtin().unwrap();
        let mut cache = CotCache::default();
        let sgs = vec![
            subgraph("obj-1", "sink", [0.0, 0.0], Some("bathroom"), 1),
            subgraph("obj-2", "refrigerator", [10.0, 0.0], Some("kitchen"), 2),
        ];
        let scores = cache.score(&r, &sgs, "toilet");
        assert_eq!(cache.chains_run, 2);
        let sink = &scores[0];
        let fridge = &scores[1];
        assert!(
            sink.distance_m < fridge.distance_m,
            "{sink:?} vs {fridge:?}"
        );
        assert!(sink.reason.contains("bathroom"));
        // A frontier by the sink outscores one by the fridge.
        assert!(frontier_score(&scores, [0.5, 0.0]) > frontier_score(&scores, [9.5, 0.0]));
        // The same signatures are not asked again.
        let _ = cache.score(&r, &sgs, "toilet");
        assert_eq!(cache.chains_run, 2);
        assert_eq!(cache.cache_hits, 2);
        // The goal's own subgraph is not context.
        let with_goal = vec![subgraph("obj-3", "toilet", [0.0, 1.0], None, 3)];
        assert!(cache.score(&r, &with_goal, "toilet").is_empty());
        assert_eq!(nearest(&scores, [9.0, 0.0], 1)[0].center, "obj-2");
        assert!(
            context_support(&scores, [0.0, 0.5], "obj-1")
                < context_support(&scores, [0.0, 0.5], "obj-9")
        );
    }
}
