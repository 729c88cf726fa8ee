//! Several nodes on one store: a session has one owner at a time. Another node answers
//! 503 `session-owned-elsewhere` while the owner's lease runs, takes the session over
//! once it has run out (restoring it from the store, so the decisions go on exactly as an
//! uninterrupted run's), and from then on the old owner's writes are refused by the
//! fencing epoch, so nothing it still computes reaches the store.
//!
//! Both nodes run in this process on one SQLite file or one PostgreSQL. The old owner's
//! lease is ended through the store as that node (`Storage::release`, what a graceful
//! shutdown does) instead of by waiting it out, so the test holds the exact moment.

// Test code: a failed expectation is the test failing.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::store::{
    comparable, drive_range, post, postgres_url, reference_run, session_id, sqlite_url,
};
use common::world::{Robot, Room};
use common::{TestServer, bed_session_body, camera, frame_json, metric};
use serde_json::Value;

/// Long enough that no lease runs out by itself during the test.
const LEASE_S: f64 = 600.0;

fn node(url: String, name: &'static str) -> impl FnOnce(&mut sgnav::config::Config) {
    move |c| {
        c.storage.url = url;
        c.storage.node_id = name.to_string();
        c.storage.lease_s = LEASE_S;
    }
}

/// The store as `name` sees it, outside any server.
async fn store_as(url: &str, name: &str) -> sgnav::storage::Storage {
    sgnav::storage::Storage::open(
        &sgnav::storage::StorageConfig {
            url: url.to_string(),
            node_id: name.to_string(),
            lease_s: LEASE_S,
            ..Default::default()
        },
        Default::default(),
    )
    .await
    .expect("open store")
    .expect("a store")
}

fn assert_owned_elsewhere(status: u16, body: &str, what: &str) {
    assert_eq!(status, 503, "{what}: {body}");
    let p: Value = serde_json::from_str(body).expect("problem json");
    assert_eq!(
        p["type"], "urn:sgnav:problem:session-owned-elsewhere",
        "{what}: {body}"
    );
}

