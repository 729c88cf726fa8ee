//! Session actor behaviour through the real server: full mailboxes answer 429 with
//! Retry-After, a panicking session fails alone, idle sessions close, SSE streams
//! decisions, and a graceful shutdown finishes in-flight frames and refuses new ones (503
//! `draining` over HTTP, `UNAVAILABLE` over gRPC).
//!
//! Events are ordered by the server's own signals, never by sleeping: the fault-injection
//! stall label holds an actor, `/metrics` tells when a frame has been handed to its actor,
//! `100 Continue` tells that a request was admitted, and an event stream ending tells that
//! draining began.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{
    TestServer, create_session, eventually, frames_handed_to_actors, hang_guard,
    until_frames_handed_to_actors,
};
use futures::StreamExt;
use serde_json::{Value, json};
use sgnav::api::pb;
use sgnav::api::pb::navigator_client::NavigatorClient;
use sgnav::session::{FAULT_INJECTION_PANIC_LABEL, FAULT_INJECTION_STALL_LABEL};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::oneshot;
use tonic::codegen::http::uri::PathAndQuery;

fn frame(seq: u64) -> Value {
    common::room_frame(seq)
}

fn with_label(mut f: Value, label: &str) -> Value {
    if let Some(d) = f["detections"].as_array_mut() {
        d.push(json!({"label": label, "score": 0.5, "bbox": [1, 1, 5, 5]}));
    }
    f
}

/// The same frame as [`frame`] for gRPC.
fn grpc_frame(seq: u64) -> pb::Frame {
    let f = frame(seq);
    let depth = f["depth"]["data"].as_str().expect("depth");
    let floats = |v: &Value| -> Vec<f64> {
        v.as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default()
    };
    pb::Frame {
        seq,
        timestamp_s: f["timestamp_s"].as_f64().unwrap_or(0.0),
        pose: Some(pb::Pose {
            position: floats(&f["pose"]["position"]),
            orientation: floats(&f["pose"]["orientation"]),
        }),
        depth: Some(pb::Image {
            encoding: "png16_mm".to_string(),
            data: base64::Engine::decode(&base64::engine::general_purpose::STANDARD, depth)
                .expect("base64"),
        }),
        rgb: None,
        detections: Vec::new(),
    }
}

