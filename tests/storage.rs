//! Durable sessions against a real SQLite file: a restart restores every open session by
//! replaying its stored frames, a robot re-sending its last frame gets the same bytes, the
//! run goes on exactly as an uninterrupted one, and closed sessions stay readable. The
//! crash test kills the real binary with SIGKILL at random moments while 20 robots stream
//! frames, and checks that no acknowledged frame is lost and every decision stream equals
//! an uninterrupted reference run.

// Test code: a failed expectation is the test failing.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::store::{
    Streamer, comparable, create_sessions, drive_range, drive_through_faults, free_port,
    open_store, post, postgres_url, reference_run, session_id, spawn_node, sqlite_url, wait_ready,
};
use common::world::{Robot, Room};
use common::{TestServer, bed_session_body, camera, frame_json};
use rand::{Rng, SeedableRng};
use serde_json::Value;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_restores_the_session_and_a_resent_frame_gets_the_same_bytes() {
    let (url, dir) = sqlite_url("restart");
    restart_case(url, 0).await;
    let _ = std::fs::remove_dir_all(dir);
}

/// As above, from the snapshot taken after frame 9 (every 5 frames) plus frames 10 and 11.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restart_from_a_snapshot_restores_the_session_exactly() {
    let (url, dir) = sqlite_url("restart-snapshot");
    restart_case(url, 5).await;
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_a_restart_restores_the_session_and_a_resent_frame_gets_the_same_bytes() {
    if let Some(url) = postgres_url() {
        restart_case(url, 0).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_a_restart_from_a_snapshot_restores_the_session_exactly() {
    if let Some(url) = postgres_url() {
        restart_case(url, 5).await;
    }
}

/// Twelve frames, a restart, the last frame re-sent, twelve more; with `snapshot_every`
/// above 0 the session is restored from its latest snapshot.
async fn restart_case(url: String, snapshot_every: u64) {
    let room = Room::simple();
    let client = reqwest::Client::new();
    let body = bed_session_body("sgnav", 200);
    let start = || Robot::new([1.0, 1.0], 0.3);

    let ref_run = reference_run(&client, &body, &room, start(), 24).await;

    let with_store = |url: String| {
        move |c: &mut sgnav::config::Config| {
            c.storage.url = url;
            c.storage.snapshot_every_frames = snapshot_every;
            // By count only: 0 is no snapshots at all.
            c.storage.snapshot_every_s = 0.0;
        }
    };
    let first = TestServer::start(with_store(url.clone())).await;
    let id = session_id(&client, &first, &body).await;
    let mut robot = start();
    let before = drive_range(&client, &first, &id, &room, &mut robot, 0, 12).await;
    // The robot's pose for frame 11, to re-send that frame after the restart.
    let mut replay_robot = start();
    for d in &before[..11] {
        let d: Value = serde_json::from_str(d).expect("json");
        replay_robot.apply(d["action"].as_str().expect("action"), &room);
    }
    first.stop().await.expect("stop first");

    let second = TestServer::start(with_store(url.clone())).await;
    let resent = frame_json(11, &replay_robot, &room, &camera());
    let (status, text) = post(&client, &second, &id, &resent).await;
    assert_eq!(status, 200, "re-sent frame after restart: {text}");
    assert_eq!(
        text, before[11],
        "the re-sent frame gets the stored decision, byte for byte"
    );
    let info = second.get_json(&format!("/v1/sessions/{id}")).await;
    assert_eq!(info["last_seq"], 11);
    assert_eq!(info["frames"], 12);
    // The history holds every decision, those before the snapshot included.
    let page = second
        .get_json(&format!("/v1/sessions/{id}/decisions?limit=100"))
        .await;
    let seqs: Vec<u64> = page["decisions"]
        .as_array()
        .expect("decisions")
        .iter()
        .map(|d| d["decision"]["seq"].as_u64().expect("seq"))
        .collect();
    assert_eq!(seqs, (0..12).collect::<Vec<_>>(), "the restored history");
    let after = drive_range(&client, &second, &id, &room, &mut robot, 12, 24).await;

    let run: Vec<Value> = before
        .iter()
        .chain(after.iter())
        .map(|t| comparable(serde_json::from_str(t).expect("json")))
        .collect();
    let expected: Vec<Value> = ref_run
        .iter()
        .map(|t| comparable(serde_json::from_str(t).expect("json")))
        .collect();
    assert_eq!(run, expected, "restored run equals the uninterrupted one");
    let metrics = second.get_text("/metrics").await;
    assert_eq!(
        common::metric(&metrics, "sgnav_restored_sessions_total"),
        Some(1.0)
    );
    assert_eq!(
        common::metric(&metrics, "sgnav_restore_divergences_total"),
        Some(0.0)
    );
    assert_eq!(
        common::metric(&metrics, "sgnav_restored_from_snapshots_total"),
        Some(if snapshot_every > 0 { 1.0 } else { 0.0 }),
        "restored from a snapshot"
    );
    assert_eq!(
        common::metric(&metrics, "sgnav_snapshot_fallbacks_total"),
        Some(0.0)
    );

    // Closed sessions stay readable as history after another restart: decisions, graph
    // (the last one, and an earlier version) and map, as they were before the close.
    let graph_before = second.get_json(&format!("/v1/sessions/{id}/graph")).await;
    let mid_version = page_version(&second, &id, 18).await;
    let mid_graph = second
        .get_json(&format!("/v1/sessions/{id}/graph?version={mid_version}"))
        .await;
    let map_before = map_png(&client, &second, &id).await;
    let resp = client
        .delete(second.url(&format!("/v1/sessions/{id}")))
        .send()
        .await
        .expect("delete");
    assert_eq!(resp.status(), 204);
    common::eventually("the session is closed in the store", || {
        let url = url.clone();
        let id = id.clone();
        async move {
            let Ok(Some(storage)) = sgnav::storage::Storage::open(
                &sgnav::storage::StorageConfig {
                    url,
                    ..Default::default()
                },
                Default::default(),
            )
            .await
            else {
                return false;
            };
            matches!(storage.session(&id).await, Ok(Some(s)) if s.closed_at_s.is_some())
        }
    })
    .await;
    second.stop().await.expect("stop second");
    let third = TestServer::start(with_store(url.clone())).await;
    // Listed as recent from the store, before anything read it back.
    let list = third.get_json("/v1/sessions?include_recent=true").await;
    let listed: Vec<(&str, &str)> = list["sessions"]
        .as_array()
        .expect("sessions")
        .iter()
        .map(|s| {
            (
                s["session_id"].as_str().unwrap_or(""),
                s["state"].as_str().unwrap_or(""),
            )
        })
        .collect();
    // (Other tests' sessions share a PostgreSQL database with this one.)
    assert!(
        listed.contains(&(id.as_str(), "closed")),
        "recent sessions after a restart: {listed:?}"
    );
    let page = third
        .get_json(&format!("/v1/sessions/{id}/decisions?limit=10"))
        .await;
    assert_eq!(page["session"]["state"], "closed");
    assert_eq!(page["session"]["close_reason"], "deleted");
    assert_eq!(page["decisions"].as_array().map(Vec::len), Some(10));
    assert_eq!(page["next_after_seq"], 9);
    let rest = third
        .get_json(&format!(
            "/v1/sessions/{id}/decisions?after_seq=9&limit=100"
        ))
        .await;
    let seqs: Vec<u64> = rest["decisions"]
        .as_array()
        .expect("decisions")
        .iter()
        .filter_map(|d| d["decision"]["seq"].as_u64())
        .collect();
    assert_eq!(seqs, (10..24).collect::<Vec<u64>>());
    assert_eq!(
        third.get_json(&format!("/v1/sessions/{id}/graph")).await,
        graph_before,
        "the closed session's last graph, read back from the store"
    );
    assert_eq!(
        third
            .get_json(&format!("/v1/sessions/{id}/graph?version={mid_version}"))
            .await,
        mid_graph,
        "an earlier graph version of the closed session"
    );
    assert_eq!(
        map_png(&client, &third, &id).await,
        map_before,
        "the closed session's last map, byte for byte"
    );
    let metrics = third.get_text("/metrics").await;
    assert_eq!(
        common::metric(&metrics, "sgnav_closed_sessions_rebuilt_total"),
        Some(1.0),
        "read back once, for all of those reads"
    );
    assert_eq!(
        common::metric(&metrics, "sgnav_restore_divergences_total"),
        Some(0.0)
    );
    assert_eq!(
        common::metric(&metrics, "sgnav_restored_sessions_total"),
        Some(0.0),
        "a closed session is read back, not restored"
    );
    let resp = client
        .get(third.url(&format!("/v1/sessions/{id}")))
        .send()
        .await
        .expect("get");
    assert_eq!(resp.status(), 404, "a closed session is history, not live");
    third.stop().await.expect("stop third");
}

/// The graph version right after the decision at `seq`, from the decisions page.
async fn page_version(server: &TestServer, id: &str, seq: u64) -> u64 {
    let page = server
        .get_json(&format!(
            "/v1/sessions/{id}/decisions?after_seq={}&limit=1",
            seq - 1
        ))
        .await;
    page["decisions"][0]["graph_version"]
        .as_u64()
        .expect("graph_version")
}

async fn map_png(client: &reqwest::Client, server: &TestServer, id: &str) -> Vec<u8> {
    let resp = client
        .get(server.url(&format!("/v1/sessions/{id}/map.png")))
        .send()
        .await
        .expect("map");
    assert_eq!(resp.status(), 200, "map of {id}");
    resp.bytes().await.expect("map bytes").to_vec()
}

const CRASH_SESSIONS: usize = 20;
/// Snapshots every 4 frames: restores start from one (kills land mid-snapshot too).
const CRASH_ENV: &[(&str, &str)] = &[("SGNAV__STORAGE__SNAPSHOT_EVERY_FRAMES", "4")];
const CRASH_FRAMES: u64 = 24;
const MIN_KILLS: usize = 20;

fn crash_robot(i: usize) -> Robot {
    let x = 0.8 + 0.15 * (i % 5) as f32;
    let y = 0.8 + 0.2 * (i / 5) as f32;
    Robot::new([x, y], 0.4 * i as f32)
}

/// One crash-test robot: see [`drive_through_faults`].
async fn crash_client(
    base: String,
    id: String,
    i: usize,
    room: Room,
    acks: Arc<AtomicU64>,
) -> Vec<String> {
    drive_through_faults(
        Streamer {
            base,
            id,
            i,
            room,
            frames: CRASH_FRAMES,
            timeout: Duration::from_secs(20),
            acks,
        },
        crash_robot(i),
    )
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_at_random_moments_loses_no_acknowledged_frame() {
    let (url, dir) = sqlite_url("crash");
    crash_case(url).await;
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_sigkill_at_random_moments_loses_no_acknowledged_frame() {
    if let Some(url) = postgres_url() {
        crash_case(url).await;
    }
}

async fn crash_case(url: String) {
    let room = Room::simple();
    let client = reqwest::Client::new();
    let body = bed_session_body("sgnav", 500);

    // The uninterrupted reference, in memory.
    let reference = TestServer::start(|_| {}).await;
    let mut expected = Vec::new();
    for i in 0..CRASH_SESSIONS {
        let id = session_id(&client, &reference, &body).await;
        let run = crash_client(reference.base.clone(), id, i, room.clone(), Arc::default()).await;
        expected.push(run);
    }
    reference.stop().await.expect("stop reference");

    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    let mut server = spawn_node(port, &url, CRASH_ENV);
    wait_ready(&client, &base).await;
    let ids = create_sessions(&client, &base, &body, CRASH_SESSIONS).await;
    let acks = Arc::new(AtomicU64::new(0));
    let clients: Vec<_> = ids
        .iter()
        .enumerate()
        .map(|(i, id)| {
            tokio::spawn(crash_client(
                base.clone(),
                id.clone(),
                i,
                room.clone(),
                acks.clone(),
            ))
        })
        .collect();

    // Kill after a seeded random number (5 to 19) of acknowledged frames across all
    // robots, so kills land mid-frame, mid-commit and mid-restore alike, and at least
    // 480 / 19 > 20 of them happen while the robots stream.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut kills = 0usize;
    while clients.iter().any(|c| !c.is_finished()) {
        let target = acks.load(Ordering::SeqCst) + rng.gen_range(5..20);
        while acks.load(Ordering::SeqCst) < target && clients.iter().any(|c| !c.is_finished()) {
            tokio::task::yield_now().await;
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
        if clients.iter().all(|c| c.is_finished()) {
            break;
        }
        server.start_kill().expect("SIGKILL");
        let _ = server.wait().await;
        kills += 1;
        server = spawn_node(port, &url, CRASH_ENV);
        wait_ready(&client, &base).await;
    }
    let streaming_kills = kills;
    let mut runs = Vec::new();
    for c in clients {
        runs.push(c.await.expect("client task"));
    }
    // Three more kills once the robots are done, each with a check that the restarted
    // server still has the sessions, at their last frame.
    for _ in 0..3 {
        server.start_kill().expect("SIGKILL");
        let _ = server.wait().await;
        kills += 1;
        server = spawn_node(port, &url, CRASH_ENV);
        wait_ready(&client, &base).await;
        let id = &ids[kills % ids.len()];
        let info: Value = client
            .get(format!("{base}/v1/sessions/{id}"))
            .send()
            .await
            .expect("get")
            .json()
            .await
            .expect("json");
        assert_eq!(
            info["last_seq"],
            CRASH_FRAMES - 1,
            "restored after kill {kills}"
        );
    }
    server.start_kill().expect("SIGKILL");
    let _ = server.wait().await;
    eprintln!(
        "crash test ({}): {kills} SIGKILLs, {CRASH_SESSIONS} sessions x {CRASH_FRAMES} frames",
        url.split(':').next().unwrap_or("")
    );

    // Every acknowledged seq is in the store, with the decision that was sent.
    let storage = open_store(&url).await;
    for (i, id) in ids.iter().enumerate() {
        let frames = storage.all_frames(id).await.expect("frames");
        let seqs: Vec<u64> = frames.iter().map(|f| f.seq).collect();
        assert_eq!(
            seqs,
            (0..CRASH_FRAMES).collect::<Vec<_>>(),
            "session {i}: stored seqs"
        );
        for (f, sent) in frames.iter().zip(&runs[i]) {
            let stored = f.decision().expect("stored decision");
            let sent: Value = serde_json::from_str(sent).expect("json");
            assert_eq!(
                serde_json::to_value(&stored.decision).expect("json"),
                sent,
                "session {i} seq {}: the stored decision is the one acknowledged",
                f.seq
            );
        }
        let got: Vec<Value> = runs[i]
            .iter()
            .map(|t| comparable(serde_json::from_str(t).expect("json")))
            .collect();
        let want: Vec<Value> = expected[i]
            .iter()
            .map(|t| comparable(serde_json::from_str(t).expect("json")))
            .collect();
        assert_eq!(
            got, want,
            "session {i}: decisions equal the uninterrupted run"
        );
    }
    assert!(
        streaming_kills >= MIN_KILLS,
        "{streaming_kills} kills while the robots streamed"
    );
}

#[tokio::test]
async fn an_unknown_storage_url_is_refused_at_start() {
    let cfg = sgnav::storage::StorageConfig {
        url: "mysql://nope".to_string(),
        ..Default::default()
    };
    assert!(cfg.validate().is_err());
    assert!(
        sgnav::storage::Storage::open(&cfg, Default::default())
            .await
            .is_err()
    );
    let none = sgnav::storage::StorageConfig {
        url: "none".to_string(),
        ..Default::default()
    };
    assert!(matches!(
        sgnav::storage::Storage::open(&none, Default::default()).await,
        Ok(None)
    ));
}

/// A restored session keeps its owner and its LLM budget: after a restart the key that
/// created it still uses it, another robot's key is still refused, and the stored row
/// carries both.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ownership_survives_a_restart() {
    use sgnav::auth::Role;
    const R1: &str = "sgk_storage_owner";
    const R2: &str = "sgk_storage_other";
    let (url, dir) = sqlite_url("owner");
    let cfg = |url: String| {
        move |c: &mut sgnav::config::Config| {
            c.storage.url = url;
            let mut r1 = common::key_config("r1", Role::Robot, R1);
            r1.quota = Some(sgnav::auth::Quota {
                llm_questions_per_session: 7,
                ..Default::default()
            });
            c.auth.keys = vec![r1, common::key_config("r2", Role::Robot, R2)];
        }
    };
    let client = reqwest::Client::new();
    let first = TestServer::start(cfg(url.clone())).await;
    let resp = client
        .post(first.url("/v1/sessions"))
        .bearer_auth(R1)
        .json(&bed_session_body("fbe", 50))
        .send()
        .await
        .expect("create");
    assert_eq!(resp.status(), 201);
    let id = resp.json::<Value>().await.expect("json")["session_id"]
        .as_str()
        .expect("id")
        .to_string();
    first.stop().await.expect("stop first");

    let storage = open_store(&url).await;
    let row = storage.session(&id).await.expect("read").expect("row");
    assert_eq!(row.owner.as_deref(), Some("r1"));
    assert_eq!(row.llm_question_budget, Some(7));

    let second = TestServer::start(cfg(url.clone())).await;
    let get = |key: &'static str| {
        client
            .get(second.url(&format!("/v1/sessions/{id}")))
            .bearer_auth(key)
            .send()
    };
    let other = get(R2).await.expect("get");
    assert_eq!(other.status(), 403, "another robot, after the restart");
    let mine = get(R1).await.expect("get");
    assert_eq!(mine.status(), 200);
    assert_eq!(mine.json::<Value>().await.expect("json")["owner"], "r1");
    second.stop().await.expect("stop second");
    let _ = std::fs::remove_dir_all(dir);
}

/// A snapshot taken under other navigation parameters (the configuration changed between
/// the runs) is not used: the session is replayed from its first frame instead, and the
/// fallback is counted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_snapshot_from_another_configuration_falls_back_to_a_full_replay() {
    let (url, dir) = sqlite_url("snapshot-fallback");
    let room = Room::simple();
    let client = reqwest::Client::new();
    let body = bed_session_body("sgnav", 200);
    let config = |url: String, goal_min_score: f64| {
        move |c: &mut sgnav::config::Config| {
            c.storage.url = url;
            c.storage.snapshot_every_frames = 3;
            c.navigation.goal_min_score = goal_min_score;
        }
    };
    let defaults = sgnav::config::Config::default().navigation.goal_min_score;
    let first = TestServer::start(config(url.clone(), defaults)).await;
    let id = session_id(&client, &first, &body).await;
    let mut robot = Robot::new([1.0, 1.0], 0.3);
    drive_range(&client, &first, &id, &room, &mut robot, 0, 8).await;
    first.stop().await.expect("stop first");

    let second = TestServer::start(config(url.clone(), defaults * 0.5)).await;
    let info = second.get_json(&format!("/v1/sessions/{id}")).await;
    assert_eq!(info["frames"], 8, "restored: {info}");
    let metrics = second.get_text("/metrics").await;
    assert_eq!(
        common::metric(&metrics, "sgnav_snapshot_fallbacks_total"),
        Some(1.0)
    );
    assert_eq!(
        common::metric(&metrics, "sgnav_restored_from_snapshots_total"),
        Some(0.0)
    );
    assert_eq!(
        common::metric(&metrics, "sgnav_restored_sessions_total"),
        Some(1.0)
    );
    second.stop().await.expect("stop second");
    let _ = std::fs::remove_dir_all(dir);
}

/// Snapshots by time: with a period shorter than any frame, every acknowledged frame is
/// followed by one; with snapshots off by count and by time, none (not even at the end).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn snapshots_are_taken_by_time_as_well_as_by_count() {
    for (name, every_s, expected) in [("snapshot-by-time", 1e-6, 6.0), ("snapshot-off", 0.0, 0.0)] {
        let (url, dir) = sqlite_url(name);
        let room = Room::simple();
        let client = reqwest::Client::new();
        let store_url = url.clone();
        let server = TestServer::start(move |c| {
            c.storage.url = url;
            c.storage.snapshot_every_frames = 0;
            c.storage.snapshot_every_s = every_s;
        })
        .await;
        let id = session_id(&client, &server, &bed_session_body("sgnav", 200)).await;
        let mut robot = Robot::new([1.0, 1.0], 0.3);
        drive_range(&client, &server, &id, &room, &mut robot, 0, 6).await;
        // The snapshot after a frame is written once its reply is sent; the next frame
        // waits for it, the last one is waited for here.
        common::eventually("the snapshots are counted", || {
            let server = &server;
            async move {
                common::metric(
                    &server.get_text("/metrics").await,
                    "sgnav_storage_snapshots_total",
                ) == Some(expected)
            }
        })
        .await;
        server.stop().await.expect("stop");
        let storage = open_store(&store_url).await;
        let latest = storage
            .latest_snapshot(&id)
            .await
            .expect("read")
            .map(|s| s.seq);
        assert_eq!(
            latest,
            (expected > 0.0).then_some(5),
            "{name}: the latest snapshot"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
