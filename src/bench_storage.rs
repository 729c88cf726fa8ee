//! `sgnav bench`, durability: what the store costs a robot, measured side by side in one
//! run. The same paced load (every session sends a frame at a fixed rate, as a robot's
//! camera does) runs against a server with no store, with SQLite, and with PostgreSQL
//! when a URL is given; it prints each one's ack latency (p50, p99), frames per commit and
//! stored bytes per frame. Then the sustained rate with the store on (closed loop), and the
//! time to restore one long session after a restart (replaying every stored frame).

use crate::api;
use crate::bench::{
    BenchArgs, HEIGHT, WIDTH, bench_request, frame_body_tails, summarize, synthetic_frames,
};
use crate::config::Config;
use sgnav_core::geom::Intrinsics;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A server of this process on a free port, stopped by dropping `stop`.
pub(crate) struct Running {
    pub base: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    done: tokio::task::JoinHandle<anyhow::Result<()>>,
}

impl Running {
    async fn start(storage_url: &str, sessions: usize) -> anyhow::Result<Self> {
        Self::with(|cfg| {
            cfg.session.max_sessions = cfg.session.max_sessions.max(sessions + 1);
            cfg.storage.url = storage_url.to_string();
        })
        .await
    }

    /// A server on the bench's defaults (loopback, free port, long idle timeout) as
    /// changed by `tweak`.
    pub async fn with(tweak: impl FnOnce(&mut Config)) -> anyhow::Result<Self> {
        let mut cfg = Config::default();
        cfg.server.listen = "127.0.0.1:0".to_string();
        cfg.session.idle_timeout_s = 600.0;
        tweak(&mut cfg);
        cfg.validate()?;
        let cfg = Arc::new(cfg);
        let (listener, addr) = api::bind(&cfg).await?;
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let done = tokio::spawn(api::serve(cfg, listener, async move {
            let _ = rx.await;
        }));
        Ok(Self {
            base: format!("http://{addr}"),
            stop: Some(tx),
            done,
        })
    }

    /// The server's `/metrics` text.
    async fn metrics(&self, client: &reqwest::Client) -> anyhow::Result<String> {
        Ok(client
            .get(format!("{}/metrics", self.base))
            .send()
            .await?
            .text()
            .await?)
    }

    pub async fn stop(mut self) -> anyhow::Result<()> {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        self.done.await?
    }
}

/// Opens `n` sessions with `request` (the bench's default request when `None`).
pub(crate) async fn create_sessions(
    client: &reqwest::Client,
    base: &str,
    n: usize,
    request: Option<&crate::session::CreateSessionRequest>,
) -> anyhow::Result<Vec<String>> {
    let default = bench_request();
    let request = request.unwrap_or(&default);
    let mut ids = Vec::with_capacity(n);
    for _ in 0..n {
        let v: serde_json::Value = client
            .post(format!("{base}/v1/sessions"))
            .json(request)
            .send()
            .await?
            .error_for_status()?
            .json()
            .await?;
        let id = v
            .get("session_id")
            .and_then(|s| s.as_str())
            .ok_or_else(|| anyhow::anyhow!("no session_id in {v}"))?;
        ids.push(id.to_string());
    }
    Ok(ids)
}

/// Posts frame `seq` (the body of `tails[seq % len]`).
async fn post_frame(
    client: &reqwest::Client,
    url: &str,
    seq: u64,
    tails: &[String],
) -> reqwest::Result<reqwest::Response> {
    let tail = tails
        .get(seq as usize % tails.len().max(1))
        .map(String::as_str)
        .unwrap_or_default();
    client
        .post(url)
        .header("content-type", "application/json")
        .body(format!("{{\"seq\":{seq},{tail}"))
        .send()
        .await
}

/// A counter's value in Prometheus text (`name` without labels).
fn counter(metrics: &str, name: &str) -> f64 {
    metrics
        .lines()
        .find_map(|l| {
            l.strip_prefix(name)
                .and_then(|rest| rest.trim().parse::<f64>().ok())
        })
        .unwrap_or(0.0)
}

