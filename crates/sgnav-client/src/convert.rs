//! Field-for-field conversion between the gRPC messages and the wire types, in both
//! directions: the service answers gRPC by converting its wire values to messages, and the
//! client turns messages back into the same wire values, so one contract serves both
//! transports. `tests/contract.rs` round-trips every type through here.

use crate::pb;
use crate::wire::{
    Action, AgentRequest, AgentSpec, BBox3, CameraRequest, CameraSpec, CreateSessionRequest,
    Decision, DecisionPage, DecisionRecord, EdgeKind, EdgeRange, Explanation, FrontierInfo,
    GoalCandidate, GoalRejection, GraphEdge, GraphNode, LabelCount, Mode, NodeKind, OptionsRequest,
    OptionsSpec, Problem, Provenance, ReasoningStats, ReasoningStep, SceneGraph, SessionInfo,
    SessionOutcome, SessionState, SubgraphExplanation, Target, TargetKind, Timings,
};

/// A message that does not hold a valid wire value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {detail}")]
pub struct ConvertError {
    pub field: &'static str,
    pub detail: String,
}

fn bad(field: &'static str, detail: impl Into<String>) -> ConvertError {
    ConvertError {
        field,
        detail: detail.into(),
    }
}

/// A wire enum's value from its contract string.
fn parse<T: serde::de::DeserializeOwned>(field: &'static str, s: &str) -> Result<T, ConvertError> {
    serde_json::from_value(serde_json::Value::String(s.to_string()))
        .map_err(|_| bad(field, format!("unknown value {s:?}")))
}

/// A wire enum's contract string.
fn name<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

fn point2(p: [f64; 2]) -> pb::Point2 {
    pb::Point2 { x: p[0], y: p[1] }
}

fn from_point2(p: Option<pb::Point2>) -> [f64; 2] {
    let p = p.unwrap_or_default();
    [p.x, p.y]
}

