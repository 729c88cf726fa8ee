//! Shared helpers for the integration tests: a real server on port 0, frame builders, and
//! the synchronisation the tests use instead of sleeping: conditions polled a bounded
//! number of times (yielding between polls), server-side signals read from `/metrics`, and
//! a hang guard.

#![allow(dead_code)]

pub mod llm_stub;
pub mod store;
pub mod world;

use base64::Engine;
use serde_json::{Value, json};
use sgnav::api::pb;
use sgnav::config::Config;
use sgnav_core::geom::Intrinsics;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use world::{Robot, Room, View};

pub struct TestServer {
    pub addr: SocketAddr,
    /// `https://…` when `server.tls` is configured, else `http://…`.
    pub base: String,
    /// What [`TestServer::get_json`] and [`TestServer::get_text`] send with (see
    /// [`TestServer::with_client`]).
    client: reqwest::Client,
    stop: Option<oneshot::Sender<()>>,
    handle: Option<JoinHandle<anyhow::Result<()>>>,
}

impl TestServer {
    pub async fn start(tweak: impl FnOnce(&mut Config)) -> Self {
        let mut cfg = Config::default();
        cfg.server.listen = "127.0.0.1:0".to_string();
        cfg.session.fault_injection = true;
        cfg.server.shutdown_grace_s = 5.0;
        // Memory only unless a test asks for a store (tests/storage.rs does).
        cfg.storage.url = "none".to_string();
        tweak(&mut cfg);
        cfg.validate().expect("test config is valid");
        let scheme = if cfg.server.tls.enabled() {
            "https"
        } else {
            "http"
        };
        let cfg = Arc::new(cfg);
        let (listener, addr) = sgnav::api::bind(&cfg).await.expect("bind");
        let (tx, rx) = oneshot::channel::<()>();
        let handle = tokio::spawn(sgnav::api::serve(cfg, listener, async move {
            let _ = rx.await;
        }));
        Self {
            addr,
            base: format!("{scheme}://{addr}"),
            client: reqwest::Client::new(),
            stop: Some(tx),
            handle: Some(handle),
        }
    }

