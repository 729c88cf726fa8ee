//! Field-for-field conversion between the gRPC messages and the domain types, so both
//! transports share one validation path.

use super::pb;
use crate::graph::SceneGraph;
use crate::navigation::{Decision, MapImage};
use crate::perception::{ImageData, RawDetection, RawFrame, RawImage, RawMask};
use crate::session::SessionInfo;
use crate::session::spec::{AgentRequest, CameraRequest, CreateSessionRequest, OptionsRequest};

pub fn create_request(r: pb::CreateSessionRequest) -> CreateSessionRequest {
    let camera = r.camera.unwrap_or_default();
    CreateSessionRequest {
        goal: r.goal,
        camera: CameraRequest {
            width: camera.width,
            height: camera.height,
            fx: camera.fx,
            fy: camera.fy,
            cx: camera.cx,
            cy: camera.cy,
            hfov_deg: camera.hfov_deg,
        },
        agent: r.agent.map(|a| AgentRequest {
            height_m: a.height_m,
            radius_m: a.radius_m,
            forward_step_m: a.forward_step_m,
            turn_deg: a.turn_deg,
            camera_height_m: a.camera_height_m,
        }),
        options: r.options.map(|o| OptionsRequest {
            policy: o.policy,
            reasoner: o.reasoner,
            seed: o.seed,
            max_steps: o.max_steps,
            success_distance_m: o.success_distance_m,
            sync_llm: o.sync_llm,
        }),
    }
}

pub fn session(i: &SessionInfo) -> pb::Session {
    pb::Session {
        session_id: i.session_id.clone(),
        goal: i.goal.clone(),
        camera: Some(pb::Camera {
            width: i.camera.width,
            height: i.camera.height,
            fx: Some(i.camera.fx),
            fy: Some(i.camera.fy),
            cx: Some(i.camera.cx),
            cy: Some(i.camera.cy),
            hfov_deg: None,
        }),
        agent: Some(pb::Agent {
            height_m: Some(i.agent.height_m),
            radius_m: Some(i.agent.radius_m),
            forward_step_m: Some(i.agent.forward_step_m),
            turn_deg: Some(i.agent.turn_deg),
            camera_height_m: Some(i.agent.camera_height_m),
        }),
        options: Some(pb::SessionOptions {
            policy: Some(i.options.policy.as_str().to_string()),
            reasoner: Some(i.options.reasoner.as_str().to_string()),
            seed: Some(i.options.seed),
            max_steps: Some(i.options.max_steps),
            success_distance_m: Some(i.options.success_distance_m),
            sync_llm: Some(i.options.sync_llm),
        }),
        state: i.state.as_str().to_string(),
        step: i.step,
        mode: i.mode.as_str().to_string(),
        last_seq: i.last_seq,
        created_at_s: i.created_at_s,
        last_decision_at_s: i.last_decision_at_s,
        error: i.error.clone(),
        frames: i.frames,
        llm_calls: i.reasoning.llm_calls,
        reasoning_chains: i.reasoning.chains_run,
        reasoning_cache_hits: i.reasoning.cache_hits,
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

fn point2(p: [f64; 2]) -> pb::Point2 {
    pb::Point2 { x: p[0], y: p[1] }
}

pub fn decision(d: &Decision) -> pb::Decision {
    pb::Decision {
        seq: d.seq,
        step: d.step,
        action: d.action.as_str().to_string(),
        waypoint: d.waypoint.map(point2),
        path: d.path.iter().copied().map(point2).collect(),
        mode: d.mode.as_str().to_string(),
        target: Some(pb::Target {
            kind: d.target.kind.as_str().to_string(),
            frontier_id: d.target.frontier_id,
            position: d.target.position.map(point2),
            distance_m: d.target.distance_m,
            score: d.target.score,
            reason: d.target.reason.clone(),
            node_id: d.target.node_id.clone(),
        }),
        explanation: Some(pb::Explanation {
            summary: d.explanation.summary.clone(),
            subgraphs: d
                .explanation
                .subgraphs
                .iter()
                .map(|s| pb::SubgraphExplanation {
                    center: s.center.clone(),
                    nodes: s.nodes.clone(),
                    edges: s.edges.clone(),
                    distance_m: s.distance_m,
                    reason: s.reason.clone(),
                    provenance: s.provenance.clone(),
                })
                .collect(),
        }),
        goal_candidate: d.goal_candidate.as_ref().map(|g| pb::GoalCandidate {
            node_id: g.node_id.clone(),
            label: g.label.clone(),
            credibility: g.credibility,
            threshold: g.threshold,
            observations: g.observations,
            position: Some(point2(g.position)),
            distance_m: g.distance_m,
        }),
        goal_rejections: d
            .goal_rejections
            .iter()
            .map(|r| pb::GoalRejection {
                node_id: r.node_id.clone(),
                label: r.label.clone(),
                position: Some(point2(r.position)),
                reason: r.reason.clone(),
            })
            .collect(),
        timings_ms: Some(pb::Timings {
            decode: d.timings_ms.decode,
            map: d.timings_ms.map,
            plan: d.timings_ms.plan,
            total: d.timings_ms.total,
            graph: d.timings_ms.graph,
            reason: d.timings_ms.reason,
        }),
        frontiers: d
            .frontiers
            .iter()
            .map(|f| pb::FrontierInfo {
                id: f.id,
                position: Some(point2(f.position)),
                distance_m: f.distance_m,
                score: f.score,
            })
            .collect(),
    }
}

fn vec3(p: [f64; 3]) -> pb::Vec3 {
    pb::Vec3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn enum_str<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

pub fn graph(g: &SceneGraph) -> pb::SceneGraph {
    pb::SceneGraph {
        session_id: g.session_id.clone(),
        version: g.version,
        nodes: g
            .nodes
            .iter()
            .map(|n| pb::GraphNode {
                id: n.id.clone(),
                kind: enum_str(&n.kind),
                label: n.label.clone(),
                confidence: n.confidence,
                position: Some(vec3(n.position)),
                bbox: Some(pb::Box3 {
                    min: Some(vec3(n.bbox.min)),
                    max: Some(vec3(n.bbox.max)),
                }),
                observations: n.observations,
                label_histogram: n
                    .label_histogram
                    .iter()
                    .map(|l| pb::LabelCount {
                        label: l.label.clone(),
                        count: l.count,
                    })
                    .collect(),
            })
            .collect(),
        edges: g
            .edges
            .iter()
            .map(|e| pb::GraphEdge {
                source: e.source.clone(),
                target: e.target.clone(),
                kind: enum_str(&e.kind),
                relation: e.relation.clone(),
                range: enum_str(&e.range),
                provenance: enum_str(&e.provenance),
            })
            .collect(),
    }
}

pub fn map_image(m: MapImage) -> pb::MapImage {
    pb::MapImage {
        content_type: "image/png".to_string(),
        data: m.png,
        origin_x_m: m.origin_x_m,
        origin_y_m: m.origin_y_m,
        cell_m: m.cell_m,
    }
}