/// Posts `body` as frame of session `id` in a task of its own.
fn spawn_post(
    client: &reqwest::Client,
    server: &TestServer,
    id: &str,
    body: Value,
) -> tokio::task::JoinHandle<reqwest::Result<reqwest::Response>> {
    let (client, url) = (
        client.clone(),
        server.url(&format!("/v1/sessions/{id}/frames")),
    );
    tokio::spawn(async move { client.post(url).json(&body).send().await })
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
    // Frame 1 stalls its step (FAULT_INJECTION_STALL_MS on a compute thread); frame 2 is
    // admitted (the one mailbox slot) and waits for its turn on the compute pool, which a
    // session holds one job at a time; frame 3 is refused. Each step waits for the
    // server's signal that the previous one happened, so the order is the server's.
    let stalled = spawn_post(
        &client,
        &server,
        &id,
        with_label(frame(1), FAULT_INJECTION_STALL_LABEL),
    );
    until_frames_handed_to_actors(&server, 1).await;
    eventually("frame 1's step running", || async {
        let text = server.get_text("/metrics").await;
        common::metric(&text, "sgnav_compute_running_jobs") == Some(1.0)
    })
    .await;
    let queued = spawn_post(&client, &server, &id, frame(2));
    eventually(
        "frame 2 admitted and waiting for the compute pool",
        || async {
            let text = server.get_text("/metrics").await;
            common::metric(&text, "sgnav_compute_queued_jobs") == Some(1.0)
        },
    )
    .await;
    let refused = post(&client, &server, &id, &frame(3)).await;
    assert_eq!(refused.status(), 429);
    assert_eq!(refused.headers()["retry-after"], "2");
    let p: Value = refused.json().await.expect("problem");
    assert_eq!(p["type"], "urn:sgnav:problem:session-busy");
    // Refused at once, not after a wait for room: the actor has not finished frame 1 yet
    // (a session counts a frame once its decision is made).
    let info: Value = server.get_json(&format!("/v1/sessions/{id}")).await;
    assert_eq!(info["frames"], 0, "frame 1 still holds the actor: {info}");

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
    assert_eq!(
        frames_handed_to_actors(&server).await,
        2,
        "frame 3 never reached the actor"
    );
    let metrics = server.get_text("/metrics").await;
    assert_eq!(
        common::metric(
            &metrics,
            "sgnav_rejected_inputs_total{problem=\"session-busy\",transport=\"http\"}"
        ),
        Some(1.0),
        "{metrics}"
    );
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
    // The panic's text stays in the log; the client gets an incident id.
    let detail = p["detail"].as_str().unwrap_or("");
    assert!(!detail.contains("fault injection"), "{p}");
    let incident = detail
        .split("(incident ")
        .nth(1)
        .and_then(|rest| rest.split(')').next())
        .unwrap_or_else(|| panic!("an incident id in {p}"));
    assert_eq!(incident.len(), 16, "{p}");

    // The failed session says so, with the same incident, and refuses further frames; the
    // other one carries on.
    let info: Value = server.get_json(&format!("/v1/sessions/{bad}")).await;
    assert_eq!(info["state"], "failed");
    let error = info["error"].as_str().unwrap_or("");
    assert!(
        error.contains(incident) && !error.contains("fault injection"),
        "{info}"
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
    let server = TestServer::start(|c| c.session.idle_timeout_s = 1.0).await;
    let client = reqwest::Client::new();
    let idle = create_session(&client, &server, "chair", "fbe").await;
    // The idle session's own event stream reports its end; subscribing is no activity.
    let events = client
        .get(server.url(&format!("/v1/sessions/{idle}/events")))
        .send()
        .await
        .expect("events");
    assert_eq!(events.status(), 200);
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

    // Nothing is sent to the idle session: it closes by itself, and says why.
    let text = hang_guard("the idle session's event stream ending", events.text())
        .await
        .expect("event stream");
    assert!(text.contains("event: closed"), "{text}");
    assert!(text.contains("\"reason\":\"idle\""), "{text}");
    // Then the registry forgets it and counts both closes.
    eventually("the idle session is gone", || async {
        let resp = client
            .get(server.url(&format!("/v1/sessions/{idle}")))
            .send()
            .await
            .expect("get");
        resp.status() == 404
    })
    .await;
    let closed = |outcome: &str| format!("sgnav_sessions_closed_total{{outcome=\"{outcome}\"}}");
    eventually("both closes counted", || async {
        let m = server.get_text("/metrics").await;
        common::metric(&m, &closed("idle")) == Some(1.0)
            && common::metric(&m, &closed("deleted")) == Some(1.0)
    })
    .await;
    let list: Value = server.get_json("/v1/sessions").await;
    assert_eq!(list["sessions"].as_array().map(Vec::len), Some(0));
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
    hang_guard("the event stream ending after the close", read).await;
    assert!(text.contains("event: session"), "{text}");
    assert!(text.contains("event: decision"), "{text}");
    assert!(text.contains("\"seq\":1"), "{text}");
    assert!(text.contains("event: closed"), "{text}");
    server.stop().await.expect("clean stop");
}

/// A raw HTTP/1.1 `POST` whose body is held back: it asks for `100 Continue`, which the
/// server sends when the handler first reads the body, that is after the request was
/// routed and admitted. So once [`HeldBack::open`] returns, the server has the request in
/// progress, and a graceful shutdown lets it finish instead of closing the connection.
struct HeldBack {
    stream: tokio::net::TcpStream,
    body: Vec<u8>,
}

impl HeldBack {
    async fn open(server: &TestServer, path: &str, body: &Value) -> Self {
        let body = serde_json::to_vec(body).expect("json");
        let mut stream = tokio::net::TcpStream::connect(server.addr)
            .await
            .expect("connect");
        let head = format!(
            "POST {path} HTTP/1.1\r\nhost: {}\r\ncontent-type: application/json\r\n\
             content-length: {}\r\nexpect: 100-continue\r\n\r\n",
            server.addr,
            body.len()
        );
        stream.write_all(head.as_bytes()).await.expect("write head");
        let (interim, rest) = read_head(&mut stream).await;
        assert!(interim.starts_with("HTTP/1.1 100"), "{interim}");
        assert!(rest.is_empty(), "nothing after 100 Continue yet");
        Self { stream, body }
    }

    /// Sends the body; returns the status, the head and the body of the answer.
    async fn finish(mut self) -> (u16, String, Value) {
        self.stream.write_all(&self.body).await.expect("write body");
        let (head, mut body) = read_head(&mut self.stream).await;
        let status: u16 = head
            .split_whitespace()
            .nth(1)
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("status line: {head}"));
        let length: usize = head
            .lines()
            .find_map(|l| {
                let (name, value) = l.split_once(':')?;
                name.eq_ignore_ascii_case("content-length")
                    .then(|| value.trim().parse().ok())
                    .flatten()
            })
            .unwrap_or_else(|| panic!("content-length: {head}"));
        while body.len() < length {
            let mut buf = [0u8; 4096];
            let n = self.stream.read(&mut buf).await.expect("read body");
            assert!(n > 0, "connection closed mid-body: {head}");
            body.extend_from_slice(&buf[..n]);
        }
        let json = serde_json::from_slice(&body[..length]).expect("json body");
        (status, head.to_ascii_lowercase(), json)
    }
}

