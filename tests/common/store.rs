//! Helpers for the tests that run servers on a durable store (tests/storage.rs,
//! tests/cluster.rs): store URLs, and a robot driven frame by frame.

use super::world::{Robot, Room};
use super::{TestServer, camera, frame_json, open_session};
use serde_json::Value;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// A fresh SQLite URL in the temp directory, unique to this test process and `name`.
pub fn sqlite_url(name: &str) -> (String, PathBuf) {
    let dir = std::env::temp_dir().join(format!("sgnav-storage-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("sgnav.db");
    (format!("sqlite://{}", path.display()), dir)
}

/// The store at `url` as this test sees it, outside any server (node id "observer").
pub async fn open_store(url: &str) -> sgnav::storage::Storage {
    sgnav::storage::Storage::open(
        &sgnav::storage::StorageConfig {
            url: url.to_string(),
            node_id: "observer".to_string(),
            ..Default::default()
        },
        Default::default(),
    )
    .await
    .expect("open store")
    .expect("a store")
}

/// Opens a session with `body` and returns its id.
pub async fn session_id(client: &reqwest::Client, server: &TestServer, body: &Value) -> String {
    open_session(client, server, body).await["session_id"]
        .as_str()
        .expect("id")
        .to_string()
}

/// The decision without what no replay reproduces (its timings).
pub fn comparable(mut d: Value) -> Value {
    if let Some(o) = d.as_object_mut() {
        o.remove("timings_ms");
    }
    d
}

pub async fn post(
    client: &reqwest::Client,
    server: &TestServer,
    id: &str,
    body: &Value,
) -> (u16, String) {
    post_at(client, &server.base, id, body).await
}

/// [`post`] to the server (or proxy) at `base`.
pub async fn post_at(
    client: &reqwest::Client,
    base: &str,
    id: &str,
    body: &Value,
) -> (u16, String) {
    let resp = client
        .post(format!("{base}/v1/sessions/{id}/frames"))
        .json(body)
        .send()
        .await
        .expect("post frame");
    let status = resp.status().as_u16();
    (status, resp.text().await.expect("body"))
}

/// Drives `robot` for frames `from..to` (closed loop), returning each decision's body.
pub async fn drive_range(
    client: &reqwest::Client,
    server: &TestServer,
    id: &str,
    room: &Room,
    robot: &mut Robot,
    from: u64,
    to: u64,
) -> Vec<String> {
    let mut out = Vec::new();
    for seq in from..to {
        let body = frame_json(seq, robot, room, &camera());
        let (status, text) = post(client, server, id, &body).await;
        assert_eq!(status, 200, "frame {seq}: {text}");
        let d: Value = serde_json::from_str(&text).expect("decision json");
        robot.apply(d["action"].as_str().expect("action"), room);
        out.push(text);
    }
    out
}

/// The PostgreSQL the test command started (`scripts/postgres.sh`), if any. Without it the
/// PostgreSQL cases are skipped with a note, unless `SGNAV_REQUIRE_POSTGRES` is set (the
/// test command sets it, so there they cannot be skipped).
pub fn postgres_url() -> Option<String> {
    match std::env::var("SGNAV_TEST_POSTGRES_URL") {
        Ok(url) if !url.is_empty() => Some(url),
        _ => {
            assert!(
                std::env::var_os("SGNAV_REQUIRE_POSTGRES").is_none(),
                "SGNAV_REQUIRE_POSTGRES is set but SGNAV_TEST_POSTGRES_URL is not"
            );
            eprintln!("SGNAV_TEST_POSTGRES_URL not set: PostgreSQL case skipped");
            None
        }
    }
}

/// The server binary, started on `port` with the store at `url` and `env` set.
pub fn spawn_node(port: u16, url: &str, env: &[(&str, &str)]) -> tokio::process::Child {
    tokio::process::Command::new(env!("CARGO_BIN_EXE_sgnav"))
        .args(["serve", "--listen", &format!("127.0.0.1:{port}")])
        .env("SGNAV__STORAGE__URL", url)
        .envs(env.iter().copied())
        .env("SGNAV__LOG__FILTER", "warn")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .expect("spawn sgnav")
}

/// Waits until the server answers `/healthz` (bounded: the binary starts in well under the
/// bound on any machine this runs on).
pub async fn wait_ready(client: &reqwest::Client, base: &str) {
    for _ in 0..600 {
        if let Ok(r) = client.get(format!("{base}/healthz")).send().await
            && r.status().is_success()
        {
            return;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    panic!("the server did not become ready");
}

pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("free port")
}

/// What [`drive_through_faults`] drives: which server and session, the robot's number (for
/// messages), how many frames, how long one request may take before it is sent again,
/// and the counter of acknowledged frames.
pub struct Streamer {
    pub base: String,
    pub id: String,
    pub i: usize,
    pub room: Room,
    pub frames: u64,
    pub timeout: Duration,
    pub acks: Arc<AtomicU64>,
}

/// One robot against servers that may vanish at any moment: each frame is re-sent until
/// it is answered 200 (connection errors, 503 and 429 are retried, and so is a request
/// not answered within the timeout), and the robot moves only on an acknowledged
/// decision. Returns each decision's body; the counter counts them as they come.
pub async fn drive_through_faults(s: Streamer, mut robot: Robot) -> Vec<String> {
    let Streamer {
        base,
        id,
        i,
        room,
        frames,
        timeout,
        acks,
    } = s;
    let client = reqwest::Client::builder()
        .timeout(timeout)
        .build()
        .expect("client");
    let mut out = Vec::new();
    for seq in 0..frames {
        let body = frame_json(seq, &robot, &room, &camera());
        let mut attempts = 0;
        let text = loop {
            attempts += 1;
            assert!(
                attempts < 2000,
                "session {i} frame {seq}: no answer after many retries"
            );
            match client
                .post(format!("{base}/v1/sessions/{id}/frames"))
                .json(&body)
                .send()
                .await
            {
                Ok(r) if r.status() == 200 => match r.text().await {
                    Ok(t) => break t,
                    Err(_) => continue,
                },
                Ok(r) if r.status() == 503 || r.status() == 429 => {}
                Ok(r) => {
                    let status = r.status();
                    panic!(
                        "session {i} frame {seq}: {status} {}",
                        r.text().await.unwrap_or_default()
                    );
                }
                Err(_) => {}
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        };
        let d: Value = serde_json::from_str(&text).expect("decision json");
        assert_eq!(d["seq"], seq);
        robot.apply(d["action"].as_str().expect("action"), &room);
        out.push(text);
        acks.fetch_add(1, Ordering::SeqCst);
    }
    out
}

/// Opens `n` sessions with `body` at `base` (a node or the proxy) and returns their ids.
pub async fn create_sessions(
    client: &reqwest::Client,
    base: &str,
    body: &Value,
    n: usize,
) -> Vec<String> {
    let mut ids = Vec::new();
    for _ in 0..n {
        let resp = client
            .post(format!("{base}/v1/sessions"))
            .json(body)
            .send()
            .await
            .expect("create");
        assert_eq!(resp.status(), 201);
        let v: Value = resp.json().await.expect("json");
        ids.push(v["session_id"].as_str().expect("id").to_string());
    }
    ids
}

/// The reference a durable run is compared with: `robot` driven for frames `0..frames`
/// on a memory-only server that is never interrupted.
pub async fn reference_run(
    client: &reqwest::Client,
    body: &Value,
    room: &Room,
    mut robot: Robot,
    frames: u64,
) -> Vec<String> {
    let reference = TestServer::start(|_| {}).await;
    let id = session_id(client, &reference, body).await;
    let run = drive_range(client, &reference, &id, room, &mut robot, 0, frames).await;
    reference.stop().await.expect("stop reference");
    run
}