fn vec3(p: [f64; 3]) -> pb::Vec3 {
    pb::Vec3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn from_vec3(p: Option<pb::Vec3>) -> [f64; 3] {
    let p = p.unwrap_or_default();
    [p.x, p.y, p.z]
}

pub fn decision_to_pb(d: &Decision) -> pb::Decision {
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
                    steps: s
                        .steps
                        .iter()
                        .map(|st| pb::ReasoningStep {
                            question: st.question.clone(),
                            answer: st.answer.clone(),
                        })
                        .collect(),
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
                cause: r.cause.clone(),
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

pub fn decision_from_pb(d: pb::Decision) -> Result<Decision, ConvertError> {
    let target = d.target.unwrap_or_default();
    let explanation = d.explanation.unwrap_or_default();
    let t = d.timings_ms.unwrap_or_default();
    Ok(Decision {
        seq: d.seq,
        step: d.step,
        action: parse::<Action>("action", &d.action)?,
        waypoint: d.waypoint.map(|p| [p.x, p.y]),
        path: d.path.into_iter().map(|p| [p.x, p.y]).collect(),
        mode: parse::<Mode>("mode", &d.mode)?,
        target: Target {
            kind: parse::<TargetKind>("target.kind", &target.kind)?,
            frontier_id: target.frontier_id,
            node_id: target.node_id,
            position: target.position.map(|p| [p.x, p.y]),
            distance_m: target.distance_m,
            score: target.score,
            reason: target.reason,
        },
        explanation: Explanation {
            summary: explanation.summary,
            subgraphs: explanation
                .subgraphs
                .into_iter()
                .map(|s| SubgraphExplanation {
                    center: s.center,
                    nodes: s.nodes,
                    edges: s.edges,
                    distance_m: s.distance_m,
                    reason: s.reason,
                    steps: s
                        .steps
                        .into_iter()
                        .map(|st| ReasoningStep {
                            question: st.question,
                            answer: st.answer,
                        })
                        .collect(),
                    provenance: s.provenance,
                })
                .collect(),
        },
        goal_candidate: d.goal_candidate.map(|g| GoalCandidate {
            node_id: g.node_id,
            label: g.label,
            credibility: g.credibility,
            threshold: g.threshold,
            observations: g.observations,
            position: from_point2(g.position),
            distance_m: g.distance_m,
        }),
        goal_rejections: d
            .goal_rejections
            .into_iter()
            .map(|r| GoalRejection {
                node_id: r.node_id,
                label: r.label,
                position: from_point2(r.position),
                reason: r.reason,
                cause: r.cause,
            })
            .collect(),
        frontiers: d
            .frontiers
            .into_iter()
            .map(|f| FrontierInfo {
                id: f.id,
                position: from_point2(f.position),
                distance_m: f.distance_m,
                score: f.score,
            })
            .collect(),
        timings_ms: Timings {
            decode: t.decode,
            map: t.map,
            graph: t.graph,
            reason: t.reason,
            plan: t.plan,
            total: t.total,
        },
    })
}

pub fn graph_to_pb(g: &SceneGraph) -> pb::SceneGraph {
    pb::SceneGraph {
        session_id: g.session_id.clone(),
        version: g.version,
        nodes: g
            .nodes
            .iter()
            .map(|n| pb::GraphNode {
                id: n.id.clone(),
                kind: name(&n.kind),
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
                kind: name(&e.kind),
                relation: e.relation.clone(),
                range: name(&e.range),
                provenance: name(&e.provenance),
            })
            .collect(),
    }
}

pub fn graph_from_pb(g: pb::SceneGraph) -> Result<SceneGraph, ConvertError> {
    let nodes = g
        .nodes
        .into_iter()
        .map(|n| {
            let bbox = n.bbox.unwrap_or_default();
            Ok(GraphNode {
                id: n.id,
                kind: parse::<NodeKind>("nodes.kind", &n.kind)?,
                label: n.label,
                confidence: n.confidence,
                position: from_vec3(n.position),
                bbox: BBox3 {
                    min: from_vec3(bbox.min),
                    max: from_vec3(bbox.max),
                },
                observations: n.observations,
                label_histogram: n
                    .label_histogram
                    .into_iter()
                    .map(|l| LabelCount {
                        label: l.label,
                        count: l.count,
                    })
                    .collect(),
            })
        })
        .collect::<Result<Vec<_>, ConvertError>>()?;
    let edges = g
        .edges
        .into_iter()
        .map(|e| {
            Ok(GraphEdge {
                source: e.source,
                target: e.target,
                kind: parse::<EdgeKind>("edges.kind", &e.kind)?,
                relation: e.relation,
                range: parse::<EdgeRange>("edges.range", &e.range)?,
                provenance: parse::<Provenance>("edges.provenance", &e.provenance)?,
            })
        })
        .collect::<Result<Vec<_>, ConvertError>>()?;
    Ok(SceneGraph {
        session_id: g.session_id,
        version: g.version,
        nodes,
        edges,
    })
}

fn reasoning_to_pb(r: &ReasoningStats) -> pb::ReasoningStats {
    pb::ReasoningStats {
        llm_calls: r.llm_calls,
        llm_questions: r.llm_questions,
        llm_answered: r.llm_answered,
        llm_cache_hits: r.llm_cache_hits,
        llm_failed: r.llm_failed,
        llm_fallbacks: r.llm_fallbacks,
        llm_stand_in_scores: r.llm_stand_in_scores,
        uncached_protocol_requests: r.uncached_protocol_requests,
        chains_run: r.chains_run,
        cache_hits: r.cache_hits,
        cache_hit_rate: r.cache_hit_rate,
    }
}

fn reasoning_from_pb(r: pb::ReasoningStats) -> ReasoningStats {
    ReasoningStats {
        llm_calls: r.llm_calls,
        llm_questions: r.llm_questions,
        llm_answered: r.llm_answered,
        llm_cache_hits: r.llm_cache_hits,
        llm_failed: r.llm_failed,
        llm_fallbacks: r.llm_fallbacks,
        llm_stand_in_scores: r.llm_stand_in_scores,
        uncached_protocol_requests: r.uncached_protocol_requests,
        chains_run: r.chains_run,
        cache_hits: r.cache_hits,
        cache_hit_rate: r.cache_hit_rate,
    }
}

pub fn session_to_pb(i: &SessionInfo) -> pb::Session {
    pb::Session {
        session_id: i.session_id.clone(),
        goal: i.goal.clone(),
        goal_label: i.goal_label.clone(),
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
            policy: Some(i.options.policy.clone()),
            reasoner: Some(i.options.reasoner.clone()),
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
        reasoning: Some(reasoning_to_pb(&i.reasoning)),
        outcome: i.outcome.as_str().to_string(),
        close_reason: i.close_reason.clone(),
        closed_at_s: i.closed_at_s,
        owner: i.owner.clone(),
    }
}

pub fn session_from_pb(s: pb::Session) -> Result<SessionInfo, ConvertError> {
    let camera = s.camera.unwrap_or_default();
    let agent = s.agent.unwrap_or_default();
    let options = s.options.unwrap_or_default();
    let missing = |field: &'static str| bad(field, "missing");
    Ok(SessionInfo {
        session_id: s.session_id,
        goal: s.goal,
        goal_label: s.goal_label,
        camera: CameraSpec {
            width: camera.width,
            height: camera.height,
            fx: camera.fx.ok_or_else(|| missing("camera.fx"))?,
            fy: camera.fy.ok_or_else(|| missing("camera.fy"))?,
            cx: camera.cx.ok_or_else(|| missing("camera.cx"))?,
            cy: camera.cy.ok_or_else(|| missing("camera.cy"))?,
        },
        agent: AgentSpec {
            height_m: agent.height_m.ok_or_else(|| missing("agent.height_m"))?,
            radius_m: agent.radius_m.ok_or_else(|| missing("agent.radius_m"))?,
            forward_step_m: agent
                .forward_step_m
                .ok_or_else(|| missing("agent.forward_step_m"))?,
            turn_deg: agent.turn_deg.ok_or_else(|| missing("agent.turn_deg"))?,
            camera_height_m: agent
                .camera_height_m
                .ok_or_else(|| missing("agent.camera_height_m"))?,
        },
        options: OptionsSpec {
            policy: options.policy.ok_or_else(|| missing("options.policy"))?,
            reasoner: options
                .reasoner
                .ok_or_else(|| missing("options.reasoner"))?,
            seed: options.seed.unwrap_or(0),
            max_steps: options.max_steps.unwrap_or(0),
            success_distance_m: options.success_distance_m.unwrap_or(0.0),
            sync_llm: options.sync_llm.unwrap_or(false),
        },
        state: parse::<SessionState>("state", &s.state)?,
        step: s.step,
        frames: s.frames,
        mode: parse::<Mode>("mode", &s.mode)?,
        last_seq: s.last_seq,
        created_at_s: s.created_at_s,
        last_decision_at_s: s.last_decision_at_s,
        error: s.error,
        reasoning: s.reasoning.map(reasoning_from_pb).unwrap_or_default(),
        outcome: if s.outcome.is_empty() {
            SessionOutcome::Unfinished
        } else {
            parse::<SessionOutcome>("outcome", &s.outcome)?
        },
        close_reason: s.close_reason,
        closed_at_s: s.closed_at_s,
        owner: s.owner,
    })
}

pub fn decision_page_to_pb(p: &DecisionPage) -> pb::ListDecisionsResponse {
    pb::ListDecisionsResponse {
        session: Some(session_to_pb(&p.session)),
        decisions: p
            .decisions
            .iter()
            .map(|r| pb::DecisionRecord {
                decided_at_s: r.decided_at_s,
                graph_version: r.graph_version,
                decision: Some(decision_to_pb(&r.decision)),
                position: r.position.to_vec(),
                heading_rad: r.heading_rad,
            })
            .collect(),
        next_after_seq: p.next_after_seq,
        dropped: p.dropped,
    }
}

pub fn decision_page_from_pb(p: pb::ListDecisionsResponse) -> Result<DecisionPage, ConvertError> {
    let session = p.session.ok_or_else(|| bad("session", "missing"))?;
    let decisions = p
        .decisions
        .into_iter()
        .map(|r| {
            let decision = r
                .decision
                .ok_or_else(|| bad("decisions.decision", "missing"))?;
            let position: [f64; 3] = r
                .position
                .as_slice()
                .try_into()
                .map_err(|_| bad("decisions.position", "needs 3 numbers"))?;
            Ok(DecisionRecord {
                decided_at_s: r.decided_at_s,
                graph_version: r.graph_version,
                position,
                heading_rad: r.heading_rad,
                decision: decision_from_pb(decision)?,
            })
        })
        .collect::<Result<Vec<_>, ConvertError>>()?;
    Ok(DecisionPage {
        session: session_from_pb(session)?,
        decisions,
        next_after_seq: p.next_after_seq,
        dropped: p.dropped,
    })
}

pub fn create_request_to_pb(r: &CreateSessionRequest) -> pb::CreateSessionRequest {
    let c = &r.camera;
    pb::CreateSessionRequest {
        goal: r.goal.clone(),
        camera: Some(pb::Camera {
            width: c.width,
            height: c.height,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            hfov_deg: c.hfov_deg,
        }),
        agent: r.agent.as_ref().map(|a| pb::Agent {
            height_m: a.height_m,
            radius_m: a.radius_m,
            forward_step_m: a.forward_step_m,
            turn_deg: a.turn_deg,
            camera_height_m: a.camera_height_m,
        }),
        options: r.options.as_ref().map(|o| pb::SessionOptions {
            policy: o.policy.clone(),
            reasoner: o.reasoner.clone(),
            seed: o.seed,
            max_steps: o.max_steps,
            success_distance_m: o.success_distance_m,
            sync_llm: o.sync_llm,
        }),
    }
}

pub fn create_request_from_pb(r: pb::CreateSessionRequest) -> CreateSessionRequest {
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

pub fn problem_to_pb(p: &Problem) -> pb::Problem {
    pb::Problem {
        r#type: p.problem_type.clone(),
        title: p.title.clone(),
        status: u32::from(p.status),
        detail: p.detail.clone(),
        field: p.field.clone(),
    }
}

pub fn problem_from_pb(p: pb::Problem) -> Problem {
    Problem {
        problem_type: p.r#type,
        title: p.title,
        status: u16::try_from(p.status).unwrap_or(0),
        detail: p.detail,
        field: p.field,
    }
}