struct Paced {
    p50_ms: f64,
    p99_ms: f64,
    frames: u64,
    errors: u64,
    per_commit: f64,
    bytes_per_frame: f64,
}

/// `sessions` robots, each sending one frame every `1 / rate_hz` seconds for `seconds`.
async fn paced(
    storage_url: &str,
    sessions: usize,
    rate_hz: f64,
    seconds: f64,
    tails: Arc<Vec<String>>,
) -> anyhow::Result<Paced> {
    let server = Running::start(storage_url, sessions).await?;
    let client = reqwest::Client::builder()
        .pool_max_idle_per_host(256)
        .build()?;
    let ids = create_sessions(&client, &server.base, sessions, None).await?;
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let mut tasks = Vec::new();
    for (k, id) in ids.into_iter().enumerate() {
        let client = client.clone();
        let url = format!("{}/v1/sessions/{id}/frames", server.base);
        let tails = tails.clone();
        // Spread the sessions over the period, as independent robots are.
        let offset = period.mul_f64(k as f64 / sessions as f64);
        tasks.push(tokio::spawn(async move {
            tokio::time::sleep(offset).await;
            let mut tick = tokio::time::interval(period);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            let (mut lat, mut errors, mut seq) = (Vec::new(), 0u64, 0u64);
            while Instant::now() < deadline {
                tick.tick().await;
                seq += 1;
                let t = Instant::now();
                let res = post_frame(&client, &url, seq, &tails).await;
                match res {
                    Ok(r) if r.status().is_success() => {
                        let _ = r.bytes().await;
                        lat.push(t.elapsed().as_secs_f64() * 1e3);
                    }
                    _ => errors += 1,
                }
            }
            (lat, errors)
        }));
    }
    let (mut all, mut errors) = (Vec::new(), 0u64);
    for t in tasks {
        let (lat, e) = t.await?;
        all.extend(lat);
        errors += e;
    }
    let metrics = server.metrics(&client).await?;
    server.stop().await?;
    let frames = all.len() as u64;
    let s = summarize(all);
    let commits = counter(&metrics, "sgnav_storage_commits_total");
    let stored = counter(&metrics, "sgnav_storage_frames_total");
    let bytes = counter(&metrics, "sgnav_storage_frame_bytes_total");
    Ok(Paced {
        p50_ms: s.median,
        p99_ms: s.p99,
        frames,
        errors,
        per_commit: if commits > 0.0 {
            stored / commits
        } else {
            f64::NAN
        },
        bytes_per_frame: if stored > 0.0 {
            bytes / stored
        } else {
            f64::NAN
        },
    })
}

/// A temporary SQLite URL under the system temp directory, removed on drop.
struct TempDb {
    dir: std::path::PathBuf,
}

