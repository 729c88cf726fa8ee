//! The wire types against the written contract.
//!
//! - HTTP: a fully populated value of every wire type is serialised and walked against its
//!   schema in `openapi.yaml`: every key it writes must be a property of the schema, and
//!   every property the schema requires must be written. A renamed field on either side
//!   fails here.
//! - gRPC: every type that has a message survives wire → proto → wire unchanged, so no
//!   field is dropped or confused by the conversion.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use serde_json::{Value, json};
use sgnav_client::convert::*;
use sgnav_client::wire::*;

fn spec() -> serde_yaml::Value {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../openapi.yaml"))
        .expect("openapi.yaml");
    serde_yaml::from_str(&text).expect("openapi.yaml parses")
}

fn resolve<'a>(
    spec: &'a serde_yaml::Value,
    schema: &'a serde_yaml::Value,
) -> &'a serde_yaml::Value {
    match schema.get("$ref").and_then(|r| r.as_str()) {
        Some(r) => {
            let name = r.trim_start_matches("#/components/schemas/");
            resolve(spec, &spec["components"]["schemas"][name])
        }
        None => schema,
    }
}

fn types_of(schema: &serde_yaml::Value) -> Vec<String> {
    match schema.get("type") {
        Some(serde_yaml::Value::String(t)) => vec![t.clone()],
        Some(serde_yaml::Value::Sequence(ts)) => ts
            .iter()
            .filter_map(|t| t.as_str().map(str::to_string))
            .collect(),
        _ => Vec::new(),
    }
}

/// Every mismatch between `value` and `schema`, as `path: what`.
fn check(
    spec: &serde_yaml::Value,
    schema: &serde_yaml::Value,
    value: &Value,
    path: &str,
) -> Vec<String> {
    let schema = resolve(spec, schema);
    // Branches beside the schema's own properties only constrain which of them must be
    // present (Camera: fx or hfov_deg; Detection: bbox or mask): some branch's `required`
    // must be met, and the properties are checked as usual.
    if schema.get("properties").is_some()
        && (schema.get("oneOf").is_some() || schema.get("anyOf").is_some())
    {
        let mut e = Vec::new();
        for key in ["oneOf", "anyOf"] {
            let Some(branches) = schema.get(key).and_then(|b| b.as_sequence()) else {
                continue;
            };
            let met = branches.iter().any(|b| {
                b.get("required")
                    .and_then(|r| r.as_sequence())
                    .into_iter()
                    .flatten()
                    .filter_map(|r| r.as_str())
                    .all(|r| value.get(r).is_some())
            });
            if !met {
                e.push(format!("{path}: meets the `required` of no {key} branch"));
            }
        }
        let mut own = schema.clone();
        if let Some(map) = own.as_mapping_mut() {
            map.remove("oneOf");
            map.remove("anyOf");
        }
        e.extend(check(spec, &own, value, path));
        return e;
    }
    for key in ["oneOf", "anyOf"] {
        if let Some(branches) = schema.get(key).and_then(|b| b.as_sequence()) {
            let results: Vec<Vec<String>> = branches
                .iter()
                .map(|b| check(spec, b, value, path))
                .collect();
            if results.iter().any(Vec::is_empty) {
                return Vec::new();
            }
            return results.into_iter().min_by_key(Vec::len).unwrap_or_default();
        }
    }
    let types = types_of(schema);
    let fits = |t: &str| types.is_empty() || types.iter().any(|x| x == t);
    match value {
        Value::Null if fits("null") => Vec::new(),
        Value::Bool(_) if fits("boolean") => Vec::new(),
        Value::Number(n) if fits("number") || (fits("integer") && (n.is_i64() || n.is_u64())) => {
            Vec::new()
        }
        Value::String(s) => {
            let mut e = Vec::new();
            if !fits("string") {
                e.push(format!("{path}: string where the spec has {types:?}"));
            }
            if let Some(options) = schema.get("enum").and_then(|v| v.as_sequence())
                && !options.iter().any(|o| o.as_str() == Some(s))
            {
                e.push(format!("{path}: {s:?} is not in the spec's enum"));
            }
            e
        }
        Value::Array(items) if fits("array") => items
            .iter()
            .enumerate()
            .flat_map(|(i, v)| match schema.get("items") {
                Some(item) => check(spec, item, v, &format!("{path}[{i}]")),
                None => Vec::new(),
            })
            .collect(),
        Value::Object(map) if fits("object") => {
            let mut e = Vec::new();
            let props = schema.get("properties").and_then(|p| p.as_mapping());
            for (k, v) in map {
                match props.and_then(|p| p.get(serde_yaml::Value::String(k.clone()))) {
                    Some(sub) => e.extend(check(spec, sub, v, &format!("{path}.{k}"))),
                    None if schema
                        .get("additionalProperties")
                        .is_some_and(|a| a.as_bool() != Some(false)) => {}
                    None => e.push(format!(
                        "{path}.{k}: written, but not a property in the spec"
                    )),
                }
            }
            for r in schema
                .get("required")
                .and_then(|r| r.as_sequence())
                .into_iter()
                .flatten()
            {
                if let Some(r) = r.as_str()
                    && !map.contains_key(r)
                {
                    e.push(format!("{path}.{r}: required by the spec, not written"));
                }
            }
            e
        }
        other => vec![format!("{path}: {other} does not fit {types:?}")],
    }
}

