//! The scene-graph policies (`sgnav`, `sgnav-no-rp`) over real HTTP with the embedded
//! reasoner, no LLM server: a scripted robot in the synthetic room drives a session to
//! the bed, and the decisions show the scene graph at work: frontiers ranked by subgraph
//! scores rather than distance, explanations naming subgraphs the rule reasoner scored,
//! object and room nodes in `GET /v1/sessions/{id}/graph`, and a stop at the bed within the
//! session's step budget. `sgnav` accumulates credibility for the bed (re-perception)
//! before it stops; `sgnav-no-rp` stops on sightings alone. The `fbe` runs are in
//! `tests/http_navigation.rs`.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Robot, Room};
use common::{Run, TestServer, bed_session_body, drive, open_session};
use serde_json::Value;

/// The session's own step budget; the run must end at the bed well inside it.
const MAX_STEPS: u64 = 120;

/// A run of `policy` from the south-west corner toward "a bed", and the final scene graph.
async fn run_to_the_bed(policy: &str) -> (Run, Value, Room) {
    let server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    let info = open_session(&client, &server, &bed_session_body(policy, MAX_STEPS)).await;
    assert_eq!(info["options"]["policy"], policy);
    assert_eq!(info["options"]["reasoner"], "embedded");
    let id = info["session_id"].as_str().expect("session_id").to_string();
    let room = Room::simple();
    let run = drive(
        &server,
        &id,
        &room,
        Robot::new([-2.2, -1.8], 0.0),
        MAX_STEPS,
    )
    .await;
    let graph: Value = server.get_json(&format!("/v1/sessions/{id}/graph")).await;
    server.stop().await.expect("clean stop");
    (run, graph, room)
}

