//! The core's decisions and scene graphs as the public contract (`sgnav_client::wire`),
//! field for field. This is the one place the service translates its domain types into
//! what it sends; HTTP, SSE and gRPC all serve the result.

use sgnav_client::{pb, wire};
use sgnav_core::graph as cg;
use sgnav_core::navigation as nav;
use sgnav_core::perception::{ImageData, RawDetection, RawFrame, RawImage, RawMask};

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

/// Arrays of the wrong length become NaN-filled so validation names the field.
fn fixed<const N: usize>(v: &[f64]) -> [f64; N] {
    let mut out = [f64::NAN; N];
    if v.len() == N {
        out.copy_from_slice(v);
    }
    out
}

/// A gRPC frame as the perception layer's raw frame, so both transports (and the session
/// store, which keeps frames in this form) share one validation path.
pub fn raw_frame(f: pb::Frame) -> RawFrame {
    let pose = f.pose.unwrap_or_default();
    let depth = f.depth.unwrap_or_default();
    RawFrame {
        seq: f.seq,
        timestamp_s: f.timestamp_s,
        position: fixed::<3>(&pose.position),
        orientation_xyzw: fixed::<4>(&pose.orientation),
        depth: RawImage {
            encoding: depth.encoding,
            data: ImageData::Bytes(depth.data),
        },
        rgb: f.rgb.map(|r| RawImage {
            encoding: r.encoding,
            data: ImageData::Bytes(r.data),
        }),
        detections: f
            .detections
            .into_iter()
            .map(|d| RawDetection {
                label: d.label,
                score: d.score,
                bbox: if d.bbox.is_empty() {
                    None
                } else {
                    Some(fixed::<4>(&d.bbox))
                },
                mask: d.mask.map(|m| RawMask {
                    size: [
                        m.size.first().copied().unwrap_or(0),
                        m.size.get(1).copied().unwrap_or(0),
                    ],
                    counts: m.counts,
                }),
            })
            .collect(),
    }
}

/// A raw frame back into the wire protobuf, images as bytes: how the session store keeps
/// it. The inverse of [`raw_frame`] for every frame that passed validation.
pub fn raw_frame_to_pb(f: &RawFrame) -> Result<pb::Frame, base64::DecodeError> {
    let image = |i: &RawImage| -> Result<pb::Image, base64::DecodeError> {
        Ok(pb::Image {
            encoding: i.encoding.clone(),
            data: i.data.to_bytes()?,
        })
    };
    Ok(pb::Frame {
        seq: f.seq,
        timestamp_s: f.timestamp_s,
        pose: Some(pb::Pose {
            position: f.position.to_vec(),
            orientation: f.orientation_xyzw.to_vec(),
        }),
        depth: Some(image(&f.depth)?),
        rgb: f.rgb.as_ref().map(image).transpose()?,
        detections: f
            .detections
            .iter()
            .map(|d| pb::Detection {
                label: d.label.clone(),
                score: d.score,
                bbox: d.bbox.map(|b| b.to_vec()).unwrap_or_default(),
                mask: d.mask.as_ref().map(|m| pb::Mask {
                    size: m.size.to_vec(),
                    counts: m.counts.clone(),
                }),
            })
            .collect(),
    })
}
