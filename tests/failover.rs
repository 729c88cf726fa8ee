//! Three real `sgnav` nodes on one PostgreSQL behind Debian's HAProxy, with the proxy's
//! configuration from `deploy/haproxy/haproxy.cfg` (consistent hashing on the session id).
//! Robots stream frames through the proxy while one node is killed (SIGKILL) and, later,
//! another is paused (SIGSTOP) past its sessions' leases and then resumed:
//! - the killed node's sessions go on at the other nodes, and no acknowledged frame is
//!   lost: every robot's decisions equal an uninterrupted reference run, and every one is
//!   in the store;
//! - no session is served by two nodes at once: once the paused node's sessions are taken
//!   over, its own writes are refused by the fencing epoch (a frame sent to it directly is
//!   answered 503 `session-owned-elsewhere`, and its refused-write counter shows it), and
//!   the store never holds a record the robots were not acknowledged.
//!
//! Needs PostgreSQL (`SGNAV_TEST_POSTGRES_URL`) and the `haproxy` binary; without them the
//! test is skipped with a note, unless `SGNAV_REQUIRE_POSTGRES` / `SGNAV_REQUIRE_HAPROXY`
//! is set (the test command sets both).

// Test code: a failed expectation is the test failing.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::store::{
    Streamer, comparable, create_sessions, drive_through_faults, free_port, open_store, post_at,
    postgres_url, session_id, spawn_node, wait_ready,
};
use common::world::{Robot, Room};
use common::{TestServer, bed_session_body, camera, frame_json, metric};
use serde_json::Value;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

const NODES: usize = 3;
const SESSIONS: usize = 12;
/// Enough that every robot is still streaming when the paused node resumes, so the node
/// that took its sessions over keeps their leases.
const FRAMES: u64 = 48;
/// Short, so the test waits little for takeovers; each committed frame renews it.
const LEASE_S: &str = "2";
/// A robot gives up on one request after this and sends it again (a paused node holds
/// requests that reached it).
const REQUEST_TIMEOUT: Duration = Duration::from_secs(3);

fn robot(i: usize) -> Robot {
    let x = 0.8 + 0.15 * (i % 5) as f32;
    let y = 0.8 + 0.2 * (i / 5) as f32;
    Robot::new([x, y], 0.4 * i as f32)
}

fn haproxy() -> Option<&'static str> {
    let found = ["/usr/sbin/haproxy", "/usr/bin/haproxy"]
        .into_iter()
        .find(|p| std::path::Path::new(p).exists());
    if found.is_none() {
        assert!(
            std::env::var_os("SGNAV_REQUIRE_HAPROXY").is_none(),
            "SGNAV_REQUIRE_HAPROXY is set but haproxy is not installed"
        );
        eprintln!("haproxy not installed: failover test skipped");
    }
    found
}

struct Node {
    name: String,
    port: u16,
    child: Option<tokio::process::Child>,
}

impl Node {
    fn base(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }

    fn pid(&self) -> String {
        self.child
            .as_ref()
            .and_then(|c| c.id())
            .expect("running node")
            .to_string()
    }

    fn signal(&self, sig: &str) {
        let status = std::process::Command::new("kill")
            .args([sig, &self.pid()])
            .status()
            .expect("kill");
        assert!(status.success(), "kill {sig} {}", self.name);
    }
}

/// Debian's HAProxy with `deploy/haproxy/haproxy.cfg` in front of `nodes`, on a free port:
/// the process and the proxy's base URL.
fn start_proxy(haproxy: &str, nodes: &[Node]) -> (tokio::process::Child, String) {
    let proxy_port = free_port();
    let child = tokio::process::Command::new(haproxy)
        .args(["-db", "-f"])
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/deploy/haproxy/haproxy.cfg"
        ))
        .env("SGNAV_PROXY_BIND", format!("127.0.0.1:{proxy_port}"))
        .envs(nodes.iter().enumerate().map(|(n, node)| {
            (
                format!("SGNAV_NODE{}", n + 1),
                format!("127.0.0.1:{}", node.port),
            )
        }))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .expect("start haproxy");
    (child, format!("http://127.0.0.1:{proxy_port}"))
}

fn start_nodes(url: &str, env: &[(&str, &str)]) -> Vec<Node> {
    (0..NODES)
        .map(|n| {
            let name = format!("node{}", n + 1);
            let port = free_port();
            let mut all = vec![("SGNAV__STORAGE__NODE_ID", name.as_str())];
            all.extend_from_slice(env);
            let child = spawn_node(port, url, &all);
            Node {
                name,
                port,
                child: Some(child),
            }
        })
        .collect()
}

/// Which node owns each session now, from the store.
async fn owners(store: &sgnav::storage::Storage, ids: &[String]) -> Vec<Option<String>> {
    let mut out = Vec::new();
    for id in ids {
        let row = store.session(id).await.expect("read").expect("row");
        out.push(row.owner_node);
    }
    out
}

