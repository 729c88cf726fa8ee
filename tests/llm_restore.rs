//! A `reasoner: llm` session restored from the store is rebuilt from the answers its
//! frames consumed (each frame's reasoner tape), not by asking the LLM again: after a
//! restart in front of an LLM that now answers differently, the replayed decisions equal
//! the stored ones and the LLM was not asked during the restore. With snapshots, the
//! restore starts from the latest one and answers the frames after it from their tapes.

// Test code: a failed expectation is the test failing.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::llm_stub::{Answers, start_answering};
use common::store::{drive_range, post, session_id, sqlite_url};
use common::world::{Robot, Room};
use common::{TestServer, bed_session_body, camera, frame_json, metric, stub_endpoint};
use serde_json::Value;

/// Past the look-around, so the session has asked its LLM for relations and chains of
/// thought.
const FRAMES: u64 = 30;
const LAST: u64 = FRAMES - 1;

fn llm_body() -> Value {
    let mut body = bed_session_body("sgnav", 200);
    body["options"]["reasoner"] = Value::from("llm");
    body["options"]["sync_llm"] = Value::from(true);
    body
}

async fn restore_case(name: &str, snapshot_every: u64) {
    let (url, dir) = sqlite_url(name);
    let room = Room::simple();
    let client = reqwest::Client::new();
    let config = |url: String, llm: String| {
        move |c: &mut sgnav::config::Config| {
            c.storage.url = url;
            c.storage.snapshot_every_frames = snapshot_every;
            // By count only: 0 is no snapshots at all.
            c.storage.snapshot_every_s = 0.0;
            c.llm.endpoints = vec![stub_endpoint(llm)];
        }
    };
    let first_llm = start_answering(Answers::First).await;
    let first = TestServer::start(config(url.clone(), first_llm.base_url.clone())).await;
    let id = session_id(&client, &first, &llm_body()).await;
    // Where the table and the bed are both in view (as in tests/quotas.rs).
    let start = || Robot::new([-2.0, -1.5], 0.3);
    let mut robot = start();
    let before = drive_range(&client, &first, &id, &room, &mut robot, 0, FRAMES).await;
    let info = first.get_json(&format!("/v1/sessions/{id}")).await;
    assert!(
        first_llm.answered() > 0,
        "the session asked its LLM: {}",
        info["reasoning"]
    );
    // Offline, `sgnav replay` answers the session from the tapes in its bag, with no LLM.
    let text = client
        .get(first.url(&format!("/v1/sessions/{id}/export")))
        .send()
        .await
        .expect("export")
        .text()
        .await
        .expect("bag");
    let bag = sgnav::session::bag::parse(&text).expect("a bag");
    assert!(bag.frames.iter().all(|f| f.reasoner_tape.is_some()));
    let cfg = sgnav::config::Config::default();
    let report = sgnav::replay::replay(&bag, &cfg).await.expect("replay");
    assert_eq!(report.frames, FRAMES as usize);
    assert_eq!(report.differing, 0, "{report}");
    // A tape that lost its last answer is reported at its frame.
    let mut cut = bag.clone();
    let k = cut
        .frames
        .iter()
        .rposition(|f| {
            f.reasoner_tape
                .as_ref()
                .is_some_and(|t| !t.calls.is_empty())
        })
        .expect("a frame that asked the reasoner");
    if let Some(t) = cut.frames[k].reasoner_tape.as_mut() {
        t.calls.pop();
    }
    let report = sgnav::replay::replay(&cut, &cfg).await.expect("replay");
    let (seq, what) = report.first.clone().expect("a difference");
    assert_eq!(seq, cut.frames[k].seq, "{report}");
    assert!(what.contains("did not match the frame's tape"), "{what}");
    first.stop().await.expect("stop first");

    let second_llm = start_answering(Answers::Last).await;
    let second = TestServer::start(config(url.clone(), second_llm.base_url.clone())).await;
    let mut resend_robot = start();
    for d in &before[..LAST as usize] {
        let d: Value = serde_json::from_str(d).expect("json");
        resend_robot.apply(d["action"].as_str().expect("action"), &room);
    }
    let resent = frame_json(LAST, &resend_robot, &room, &camera());
    let (status, text) = post(&client, &second, &id, &resent).await;
    assert_eq!(status, 200, "{text}");
    assert_eq!(
        text, before[LAST as usize],
        "the re-sent frame gets the stored bytes"
    );
    let metrics = second.get_text("/metrics").await;
    assert_eq!(metric(&metrics, "sgnav_restored_sessions_total"), Some(1.0));
    assert_eq!(
        metric(&metrics, "sgnav_restore_divergences_total"),
        Some(0.0),
        "every replayed decision equals the stored one"
    );
    assert_eq!(
        metric(&metrics, "sgnav_restored_from_snapshots_total"),
        Some(if snapshot_every > 0 { 1.0 } else { 0.0 })
    );
    assert_eq!(
        second_llm.answered(),
        0,
        "the restore asked the LLM nothing: every answer came from the tapes"
    );
    // The session goes on live, asking the new LLM.
    drive_range(&client, &second, &id, &room, &mut robot, FRAMES, FRAMES + 2).await;
    second.stop().await.expect("stop second");
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restored_llm_session_replays_its_taped_answers() {
    restore_case("llm-tape", 0).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restored_llm_session_starts_from_its_snapshot_then_its_tapes() {
    // Snapshots after frames 6, 13, 20 and 27: frames 28 and 29 come from their tapes.
    restore_case("llm-tape-snapshot", 7).await;
}
