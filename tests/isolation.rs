//! Per-frame work runs on the compute pool, not on the async I/O workers: with a single
//! async worker, a frame whose step holds its compute thread (the fault-injection stall)
//! leaves `/healthz`, the session's own reads and another session's frame answered while
//! it is in flight. Before the pool, the stall held the one worker and nothing answered
//! until the frame was done.
//!
//! Ordered by the server's own signals: `sgnav_compute_running_jobs` tells that the
//! stalled step is running, and the session's `frames` count tells whether its decision
//! was made. How fast a flood is absorbed is measured by `sgnav bench` (isolation run),
//! never timed here.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{TestServer, create_session, eventually, metric};
use serde_json::{Value, json};
use sgnav::session::FAULT_INJECTION_STALL_LABEL;

fn frame(seq: u64) -> Value {
    common::room_frame(seq)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn a_stalled_step_holds_no_async_worker() {
    let server = TestServer::start(|c| c.compute.threads = 2).await;
    let client = reqwest::Client::new();
    let stalled_id = create_session(&client, &server, "chair", "fbe").await;
    let other_id = create_session(&client, &server, "chair", "fbe").await;
    let mut stalled_frame = frame(1);
    stalled_frame["detections"]
        .as_array_mut()
        .expect("detections")
        .push(json!({"label": FAULT_INJECTION_STALL_LABEL, "score": 0.5, "bbox": [1, 1, 5, 5]}));
    let stalled = {
        let (client, url) = (
            client.clone(),
            server.url(&format!("/v1/sessions/{stalled_id}/frames")),
        );
        tokio::spawn(async move { client.post(url).json(&stalled_frame).send().await })
    };
    eventually("the stalled step running on a compute thread", || async {
        let text = server.get_text("/metrics").await;
        metric(&text, "sgnav_compute_running_jobs") == Some(1.0)
    })
    .await;

    let health = client
        .get(server.url("/healthz"))
        .send()
        .await
        .expect("healthz");
    assert_eq!(health.status(), 200);
    let info: Value = server.get_json(&format!("/v1/sessions/{stalled_id}")).await;
    assert_eq!(
        info["frames"], 0,
        "/healthz and the session's info answered only after the stalled frame: {info}"
    );

    // Another session's frame runs on the second compute thread meanwhile.
    let decided = client
        .post(server.url(&format!("/v1/sessions/{other_id}/frames")))
        .json(&frame(1))
        .send()
        .await
        .expect("other frame");
    assert_eq!(decided.status(), 200);
    let info: Value = server.get_json(&format!("/v1/sessions/{stalled_id}")).await;
    assert_eq!(
        info["frames"], 0,
        "another session's frame waited for the stalled one: {info}"
    );

    let first = stalled.await.expect("join").expect("send");
    assert_eq!(first.status(), 200);
    let info: Value = server.get_json(&format!("/v1/sessions/{stalled_id}")).await;
    assert_eq!(info["frames"], 1, "{info}");
}