fn assert_fits<T: serde::Serialize>(schema: &str, value: &T) {
    let spec = spec();
    let v = serde_json::to_value(value).expect("serialises");
    let errors = check(&spec, &spec["components"]["schemas"][schema], &v, schema);
    assert!(
        errors.is_empty(),
        "{schema} drifted from openapi.yaml:\n{}",
        errors.join("\n")
    );
}

fn decision() -> Decision {
    Decision {
        seq: 7,
        step: 3,
        action: Action::TurnLeft,
        waypoint: Some([1.0, 2.0]),
        path: vec![[0.0, 0.0], [1.0, 2.0]],
        mode: Mode::Verify,
        target: Target {
            kind: TargetKind::Object,
            frontier_id: Some(4),
            node_id: Some("o12".into()),
            position: Some([1.5, 2.5]),
            distance_m: Some(1.2),
            score: Some(0.7),
            reason: "bed seen 3 times".into(),
        },
        explanation: Explanation {
            summary: "re-perceiving bed".into(),
            subgraphs: vec![SubgraphExplanation {
                center: "pillow".into(),
                nodes: vec!["pillow".into(), "bedroom".into()],
                edges: vec!["pillow on bed".into()],
                distance_m: 0.5,
                reason: "pillows lie on beds".into(),
                steps: vec![ReasoningStep {
                    question: "How far is a bed from a pillow, usually?".into(),
                    answer: "about 0.5 m".into(),
                }],
                provenance: "rule".into(),
            }],
        },
        goal_candidate: Some(GoalCandidate {
            node_id: "o12".into(),
            label: "bed".into(),
            credibility: 0.4,
            threshold: 0.8,
            observations: 2,
            position: [1.5, 2.5],
            distance_m: 1.1,
        }),
        goal_rejections: vec![GoalRejection {
            node_id: "o3".into(),
            label: "bed".into(),
            position: [4.0, 1.0],
            reason: "credibility 0.20 below 0.80 after 10 observations".into(),
            cause: "verification".into(),
        }],
        frontiers: vec![FrontierInfo {
            id: 4,
            position: [3.0, 1.0],
            distance_m: 2.5,
            score: 0.3,
        }],
        timings_ms: Timings {
            decode: 0.1,
            map: 0.2,
            graph: 0.3,
            reason: 0.4,
            plan: 0.5,
            total: 1.5,
        },
    }
}

