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
