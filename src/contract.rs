//! The core's decisions and scene graphs as the public contract (`sgnav_client::wire`),
//! field for field. This is the one place the service translates its domain types into
//! what it sends; HTTP, SSE and gRPC all serve the result.

use sgnav_client::wire;
use sgnav_core::graph as cg;
use sgnav_core::navigation as nav;

pub fn action(a: nav::Action) -> wire::Action {
    match a {
        nav::Action::MoveForward => wire::Action::MoveForward,
        nav::Action::TurnLeft => wire::Action::TurnLeft,
        nav::Action::TurnRight => wire::Action::TurnRight,
        nav::Action::Stop => wire::Action::Stop,
    }
}

pub fn mode(m: nav::Mode) -> wire::Mode {
    match m {
        nav::Mode::LookAround => wire::Mode::LookAround,
        nav::Mode::Explore => wire::Mode::Explore,
        nav::Mode::Verify => wire::Mode::Verify,
        nav::Mode::Approach => wire::Mode::Approach,
        nav::Mode::Done => wire::Mode::Done,
    }
}

fn target_kind(k: nav::TargetKind) -> wire::TargetKind {
    match k {
        nav::TargetKind::Frontier => wire::TargetKind::Frontier,
        nav::TargetKind::Object => wire::TargetKind::Object,
        nav::TargetKind::None => wire::TargetKind::None,
    }
}

pub fn decision(d: nav::Decision) -> wire::Decision {
    wire::Decision {
        seq: d.seq,
        step: d.step,
        action: action(d.action),
        waypoint: d.waypoint,
        path: d.path,
        mode: mode(d.mode),
        target: wire::Target {
            kind: target_kind(d.target.kind),
            frontier_id: d.target.frontier_id,
            node_id: d.target.node_id,
            position: d.target.position,
            distance_m: d.target.distance_m,
            score: d.target.score,
            reason: d.target.reason,
        },
        explanation: wire::Explanation {
            summary: d.explanation.summary,
            subgraphs: d
                .explanation
                .subgraphs
                .into_iter()
                .map(|s| wire::SubgraphExplanation {
                    center: s.center,
                    nodes: s.nodes,
                    edges: s.edges,
                    distance_m: s.distance_m,
                    reason: s.reason,
                    steps: s
                        .steps
                        .into_iter()
                        .map(|(question, answer)| wire::ReasoningStep { question, answer })
                        .collect(),
                    provenance: s.provenance,
                })
                .collect(),
        },
        goal_candidate: d.goal_candidate.map(|g| wire::GoalCandidate {
            node_id: g.node_id,
            label: g.label,
            credibility: g.credibility,
            threshold: g.threshold,
            observations: g.observations,
            position: g.position,
            distance_m: g.distance_m,
        }),
        goal_rejections: d
            .goal_rejections
            .into_iter()
            .map(|r| wire::GoalRejection {
                node_id: r.node_id,
                label: r.label,
                position: r.position,
                reason: r.reason,
                cause: r.cause.as_str().to_string(),
            })
            .collect(),
        frontiers: d
            .frontiers
            .into_iter()
            .map(|f| wire::FrontierInfo {
                id: f.id,
                position: f.position,
                distance_m: f.distance_m,
                score: f.score,
            })
            .collect(),
        timings_ms: wire::Timings {
            decode: d.timings_ms.decode,
            map: d.timings_ms.map,
            graph: d.timings_ms.graph,
            reason: d.timings_ms.reason,
            plan: d.timings_ms.plan,
            total: d.timings_ms.total,
        },
    }
}

pub fn provenance(p: cg::Provenance) -> wire::Provenance {
    match p {
        cg::Provenance::Llm => wire::Provenance::Llm,
        cg::Provenance::Vlm => wire::Provenance::Vlm,
        cg::Provenance::Geometry => wire::Provenance::Geometry,
        cg::Provenance::Rule => wire::Provenance::Rule,
    }
}

pub fn graph(g: cg::SceneGraph) -> wire::SceneGraph {
    wire::SceneGraph {
        session_id: g.session_id,
        version: g.version,
        nodes: g
            .nodes
            .into_iter()
            .map(|n| wire::GraphNode {
                id: n.id,
                kind: match n.kind {
                    cg::NodeKind::Object => wire::NodeKind::Object,
                    cg::NodeKind::Group => wire::NodeKind::Group,
                    cg::NodeKind::Room => wire::NodeKind::Room,
                },
                label: n.label,
                confidence: n.confidence,
                position: n.position,
                bbox: wire::BBox3 {
                    min: n.bbox.min,
                    max: n.bbox.max,
                },
                observations: n.observations,
                label_histogram: n
                    .label_histogram
                    .into_iter()
                    .map(|l| wire::LabelCount {
                        label: l.label,
                        count: l.count,
                    })
                    .collect(),
            })
            .collect(),
        edges: g
            .edges
            .into_iter()
            .map(|e| wire::GraphEdge {
                source: e.source,
                target: e.target,
                kind: match e.kind {
                    cg::EdgeKind::Affiliation => wire::EdgeKind::Affiliation,
                    cg::EdgeKind::Spatial => wire::EdgeKind::Spatial,
                    cg::EdgeKind::Functional => wire::EdgeKind::Functional,
                },
                relation: e.relation,
                range: match e.range {
                    cg::EdgeRange::Short => wire::EdgeRange::Short,
                    cg::EdgeRange::Long => wire::EdgeRange::Long,
                },
                provenance: provenance(e.provenance),
            })
            .collect(),
    }
}
