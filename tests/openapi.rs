//! Spec drift: every HTTP route in code is in openapi.yaml and vice versa, and real
//! responses carry every field the spec marks required.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Robot, Room};
use common::{TestServer, camera, create_session, frame_json};
use serde_json::Value;
use std::collections::BTreeSet;

fn spec() -> serde_yaml::Value {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml"))
        .expect("openapi.yaml");
    serde_yaml::from_str(&text).expect("openapi.yaml parses")
}

#[test]
fn routes_in_code_match_routes_in_spec() {
    let spec = spec();
    assert_eq!(spec["openapi"].as_str(), Some("3.1.0"));
    let mut in_spec = BTreeSet::new();
    let paths = spec["paths"].as_mapping().expect("paths");
    for (path, item) in paths {
        let path = path.as_str().expect("path string");
        for (method, _) in item.as_mapping().expect("path item") {
            let method = method.as_str().expect("method");
            if ["get", "post", "put", "delete", "patch", "head", "options"].contains(&method) {
                in_spec.insert((method.to_uppercase(), path.to_string()));
            }
        }
    }
    let in_code: BTreeSet<(String, String)> = sgnav::api::http::ROUTES
        .iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    let missing_in_spec: Vec<_> = in_code.difference(&in_spec).collect();
    let missing_in_code: Vec<_> = in_spec.difference(&in_code).collect();
    assert!(
        missing_in_spec.is_empty(),
        "routes served but not in openapi.yaml: {missing_in_spec:?}"
    );
    assert!(
        missing_in_code.is_empty(),
        "routes in openapi.yaml but not served: {missing_in_code:?}"
    );
}