/// The node among `alive` that owns the most sessions.
fn busiest(nodes: &[Node], owners: &[Option<String>], alive: &[bool]) -> usize {
    (0..nodes.len())
        .filter(|&n| alive[n])
        .max_by_key(|&n| {
            owners
                .iter()
                .filter(|o| o.as_deref() == Some(&nodes[n].name))
                .count()
        })
        .expect("a live node")
}

fn total(acks: &[Arc<AtomicU64>]) -> u64 {
    acks.iter().map(|a| a.load(Ordering::SeqCst)).sum()
}

async fn until_acks(acks: &[Arc<AtomicU64>], n: u64) {
    for _ in 0..12_000 {
        if total(acks) >= n {
            return;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    panic!("the robots never reached {n} acknowledged frames");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_and_a_paused_node_lose_no_frame_and_never_share_a_session() {
    let (Some(url), Some(haproxy)) = (postgres_url(), haproxy()) else {
        return;
    };
    let room = Room::simple();
    let client = reqwest::Client::new();
    let body = bed_session_body("sgnav", 500);

    // The uninterrupted reference, in memory.
    let reference = TestServer::start(|_| {}).await;
    let mut expected = Vec::new();
    for i in 0..SESSIONS {
        let id = session_id(&client, &reference, &body).await;
        let run = drive_through_faults(
            Streamer {
                base: reference.base.clone(),
                id,
                i,
                room: room.clone(),
                frames: FRAMES,
                timeout: REQUEST_TIMEOUT,
                acks: Arc::default(),
            },
            robot(i),
        )
        .await;
        expected.push(run);
    }
    reference.stop().await.expect("stop reference");

    let mut nodes = start_nodes(
        &url,
        &[
            ("SGNAV__STORAGE__LEASE_S", LEASE_S),
            // Taken-over sessions restore from a snapshot.
            ("SGNAV__STORAGE__SNAPSHOT_EVERY_FRAMES", "8"),
        ],
    );
    for n in &nodes {
        wait_ready(&client, &n.base()).await;
    }
    let (mut haproxy, proxy) = start_proxy(haproxy, &nodes);
    wait_ready(&client, &proxy).await;

    let store = open_store(&url).await;

    // Any node creates sessions (the proxy spreads creations); each then lives on the
    // node its id hashes to.
    let ids = create_sessions(&client, &proxy, &body, SESSIONS).await;
    let acks: Vec<Arc<AtomicU64>> = (0..SESSIONS).map(|_| Arc::default()).collect();
    let robots: Vec<_> = ids
        .iter()
        .enumerate()
        .map(|(i, id)| {
            tokio::spawn(drive_through_faults(
                Streamer {
                    base: proxy.clone(),
                    id: id.clone(),
                    i,
                    room: room.clone(),
                    frames: FRAMES,
                    timeout: REQUEST_TIMEOUT,
                    acks: acks[i].clone(),
                },
                robot(i),
            ))
        })
        .collect();
    let mut alive = [true; NODES];

    // Kill the busiest node mid-stream; its sessions must go on elsewhere.
    until_acks(&acks, SESSIONS as u64 * 6).await;
    let owned = owners(&store, &ids).await;
    let victim = busiest(&nodes, &owned, &alive);
    let moved: Vec<usize> = (0..SESSIONS)
        .filter(|&i| owned[i].as_deref() == Some(&nodes[victim].name))
        .collect();
    let at_kill: Vec<u64> = moved
        .iter()
        .map(|&i| acks[i].load(Ordering::SeqCst))
        .collect();
    let killed_at = Instant::now();
    if let Some(mut child) = nodes[victim].child.take() {
        child.start_kill().expect("SIGKILL");
        let _ = child.wait().await;
    }
    alive[victim] = false;
    // Failover time: from the kill to each of its sessions' second acknowledged frame
    // after it. (The first may be one the node answered just before it died; a robot has
    // one frame in flight, so the second was served elsewhere.)
    let mut went_on: Vec<Option<f64>> = vec![None; moved.len()];
    for _ in 0..12_000 {
        for (k, &i) in moved.iter().enumerate() {
            if went_on[k].is_none() && acks[i].load(Ordering::SeqCst) > at_kill[k] + 1 {
                went_on[k] = Some(killed_at.elapsed().as_secs_f64());
            }
        }
        if went_on.iter().all(Option::is_some) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let mut failover_s: Vec<f64> = went_on
        .iter()
        .enumerate()
        .map(|(k, t)| {
            t.unwrap_or_else(|| panic!("session {} never went on after the kill", moved[k]))
        })
        .collect();

    // Pause another node past its leases, let its sessions be taken over, resume it.
    until_acks(&acks, total(&acks) + SESSIONS as u64 * 3).await;
    let owned = owners(&store, &ids).await;
    let paused = busiest(&nodes, &owned, &alive);
    // The one of its sessions with the most frames still to go.
    let watched = (0..SESSIONS)
        .filter(|&i| owned[i].as_deref() == Some(&nodes[paused].name))
        .min_by_key(|&i| acks[i].load(Ordering::SeqCst))
        .expect("a session on the node to pause");
    let id = &ids[watched];
    let old_epoch = store.session(id).await.expect("read").expect("row").epoch;
    nodes[paused].signal("-STOP");
    let mut taken_over = false;
    for _ in 0..3_000 {
        let row = store.session(id).await.expect("read").expect("row");
        if row.epoch > old_epoch && row.owner_node.as_deref() != Some(&nodes[paused].name) {
            taken_over = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    nodes[paused].signal("-CONT");
    assert!(
        taken_over,
        "session {watched} was not taken over from the paused node"
    );
    // At once, before the proxy sends the paused node anything again: a frame sent to it
    // directly is refused, since its epoch for the session is stale. (The robot still
    // streams through the new owner, which so keeps its lease: the resumed node cannot
    // rightly take the session back meanwhile.)
    assert!(
        !robots[watched].is_finished(),
        "session {watched}'s robot finished before the check; raise FRAMES"
    );
    let stored = store.all_frames(id).await.expect("frames");
    let next = stored.last().map_or(0, |f| f.seq + 1);
    let stray = frame_json(next, &robot(watched), &room, &camera());
    let resp = client
        .post(format!("{}/v1/sessions/{id}/frames", nodes[paused].base()))
        .json(&stray)
        .send()
        .await
        .expect("frame to the resumed node");
    let status = resp.status().as_u16();
    let text = resp.text().await.expect("body");
    assert_eq!(status, 503, "the resumed node's answer: {text}");
    let problem: Value = serde_json::from_str(&text).expect("problem");
    assert_eq!(problem["type"], "urn:sgnav:problem:session-owned-elsewhere");
    let metrics = client
        .get(format!("{}/metrics", nodes[paused].base()))
        .send()
        .await
        .expect("metrics")
        .text()
        .await
        .expect("text");
    let fenced = metric(&metrics, "sgnav_storage_fenced_writes_total").unwrap_or(0.0);
    assert!(fenced >= 1.0, "the resumed node's writes were refused");

    let mut runs = Vec::new();
    for r in robots {
        runs.push(r.await.expect("robot"));
    }
    for (i, id) in ids.iter().enumerate() {
        let frames = store.all_frames(id).await.expect("frames");
        let seqs: Vec<u64> = frames.iter().map(|f| f.seq).collect();
        assert_eq!(
            seqs,
            (0..FRAMES).collect::<Vec<_>>(),
            "session {i}: stored seqs"
        );
        for (seq, ((f, got), want)) in frames.iter().zip(&runs[i]).zip(&expected[i]).enumerate() {
            let got: Value = serde_json::from_str(got).expect("json");
            let want: Value = serde_json::from_str(want).expect("json");
            let stored =
                serde_json::to_value(f.decision().expect("decision").decision).expect("json");
            assert_eq!(stored, got, "session {i} seq {seq}: stored = acknowledged");
            assert_eq!(
                comparable(got),
                comparable(want),
                "session {i} seq {seq}: same as the uninterrupted run"
            );
        }
    }
    failover_s.sort_by(f64::total_cmp);
    eprintln!(
        "failover: 1 SIGKILL, 1 SIGSTOP; {} sessions moved at the kill, next frame after \
         {:.2} s (median) / {:.2} s (max) (the second frame after the kill); {} sessions x {FRAMES} frames, 0 lost; \
         lease {LEASE_S} s; refused writes at the resumed node: {fenced}",
        failover_s.len(),
        failover_s.get(failover_s.len() / 2).copied().unwrap_or(0.0),
        failover_s.last().copied().unwrap_or(0.0),
        SESSIONS,
    );
    let _ = haproxy.start_kill();
    for n in &mut nodes {
        if let Some(c) = n.child.as_mut() {
            let _ = c.start_kill();
        }
    }
}

/// A session's gRPC calls that carry its id in the `sgnav-session-id` metadata reach, through
/// the proxy, the node its HTTP requests reach: frames alternate between a gRPC `Navigate`
/// stream and HTTP, and with a lease that never runs out during the test, a call reaching
/// any other node would be refused (`session-owned-elsewhere`). Without the metadata,
/// calls go round-robin and some are refused, so the metadata is what routes them.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grpc_through_the_proxy_reaches_the_node_its_http_requests_reach() {
    use sgnav::api::pb;
    use sgnav::api::pb::navigator_client::NavigatorClient;
    use tokio_stream::StreamExt;
    let (Some(url), Some(haproxy)) = (postgres_url(), haproxy()) else {
        return;
    };
    let room = Room::simple();
    let client = reqwest::Client::new();
    let nodes = start_nodes(&url, &[("SGNAV__STORAGE__LEASE_S", "600")]);
    for n in &nodes {
        wait_ready(&client, &n.base()).await;
    }
    let (mut haproxy, proxy) = start_proxy(haproxy, &nodes);
    wait_ready(&client, &proxy).await;
    let mut grpc = None;
    for _ in 0..200 {
        if let Ok(c) = NavigatorClient::connect(proxy.clone()).await {
            grpc = Some(c);
            break;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    let mut grpc = grpc.expect("grpc through the proxy");
    let k = camera();
    // Each session's id and its last frame.
    let mut sessions = Vec::new();
    for i in 0..6 {
        // Created through the proxy by whichever node it picks.
        let id = loop {
            match grpc
                .create_session(common::grpc_create_request("bed"))
                .await
            {
                Ok(s) => break s.into_inner().session_id,
                // The gRPC backend's health checks may not have passed yet.
                Err(e) if e.code() == tonic::Code::Unavailable => {
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
                Err(e) => panic!("create over grpc: {e}"),
            }
        };
        let (tx, rx) = tokio::sync::mpsc::channel::<pb::NavigateRequest>(2);
        let mut responses = grpc
            .navigate(with_id(
                &id,
                tokio_stream::wrappers::ReceiverStream::new(rx),
            ))
            .await
            .expect("navigate through the proxy")
            .into_inner();
        let mut robot = robot(i);
        let mut last = None;
        for seq in 0..8u64 {
            let frame = common::grpc_frame(seq, &robot, &room, &k);
            let action = if seq % 2 == 0 {
                tx.send(pb::NavigateRequest {
                    session_id: id.clone(),
                    frame: Some(frame.clone()),
                })
                .await
                .expect("send");
                let resp = responses.next().await.expect("response").expect("ok");
                match resp.result {
                    Some(pb::navigate_response::Result::Decision(d)) => d.action,
                    other => panic!("session {i} seq {seq} over grpc: {other:?}"),
                }
            } else {
                let (status, text) =
                    post_at(&client, &proxy, &id, &frame_json(seq, &robot, &room, &k)).await;
                assert_eq!(status, 200, "session {i} seq {seq} over http: {text}");
                let d: Value = serde_json::from_str(&text).expect("decision");
                d["action"].as_str().expect("action").to_string()
            };
            last = Some((frame, action.clone()));
            robot.apply(&action, &room);
        }
        drop(tx);
        let (frame, action) = last.expect("a last frame");
        // Unary calls are routed the same way: the last frame re-sent gets its decision.
        let again = grpc
            .submit_frame(with_id(
                &id,
                pb::SubmitFrameRequest {
                    session_id: id.clone(),
                    frame: Some(frame.clone()),
                },
            ))
            .await
            .expect("re-sent frame over grpc through the proxy");
        assert_eq!(again.into_inner().action, action);
        let graph = grpc
            .get_graph(with_id(
                &id,
                pb::GetGraphRequest {
                    session_id: id.clone(),
                    version: None,
                },
            ))
            .await
            .expect("graph over grpc through the proxy");
        assert_eq!(graph.into_inner().session_id, id);
        sessions.push((id, frame));
    }

    // The metadata is what routes a call: a frame whose metadata names another node's
    // session reaches that node, which does not hold this session.
    let store = open_store(&url).await;
    let ids: Vec<String> = sessions.iter().map(|(id, _)| id.clone()).collect();
    let owned = owners(&store, &ids).await;
    assert!(
        owned.iter().all(Option::is_some),
        "every session has an owner: {owned:?}"
    );
    match (1..ids.len()).find(|&j| owned[j] != owned[0]) {
        Some(j) => {
            let refused = grpc
                .submit_frame(with_id(
                    &ids[j],
                    pb::SubmitFrameRequest {
                        session_id: ids[0].clone(),
                        frame: Some(sessions[0].1.clone()),
                    },
                ))
                .await
                .expect_err("routed to a node that does not hold the session");
            assert_eq!(refused.code(), tonic::Code::Unavailable, "{refused}");
        }
        None => eprintln!(
            "all {} sessions hash to one node: the misrouting check is skipped",
            ids.len()
        ),
    }
    let _ = haproxy.start_kill();
    drop(nodes);
}

/// `message` with the session's id in the metadata the proxy routes gRPC calls on.
fn with_id<T>(id: &str, message: T) -> tonic::Request<T> {
    let mut req = tonic::Request::new(message);
    req.metadata_mut()
        .insert("sgnav-session-id", id.parse().expect("metadata value"));
    req
}
