//! SG-Nav's decision reasoning over subgraphs: the four-step hierarchical chain of thought
//! gives each subgraph a predicted distance d to the goal and P_sub = 1/d; a frontier
//! scores P_fro = Σ_j P_sub_j / D_ij, and a goal candidate's credibility accumulates
//! S_k = C_k · Σ_j P_sub_j / D_j over observations (the paper's re-perception).
//!
//! Answers are cached by subgraph signature, so only subgraphs whose content changed are
//! asked again.

use super::{CotAnswer, CotStep, Reasoner};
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
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SubgraphScore {
    pub center: String,
    pub center_label: String,
    pub center_xy_m: [f32; 2],
    /// Predicted distance from this subgraph to the goal.
    pub distance_m: f32,
    pub p_sub: f32,
    pub reason: String,
    /// The chain of thought's questions and answers, in order.
    pub steps: Vec<CotStep>,
    pub nodes: Vec<String>,
    pub edges: Vec<String>,
    pub signature: u64,
    /// Who answered: `llm`, or `rule` for the embedded reasoner (also when it stood in).
    pub provenance: Provenance,
    /// False while the answer is the embedded reasoner's stand-in for an LLM answer.
    pub settled: bool,
}

/// Per-session cache of chain-of-thought answers and the count of reasoner questions.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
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

/// How strongly an edge ties a neighbour to the centre, for reading the subgraph's context:
/// objects in contact (on, under, inside) belong to one arrangement, objects facing each
/// other across a room less so.
fn relation_weight(relation: Option<&str>) -> f32 {
    match relation {
        Some("on" | "under" | "inside" | "contains" | "above" | "below") => 1.0,
        Some("next to" | "near") => 0.8,
        Some(_) => 0.6,
        None => 0.5,
    }
}

/// Context weight below which the subgraph says nothing about its room.
const MIN_CONTEXT_WEIGHT: f32 = 0.5;