    /// Makes the helpers that read the server ([`TestServer::get_json`],
    /// [`TestServer::get_text`], and so the metrics helpers) send with `client`, e.g. one
    /// that trusts a TLS test CA.
    pub fn with_client(mut self, client: reqwest::Client) -> Self {
        self.client = client;
        self
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    /// `GET path` decoded as JSON, whatever the status.
    pub async fn get_json(&self, path: &str) -> Value {
        self.client
            .get(self.url(path))
            .send()
            .await
            .unwrap_or_else(|e| panic!("GET {path}: {e}"))
            .json()
            .await
            .unwrap_or_else(|e| panic!("GET {path}: not JSON: {e}"))
    }

    /// `GET path` as text, whatever the status.
    pub async fn get_text(&self, path: &str) -> String {
        self.client
            .get(self.url(path))
            .send()
            .await
            .unwrap_or_else(|e| panic!("GET {path}: {e}"))
            .text()
            .await
            .unwrap_or_else(|e| panic!("GET {path}: {e}"))
    }

    /// Triggers the graceful shutdown and waits for the server to return.
    pub async fn stop(mut self) -> anyhow::Result<()> {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        match self.handle.take() {
            Some(h) => h.await?,
            None => Ok(()),
        }
    }

    /// Starts the graceful shutdown without waiting for it.
    pub fn begin_stop(&mut self) -> Option<JoinHandle<anyhow::Result<()>>> {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        self.handle.take()
    }
}

pub const W: u32 = 160;
pub const H: u32 = 120;

pub fn camera() -> Intrinsics {
    Intrinsics::from_hfov(W, H, 79f32.to_radians())
}

pub fn session_body(goal: &str, policy: &str) -> Value {
    json!({
        "goal": goal,
        "camera": {"width": W, "height": H, "hfov_deg": 79.0},
        "options": {"policy": policy, "seed": 3}
    })
}

pub fn b64(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// Detections of every box with enough visible pixels, with exact masks.
pub fn detections(room: &Room, view: &View, k: &Intrinsics) -> Vec<Value> {
    let mut out = Vec::new();
    for (i, b) in room.boxes.iter().enumerate() {
        let id = i as u32 + 1;
        let mask: Vec<bool> = view.instance.iter().map(|&x| x == id).collect();
        if mask.iter().filter(|&&m| m).count() < 30 {
            continue;
        }
        let rle = sgnav_codec::encode_rle(&mask, k.height, k.width);
        out.push(json!({
            "label": b.label,
            "score": 0.9,
            "mask": {"size": rle.size, "counts": rle.counts},
        }));
    }
    out
}

/// Frame `seq` of a robot standing in the simple room, the frame most actor tests send.
pub fn room_frame(seq: u64) -> Value {
    frame_json(
        seq,
        &Robot::new([-2.0, -1.5], 0.3),
        &Room::simple(),
        &camera(),
    )
}

pub fn frame_json(seq: u64, robot: &Robot, room: &Room, k: &Intrinsics) -> Value {
    let pose = robot.pose();
    let view = room.render(k, &pose);
    let png = sgnav_codec::encode_png16_mm(&view.depth_m, k.width, k.height).expect("encode depth");
    let p = pose.position();
    json!({
        "seq": seq,
        "timestamp_s": seq as f64 * 0.1,
        "pose": {"position": [p.x, p.y, p.z], "orientation": pose.orientation_xyzw()},
        "depth": {"encoding": "png16_mm", "data": b64(&png)},
        "detections": detections(room, &view, k),
    })
}

pub async fn create_session(
    client: &reqwest::Client,
    server: &TestServer,
    goal: &str,
    policy: &str,
) -> String {
    let v = open_session(client, server, &session_body(goal, policy)).await;
    v["session_id"].as_str().expect("session_id").to_string()
}

/// `POST /v1/sessions` with `body` on the test camera; asserts 201 and returns the
/// session's JSON.
pub async fn open_session(client: &reqwest::Client, server: &TestServer, body: &Value) -> Value {
    let resp = client
        .post(server.url("/v1/sessions"))
        .json(body)
        .send()
        .await
        .expect("create session");
    assert_eq!(resp.status(), 201, "create session");
    resp.json().await.expect("session json")
}

/// A session body for "a bed" under `policy`, seed 3, ending after `max_steps` frames.
pub fn bed_session_body(policy: &str, max_steps: u64) -> Value {
    json!({
        "goal": "a bed",
        "camera": {"width": W, "height": H, "hfov_deg": 79.0},
        "options": {"policy": policy, "seed": 3, "max_steps": max_steps},
    })
}

/// Posts frame `seq` of `robot` in `room` and returns the decision; panics on any status
/// but 200.
pub async fn post_frame(
    client: &reqwest::Client,
    server: &TestServer,
    id: &str,
    seq: u64,
    robot: &Robot,
    room: &Room,
) -> Value {
    let resp = client
        .post(server.url(&format!("/v1/sessions/{id}/frames")))
        .json(&frame_json(seq, robot, room, &camera()))
        .send()
        .await
        .expect("post frame");
    assert_eq!(
        resp.status(),
        200,
        "frame {seq}: {}",
        resp.text().await.unwrap_or_default()
    );
    let d: Value = resp.json().await.expect("decision json");
    assert_eq!(d["seq"], seq);
    d
}

/// How many times [`eventually`] polls before it gives up.
pub const POLLS: usize = 2_000;

/// Polls `condition` until it holds, yielding to the runtime between polls, at most
/// [`POLLS`] times; panics with `what` if it never held. For conditions that something
/// already under way makes true (a frame sent, a session closing), never for waiting out
/// a duration.
pub async fn eventually<F, Fut>(what: &str, mut condition: F)
where
    F: FnMut() -> Fut,
    Fut: Future<Output = bool>,
{
    for _ in 0..POLLS {
        if condition().await {
            return;
        }
        tokio::task::yield_now().await;
    }
    panic!("{what}: still not so after {POLLS} polls");
}

/// Far above anything a working build takes; see [`hang_guard`].
const HANG_GUARD: Duration = Duration::from_secs(120);

/// Awaits `fut`, failing the test if it never completes. Not a latency check: the limit is
/// far above what any step takes and no assertion depends on how fast anything was; it
/// only turns a hang (a bug: a stream that never ends) into a failure naming `what`.
pub async fn hang_guard<T>(what: &str, fut: impl Future<Output = T>) -> T {
    match tokio::time::timeout(HANG_GUARD, fut).await {
        Ok(v) => v,
        Err(_) => panic!("hang guard: {what} never happened"),
    }
}

/// The value of the series `series` (name and labels exactly as exposed) in an OpenMetrics
/// text, if present.
pub fn metric(text: &str, series: &str) -> Option<f64> {
    text.lines().find_map(|l| {
        l.strip_prefix(series)
            .and_then(|rest| rest.strip_prefix(' '))
            .and_then(|v| v.trim().parse().ok())
    })
}

/// Frames the server has decoded and handed to a session actor's mailbox (or found it
/// full): the decode stage is observed right before the frame is queued, after every
/// refusal that can come first (draining, admission, validation).
pub async fn frames_handed_to_actors(server: &TestServer) -> u64 {
    let text = server.get_text("/metrics").await;
    metric(
        &text,
        "sgnav_stage_duration_seconds_count{stage=\"decode\"}",
    )
    .unwrap_or(0.0) as u64
}

/// Waits until `n` frames have been handed to session actors (see
/// [`frames_handed_to_actors`]).
pub async fn until_frames_handed_to_actors(server: &TestServer, n: u64) {
    eventually(&format!("{n} frames handed to session actors"), || async {
        frames_handed_to_actors(server).await >= n
    })
    .await;
}

/// A scripted robot's run: every decision, and the forward steps that hit something.
pub struct Run {
    pub decisions: Vec<Value>,
    pub collisions: usize,
    pub robot: Robot,
}

/// Drives `robot` in `room` by session `id`'s decisions, one frame per step, until a
/// decision's mode is `done` or after `max_steps` frames. `SGNAV_TEST_TRACE=1` prints each
/// step.
pub async fn drive(
    server: &TestServer,
    id: &str,
    room: &Room,
    mut robot: Robot,
    max_steps: u64,
) -> Run {
    let client = reqwest::Client::new();
    let trace = std::env::var_os("SGNAV_TEST_TRACE").is_some();
    let mut decisions = Vec::new();
    let mut collisions = 0;
    for seq in 1..=max_steps {
        let d = post_frame(&client, server, id, seq, &robot, room).await;
        let action = d["action"].as_str().expect("action").to_string();
        if trace {
            eprintln!(
                "{seq:>4} at ({:.2},{:.2}) yaw {:>5.0}° {:<12} {:<11} target {} d={} | {}",
                robot.xy[0],
                robot.xy[1],
                robot.yaw_rad.to_degrees(),
                action,
                d["mode"].as_str().unwrap_or(""),
                d["target"]["position"],
                d["target"]["distance_m"],
                d["explanation"]["summary"].as_str().unwrap_or("")
            );
        }
        if robot.apply(&action, room) {
            collisions += 1;
            if trace {
                eprintln!("     ^ collision");
            }
        }
        let done = d["mode"] == "done";
        decisions.push(d);
        if done {
            break;
        }
    }
    Run {
        decisions,
        collisions,
        robot,
    }
}

/// Frame `seq` of `robot` in `room` as the gRPC message: f32 depth, exact masks.
pub fn grpc_frame(seq: u64, robot: &Robot, room: &Room, k: &Intrinsics) -> pb::Frame {
    let pose = robot.pose();
    let view = room.render(k, &pose);
    let p = pose.position();
    let detections = room
        .boxes
        .iter()
        .enumerate()
        .filter_map(|(i, b)| {
            let mask: Vec<bool> = view.instance.iter().map(|&x| x == i as u32 + 1).collect();
            (mask.iter().filter(|&&m| m).count() >= 30).then(|| {
                let rle = sgnav_codec::encode_rle(&mask, k.height, k.width);
                pb::Detection {
                    label: b.label.clone(),
                    score: 0.9,
                    bbox: Vec::new(),
                    mask: Some(pb::Mask {
                        size: rle.size.to_vec(),
                        counts: rle.counts,
                    }),
                }
            })
        })
        .collect();
    pb::Frame {
        seq,
        timestamp_s: seq as f64 * 0.1,
        pose: Some(pb::Pose {
            position: vec![f64::from(p.x), f64::from(p.y), f64::from(p.z)],
            orientation: pose
                .orientation_xyzw()
                .iter()
                .map(|&q| f64::from(q))
                .collect(),
        }),
        depth: Some(pb::Image {
            encoding: "f32_m".to_string(),
            data: sgnav_codec::encode_f32_m(&view.depth_m),
        }),
        rgb: None,
        detections,
    }
}

/// A configured API key: `key`'s hash under `name` with `role`, no quota of its own.
pub fn key_config(name: &str, role: sgnav::auth::Role, key: &str) -> sgnav::auth::KeyConfig {
    sgnav::auth::KeyConfig {
        name: name.to_string(),
        role,
        hash: sgnav::auth::KeyHash::of(key).to_config(),
        quota: None,
    }
}

/// `CreateSession` for `goal` on the test camera, policy fbe.
pub fn grpc_create_request(goal: &str) -> pb::CreateSessionRequest {
    pb::CreateSessionRequest {
        goal: goal.to_string(),
        camera: Some(pb::Camera {
            width: W,
            height: H,
            hfov_deg: Some(79.0),
            ..Default::default()
        }),
        agent: None,
        options: Some(pb::SessionOptions {
            policy: Some("fbe".to_string()),
            ..Default::default()
        }),
    }
}

/// The LLM pool's one endpoint: the schema stub at `base_url` (see [`llm_stub`]).
pub fn stub_endpoint(base_url: String) -> sgnav::llm::EndpointConfig {
    sgnav::llm::EndpointConfig {
        name: Some("stub".into()),
        base_url,
        model: "stub".into(),
        api_key: None,
        dialect: sgnav::llm::Dialect::JsonObject,
        max_concurrent: 2,
    }
}
