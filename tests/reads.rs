//! Reads never queue behind a frame: while a `sync_llm` session's frame waits on an LLM
//! endpoint that does not answer, `GET` session, graph, map and events (HTTP) and
//! `GetSession`, `GetGraph` and `GetMap` (gRPC) still answer, from the snapshots the
//! actor published after its previous frame.
//!
//! Nothing here sleeps or reads a clock: the endpoint announces each request it holds on
//! a channel, the reads are made only after it has, and the frame is shown still pending
//! by its task not having finished. The hang guards only turn a hang into a failure.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use axum::extract::State;
use axum::response::{IntoResponse, Response};
use common::world::{Robot, Room};
use common::{TestServer, camera, frame_json, hang_guard, llm_stub, session_body};
use serde_json::{Value, json};
use sgnav::api::pb;
use sgnav::api::pb::navigator_client::NavigatorClient;
use tokio::sync::{mpsc, watch};

/// An OpenAI-compatible endpoint that announces every request on `arrived` and holds it
/// until `release` turns true, then answers it with the smallest reply its schema allows.
#[derive(Clone)]
struct StalledLlm {
    arrived: mpsc::UnboundedSender<()>,
    release: watch::Receiver<bool>,
}

async fn chat(State(s): State<StalledLlm>, axum::Json(body): axum::Json<Value>) -> Response {
    let _ = s.arrived.send(());
    let mut release = s.release.clone();
    let _ = release.wait_for(|r| *r).await;
    let format = &body["response_format"];
    let schema = if format["schema"].is_object() {
        &format["schema"]
    } else {
        &format["json_schema"]["schema"]
    };
    axum::Json(json!({
        "choices": [{"message": {"role": "assistant", "content": llm_stub::instance(schema).to_string()}}],
        "usage": {"prompt_tokens": 10, "completion_tokens": 5}
    }))
    .into_response()
}

/// Starts the stalled endpoint; returns its base URL, the arrivals and the release.
async fn stalled_llm() -> (String, mpsc::UnboundedReceiver<()>, watch::Sender<bool>) {
    let (arrived_tx, arrived) = mpsc::unbounded_channel();
    let (release, release_rx) = watch::channel(false);
    let app = axum::Router::new()
        .route("/v1/chat/completions", axum::routing::post(chat))
        .with_state(StalledLlm {
            arrived: arrived_tx,
            release: release_rx,
        });
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move { axum::serve(listener, app).await });
    (format!("http://{addr}/v1"), arrived, release)
}

async fn post(http: reqwest::Client, url: String, frame: Value) -> (u16, Value) {
    let resp = http.post(url).json(&frame).send().await.unwrap();
    let status = resp.status().as_u16();
    (status, resp.json().await.unwrap_or(Value::Null))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reads_answer_while_a_frame_waits_on_a_stalled_llm() {
    let (base_url, mut arrived, release) = stalled_llm().await;
    let server = TestServer::start(move |cfg| {
        cfg.llm.endpoints = vec![common::stub_endpoint(base_url)];
        // Nothing gives up on the held request: only the release ends the frame's wait.
        cfg.llm.sync_timeout_ms = 600_000;
        cfg.llm.decision_deadline_ms = 600_000;
        cfg.llm.request_deadline_ms = 600_000;
        cfg.llm.edge_deadline_ms = 600_000;
        cfg.llm.attempt_timeout_ms = 600_000;
    })
    .await;
    let http = reqwest::Client::new();
    let mut body = session_body("bed", "sgnav");
    body["options"]["reasoner"] = json!("llm");
    body["options"]["sync_llm"] = json!(true);
    let id = common::open_session(&http, &server, &body).await["session_id"]
        .as_str()
        .unwrap()
        .to_string();
    let frames_url = server.url(&format!("/v1/sessions/{id}/frames"));

    // Frames until one makes the session ask the LLM; that frame then waits on the held
    // request (sync_llm waits for every answer).
    let room = Room::simple();
    let mut robot = Robot::new([-2.2, -1.8], 0.0);
    let mut answered = 0u64;
    let mut pending = None;
    for seq in 1..=40u64 {
        let frame = frame_json(seq, &robot, &room, &camera());
        let mut task = tokio::spawn(post(http.clone(), frames_url.clone(), frame));
        let finished = hang_guard("a frame or an LLM request", async {
            tokio::select! {
                biased;
                a = arrived.recv() => {
                    a.expect("the endpoint is up");
                    None
                }
                r = &mut task => Some(r.unwrap()),
            }
        })
        .await;
        match finished {
            None => {
                pending = Some((seq, task));
                break;
            }
            Some((status, d)) => {
                assert_eq!(status, 200, "frame {seq}: {d}");
                answered += 1;
                robot.apply(d["action"].as_str().unwrap(), &room);
            }
        }
    }
    let (seq, task) = pending.expect("some frame asks the LLM");

    // The frame is held by the endpoint; every read answers all the same.
    let get = |path: String| {
        let http = http.clone();
        let url = server.url(&path);
        async move {
            let resp = hang_guard(&format!("GET {path}"), http.get(url).send())
                .await
                .unwrap();
            assert_eq!(resp.status(), 200, "GET {path}");
            resp
        }
    };
    let info: Value = get(format!("/v1/sessions/{id}"))
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(info["frames"], answered, "{info}");
    let graph: Value = get(format!("/v1/sessions/{id}/graph"))
        .await
        .json()
        .await
        .unwrap();
    assert!(graph["nodes"].is_array(), "{graph}");
    let map = get(format!("/v1/sessions/{id}/map.png"))
        .await
        .bytes()
        .await
        .unwrap();
    assert_eq!(&map[1..4], b"PNG");
    let events = get(format!("/v1/sessions/{id}/events")).await;
    assert_eq!(
        events
            .headers()
            .get("content-type")
            .and_then(|v| v.to_str().ok()),
        Some("text/event-stream")
    );
    drop(events);

    let mut grpc = NavigatorClient::connect(server.base.clone()).await.unwrap();
    let session = hang_guard(
        "GetSession",
        grpc.get_session(pb::GetSessionRequest {
            session_id: id.clone(),
        }),
    )
    .await
    .unwrap()
    .into_inner();
    assert_eq!(session.session_id, id);
    let g = hang_guard(
        "GetGraph",
        grpc.get_graph(pb::GetGraphRequest {
            session_id: id.clone(),
            version: None,
        }),
    )
    .await
    .unwrap()
    .into_inner();
    assert_eq!(g.nodes.len(), graph["nodes"].as_array().unwrap().len());
    let m = hang_guard(
        "GetMap",
        grpc.get_map(pb::GetMapRequest {
            session_id: id.clone(),
            step: None,
        }),
    )
    .await
    .unwrap()
    .into_inner();
    assert_eq!(&m.data[1..4], b"PNG");

    // Every read above was answered while the frame was still held.
    assert!(
        !task.is_finished(),
        "frame {seq} finished before the release"
    );
    release.send_replace(true);
    let (status, d) = hang_guard("the held frame", task).await.unwrap();
    assert_eq!(status, 200, "frame {seq}: {d}");
    assert_eq!(d["seq"], seq);
    let info = server.get_json(&format!("/v1/sessions/{id}")).await;
    assert_eq!(info["frames"], answered + 1, "{info}");
    server.stop().await.unwrap();
}
