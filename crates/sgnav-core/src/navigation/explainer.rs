//! The explanation of an exploration decision, as the paper gives it: the three subgraphs
//! nearest the chosen frontier, each with the distance the reasoner predicted and why, and
//! one paragraph summarising them. The paragraph is composed from the reasoner's own
//! answers, so an explanation costs no extra question.

use super::decision::{Explanation, SubgraphExplanation};
use crate::reasoning::Reasoner;
use crate::reasoning::sgnav::{SubgraphScore, nearest};

/// Subgraphs shown per explanation.
pub const EXPLAINED_SUBGRAPHS: usize = 3;

/// The explanation for choosing the frontier at `frontier_xy_m`; `headline` is the
/// decision's one-line reason, kept when there are no subgraphs to explain it with.
pub fn explain_frontier(
    reasoner: &dyn Reasoner,
    goal: &str,
    headline: String,
    scores: &[SubgraphScore],
    frontier_xy_m: [f32; 2],
) -> Explanation {
    let near = nearest(scores, frontier_xy_m, EXPLAINED_SUBGRAPHS);
    let subgraphs = near
        .iter()
        .map(|s| SubgraphExplanation {
            center: s.center_label.clone(),
            nodes: s.nodes.clone(),
            edges: s.edges.clone(),
            distance_m: f64::from(s.distance_m),
            reason: s.reason.clone(),
            steps: s
                .steps
                .iter()
                .map(|st| (st.question.clone(), st.answer.clone()))
                .collect(),
            provenance: s.provenance.as_str().to_string(),
        })
        .collect();
    let summary = if near.is_empty() {
        headline
    } else {
        reasoner.explanation_summary(&headline, goal, &near, scores)
    };
    Explanation { summary, subgraphs }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Provenance;
    use crate::reasoning::EmbeddedReasoner;

    fn score(label: &str, x: f32, d: f32) -> SubgraphScore {
        SubgraphScore {
            center: format!("obj-{label}"),
            center_label: label.into(),
            center_xy_m: [x, 0.0],
            distance_m: d,
            p_sub: 1.0 / d,
            reason: format!("{label} is {d} m from a bed"),
            steps: Vec::new(),
            nodes: vec![label.into()],
            edges: vec![],
            signature: 0,
            provenance: Provenance::Rule,
            settled: true,
        }
    }

    #[test]
    fn the_three_nearest_subgraphs_explain_the_choice() {
        let r = EmbeddedReasoner::builtin().unwrap();
        let scores = [
            score("pillow", 5.0, 0.5),
            score("sink", -4.0, 6.0),
            score("lamp", 4.0, 1.5),
            score("nightstand", 6.0, 1.0),
        ];
        let e = explain_frontier(&r, "bed", "frontier scored 1.2".into(), &scores, [5.0, 0.0]);
        let centers: Vec<&str> = e.subgraphs.iter().map(|s| s.center.as_str()).collect();
        assert_eq!(centers, ["pillow", "lamp", "nightstand"]);
        assert!(e.subgraphs.iter().all(|s| s.provenance == "rule"));
        assert!(
            e.summary.len() > "frontier scored 1.2".len(),
            "{}",
            e.summary
        );
        let bare = explain_frontier(&r, "bed", "nearest frontier".into(), &[], [0.0, 0.0]);
        assert_eq!(bare.summary, "nearest frontier");
        assert!(bare.subgraphs.is_empty());
    }
}
