//! A session's bag (`GET /v1/sessions/{id}/export`) and `sgnav replay`: the bag holds every
//! acknowledged frame with the decision that was sent, and replaying it offline gives the
//! same decisions; a bag whose recorded decision was changed is reported at that seq, by
//! the library and by the real binary's exit status.

// Test code: a failed expectation is the test failing.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::store::{drive_range, session_id, sqlite_url};
use common::world::{Robot, Room};
use common::{TestServer, bed_session_body};
use serde_json::Value;
use sgnav::session::bag;

const FRAMES: u64 = 14;

async fn export(client: &reqwest::Client, server: &TestServer, id: &str) -> (u16, String) {
    let resp = client
        .get(server.url(&format!("/v1/sessions/{id}/export")))
        .send()
        .await
        .expect("export");
    let status = resp.status().as_u16();
    (status, resp.text().await.expect("body"))
}

/// `sgnav replay ARGS`'s exit status and what it printed.
fn replay_binary(args: &[&str]) -> (i32, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_sgnav"))
        .arg("replay")
        .args(args)
        .env("SGNAV__LOG__FILTER", "warn")
        .output()
        .expect("run sgnav replay");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code().unwrap_or(-1), text)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_exported_session_replays_to_the_same_decisions() {
    let (url, dir) = sqlite_url("replay");
    let room = Room::simple();
    let client = reqwest::Client::new();
    let store_url = url.clone();
    let server = TestServer::start(move |c| c.storage.url = store_url).await;
    let id = session_id(&client, &server, &bed_session_body("sgnav", 200)).await;
    let mut robot = Robot::new([1.0, 1.0], 0.3);
    let sent = drive_range(&client, &server, &id, &room, &mut robot, 0, FRAMES).await;

    let (status, text) = export(&client, &server, &id).await;
    assert_eq!(status, 200, "{text}");
    let parsed = bag::parse(&text).expect("a bag");
    assert_eq!(parsed.header.session_id, id);
    assert_eq!(parsed.header.frames, FRAMES);
    assert_eq!(parsed.header.request["goal"], "a bed");
    assert!(parsed.header.final_info.is_none(), "the session is open");
    let seqs: Vec<u64> = parsed.frames.iter().map(|f| f.seq).collect();
    assert_eq!(seqs, (0..FRAMES).collect::<Vec<_>>());
    for (f, sent) in parsed.frames.iter().zip(&sent) {
        let sent: Value = serde_json::from_str(sent).expect("json");
        assert_eq!(
            serde_json::to_value(&f.decision.decision).expect("json"),
            sent,
            "seq {}: the bag holds the decision that was sent",
            f.seq
        );
    }

    // Offline, in this process, under the default configuration.
    let cfg = sgnav::config::Config::default();
    let report = sgnav::replay::replay(&parsed, &cfg).await.expect("replay");
    assert_eq!(report.frames, FRAMES as usize);
    assert_eq!(report.differing, 0, "{report}");

    // A bag whose recorded decision at seq 9 was changed is caught there.
    let mut tampered = parsed.clone();
    let target = &mut tampered.frames[9].decision.decision;
    target.step += 1000;
    let report = sgnav::replay::replay(&tampered, &cfg)
        .await
        .expect("replay");
    assert_eq!(report.differing, 1, "{report}");
    let (seq, what) = report.first.clone().expect("a difference");
    assert_eq!(seq, 9);
    assert!(what.starts_with("step: recorded"), "{what}");

    // The real binary: from the file, from the store, and its exit statuses.
    let file = dir.join("session.bag.ndjson");
    std::fs::write(&file, &text).expect("write bag");
    let (code, out) = replay_binary(&[file.to_str().expect("path")]);
    assert_eq!(code, 0, "{out}");
    assert!(
        out.contains("every decision equals the recorded one"),
        "{out}"
    );
    let (code, out) = replay_binary(&["--session", &id, "--storage-url", &url]);
    assert_eq!(code, 0, "{out}");
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut frame: Value = serde_json::from_str(&lines[10]).expect("json");
    frame["decision"]["decision"]["step"] = Value::from(99_999);
    lines[10] = frame.to_string();
    let bad = dir.join("tampered.bag.ndjson");
    std::fs::write(&bad, lines.join("\n")).expect("write");
    let (code, out) = replay_binary(&[bad.to_str().expect("path")]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("the first at seq 9"), "{out}");
    let short = dir.join("short.bag.ndjson");
    std::fs::write(&short, lines[..5].join("\n")).expect("write");
    let (code, out) = replay_binary(&[short.to_str().expect("path")]);
    assert_eq!(code, 2, "{out}");
    assert!(out.contains("cut short"), "{out}");

    // A closed session is exported with its final state.
    let deleted = client
        .delete(server.url(&format!("/v1/sessions/{id}")))
        .send()
        .await
        .expect("delete");
    assert_eq!(deleted.status(), 204);
    let (status, text) = export(&client, &server, &id).await;
    assert_eq!(status, 200, "{text}");
    let closed = bag::parse(&text).expect("a bag");
    assert_eq!(closed.frames.len(), FRAMES as usize);
    assert_eq!(closed.header.close_reason.as_deref(), Some("deleted"));

    let (status, text) = export(&client, &server, "0123456789abcdef0123456789abcdef").await;
    assert_eq!(status, 404, "{text}");
    server.stop().await.expect("stop");
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_server_without_a_store_has_nothing_to_export() {
    let client = reqwest::Client::new();
    let server = TestServer::start(|_| {}).await;
    let id = session_id(&client, &server, &bed_session_body("sgnav", 200)).await;
    let (status, text) = export(&client, &server, &id).await;
    assert_eq!(status, 422, "{text}");
    let problem: Value = serde_json::from_str(&text).expect("problem");
    assert_eq!(problem["type"], "urn:sgnav:problem:unsupported-option");
    server.stop().await.expect("stop");
}