fn graph() -> SceneGraph {
    SceneGraph {
        session_id: "s".into(),
        version: 9,
        nodes: vec![
            GraphNode {
                id: "o1".into(),
                kind: NodeKind::Object,
                label: "bed".into(),
                confidence: 0.9,
                position: [1.0, 2.0, 0.4],
                bbox: BBox3 {
                    min: [0.0, 1.0, 0.0],
                    max: [2.0, 3.0, 0.8],
                },
                observations: Some(5),
                label_histogram: vec![LabelCount {
                    label: "bed".into(),
                    count: 5,
                }],
            },
            GraphNode {
                id: "r1".into(),
                kind: NodeKind::Room,
                label: "bedroom".into(),
                confidence: 0.6,
                position: [1.0, 2.0, 0.0],
                bbox: BBox3 {
                    min: [0.0, 0.0, 0.0],
                    max: [4.0, 4.0, 2.5],
                },
                observations: None,
                label_histogram: Vec::new(),
            },
        ],
        edges: vec![GraphEdge {
            source: "o1".into(),
            target: "r1".into(),
            kind: EdgeKind::Affiliation,
            relation: "in".into(),
            range: EdgeRange::Short,
            provenance: Provenance::Geometry,
        }],
    }
}

fn session() -> SessionInfo {
    SessionInfo {
        session_id: "s".into(),
        goal: "a bed".into(),
        goal_label: "bed".into(),
        camera: CameraSpec {
            width: 160,
            height: 120,
            fx: 97.0,
            fy: 97.0,
            cx: 79.5,
            cy: 59.5,
        },
        agent: AgentSpec {
            height_m: 1.5,
            radius_m: 0.18,
            forward_step_m: 0.25,
            turn_deg: 30.0,
            camera_height_m: 0.88,
        },
        options: OptionsSpec {
            policy: "sgnav".into(),
            reasoner: "embedded".into(),
            seed: 3,
            max_steps: 500,
            success_distance_m: 1.0,
            sync_llm: false,
        },
        state: SessionState::Active,
        step: 4,
        frames: 4,
        mode: Mode::Explore,
        last_seq: Some(4),
        created_at_s: 1.5e9,
        last_decision_at_s: Some(1.5e9 + 2.0),
        error: Some("none".into()),
        reasoning: ReasoningStats {
            llm_calls: 1,
            llm_questions: 2,
            llm_answered: 3,
            llm_cache_hits: 4,
            llm_failed: 5,
            llm_fallbacks: 6,
            llm_stand_in_scores: 7,
            uncached_protocol_requests: 8,
            chains_run: 9,
            cache_hits: 10,
            cache_hit_rate: Some(0.5),
        },
        outcome: SessionOutcome::Found,
        close_reason: Some("deleted".into()),
        closed_at_s: Some(1.5e9 + 9.0),
        owner: Some("r2".into()),
    }
}

fn decision_page() -> DecisionPage {
    let mut later = decision();
    later.seq += 1;
    later.step += 1;
    DecisionPage {
        session: session(),
        decisions: vec![
            DecisionRecord {
                decided_at_s: 1.5e9 + 1.0,
                graph_version: 3,
                position: [1.0, -2.0, 0.9],
                heading_rad: 1.25,
                decision: decision(),
            },
            DecisionRecord {
                decided_at_s: 1.5e9 + 1.5,
                graph_version: 4,
                position: [1.25, -2.0, 0.9],
                heading_rad: 1.25,
                decision: later,
            },
        ],
        next_after_seq: Some(8),
        dropped: 2,
    }
}

fn create() -> CreateSessionRequest {
    CreateSessionRequest {
        goal: "bed".into(),
        camera: CameraRequest {
            width: 640,
            height: 480,
            fx: Some(500.0),
            fy: Some(500.0),
            cx: Some(319.5),
            cy: Some(239.5),
            hfov_deg: None,
        },
        agent: Some(AgentRequest {
            height_m: Some(1.5),
            radius_m: Some(0.2),
            forward_step_m: Some(0.25),
            turn_deg: Some(30.0),
            camera_height_m: Some(0.9),
        }),
        options: Some(OptionsRequest {
            policy: Some("sgnav".into()),
            reasoner: Some("embedded".into()),
            seed: Some(1),
            max_steps: Some(100),
            success_distance_m: Some(1.0),
            sync_llm: Some(false),
        }),
    }
}

fn problem() -> Problem {
    Problem {
        problem_type: format!("{PROBLEM_TYPE_PREFIX}invalid-input"),
        title: "Invalid input".into(),
        status: 422,
        detail: "pose.orientation: not a unit quaternion".into(),
        field: Some("pose.orientation".into()),
    }
}