fn required(spec: &serde_yaml::Value, schema: &str) -> Vec<String> {
    spec["components"]["schemas"][schema]["required"]
        .as_sequence()
        .map(|s| {
            s.iter()
                .filter_map(|v| v.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default()
}

fn assert_has(spec: &serde_yaml::Value, schema: &str, value: &Value) {
    let fields = required(spec, schema);
    assert!(!fields.is_empty(), "schema {schema} lists required fields");
    for f in fields {
        assert!(value.get(&f).is_some(), "{schema}.{f} missing from {value}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn responses_carry_the_required_fields() {
    let spec = spec();
    let server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    let id = create_session(&client, &server, "bed", "fbe").await;
    let session: Value = server.get_json(&format!("/v1/sessions/{id}")).await;
    assert_has(&spec, "Session", &session);
    assert_has(&spec, "ResolvedCamera", &session["camera"]);
    assert_has(&spec, "ResolvedAgent", &session["agent"]);
    assert_has(&spec, "ResolvedOptions", &session["options"]);
    assert_has(&spec, "ReasoningStats", &session["reasoning"]);
    let room = Room::simple();
    let mut robot = Robot::new([-2.2, -1.8], 0.0);
    let mut last = Value::Null;
    for seq in 1..=60 {
        let d: Value = client
            .post(server.url(&format!("/v1/sessions/{id}/frames")))
            .json(&frame_json(seq, &robot, &room, &camera()))
            .send()
            .await
            .expect("frame")
            .json()
            .await
            .expect("decision");
        assert_has(&spec, "Decision", &d);
        assert_has(&spec, "Target", &d["target"]);
        assert_has(&spec, "Explanation", &d["explanation"]);
        assert_has(&spec, "Timings", &d["timings_ms"]);
        for f in d["frontiers"].as_array().expect("frontiers") {
            assert_has(&spec, "FrontierInfo", f);
        }
        if d.get("goal_candidate").is_some() {
            assert_has(&spec, "GoalCandidate", &d["goal_candidate"]);
        }
        robot.apply(d["action"].as_str().unwrap_or(""), &room);
        last = d;
        if last["mode"] == "done" {
            break;
        }
    }
    assert!(
        last.get("goal_candidate").is_some(),
        "the bed was seen within 60 frames"
    );
    let graph: Value = server.get_json(&format!("/v1/sessions/{id}/graph")).await;
    assert_has(&spec, "SceneGraph", &graph);
    for n in graph["nodes"].as_array().expect("nodes") {
        assert_has(&spec, "GraphNode", n);
    }
    let health: Value = server.get_json("/healthz").await;
    assert_has(&spec, "Health", &health);
    let problem: Value = server.get_json("/v1/sessions/nope").await;
    assert_has(&spec, "Problem", &problem);
    server.stop().await.expect("clean stop");
}

/// Every component schema a request body reaches (through `$ref`, properties, items and
/// the `oneOf`/`anyOf`/`allOf` branches), by name.
fn request_schemas(spec: &serde_yaml::Value) -> BTreeSet<String> {
    fn walk(spec: &serde_yaml::Value, schema: &serde_yaml::Value, seen: &mut BTreeSet<String>) {
        if let Some(r) = schema.get("$ref").and_then(|r| r.as_str()) {
            let name = r.trim_start_matches("#/components/schemas/").to_string();
            if seen.insert(name.clone()) {
                walk(spec, &spec["components"]["schemas"][name.as_str()], seen);
            }
            return;
        }
        if let Some(props) = schema.get("properties").and_then(|p| p.as_mapping()) {
            for (_, sub) in props {
                walk(spec, sub, seen);
            }
        }
        if let Some(items) = schema.get("items") {
            walk(spec, items, seen);
        }
        for key in ["oneOf", "anyOf", "allOf"] {
            for branch in schema
                .get(key)
                .and_then(|b| b.as_sequence())
                .into_iter()
                .flatten()
            {
                walk(spec, branch, seen);
            }
        }
    }
    let mut seen = BTreeSet::new();
    for (_, item) in spec["paths"].as_mapping().expect("paths") {
        for (_, op) in item.as_mapping().expect("path item") {
            let Some(content) = op
                .get("requestBody")
                .and_then(|b| b.get("content"))
                .and_then(|c| c.as_mapping())
            else {
                continue;
            };
            for (_, media) in content {
                walk(spec, &media["schema"], &mut seen);
            }
        }
    }
    seen
}

/// Whether `T` refuses a key it does not know: `sample` must be a valid `T`; the same value
/// with one more key must not be.
fn denies_unknown_fields<T: serde::de::DeserializeOwned>(schema: &str, sample: Value) -> bool {
    if let Err(e) = serde_json::from_value::<T>(sample.clone()) {
        panic!("the sample for {schema} is not a valid body: {e}");
    }
    let mut extended = sample;
    extended
        .as_object_mut()
        .expect("an object sample")
        .insert("not_a_field_of_the_contract".into(), Value::from(1));
    serde_json::from_value::<T>(extended).is_err()
}

/// The spec says `additionalProperties: false` exactly where the server's DTO refuses
/// unknown fields (serde `deny_unknown_fields`): a client generated from the spec must not
/// send what the server rejects, and must not be told that the server rejects what it takes.
/// Every schema a request body reaches has to be listed here, so a new request DTO cannot
/// slip past the check.
#[test]
fn additional_properties_match_what_the_dtos_refuse() {
    use serde_json::json;
    use sgnav_client::wire::{
        AgentRequest, CameraRequest, CreateSessionRequest, DetectionJson, FrameJson, ImageJson,
        MaskJson, OptionsRequest, PoseJson,
    };
    let spec = spec();
    let image = json!({"encoding": "f32_m", "data": "AAAAQA=="});
    let pose = json!({"position": [0.0, 0.0, 0.88], "orientation": [-0.5, 0.5, -0.5, 0.5]});
    let mask = json!({"size": [1, 1], "counts": [0, 1]});
    let detection = json!({"label": "bed", "score": 0.9, "mask": mask});
    let camera = json!({"width": 1, "height": 1, "hfov_deg": 90.0});
    let dtos: Vec<(&str, bool)> = vec![
        (
            "CreateSessionRequest",
            denies_unknown_fields::<CreateSessionRequest>(
                "CreateSessionRequest",
                json!({"goal": "bed", "camera": camera}),
            ),
        ),
        (
            "Camera",
            denies_unknown_fields::<CameraRequest>("Camera", camera.clone()),
        ),
        (
            "Agent",
            denies_unknown_fields::<AgentRequest>("Agent", json!({})),
        ),
        (
            "Options",
            denies_unknown_fields::<OptionsRequest>("Options", json!({})),
        ),
        (
            "Frame",
            denies_unknown_fields::<FrameJson>(
                "Frame",
                json!({"seq": 1, "timestamp_s": 0.0, "pose": pose, "depth": image}),
            ),
        ),
        (
            "Pose",
            denies_unknown_fields::<PoseJson>("Pose", pose.clone()),
        ),
        (
            "DepthImage",
            denies_unknown_fields::<ImageJson>("DepthImage", image.clone()),
        ),
        (
            "RgbImage",
            denies_unknown_fields::<ImageJson>("RgbImage", image.clone()),
        ),
        (
            "Mask",
            denies_unknown_fields::<MaskJson>("Mask", mask.clone()),
        ),
        (
            "Detection",
            denies_unknown_fields::<DetectionJson>("Detection", detection.clone()),
        ),
    ];
    let listed: BTreeSet<String> = dtos.iter().map(|(s, _)| s.to_string()).collect();
    let reached = request_schemas(&spec);
    let unlisted: Vec<_> = reached.difference(&listed).collect();
    assert!(
        unlisted.is_empty(),
        "request schemas without a DTO check in this test: {unlisted:?}"
    );
    let stale: Vec<_> = listed.difference(&reached).collect();
    assert!(
        stale.is_empty(),
        "schemas checked here that no request body uses: {stale:?}"
    );
    let mut wrong = Vec::new();
    for (schema, denies) in dtos {
        let closed =
            spec["components"]["schemas"][schema]["additionalProperties"].as_bool() == Some(false);
        if denies != closed {
            wrong.push(format!(
                "{schema}: the DTO {} unknown fields, the spec {} additionalProperties: false",
                if denies { "refuses" } else { "accepts" },
                if closed { "says" } else { "does not say" },
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// The request examples in the spec are bodies the server takes: the CreateSessionRequest
/// example opens a session and the Frame example is decided on it (schemathesis mixes the
/// examples into its generated bodies, so its stateful run reaches frame processing through
/// them, and its examples phase sends them as they are).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn request_examples_are_accepted() {
    let spec = spec();
    let examples = |schema: &str| -> Vec<Value> {
        let list = spec["components"]["schemas"][schema]["examples"]
            .as_sequence()
            .unwrap_or_else(|| panic!("{schema} has examples"));
        list.iter()
            .map(|e| serde_json::to_value(e).expect("example as JSON"))
            .collect()
    };
    let server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    for create in examples("CreateSessionRequest") {
        let session = common::open_session(&client, &server, &create).await;
        let id = session["session_id"].as_str().expect("session_id");
        for frame in examples("Frame") {
            let resp = client
                .post(server.url(&format!("/v1/sessions/{id}/frames")))
                .json(&frame)
                .send()
                .await
                .expect("post frame");
            let status = resp.status();
            let body: Value = resp.json().await.expect("json");
            assert_eq!(status, 200, "Frame example {frame} on {create}: {body}");
            assert_has(&spec, "Decision", &body);
        }
    }
    server.stop().await.expect("clean stop");
}
