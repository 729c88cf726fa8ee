//! Shared helpers for the integration tests: a real server on port 0 and frame builders.

#![allow(dead_code)]

pub mod world;

use base64::Engine;
use serde_json::{Value, json};
use sgnav::config::Config;
use sgnav_core::geom::Intrinsics;
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use world::{Robot, Room, View};

pub struct TestServer {
    pub addr: SocketAddr,
    pub base: String,
    stop: Option<oneshot::Sender<()>>,
    handle: Option<JoinHandle<anyhow::Result<()>>>,
}

impl TestServer {
    pub async fn start(tweak: impl FnOnce(&mut Config)) -> Self {
        let mut cfg = Config::default();
        cfg.server.listen = "127.0.0.1:0".to_string();
        cfg.session.fault_injection = true;
        cfg.server.shutdown_grace_s = 5.0;
        tweak(&mut cfg);
        cfg.validate().expect("test config is valid");
        let cfg = Arc::new(cfg);
        let (listener, addr) = sgnav::api::bind(&cfg).await.expect("bind");
        let (tx, rx) = oneshot::channel::<()>();
        let handle = tokio::spawn(sgnav::api::serve(cfg, listener, async move {
            let _ = rx.await;
        }));
        Self {
            addr,
            base: format!("http://{addr}"),
            stop: Some(tx),
            handle: Some(handle),
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    /// `GET path` decoded as JSON, whatever the status.
    pub async fn get_json(&self, path: &str) -> Value {
        reqwest::get(self.url(path))
            .await
            .unwrap_or_else(|e| panic!("GET {path}: {e}"))
            .json()
            .await
            .unwrap_or_else(|e| panic!("GET {path}: not JSON: {e}"))
    }

    /// `GET path` as text, whatever the status.
    pub async fn get_text(&self, path: &str) -> String {
        reqwest::get(self.url(path))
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
    let resp = client
        .post(server.url("/v1/sessions"))
        .json(&session_body(goal, policy))
        .send()
        .await
        .expect("create session");
    assert_eq!(resp.status(), 201, "create session");
    let v: Value = resp.json().await.expect("session json");
    v["session_id"].as_str().expect("session_id").to_string()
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
