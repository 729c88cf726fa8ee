//! Drives sessions over real HTTP against the real server with synthetic posed depth
//! frames of a simple room: exploration until done, and a goal found and stopped at.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Robot, Room};
use common::{TestServer, create_session, drive};
use serde_json::Value;

fn explored_fraction(png_bytes: &[u8], room: &Room, cell_m: f32) -> f32 {
    let decoder = png::Decoder::new(png_bytes);
    let mut reader = decoder.read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("png data");
    let px = &buf[..info.buffer_size()];
    let known = px
        .chunks_exact(3)
        .filter(|c| c != &[128u8, 128, 128])
        .count();
    known as f32 * cell_m * cell_m / room.floor_area_m2()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn explores_a_room_without_collisions_until_no_frontier_is_left() {
    let server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    let room = Room::simple();
    let id = create_session(&client, &server, "toilet", "fbe").await;
    let run = drive(&server, &id, &room, Robot::new([-2.0, -1.5], 0.3), 400).await;

    let modes: Vec<&str> = run
        .decisions
        .iter()
        .map(|d| d["mode"].as_str().unwrap_or(""))
        .collect();
    assert!(
        modes[..12].iter().all(|m| *m == "look_around"),
        "starts with a 360° look-around: {modes:?}"
    );
    assert_eq!(run.collisions, 0, "no forward step into a wall or box");
    let last = run.decisions.last().expect("decisions");
    assert_eq!(last["mode"], "done", "exploration finishes: {last}");
    assert_eq!(last["action"], "stop");
    assert!(
        last["explanation"]["summary"]
            .as_str()
            .unwrap_or("")
            .contains("no reachable frontier"),
        "{last}"
    );

    // While a frontier target is kept, forward steps bring it closer by path.
    let mut closer = 0;
    let mut pairs = 0;
    for w in run.decisions.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if a["mode"] == "explore"
            && b["mode"] == "explore"
            && a["action"] == "move_forward"
            && a["target"]["position"] == b["target"]["position"]
        {
            pairs += 1;
            if b["target"]["distance_m"].as_f64() < a["target"]["distance_m"].as_f64() {
                closer += 1;
            }
        }
    }
    assert!(
        pairs > 10,
        "the agent drove toward frontiers ({pairs} steps)"
    );
    assert!(
        closer as f64 >= 0.9 * pairs as f64,
        "forward steps approach the target: {closer}/{pairs}"
    );
    for d in &run.decisions {
        if d["mode"] == "explore" {
            assert_eq!(d["target"]["kind"], "frontier");
            // The chosen frontier is one of the reachable, scored ones the decision lists.
            let frontiers = d["frontiers"].as_array().expect("frontiers");
            let chosen = frontiers
                .iter()
                .find(|f| f["position"] == d["target"]["position"]);
            let chosen = chosen.expect("target among the frontiers");
            assert!(chosen["score"].as_f64().unwrap_or(0.0) > 0.0, "{chosen}");
            assert!(
                d["explanation"]["summary"]
                    .as_str()
                    .unwrap_or("")
                    .starts_with("nearest frontier, ")
            );
        }
    }

    let resp = client
        .get(server.url(&format!("/v1/sessions/{id}/map.png")))
        .send()
        .await
        .expect("map");
    assert_eq!(resp.status(), 200);
    assert_eq!(resp.headers()["content-type"], "image/png");
    let png = resp.bytes().await.expect("png");
    let fraction = explored_fraction(&png, &room, 0.05);
    assert!(fraction > 0.8, "explored {fraction:.2} of the room");
    server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_goal_detection_leads_to_approach_then_stop_near_it() {
    let server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    let room = Room::simple();
    let id = create_session(&client, &server, "a bed", "fbe").await;
    let run = drive(&server, &id, &room, Robot::new([-2.2, -1.8], 0.0), 300).await;
    if std::env::var_os("SGNAV_TEST_TRACE").is_some() {
        let png = client
            .get(server.url(&format!("/v1/sessions/{id}/map.png")))
            .send()
            .await
            .expect("map")
            .bytes()
            .await
            .expect("png");
        std::fs::write("/tmp/goal_map.png", &png).expect("write map");
    }
    let modes: Vec<&str> = run
        .decisions
        .iter()
        .map(|d| d["mode"].as_str().unwrap_or(""))
        .collect();
    let first_approach = modes
        .iter()
        .position(|m| *m == "approach")
        .expect("approaches the bed");
    let last = run.decisions.last().expect("decisions");
    assert_eq!(last["mode"], "done");
    assert_eq!(last["action"], "stop");
    assert_eq!(last["target"]["kind"], "object");
    assert!(first_approach < run.decisions.len() - 1);
    assert_eq!(run.collisions, 0);
    let bed = 1;
    let dist = room.footprint_distance_m(bed, run.robot.xy);
    assert!(dist <= 1.0, "stopped {dist:.2} m from the bed");
    let candidate = &last["goal_candidate"];
    assert_eq!(candidate["label"], "bed");
    assert!(candidate["observations"].as_u64().unwrap_or(0) >= 2);

    let graph: Value = server.get_json(&format!("/v1/sessions/{id}/graph")).await;
    assert!(graph["version"].as_u64().unwrap_or(0) >= 1);
    let nodes = graph["nodes"].as_array().expect("nodes");
    assert!(
        nodes
            .iter()
            .any(|n| n["label"] == "bed" && n["kind"] == "object")
    );
    // The table was seen too, and every edge joins two nodes of this graph.
    assert!(nodes.iter().any(|n| n["label"] == "table"), "{graph}");
    let ids: Vec<&str> = nodes.iter().filter_map(|n| n["id"].as_str()).collect();
    for e in graph["edges"].as_array().expect("edges") {
        assert!(ids.contains(&e["source"].as_str().unwrap_or("")), "{e}");
        assert!(ids.contains(&e["target"].as_str().unwrap_or("")), "{e}");
    }

    let info: Value = server.get_json(&format!("/v1/sessions/{id}")).await;
    assert_eq!(info["mode"], "done");
    assert_eq!(info["frames"].as_u64(), Some(run.decisions.len() as u64));
    server.stop().await.expect("clean stop");
}