#[test]
fn responses_match_the_spec_field_by_field() {
    assert_fits("Decision", &decision());
    assert_fits("SceneGraph", &graph());
    assert_fits("Session", &session());
    assert_fits("Problem", &problem());
    assert_fits("DecisionPage", &decision_page());
    assert_fits(
        "SessionList",
        &SessionList {
            sessions: vec![session()],
        },
    );
    // A live session and the last page leave the optional parts out.
    let mut live = session();
    live.outcome = SessionOutcome::Unfinished;
    live.close_reason = None;
    live.closed_at_s = None;
    assert_fits("Session", &live);
    let mut last_page = decision_page();
    last_page.next_after_seq = None;
    last_page.session = live;
    assert_fits("DecisionPage", &last_page);
    // Optional parts left out are still valid.
    let mut d = decision();
    d.goal_candidate = None;
    d.goal_rejections.clear();
    d.waypoint = None;
    assert_fits("Decision", &d);
}

#[test]
fn requests_match_the_spec_field_by_field() {
    assert_fits("CreateSessionRequest", &create());
    let frame = sgnav_client::OutgoingFrame {
        seq: 1,
        timestamp_s: 0.5,
        position: [0.0, 0.0, 0.88],
        orientation_xyzw: [-0.5, 0.5, -0.5, 0.5],
        depth: sgnav_client::EncodedImage {
            encoding: "f32_m".into(),
            data: vec![0; 16],
        },
        rgb: Some(sgnav_client::EncodedImage {
            encoding: "png".into(),
            data: vec![1, 2, 3],
        }),
        detections: vec![sgnav_client::OutgoingDetection {
            label: "bed".into(),
            score: 0.9,
            bbox: Some([0.0, 0.0, 1.0, 1.0]),
            mask: Some(sgnav_client::codec::encode_rle(
                &[true, false, false, true],
                2,
                2,
            )),
        }],
    };
    assert_fits("Frame", &frame.to_json());
}

#[test]
fn a_renamed_field_is_caught() {
    let spec = spec();
    let mut v = serde_json::to_value(decision()).expect("json");
    let action = v["action"].take();
    v.as_object_mut().expect("object").remove("action");
    v["next_action"] = action;
    let errors = check(
        &spec,
        &spec["components"]["schemas"]["Decision"],
        &v,
        "Decision",
    );
    assert!(
        errors.iter().any(|e| e.contains("next_action")),
        "{errors:?}"
    );
    assert!(
        errors.iter().any(|e| e.contains("Decision.action")),
        "{errors:?}"
    );
    let bad_enum = json!({"type": "string", "enum": ["a"]});
    let schema: serde_yaml::Value = serde_yaml::to_value(&bad_enum).expect("yaml");
    assert!(!check(&spec, &schema, &json!("b"), "x").is_empty());
}

#[test]
fn grpc_messages_round_trip() {
    let d = decision();
    assert_eq!(decision_from_pb(decision_to_pb(&d)).expect("decision"), d);
    let g = graph();
    assert_eq!(graph_from_pb(graph_to_pb(&g)).expect("graph"), g);
    let s = session();
    assert_eq!(session_from_pb(session_to_pb(&s)).expect("session"), s);
    let c = create();
    assert_eq!(create_request_from_pb(create_request_to_pb(&c)), c);
    let p = problem();
    assert_eq!(problem_from_pb(problem_to_pb(&p)), p);
    let page = decision_page();
    assert_eq!(
        decision_page_from_pb(decision_page_to_pb(&page)).expect("page"),
        page
    );
    for outcome in [
        SessionOutcome::Unfinished,
        SessionOutcome::Found,
        SessionOutcome::GaveUp,
        SessionOutcome::Budget,
    ] {
        let mut s = session();
        s.outcome = outcome;
        assert_eq!(session_from_pb(session_to_pb(&s)).expect("session"), s);
    }
    let mut bad = decision_to_pb(&d);
    bad.action = "fly".into();
    assert_eq!(
        decision_from_pb(bad).expect_err("unknown action").field,
        "action"
    );
}
