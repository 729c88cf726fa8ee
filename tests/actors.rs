//! Session actor behaviour through the real server: full mailboxes answer 429 with
//! Retry-After, a panicking session fails alone, idle sessions close, SSE streams
//! decisions, and a graceful shutdown finishes in-flight frames.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Robot, Room};
use common::{TestServer, camera, create_session, frame_json};
use futures::StreamExt;
use serde_json::{Value, json};
use sgnav::session::{FAULT_INJECTION_PANIC_LABEL, FAULT_INJECTION_STALL_LABEL};
use std::time::Duration;

fn frame(seq: u64) -> Value {
    frame_json(
        seq,
        &Robot::new([-2.0, -1.5], 0.3),
        &Room::simple(),
        &camera(),
    )
}

fn with_label(mut f: Value, label: &str) -> Value {
    if let Some(d) = f["detections"].as_array_mut() {
        d.push(json!({"label": label, "score": 0.5, "bbox": [1, 1, 5, 5]}));
    }
    f
}

async fn post(
    client: &reqwest::Client,
    server: &TestServer,
    id: &str,
    body: &Value,
) -> reqwest::Response {
    client
        .post(server.url(&format!("/v1/sessions/{id}/frames")))
        .json(body)
        .send()
        .await
        .expect("send")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn full_mailbox_is_429_with_retry_after_and_nothing_acknowledged_is_lost() {
    let server = TestServer::start(|c| {
        c.session.mailbox_capacity = 1;
        c.session.retry_after_s = 2;
    })
    .await;
    let client = reqwest::Client::new();
    let id = create_session(&client, &server, "chair", "fbe").await;
    // Frame 1 stalls the actor; frame 2 waits in the one-slot mailbox; frame 3 is refused.
    let stalled = tokio::spawn({
        let (client, url, body) = (
            client.clone(),
            server.url(&format!("/v1/sessions/{id}/frames")),
            with_label(frame(1), FAULT_INJECTION_STALL_LABEL),
        );
        async move { client.post(url).json(&body).send().await }
    });
    tokio::time::sleep(Duration::from_millis(100)).await;
    let queued = tokio::spawn({
        let (client, url, body) = (
            client.clone(),
            server.url(&format!("/v1/sessions/{id}/frames")),
            frame(2),
        );
        async move { client.post(url).json(&body).send().await }
    });
    tokio::time::sleep(Duration::from_millis(100)).await;
    let refused = post(&client, &server, &id, &frame(3)).await;
    assert_eq!(refused.status(), 429);
    assert_eq!(refused.headers()["retry-after"], "2");
    let p: Value = refused.json().await.expect("problem");
    assert_eq!(p["type"], "urn:sgnav:problem:session-busy");

    let first = stalled.await.expect("join").expect("send");
    let second = queued.await.expect("join").expect("send");
    assert_eq!(first.status(), 200);
    assert_eq!(second.status(), 200);
    let d2: Value = second.json().await.expect("decision");
    assert_eq!(d2["seq"], 2);
    // Everything acknowledged was processed: two frames, in order.
    let info: Value = server.get_json(&format!("/v1/sessions/{id}")).await;
    assert_eq!(info["frames"], 2);
    assert_eq!(info["last_seq"], 2);
    // The refused frame can be sent again once there is room.
    let retried = post(&client, &server, &id, &frame(3)).await;
    assert_eq!(retried.status(), 200);
    server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panicking_session_fails_alone() {
    let server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    let bad = create_session(&client, &server, "chair", "fbe").await;
    let good = create_session(&client, &server, "chair", "fbe").await;
    assert_eq!(post(&client, &server, &good, &frame(1)).await.status(), 200);

    let resp = post(
        &client,
        &server,
        &bad,
        &with_label(frame(1), FAULT_INJECTION_PANIC_LABEL),
    )
    .await;
    assert_eq!(resp.status(), 500);
    let p: Value = resp.json().await.expect("problem");
    assert_eq!(p["type"], "urn:sgnav:problem:session-failed");
    assert!(
        p["detail"]
            .as_str()
            .unwrap_or("")
            .contains("fault injection"),
        "{p}"
    );

    // The failed session says so and refuses further frames; the other one carries on.
    let info: Value = server.get_json(&format!("/v1/sessions/{bad}")).await;
    assert_eq!(info["state"], "failed");
    assert!(
        info["error"]
            .as_str()
            .unwrap_or("")
            .contains("fault injection")
    );
    assert_eq!(post(&client, &server, &bad, &frame(2)).await.status(), 500);
    for seq in 2..6 {
        assert_eq!(
            post(&client, &server, &good, &frame(seq)).await.status(),
            200
        );
    }
    let metrics = server.get_text("/metrics").await;
    assert!(metrics.contains("sgnav_actor_panics_total 1"), "{metrics}");
    // A new session works as usual.
    let fresh = create_session(&client, &server, "chair", "fbe").await;
    assert_eq!(
        post(&client, &server, &fresh, &frame(1)).await.status(),
        200
    );
    server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_sessions_close_and_deleted_sessions_are_gone() {
    let server = TestServer::start(|c| c.session.idle_timeout_s = 0.5).await;
    let client = reqwest::Client::new();
    let idle = create_session(&client, &server, "chair", "fbe").await;
    let deleted = create_session(&client, &server, "chair", "fbe").await;
    let resp = client
        .delete(server.url(&format!("/v1/sessions/{deleted}")))
        .send()
        .await
        .expect("delete");
    assert_eq!(resp.status(), 204);
    let resp = client
        .get(server.url(&format!("/v1/sessions/{deleted}")))
        .send()
        .await
        .expect("get");
    assert_eq!(resp.status(), 404);
    let mut gone = false;
    for _ in 0..40 {
        tokio::time::sleep(Duration::from_millis(100)).await;
        let resp = client
            .get(server.url(&format!("/v1/sessions/{idle}")))
            .send()
            .await
            .expect("get");
        if resp.status() == 404 {
            gone = true;
            break;
        }
    }
    assert!(gone, "idle session closed");
    let list: Value = server.get_json("/v1/sessions").await;
    assert_eq!(list["sessions"].as_array().map(Vec::len), Some(0));
    let metrics = server.get_text("/metrics").await;
    assert!(
        metrics.contains("sgnav_sessions_closed_total{outcome=\"idle\"} 1"),
        "{metrics}"
    );
    assert!(
        metrics.contains("sgnav_sessions_closed_total{outcome=\"deleted\"} 1"),
        "{metrics}"
    );
    server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn events_stream_decisions_and_end_when_the_session_closes() {
    let server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    let id = create_session(&client, &server, "chair", "fbe").await;
    let resp = client
        .get(server.url(&format!("/v1/sessions/{id}/events")))
        .send()
        .await
        .expect("events");
    assert_eq!(resp.status(), 200);
    assert!(
        resp.headers()["content-type"]
            .to_str()
            .unwrap_or("")
            .starts_with("text/event-stream")
    );
    let mut stream = resp.bytes_stream();
    assert_eq!(post(&client, &server, &id, &frame(1)).await.status(), 200);
    client
        .delete(server.url(&format!("/v1/sessions/{id}")))
        .send()
        .await
        .expect("delete");
    let mut text = String::new();
    let read = async {
        while let Some(chunk) = stream.next().await {
            text.push_str(&String::from_utf8_lossy(&chunk.expect("chunk")));
        }
    };
    tokio::time::timeout(Duration::from_secs(10), read)
        .await
        .expect("stream ends after close");
    assert!(text.contains("event: session"), "{text}");
    assert!(text.contains("event: decision"), "{text}");
    assert!(text.contains("\"seq\":1"), "{text}");
    assert!(text.contains("event: closed"), "{text}");
    server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn graceful_shutdown_finishes_in_flight_frames_and_refuses_new_ones() {
    let mut server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    let id = create_session(&client, &server, "chair", "fbe").await;
    let events = client
        .get(server.url(&format!("/v1/sessions/{id}/events")))
        .send()
        .await
        .expect("events");
    let in_flight = tokio::spawn({
        let (client, url, body) = (
            client.clone(),
            server.url(&format!("/v1/sessions/{id}/frames")),
            with_label(frame(1), FAULT_INJECTION_STALL_LABEL),
        );
        async move { client.post(url).json(&body).send().await }
    });
    tokio::time::sleep(Duration::from_millis(100)).await;
    let stopping = server.begin_stop().expect("server task");
    tokio::time::sleep(Duration::from_millis(50)).await;
    let resp = in_flight
        .await
        .expect("join")
        .expect("in-flight request completes");
    assert_eq!(resp.status(), 200, "the in-flight frame is answered");
    let d: Value = resp.json().await.expect("decision");
    assert_eq!(d["seq"], 1);
    // The open event stream ends by itself instead of holding the shutdown.
    let body = tokio::time::timeout(Duration::from_secs(5), events.text())
        .await
        .expect("sse ends");
    assert!(body.is_ok());
    tokio::time::timeout(Duration::from_secs(10), stopping)
        .await
        .expect("server stops within the grace period")
        .expect("join")
        .expect("clean stop");
    assert!(
        client.get(server.url("/healthz")).send().await.is_err(),
        "port closed"
    );
}