/// Reads one response head; returns it and whatever was read past it.
async fn read_head(stream: &mut tokio::net::TcpStream) -> (String, Vec<u8>) {
    let mut buf = Vec::new();
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&buf[..end]).to_string();
            return (head, buf[end + 4..].to_vec());
        }
        let mut chunk = [0u8; 4096];
        let n = stream.read(&mut chunk).await.expect("read head");
        assert!(n > 0, "connection closed before a response head");
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// The graceful shutdown, step by step, each step waiting for the server's own signal:
/// 1. frame 1 is in flight: handed to its actor, which it stalls;
/// 2. frame 2 over HTTP has been admitted (the server sent `100 Continue`), body held back;
/// 3. frame 3 over gRPC has its stream open, message held back: the body stream was polled
///    (so its HEADERS went out) and a later unary call on the same connection was answered
///    (so the server processed those HEADERS first; HTTP/2 streams open in order);
/// 4. the shutdown begins; draining has started once the open event stream ends by itself
///    (ending streams is the registry's first drain step);
/// 5. the held-back requests complete: 503 `draining` and `UNAVAILABLE`, because nothing of
///    them started before draining. Requests that open a new connection now could not be
///    checked deterministically: the listener stops accepting when the drain begins.
/// 6. frame 1 is answered, and the server stops and closes its port.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn graceful_shutdown_finishes_in_flight_frames_and_refuses_new_ones() {
    let mut server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    let id = create_session(&client, &server, "chair", "fbe").await;
    let frames = format!("/v1/sessions/{id}/frames");
    let events = client
        .get(server.url(&format!("/v1/sessions/{id}/events")))
        .send()
        .await
        .expect("events");
    assert_eq!(events.status(), 200);
    let channel = tonic::transport::Channel::from_shared(server.base.clone())
        .expect("uri")
        .connect()
        .await
        .expect("grpc connect");

    // 1.
    let in_flight = spawn_post(
        &client,
        &server,
        &id,
        with_label(frame(1), FAULT_INJECTION_STALL_LABEL),
    );
    until_frames_handed_to_actors(&server, 1).await;
    // 2.
    let late_http = HeldBack::open(&server, &frames, &frame(2)).await;
    // 3.
    let (polled, body_polled) = oneshot::channel::<()>();
    let (release, released) = oneshot::channel::<()>();
    let message = pb::SubmitFrameRequest {
        session_id: id.clone(),
        frame: Some(grpc_frame(3)),
    };
    let body = futures::stream::once(async move {
        let _ = polled.send(());
        let _ = released.await;
        message
    });
    let late_grpc = tokio::spawn({
        let mut grpc = tonic::client::Grpc::new(channel.clone());
        async move {
            grpc.ready().await.expect("grpc ready");
            grpc.client_streaming::<_, _, pb::Decision, _>(
                tonic::Request::new(body),
                PathAndQuery::from_static("/sgnav.v1.Navigator/SubmitFrame"),
                tonic_prost::ProstCodec::default(),
            )
            .await
        }
    });
    body_polled.await.expect("the gRPC request body is polled");
    let mut navigator = NavigatorClient::new(channel);
    let info = navigator
        .get_session(pb::GetSessionRequest {
            session_id: id.clone(),
        })
        .await
        .expect("get session")
        .into_inner();
    assert_eq!(info.frames, 0, "frame 1 is still being processed");

    // 4.
    assert!(
        !in_flight.is_finished(),
        "frame 1 must still be in flight when the shutdown begins"
    );
    let stopping = server.begin_stop().expect("server task");
    let sse = events.text().await;
    assert!(sse.is_ok(), "the event stream ends cleanly: {sse:?}");

    // 5.
    let (status, head, problem) = late_http.finish().await;
    assert_eq!(status, 503, "{head}\n{problem}");
    assert!(
        head.contains("content-type: application/problem+json"),
        "{head}"
    );
    assert!(head.contains("retry-after: 1"), "{head}");
    assert_eq!(problem["type"], "urn:sgnav:problem:draining");
    assert_eq!(problem["status"], 503);
    let _ = release.send(());
    let refused = late_grpc
        .await
        .expect("join")
        .expect_err("the gRPC frame is refused");
    assert_eq!(refused.code(), tonic::Code::Unavailable, "{refused:?}");
    assert_eq!(
        refused
            .metadata()
            .get("sgnav-problem-type")
            .and_then(|v| v.to_str().ok()),
        Some("urn:sgnav:problem:draining")
    );

    // 6.
    let resp = in_flight
        .await
        .expect("join")
        .expect("in-flight request completes");
    assert_eq!(resp.status(), 200, "the in-flight frame is answered");
    let d: Value = resp.json().await.expect("decision");
    assert_eq!(d["seq"], 1);
    stopping.await.expect("join").expect("clean stop");
    assert!(
        client.get(server.url("/healthz")).send().await.is_err(),
        "port closed"
    );
}