impl TempDb {
    fn new(name: &str) -> anyhow::Result<Self> {
        let dir = std::env::temp_dir().join(format!("sgnav-bench-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        Ok(Self { dir })
    }

    fn url(&self) -> String {
        format!("sqlite://{}", self.dir.join("sgnav.db").display())
    }
}

impl Drop for TempDb {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Twenty labelled boxes across the image: seen from 12 headings they become a few
/// hundred distinct objects on the room's walls.
fn many_detections() -> serde_json::Value {
    const LABELS: [&str; 20] = [
        "chair",
        "table",
        "sofa",
        "tv",
        "plant",
        "bed",
        "cabinet",
        "shelf",
        "lamp",
        "desk",
        "toilet",
        "sink",
        "bathtub",
        "refrigerator",
        "oven",
        "microwave",
        "book",
        "clock",
        "vase",
        "mirror",
    ];
    let step = WIDTH / 20;
    serde_json::Value::Array(
        LABELS
            .iter()
            .enumerate()
            .map(|(i, label)| {
                let x0 = i as u32 * step + 2;
                serde_json::json!({"label": label, "score": 0.9, "bbox": [x0, 200, x0 + step - 4, 280]})
            })
            .collect(),
    )
}

pub async fn run(args: &BenchArgs) -> anyhow::Result<()> {
    let k = Intrinsics::from_hfov(WIDTH, HEIGHT, 79f32.to_radians());
    let frames = synthetic_frames(&k)?;
    let one_chair =
        serde_json::json!([{"label": "chair", "score": 0.8, "bbox": [300, 200, 340, 260]}]);
    let tails = Arc::new(frame_body_tails(&frames, |_| one_chair.clone()));
    let (sessions, rate_hz) = (args.load_sessions, 2.0);
    println!(
        "== durability: {sessions} sessions x {rate_hz} Hz for {:.0} s per store, {WIDTH}x{HEIGHT} png16 frames over loopback",
        args.storage_seconds
    );
    let sqlite = TempDb::new("paced")?;
    let mut stores = vec![("none", "none".to_string()), ("sqlite", sqlite.url())];
    if let Some(pg) = &args.storage_postgres_url {
        stores.push(("postgres", pg.clone()));
    }
    let mut baseline: Option<(f64, f64)> = None;
    for (name, url) in &stores {
        let r = paced(url, sessions, rate_hz, args.storage_seconds, tails.clone()).await?;
        let ratio = match baseline {
            Some((p50, p99)) => format!(
                "  (x{:.2} p50, x{:.2} p99 vs none)",
                r.p50_ms / p50,
                r.p99_ms / p99
            ),
            None => String::new(),
        };
        println!(
            "store {name:<9} ack p50 {:>7.2} ms  p99 {:>7.2} ms  frames {:>5}  errors {}  frames/commit {:>5.1}  bytes/frame {:>8.0}{ratio}",
            r.p50_ms, r.p99_ms, r.frames, r.errors, r.per_commit, r.bytes_per_frame
        );
        if baseline.is_none() {
            baseline = Some((r.p50_ms, r.p99_ms));
        }
    }

    // Sustained rate with the store on: every session closed loop, as fast as it is answered.
    let sustained_db = TempDb::new("sustained")?;
    let server = Running::start(&sustained_db.url(), sessions).await?;
    let client = reqwest::Client::builder()
        .pool_max_idle_per_host(256)
        .build()?;
    let ids = create_sessions(&client, &server.base, sessions, None).await?;
    let seconds = (args.storage_seconds / 2.0).max(1.0);
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let started = Instant::now();
    let mut tasks = Vec::new();
    for id in ids {
        let client = client.clone();
        let url = format!("{}/v1/sessions/{id}/frames", server.base);
        let tails = tails.clone();
        tasks.push(tokio::spawn(async move {
            let (mut ok, mut seq) = (0u64, 0u64);
            while Instant::now() < deadline {
                seq += 1;
                let res = post_frame(&client, &url, seq, &tails).await;
                if let Ok(r) = res
                    && r.status().is_success()
                {
                    let _ = r.bytes().await;
                    ok += 1;
                }
            }
            ok
        }));
    }
    let mut ok = 0u64;
    for t in tasks {
        ok += t.await?;
    }
    let elapsed = started.elapsed().as_secs_f64();
    let metrics = server.metrics(&client).await?;
    server.stop().await?;
    let commits = counter(&metrics, "sgnav_storage_commits_total");
    println!(
        "sustained with sqlite: {:.1} frames/s ({sessions} sessions closed loop, {seconds:.0} s), {:.1} frames per commit",
        ok as f64 / elapsed,
        counter(&metrics, "sgnav_storage_frames_total") / commits.max(1.0)
    );

    // Recovery: one long session with a few hundred objects, then a restart; replaying
    // every frame, then from the latest snapshot.
    let many = many_detections();
    let rich = frame_body_tails(&frames, |_| many.clone());
    let n = args.recovery_frames.max(1);
    let every = Config::default().storage.snapshot_every_frames;
    recovery(&client, &rich, n, 0).await?;
    recovery(&client, &rich, n, every).await?;
    Ok(())
}

/// One session of `n` frames (bodies from `rich`), a restart, and the time to the first
/// answer after it, with a snapshot every `snapshot_every` frames (0: none, so every
/// frame is replayed); prints the line and the snapshot sizes.
async fn recovery(
    client: &reqwest::Client,
    rich: &[String],
    n: u64,
    snapshot_every: u64,
) -> anyhow::Result<()> {
    let db = TempDb::new(&format!("recovery-{snapshot_every}"))?;
    let start = |url: String| {
        Running::with(move |cfg| {
            cfg.storage.url = url;
            cfg.storage.snapshot_every_frames = snapshot_every;
            // By count only (0: none, not even the last one at the restart).
            cfg.storage.snapshot_every_s = 0.0;
        })
    };
    let server = start(db.url()).await?;
    let ids = create_sessions(client, &server.base, 1, None).await?;
    let id = ids.first().cloned().unwrap_or_default();
    let url = format!("{}/v1/sessions/{id}/frames", server.base);
    let mut last_body = String::new();
    for seq in 0..n {
        let tail = rich
            .get(seq as usize % rich.len().max(1))
            .cloned()
            .unwrap_or_default();
        last_body = format!("{{\"seq\":{seq},{tail}");
        client
            .post(&url)
            .header("content-type", "application/json")
            .body(last_body.clone())
            .send()
            .await?
            .error_for_status()?;
    }
    let graph: serde_json::Value = client
        .get(format!("{}/v1/sessions/{id}/graph", server.base))
        .send()
        .await?
        .json()
        .await?;
    let objects = graph
        .get("nodes")
        .and_then(|n| n.as_array())
        .map(|nodes| {
            nodes
                .iter()
                .filter(|n| n.get("kind").and_then(|k| k.as_str()) == Some("object"))
                .count()
        })
        .unwrap_or(0);
    // The last snapshot is written after the last frame's reply: wait for it (bounded).
    let expected = n.checked_div(snapshot_every).unwrap_or(0);
    let mut metrics = server.metrics(client).await?;
    for _ in 0..200 {
        if counter(&metrics, "sgnav_storage_snapshots_total") >= expected as f64 {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        metrics = server.metrics(client).await?;
    }
    server.stop().await?;
    let snapshots = counter(&metrics, "sgnav_storage_snapshots_total");
    let snapshot_bytes = counter(&metrics, "sgnav_storage_snapshot_bytes_total");
    let server = start(db.url()).await?;
    let url = format!("{}/v1/sessions/{id}/frames", server.base);
    let t = Instant::now();
    let resp = client
        .post(&url)
        .header("content-type", "application/json")
        .body(last_body)
        .send()
        .await?;
    let restore_ms = t.elapsed().as_secs_f64() * 1e3;
    let status = resp.status();
    let after = server.metrics(client).await?;
    // Then closed, and read back after one more restart: its first graph read waits for
    // the replay of its frames into the history.
    let read_back = if snapshot_every > 0 {
        client
            .delete(format!("{}/v1/sessions/{id}", server.base))
            .send()
            .await?
            .error_for_status()?;
        server.stop().await?;
        let server = start(db.url()).await?;
        let t = Instant::now();
        let read = client
            .get(format!("{}/v1/sessions/{id}/graph", server.base))
            .send()
            .await?
            .error_for_status();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        server.stop().await?;
        read?;
        Some(ms)
    } else {
        server.stop().await?;
        None
    };
    let map_cells = Config::default().map.size_cells;
    let how = if counter(&after, "sgnav_restored_from_snapshots_total") > 0.0 {
        format!(
            "from a snapshot (one every {snapshot_every} frames; {snapshots:.0} taken, {:.0} bytes each on average, compressed)",
            snapshot_bytes / snapshots.max(1.0)
        )
    } else {
        format!(
            "replaying all {n} frames ({:.2} ms per frame)",
            restore_ms / n as f64
        )
    };
    println!(
        "recovery: {n} frames, {objects} objects, {map_cells}x{map_cells} map: first answer after restart {restore_ms:.0} ms, {how}, status {status}"
    );
    if let Some(ms) = read_back {
        println!(
            "recovery: the same session closed, after another restart its first graph read took {ms:.0} ms (read back into the history)"
        );
    }
    Ok(())
}