async fn counter(server: &TestServer, series: &str) -> f64 {
    metric(&server.get_text("/metrics").await, series).unwrap_or(0.0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_owner_at_a_time_on_sqlite() {
    let (url, dir) = sqlite_url("cluster");
    one_owner_case(url).await;
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_owner_at_a_time_on_postgres() {
    if let Some(url) = postgres_url() {
        one_owner_case(url).await;
    }
}

async fn one_owner_case(url: String) {
    let room = Room::simple();
    let client = reqwest::Client::new();
    let body = bed_session_body("sgnav", 200);
    let start = || Robot::new([1.0, 1.0], 0.3);

    let ref_run = reference_run(&client, &body, &room, start(), 12).await;

    let a = TestServer::start(node(url.clone(), "node-a")).await;
    let b = TestServer::start(node(url.clone(), "node-b")).await;
    let id = session_id(&client, &a, &body).await;
    let mut robot = start();
    let mut run = drive_range(&client, &a, &id, &room, &mut robot, 0, 6).await;

    // While A's lease runs, B neither serves nor takes the session: reads and frames are
    // answered 503 with when to retry.
    let read = client
        .get(b.url(&format!("/v1/sessions/{id}")))
        .send()
        .await
        .expect("read on b");
    let retry_after: f64 = read
        .headers()
        .get("retry-after")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse().ok())
        .expect("Retry-After");
    assert!(
        (1.0..=LEASE_S).contains(&retry_after),
        "Retry-After {retry_after} s is within the lease"
    );
    let status = read.status().as_u16();
    assert_owned_elsewhere(status, &read.text().await.expect("body"), "read on b");
    let frame6 = frame_json(6, &robot, &room, &camera());
    let (status, text) = post(&client, &b, &id, &frame6).await;
    assert_owned_elsewhere(status, &text, "frame 6 on b while a's lease runs");

    // A's lease ends (as when A is paused past it, or shut down): B takes over, restores
    // the session from the store and goes on where A left off.
    let store = store_as(&url, "node-a").await;
    store
        .release(&id, 1, sgnav::session::unix_now_s())
        .await
        .expect("release");
    let (status, text) = post(&client, &b, &id, &frame6).await;
    assert_eq!(status, 200, "frame 6 on b after a's lease: {text}");
    let d: Value = serde_json::from_str(&text).expect("decision");
    robot.apply(d["action"].as_str().expect("action"), &room);
    run.push(text);
    let row = store.session(&id).await.expect("read").expect("row");
    assert_eq!(row.owner_node.as_deref(), Some("node-b"));
    assert_eq!(row.epoch, 2);
    assert_eq!(counter(&b, "sgnav_storage_takeovers_total").await, 1.0);

    // A still has the session in memory, at epoch 1. Its next frame is computed there but
    // refused by the store: nothing of it is stored or acknowledged.
    let frame7 = frame_json(7, &robot, &room, &camera());
    let (status, text) = post(&client, &a, &id, &frame7).await;
    assert_owned_elsewhere(status, &text, "frame 7 on the old owner");
    assert_eq!(counter(&a, "sgnav_storage_fenced_writes_total").await, 1.0);
    let seqs: Vec<u64> = store
        .all_frames(&id)
        .await
        .expect("frames")
        .iter()
        .map(|f| f.seq)
        .collect();
    assert_eq!(
        seqs,
        (0..7).collect::<Vec<_>>(),
        "the store after the fenced write"
    );
    // Asked again, A has dropped its stale actor and finds B's lease running.
    let (status, text) = post(&client, &a, &id, &frame7).await;
    assert_owned_elsewhere(status, &text, "frame 7 on a again");

    // The robot goes on through B, and the whole run equals the uninterrupted one.
    run.extend(drive_range(&client, &b, &id, &room, &mut robot, 7, 12).await);
    assert_eq!(run.len(), ref_run.len());
    for (seq, (got, want)) in run.iter().zip(&ref_run).enumerate() {
        let got: Value = serde_json::from_str(got).expect("json");
        let want: Value = serde_json::from_str(want).expect("json");
        assert_eq!(comparable(got), comparable(want), "decision for seq {seq}");
    }
    // A delete through the owner closes it for every node.
    let deleted = client
        .delete(b.url(&format!("/v1/sessions/{id}")))
        .send()
        .await
        .expect("delete");
    assert_eq!(deleted.status(), 204);
    let row = store.session(&id).await.expect("read").expect("row");
    assert!(row.closed_at_s.is_some(), "closed in the store");
    a.stop().await.expect("stop a");
    b.stop().await.expect("stop b");
}

/// Opens `url` from `n` nodes at once; every one must come up on the latest schema.
async fn open_together(url: &str, n: usize) {
    let opens = (0..n).map(|k| {
        let url = url.to_string();
        tokio::spawn(async move {
            sgnav::storage::Storage::open(
                &sgnav::storage::StorageConfig {
                    url,
                    node_id: format!("node-{k}"),
                    ..Default::default()
                },
                Default::default(),
            )
            .await
        })
    });
    for (k, open) in futures::future::join_all(opens)
        .await
        .into_iter()
        .enumerate()
    {
        let opened = open
            .expect("task")
            .unwrap_or_else(|e| panic!("node {k}: {e}"));
        assert!(opened.is_some(), "node {k}: a store");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nodes_starting_together_migrate_a_fresh_sqlite_file_once() {
    let (url, dir) = sqlite_url("migrate-together");
    open_together(&url, 4).await;
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nodes_starting_together_migrate_a_fresh_postgres_database_once() {
    use sqlx::Connection;
    let Some(url) = postgres_url() else {
        return;
    };
    sqlx::any::install_default_drivers();
    let name = format!("sgnav_migrate_{}", std::process::id());
    let mut admin = sqlx::AnyConnection::connect(&url).await.expect("connect");
    sqlx::query(&format!("DROP DATABASE IF EXISTS {name}"))
        .execute(&mut admin)
        .await
        .expect("drop");
    sqlx::query(&format!("CREATE DATABASE {name}"))
        .execute(&mut admin)
        .await
        .expect("create database");
    let (server, _) = url.rsplit_once('/').expect("a database in the URL");
    open_together(&format!("{server}/{name}"), 4).await;
    sqlx::query(&format!("DROP DATABASE {name} WITH (FORCE)"))
        .execute(&mut admin)
        .await
        .expect("drop");
}

/// A graceful shutdown ends the node's leases: another node serves its sessions at once,
/// without waiting the (here ten-minute) lease out.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_graceful_shutdown_hands_sessions_over_at_once() {
    let (url, dir) = sqlite_url("handover");
    let room = Room::simple();
    let client = reqwest::Client::new();
    let body = bed_session_body("sgnav", 200);
    let a = TestServer::start(node(url.clone(), "node-a")).await;
    let b = TestServer::start(node(url.clone(), "node-b")).await;
    let id = session_id(&client, &a, &body).await;
    let mut robot = Robot::new([1.0, 1.0], 0.3);
    drive_range(&client, &a, &id, &room, &mut robot, 0, 3).await;
    a.stop().await.expect("stop a");
    drive_range(&client, &b, &id, &room, &mut robot, 3, 5).await;
    let store = store_as(&url, "observer").await;
    let row = store.session(&id).await.expect("read").expect("row");
    assert_eq!(row.owner_node.as_deref(), Some("node-b"));
    b.stop().await.expect("stop b");
    let _ = std::fs::remove_dir_all(dir);
}