/// The paper's four-step hierarchical chain of thought, answered from `reasoner`'s knowledge
/// and the subgraph itself:
///
/// 1. *How far is a goal from the centre object?* The knowledge's typical distance d₁.
/// 2. *The questions this subgraph raises*: which room it is in, whether a neighbour is
///    something that goes with the goal, and what the whole arrangement (neighbours by
///    relation, the members of its groups) says about the room.
/// 3. *The answers, read off the subgraph*: the room node's type and its prior for the goal;
///    the neighbour that brings the goal nearest, d_n = d(n, goal) + its distance to the
///    centre, with the relation that links them; and the room type the arrangement implies,
///    each label weighted by how tightly its relation ties it to the centre (in contact 1.0,
///    next to 0.8, facing 0.6, group members 0.5), with that room's prior for the goal.
/// 4. *The subgraph's distance to the goal*: d = min(d₁, d_n) · (1.5 − p), where p blends the
///    room node's prior and the arrangement's (weighted by their confidences), so a room
///    that usually holds the goal halves the estimate and one that never does raises it by
///    half.
///
/// So relations and groups change the score when they carry information: a sink next to a
/// bathtub implies a bathroom (a toilet is near), a sink next to a stove a kitchen (it is
/// not), whatever the segmentation typed the room as.
pub fn table_chain_of_thought<R: Reasoner + ?Sized>(
    reasoner: &R,
    sg: &Subgraph,
    goal: &str,
) -> CotAnswer {
    let center = sg.center_label.as_str();
    let d_center = reasoner.distance_m(center, goal).max(MIN_DISTANCE_M);
    let mut steps = vec![CotStep {
        question: format!("How far is a {goal} from a {center}, usually?"),
        answer: format!("about {d_center:.1} m"),
    }];
    let center_xy = sg
        .nodes
        .first()
        .map(|n| [n.position[0], n.position[1]])
        .unwrap_or([0.0, 0.0]);
    let relation_to_center = |id: &str| {
        sg.edges
            .iter()
            .find(|e| {
                e.kind != EdgeKind::Affiliation
                    && ((e.source == sg.center && e.target == id)
                        || (e.target == sg.center && e.source == id))
            })
            .map(|e| e.relation.as_str())
    };
    // The neighbour that brings the goal nearest, and the arrangement's labels.
    let mut best_neighbor: Option<(f32, &str, Option<&str>)> = None;
    let mut context: BTreeMap<String, f32> = BTreeMap::new();
    *context.entry(center.to_string()).or_default() += 1.0;
    for n in sg.nodes.iter().skip(1) {
        match n.kind {
            NodeKind::Object => {
                let gap = ((n.position[0] - center_xy[0]).powi(2)
                    + (n.position[1] - center_xy[1]).powi(2))
                .sqrt() as f32;
                let via = reasoner.distance_m(&n.label, goal) + gap;
                let relation = relation_to_center(&n.id);
                *context.entry(n.label.clone()).or_default() += relation_weight(relation);
                if best_neighbor.is_none_or(|(d, _, _)| via < d) {
                    best_neighbor = Some((via, n.label.as_str(), relation));
                }
            }
            NodeKind::Group => {
                // A group's label names its members ("dining table + chair + chair").
                for member in n.label.split(" + ").filter(|m| !m.is_empty()) {
                    *context.entry(member.to_string()).or_default() += relation_weight(None);
                }
            }
            NodeKind::Room => {}
        }
    }
    let room = sg.nodes.iter().find(|n| n.kind == NodeKind::Room);
    let mut questions = Vec::new();
    if room.is_some() {
        questions.push(format!("Which room is the {center} in?"));
    }
    questions.push(format!(
        "Is the {center} next to something that goes with a {goal}?"
    ));
    questions.push(format!(
        "What room do the {center} and what surrounds it make?"
    ));
    steps.push(CotStep {
        question: format!("What to ask about the {center} to place a {goal}?"),
        answer: questions.join(" "),
    });
    // Step 3: the answers.
    let mut answers = Vec::new();
    let room_evidence = room.map(|r| {
        let prior = reasoner.room_prior(&r.label, goal).clamp(0.0, 1.0);
        answers.push(format!(
            "It is in a {} (a {goal} is there with prior {prior:.2}).",
            r.label
        ));
        (prior, r.confidence.clamp(0.0, 1.0) as f32)
    });
    let mut support_m = d_center;
    match best_neighbor {
        Some((via, label, relation)) => {
            let how = match relation {
                Some(rel) => format!("a {label} {rel} it"),
                None => format!("a {label} near it"),
            };
            if via < d_center {
                support_m = via;
                answers.push(format!(
                    "Yes: {how}, which puts a {goal} about {via:.1} m away."
                ));
            } else {
                answers.push(format!("Not closer: {how} ({via:.1} m from a {goal})."));
            }
        }
        None => answers.push("No neighbours are known yet.".to_string()),
    }
    let weighted: Vec<String> = context
        .iter()
        .filter(|(_, w)| **w >= MIN_CONTEXT_WEIGHT)
        .map(|(l, _)| l.clone())
        .collect();
    let context_evidence = if weighted.len() >= 2 {
        reasoner.room_type(&weighted).map(|(room_type, confidence)| {
            let prior = reasoner.room_prior(&room_type, goal).clamp(0.0, 1.0);
            answers.push(format!(
                "Together they look like a {room_type} ({confidence:.2}), where a {goal} has prior {prior:.2}."
            ));
            (prior, confidence.clamp(0.0, 1.0))
        })
    } else {
        None
    };
    if context_evidence.is_none() {
        answers.push("Too little around it to tell the room.".to_string());
    }
    steps.push(CotStep {
        question: "Answer from the subgraph's nodes, relations and groups.".to_string(),
        answer: answers.join(" "),
    });
    // Step 4: the distance, from the answers.
    let blended = [room_evidence, context_evidence]
        .into_iter()
        .flatten()
        .fold((0.0f32, 0.0f32), |(pw, w), (p, c)| (pw + p * c, w + c));
    let distance_m = match blended {
        (pw, w) if w > 0.0 => support_m * (1.5 - pw / w),
        _ => support_m,
    }
    .max(MIN_DISTANCE_M);
    let reason = match blended {
        (pw, w) if w > 0.0 => format!(
            "{support_m:.1} m from the nearest support, times {:.2} for the room evidence (prior {:.2})",
            1.5 - pw / w,
            pw / w
        ),
        _ => format!("{support_m:.1} m from the nearest support; no room evidence"),
    };
    steps.push(CotStep {
        question: format!("How far is this subgraph from a {goal}?"),
        answer: format!("about {distance_m:.1} m: {reason}"),
    });
    CotAnswer {
        distance_m,
        reason: format!(
            "a {goal} is typically {d_center:.1} m from a {center}; {}",
            steps.get(2).map(|s| s.answer.as_str()).unwrap_or_default()
        ),
        steps,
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
                steps: answer.value.steps,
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

    fn with_neighbor(mut sg: Subgraph, id: &str, label: &str, xy: [f64; 2], rel: &str) -> Subgraph {
        sg.nodes.push(node(id, NodeKind::Object, label, xy));
        sg.edges.push(GraphEdge {
            source: id.into(),
            target: sg.center.clone(),
            kind: EdgeKind::Spatial,
            relation: rel.into(),
            range: crate::graph::EdgeRange::Short,
            provenance: Provenance::Rule,
        });
        sg
    }

    #[test]
    fn chain_has_four_steps_and_relations_change_the_distance() {
        let r = EmbeddedReasoner::builtin().unwrap();
        // The same sink in an untyped room: next to a bathtub it implies a bathroom, next
        // to a stove a kitchen, and only the first brings a toilet near.
        let bath = with_neighbor(
            subgraph("obj-1", "sink", [0.0, 0.0], None, 1),
            "obj-2",
            "bathtub",
            [0.8, 0.0],
            "next to",
        );
        let kitchen = with_neighbor(
            subgraph("obj-1", "sink", [0.0, 0.0], None, 2),
            "obj-3",
            "stove",
            [0.8, 0.0],
            "next to",
        );
        let a = table_chain_of_thought(&r, &bath, "toilet");
        let b = table_chain_of_thought(&r, &kitchen, "toilet");
        assert_eq!(a.steps.len(), 4, "{a:?}");
        assert!(
            a.steps
                .iter()
                .all(|s| !s.question.is_empty() && !s.answer.is_empty())
        );
        assert!(a.steps[2].answer.contains("bathroom"), "{:?}", a.steps[2]);
        assert!(b.steps[2].answer.contains("kitchen"), "{:?}", b.steps[2]);
        assert!(a.distance_m < b.distance_m, "{a:?}\n{b:?}");
        // Without any neighbour the room cannot be told: the estimate is the bare distance.
        let alone = table_chain_of_thought(
            &r,
            &subgraph("obj-1", "sink", [0.0, 0.0], None, 3),
            "toilet",
        );
        assert!(
            alone.steps[2].answer.contains("Too little"),
            "{:?}",
            alone.steps[2]
        );
    }

    #[test]
    fn a_group_of_chairs_around_a_table_places_a_dining_room() {
        let r = EmbeddedReasoner::builtin().unwrap();
        let mut sg = subgraph("obj-1", "table", [0.0, 0.0], None, 1);
        let plain = table_chain_of_thought(&r, &sg, "chair");
        sg.nodes.push(node(
            "group-1",
            NodeKind::Group,
            "dining table + chair + chair",
            [0.0, 0.0],
        ));
        let grouped = table_chain_of_thought(&r, &sg, "chair");
        assert_ne!(
            plain.distance_m, grouped.distance_m,
            "{plain:?}\n{grouped:?}"
        );
        assert!(
            grouped.distance_m < plain.distance_m,
            "{plain:?}\n{grouped:?}"
        );
        assert!(
            grouped.steps[2].answer.contains("dining"),
            "{:?}",
            grouped.steps[2]
        );
    }
}