/// The authors' travel term, T(d) = 2 · (1 − (clip(d, 0, 11.6) − 1.6) / 10), written out
/// again here as the reference the service's utility is checked against.
fn travel_term(distance_m: f64) -> f64 {
    2.0 * (1.0 - (distance_m.clamp(0.0, 11.6) - 1.6) / 10.0)
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// What both scene-graph policies show, whatever they do about re-perception.
fn assert_scene_graph_navigation(policy: &str, run: &Run, graph: &Value, room: &Room) {
    let explore: Vec<&Value> = run
        .decisions
        .iter()
        .filter(|d| d["mode"] == "explore")
        .collect();
    assert!(
        !explore.is_empty(),
        "{policy}: explored before finding the bed"
    );
    let mut scored_by_more_than_distance = false;
    for d in &explore {
        // The chosen frontier is the best-scored reachable one the decision lists.
        let frontiers = d["frontiers"].as_array().expect("frontiers");
        assert!(!frontiers.is_empty(), "{policy}: frontiers listed: {d}");
        let best = frontiers
            .iter()
            .map(|f| num(&f["score"]))
            .fold(f64::MIN, f64::max);
        let chosen = frontiers
            .iter()
            .find(|f| f["position"] == d["target"]["position"])
            .expect("target among the frontiers");
        assert_eq!(num(&chosen["score"]), best, "{policy}: {d}");
        assert!(best > 0.0, "{policy}: {d}");
        // The utility is P_fro / max P_fro + w · T(d) + w_room · R / max R (w = 0.5 and
        // w_room = 1 by default): take the travel term away and what is left is the scene
        // graph's part, its frontier and room terms each in [0, 1], which must tell some
        // frontiers apart (a distance-only ranking would leave nothing).
        let graph_part: Vec<f64> = frontiers
            .iter()
            .map(|f| num(&f["score"]) - 0.5 * travel_term(num(&f["distance_m"])))
            .collect();
        let (lo, hi) = graph_part
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), &w| (lo.min(w), hi.max(w)));
        assert!(
            hi <= 2.0 + 1e-4 && lo >= -1e-4,
            "{policy}: normalised P_fro and room terms: {graph_part:?}"
        );
        if frontiers.len() >= 2 && hi - lo > 0.1 {
            scored_by_more_than_distance = true;
        }
        let summary = d["explanation"]["summary"].as_str().unwrap_or("");
        assert!(
            summary.starts_with("frontier scored ") && summary.contains("by the scene graph"),
            "{policy}: {summary}"
        );
        // The explanation names the subgraphs behind the score, scored by the rules.
        let subgraphs = d["explanation"]["subgraphs"].as_array().expect("subgraphs");
        assert!(!subgraphs.is_empty(), "{policy}: {d}");
        for s in subgraphs {
            assert_eq!(s["provenance"], "rule", "{policy}: {s}");
            assert!(num(&s["distance_m"]) > 0.0, "{policy}: {s}");
            assert!(!s["nodes"].as_array().expect("nodes").is_empty(), "{s}");
            assert!(!s["reason"].as_str().unwrap_or("").is_empty(), "{s}");
        }
    }
    assert!(
        scored_by_more_than_distance,
        "{policy}: some decision ranks frontiers by more than their distance"
    );
    for d in &run.decisions {
        for s in d["explanation"]["subgraphs"].as_array().expect("subgraphs") {
            assert_eq!(
                s["provenance"], "rule",
                "{policy}: no LLM, so no llm provenance"
            );
        }
    }

    // The session ends with a stop at the bed, inside its step budget and without a bump.
    let last = run.decisions.last().expect("decisions");
    assert_eq!(last["mode"], "done", "{policy}: {last}");
    assert_eq!(last["action"], "stop");
    assert_eq!(last["target"]["kind"], "object");
    assert_eq!(last["goal_candidate"]["label"], "bed");
    assert!(
        (run.decisions.len() as u64) < MAX_STEPS,
        "{policy}: stopped at step {} of {MAX_STEPS}",
        run.decisions.len()
    );
    assert!(
        last["explanation"]["summary"]
            .as_str()
            .unwrap_or("")
            .starts_with("found bed"),
        "{policy}: {last}"
    );
    assert_eq!(run.collisions, 0, "{policy}");
    let bed = 1;
    let dist = room.footprint_distance_m(bed, run.robot.xy);
    assert!(dist <= 1.0, "{policy}: stopped {dist:.2} m from the bed");

    // The graph has the objects it saw and the room they are in.
    let nodes = graph["nodes"].as_array().expect("nodes");
    let has = |kind: &str, label: &str| {
        nodes
            .iter()
            .any(|n| n["kind"] == kind && (label.is_empty() || n["label"] == label))
    };
    assert!(has("object", "bed"), "{policy}: {graph}");
    assert!(has("object", "table"), "{policy}: {graph}");
    assert!(has("room", ""), "{policy}: {graph}");
    let ids: Vec<&str> = nodes.iter().filter_map(|n| n["id"].as_str()).collect();
    let edges = graph["edges"].as_array().expect("edges");
    assert!(!edges.is_empty(), "{policy}: {graph}");
    for e in edges {
        assert!(ids.contains(&e["source"].as_str().unwrap_or("")), "{e}");
        assert!(ids.contains(&e["target"].as_str().unwrap_or("")), "{e}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sgnav_explores_by_the_scene_graph_and_reperceives_the_bed_before_stopping() {
    let (run, graph, room) = run_to_the_bed("sgnav").await;
    assert_scene_graph_navigation("sgnav", &run, &graph, &room);

    // Re-perception: from the first sighting, the candidate's credibility is accumulated
    // against S_thres = 0.8 and only reaches it after several observations; the stop comes
    // after that, and says so.
    let beliefs: Vec<(f64, f64)> = run
        .decisions
        .iter()
        .filter_map(|d| d.get("goal_candidate"))
        .map(|c| (num(&c["credibility"]), num(&c["threshold"])))
        .collect();
    assert!(beliefs.len() >= 2, "the bed was a candidate for a while");
    for &(_, threshold) in &beliefs {
        assert!((threshold - 0.8).abs() < 1e-6, "S_thres: {threshold}");
    }
    let (first, threshold) = beliefs[0];
    assert!(first < threshold, "not believed at first sight: {first}");
    let reached = beliefs
        .iter()
        .position(|&(c, t)| c >= t - 1e-6)
        .expect("credibility reaches the threshold");
    let rises = beliefs[..=reached]
        .windows(2)
        .filter(|w| w[1].0 > w[0].0 + 1e-9)
        .count();
    assert!(
        rises >= 2,
        "credibility climbs toward the threshold: {beliefs:?}"
    );
    assert!(
        reached < beliefs.len() - 1,
        "believed before the stop: {beliefs:?}"
    );
    let last = run.decisions.last().expect("decisions");
    assert!(
        last["explanation"]["summary"]
            .as_str()
            .unwrap_or("")
            .contains("credibility reached"),
        "{last}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sgnav_no_rp_explores_by_the_scene_graph_and_stops_on_sightings() {
    let (run, graph, room) = run_to_the_bed("sgnav-no-rp").await;
    assert_scene_graph_navigation("sgnav-no-rp", &run, &graph, &room);

    // No re-perception: the candidate's "credibility" is its sighting count against the
    // sightings a stop needs, nothing is re-perceived, and the stop says why it stopped.
    for d in &run.decisions {
        if let Some(c) = d.get("goal_candidate") {
            assert_eq!(num(&c["credibility"]), num(&c["observations"]), "{c}");
        }
        let summary = d["explanation"]["summary"].as_str().unwrap_or("");
        assert!(!summary.contains("re-perceiving"), "{summary}");
    }
    let last = run.decisions.last().expect("decisions");
    let c = &last["goal_candidate"];
    assert!(num(&c["observations"]) >= num(&c["threshold"]), "{c}");
    assert!(
        last["explanation"]["summary"]
            .as_str()
            .unwrap_or("")
            .contains("seen in"),
        "{last}"
    );
}
