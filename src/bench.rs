//! `sgnav bench`: prints per-stage frame times (median, p95), the memory of one session,
//! planner time on a large explored map, throughput and latency of a loopback load run
//! against a real server, and the isolation run ([`crate::bench_isolation`]). Numbers, not assertions: tests never time anything.

use crate::api;
use crate::config::Config;
use crate::session::spec::{CameraRequest, CreateSessionRequest, OptionsRequest, SessionSpec};
use base64::Engine;
use sgnav_core::geom::{Intrinsics, Pose};
use sgnav_core::mapping::bench_support;
use sgnav_core::navigation::Navigator;
use sgnav_core::perception::{
    self, ImageData, Limits, RawDetection, RawFrame, RawImage, encode_rle,
};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Reads the live heap in bytes; only the `sgnav-bench` binary has one (its counting
/// allocator), so the service binary never carries the bookkeeping.
pub type HeapProbe = fn() -> isize;

#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Iterations of each in-process stage measurement.
    #[arg(long, default_value_t = 200)]
    pub frames: usize,
    /// Concurrent sessions in the load run.
    #[arg(long, default_value_t = 50)]
    pub load_sessions: usize,
    /// Duration of the load run.
    #[arg(long, default_value_t = 10.0)]
    pub load_seconds: f64,
    /// Skip the loopback load run.
    #[arg(long)]
    pub skip_load: bool,
    /// Skip the durability run (ack latency with the store on and off, bytes per frame,
    /// recovery time).
    #[arg(long)]
    pub skip_storage: bool,
    /// Seconds of paced load per store in the durability run.
    #[arg(long, default_value_t = 10.0)]
    pub storage_seconds: f64,
    /// Also measure PostgreSQL at this URL in the durability run.
    #[arg(long)]
    pub storage_postgres_url: Option<String>,
    /// Frames in the session the recovery measurement restores.
    #[arg(long, default_value_t = 400)]
    pub recovery_frames: u64,
    #[arg(long, default_value_t = 5.0)]
    pub overload_seconds: f64,
    /// Side of the explored square for the large-map planning measurement.
    #[arg(long, default_value_t = 20.0)]
    pub explored_side_m: f32,
    /// With --llm-url: measure batched versus per-pair edge prompts and LLM requests per
    /// episode against that endpoint, instead of the in-process stages and load runs.
    #[command(flatten)]
    pub llm: sgnav_sim::runner::LlmEndpointArgs,
    /// Object pairs per batched edge prompt.
    #[arg(long, default_value_t = 16)]
    pub llm_batch_pairs: usize,
    /// Single-pair prompts sent per (m, n) cell before extrapolating.
    #[arg(long, default_value_t = 12)]
    pub llm_pair_sample: usize,
    /// Simulator suite for the requests-per-episode measurement (`none` to skip).
    #[arg(long, default_value = "smoke")]
    pub llm_episodes: String,
    #[arg(long, default_value_t = 150)]
    pub llm_max_steps: u32,
    /// With --llm-url: skip the batched-versus-per-pair edge table.
    #[arg(long)]
    pub llm_skip_relations: bool,
    #[command(flatten)]
    pub isolation: crate::bench_isolation::IsolationArgs,
    #[command(flatten)]
    pub capacity: crate::bench_capacity::CapacityArgs,
    #[command(flatten)]
    pub gpu: crate::bench_gpu_host::GpuHostArgs,
    #[command(flatten)]
    pub skfmm: crate::bench_skfmm::SkfmmArgs,
    #[command(flatten)]
    pub episode: crate::bench_episode::EpisodeSpeedArgs,
}

/// `sgnav sim`'s arguments parsed from an argument list, for the benches that play
/// simulator episodes with the suite's defaults and a few flags of their own.
#[derive(clap::Parser)]
pub(crate) struct SimCli {
    #[command(flatten)]
    pub sim: sgnav_sim::runner::SimArgs,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Summary {
    pub median: f64,
    pub p95: f64,
    pub p99: f64,
    pub n: usize,
}

pub(crate) fn summarize(mut v: Vec<f64>) -> Summary {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| -> f64 {
        if v.is_empty() {
            return f64::NAN;
        }
        let i = ((v.len() as f64 - 1.0) * q).round() as usize;
        v.get(i).copied().unwrap_or(f64::NAN)
    };
    Summary {
        median: at(0.5),
        p95: at(0.95),
        p99: at(0.99),
        n: v.len(),
    }
}

pub(crate) fn row(name: &str, s: Summary) {
    println!(
        "{name:<44} median {:>8.3} ms   p95 {:>8.3} ms   (n={})",
        s.median, s.p95, s.n
    );
}

pub(crate) const WIDTH: u32 = 640;
pub(crate) const HEIGHT: u32 = 480;
const TURN_RAD: f32 = std::f32::consts::PI / 6.0;

/// Ten detections spread over the image, a mix of masks and boxes, one of them the goal.
fn detections(w: u32, h: u32) -> Vec<RawDetection> {
    let labels = [
        "chair", "table", "sofa", "tv", "plant", "bed", "cabinet", "shelf", "lamp", "chair",
    ];
    labels
        .iter()
        .enumerate()
        .map(|(i, label)| {
            let x0 = (i as u32 * w / 12).min(w - 40);
            let y0 = (h / 3 + (i as u32 % 3) * 20).min(h - 60);
            let (x1, y1) = (x0 + 40, y0 + 60);
            let mut mask = vec![false; (w * h) as usize];
            for v in y0..y1 {
                for u in x0..x1 {
                    mask[(v * w + u) as usize] = true;
                }
            }
            RawDetection {
                label: (*label).to_string(),
                score: 0.5 + 0.04 * i as f64,
                bbox: Some([f64::from(x0), f64::from(y0), f64::from(x1), f64::from(y1)]),
                mask: if i % 2 == 0 {
                    Some(encode_rle(&mask, h, w))
                } else {
                    None
                },
            }
        })
        .collect()
}

/// [`detections`] as the HTTP frame body's `detections` array.
pub(crate) fn detection_json(w: u32, h: u32) -> serde_json::Value {
    let all: Vec<serde_json::Value> = detections(w, h)
        .into_iter()
        .map(|d| {
            let mut v = serde_json::json!({"label": d.label, "score": d.score, "bbox": d.bbox});
            if let (Some(m), Some(obj)) = (d.mask, v.as_object_mut()) {
                obj.insert(
                    "mask".to_string(),
                    serde_json::json!({"size": m.size, "counts": m.counts}),
                );
            }
            v
        })
        .collect();
    serde_json::Value::Array(all)
}

pub(crate) struct SyntheticFrame {
    pose: Pose,
    png_b64: String,
}

pub(crate) fn synthetic_frames(k: &Intrinsics) -> anyhow::Result<Vec<SyntheticFrame>> {
    (0..12)
        .map(|i| {
            let pose = Pose::horizontal(
                [-1.0, -0.4, bench_support::CAMERA_HEIGHT_M],
                0.2 + TURN_RAD * i as f32,
            );
            let depth = bench_support::room_depth(
                k,
                &pose,
                bench_support::ROOM_HALF_SIDE_M,
                bench_support::ROOM_WALL_HEIGHT_M,
            );
            let png = sgnav_codec::encode_png16_mm(&depth, k.width, k.height)?;
            Ok(SyntheticFrame {
                pose,
                png_b64: base64::engine::general_purpose::STANDARD.encode(png),
            })
        })
        .collect()
}

fn raw(seq: u64, f: &SyntheticFrame, dets: &[RawDetection]) -> RawFrame {
    let p = f.pose.position();
    let q = f.pose.orientation_xyzw();
    RawFrame {
        seq,
        timestamp_s: seq as f64 * 0.1,
        position: [f64::from(p.x), f64::from(p.y), f64::from(p.z)],
        orientation_xyzw: q.map(f64::from),
        depth: RawImage {
            encoding: "png16_mm".to_string(),
            data: ImageData::Base64(f.png_b64.clone()),
        },
        rgb: None,
        detections: dets.to_vec(),
    }
}

/// The synthetic frames as gRPC `Frame` messages with [`detections`] (seq 0: the sender
/// sets it).
pub(crate) fn pb_frames(frames: &[SyntheticFrame]) -> anyhow::Result<Vec<sgnav_client::pb::Frame>> {
    let dets = detections(WIDTH, HEIGHT);
    frames
        .iter()
        .map(|f| crate::contract::raw_frame_to_pb(&raw(0, f, &dets)).map_err(anyhow::Error::from))
        .collect()
}

pub(crate) fn bench_request() -> CreateSessionRequest {
    CreateSessionRequest {
        goal: "chair".to_string(),
        camera: CameraRequest {
            width: WIDTH,
            height: HEIGHT,
            hfov_deg: Some(79.0),
            ..Default::default()
        },
        agent: None,
        options: Some(OptionsRequest {
            policy: Some("fbe".to_string()),
            ..Default::default()
        }),
    }
}

fn stage_bench(args: &BenchArgs, heap: Option<HeapProbe>) -> anyhow::Result<()> {
    let cfg = Config::default();
    let spec = SessionSpec::resolve(&bench_request(), &cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
    let k = spec.intrinsics();
    let frames = synthetic_frames(&k)?;
    let dets = detections(WIDTH, HEIGHT);
    let limits = Limits::default();
    println!(
        "== per-frame stages: {WIDTH}x{HEIGHT} png16_mm depth, {} detections",
        dets.len()
    );

    let mut decode_ms = Vec::with_capacity(args.frames);
    let mut decoded = Vec::with_capacity(frames.len());
    for i in 0..args.frames {
        let f = &frames[i % frames.len()];
        let r = raw(i as u64, f, &dets);
        let t = Instant::now();
        let frame =
            perception::decode_frame(&r, &k, &limits).map_err(|e| anyhow::anyhow!("{e}"))?;
        decode_ms.push(t.elapsed().as_secs_f64() * 1e3);
        if decoded.len() < frames.len() {
            decoded.push(frame);
        }
    }
    row(
        "decode (base64 + png16 + 10 detections)",
        summarize(decode_ms),
    );

    let mut params = spec.nav_params(&cfg);
    params.look_around = false;
    let live_bytes = || heap.map_or(0, |probe| probe());
    let before = live_bytes();
    let reasoner: Arc<dyn sgnav_core::reasoning::Reasoner> =
        Arc::new(sgnav_core::reasoning::EmbeddedReasoner::builtin()?);
    let mut nav = Navigator::new(params.clone(), reasoner).map_err(anyhow::Error::msg)?;
    let mut map_ms = Vec::new();
    let mut plan_ms = Vec::new();
    for i in 0..args.frames {
        let Some(f) = decoded.get(i % decoded.len()) else {
            break;
        };
        let mut f = f.clone();
        f.seq = i as u64;
        let d = nav.step(&f);
        map_ms.push(d.timings_ms.map);
        plan_ms.push(d.timings_ms.plan);
    }
    let session_bytes = live_bytes() - before;
    row(
        "map update (integrate depth + goal lifting)",
        summarize(map_ms),
    );
    row(
        "plan (frontiers + FMM + path, 4x4 m room)",
        summarize(plan_ms),
    );

    crate::bench_plan::run(args.frames.min(100), args.explored_side_m)?;
    crate::bench_graph::graph_bench(args)?;
    crate::bench_geometry::run(args.frames)?;
    if heap.is_none() {
        println!(
            "session memory: not measured here (the service binary has no counting allocator); run `cargo run --release --bin sgnav-bench`"
        );
    } else {
        println!(
            "session memory after {} frames: {:.2} MiB live heap (target <= 8 MiB)",
            args.frames,
            session_bytes as f64 / (1024.0 * 1024.0)
        );
    }
    drop(nav);
    Ok(())
}

#[derive(Default)]
struct LoadStats {
    latencies_ms: Vec<f64>,
    ok: u64,
    busy: u64,
    busy_without_retry_after: u64,
    conflicts: u64,
    other: u64,
}

/// Each frame's JSON body after its `{"seq":N,` (a `seq` is prepended per request), with
/// `detections(i)` as the detections of frame `i`.
pub(crate) fn frame_body_tails(
    frames: &[SyntheticFrame],
    detections: impl Fn(usize) -> serde_json::Value,
) -> Vec<String> {
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let p = f.pose.position();
            let q = f.pose.orientation_xyzw();
            format!(
                "\"timestamp_s\":0.0,\"pose\":{{\"position\":[{},{},{}],\"orientation\":[{},{},{},{}]}},\"depth\":{{\"encoding\":\"png16_mm\",\"data\":\"{}\"}},\"detections\":{}}}",
                p.x, p.y, p.z, q[0], q[1], q[2], q[3], f.png_b64, detections(i)
            )
        })
        .collect()
}

async fn load_bench(args: &BenchArgs) -> anyhow::Result<()> {
    let mut cfg = Config::default();
    cfg.server.listen = "127.0.0.1:0".to_string();
    // The stage and overload figures are the navigator's: durability is measured on its
    // own, side by side, in the storage run.
    cfg.storage.url = "none".to_string();
    cfg.session.idle_timeout_s = 600.0;
    let cfg = Arc::new(cfg);
    let (listener, addr) = api::bind(&cfg).await?;
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(api::serve(cfg.clone(), listener, async move {
        let _ = stop_rx.await;
    }));
    let base = format!("http://{addr}");
    let client = reqwest::Client::builder()
        .pool_max_idle_per_host(256)
        .build()?;
    let k = Intrinsics::from_hfov(WIDTH, HEIGHT, 79f32.to_radians());
    let frames = Arc::new(synthetic_frames(&k)?);
    let one_chair =
        serde_json::json!([{"label": "chair", "score": 0.8, "bbox": [300, 200, 340, 260]}]);
    let body_tail: Arc<Vec<String>> = Arc::new(frame_body_tails(&frames, |_| one_chair.clone()));
    let mut ids = Vec::new();
    for _ in 0..args.load_sessions {
        let resp = client
            .post(format!("{base}/v1/sessions"))
            .json(&bench_request())
            .send()
            .await?;
        let v: serde_json::Value = resp.json().await?;
        let id = v
            .get("session_id")
            .and_then(|s| s.as_str())
            .ok_or_else(|| anyhow::anyhow!("no session_id in {v}"))?;
        ids.push(id.to_string());
    }
    println!(
        "== load: {} sessions, closed loop (one frame in flight per session), {:.0} s, {WIDTH}x{HEIGHT} png16 frames over loopback",
        ids.len(),
        args.load_seconds
    );
    let deadline = Instant::now() + Duration::from_secs_f64(args.load_seconds);
    let started = Instant::now();
    let mut tasks = Vec::new();
    for id in ids.clone() {
        let client = client.clone();
        let base = base.clone();
        let tails = body_tail.clone();
        tasks.push(tokio::spawn(async move {
            let mut st = LoadStats::default();
            let mut seq = 0u64;
            while Instant::now() < deadline {
                seq += 1;
                let tail = &tails[(seq as usize) % tails.len()];
                let body = format!("{{\"seq\":{seq},{tail}");
                let t = Instant::now();
                let res = client
                    .post(format!("{base}/v1/sessions/{id}/frames"))
                    .header("content-type", "application/json")
                    .body(body)
                    .send()
                    .await;
                match res {
                    Ok(r) if r.status().is_success() => {
                        let _ = r.bytes().await;
                        st.ok += 1;
                        st.latencies_ms.push(t.elapsed().as_secs_f64() * 1e3);
                    }
                    Ok(r) if r.status().as_u16() == 429 => st.busy += 1,
                    _ => st.other += 1,
                }
            }
            st
        }));
    }
    let mut total = LoadStats::default();
    for t in tasks {
        let st = t.await?;
        total.ok += st.ok;
        total.busy += st.busy;
        total.other += st.other;
        total.latencies_ms.extend(st.latencies_ms);
    }
    let elapsed = started.elapsed().as_secs_f64();
    let s = summarize(std::mem::take(&mut total.latencies_ms));
    println!(
        "sustained {:.1} frames/s; latency p50 {:.1} ms, p99 {:.1} ms; ok {}, 429 {}, other errors {}",
        total.ok as f64 / elapsed,
        s.median,
        s.p99,
        total.ok,
        total.busy,
        total.other
    );

    // Above capacity: every session pipelines `mailbox + 4` frames at a time over its own
    // HTTP/2 connection (in order, without waiting for answers), as a robot streaming
    // faster than the service can answer would. Frames past the mailbox must get 429.
    let capacity = cfg.session.mailbox_capacity;
    let depth = capacity + 4;
    println!(
        "== overload: {} sessions, each pipelining {depth} frames at a time (mailbox {capacity}), {:.0} s",
        ids.len(),
        args.overload_seconds
    );
    let overload_deadline = Instant::now() + Duration::from_secs_f64(args.overload_seconds);
    let overload_started = Instant::now();
    let mut streams = Vec::new();
    for id in ids.clone() {
        let base = base.clone();
        let tails = body_tail.clone();
        let h2 = reqwest::Client::builder().http2_prior_knowledge().build()?;
        streams.push(tokio::spawn(async move {
            use futures::StreamExt;
            let mut st = LoadStats::default();
            let mut inflight = futures::stream::FuturesOrdered::new();
            let mut seq = 2_000_000u64;
            loop {
                while inflight.len() < depth && Instant::now() < overload_deadline {
                    seq += 1;
                    let tail = &tails[(seq as usize) % tails.len()];
                    let body = format!("{{\"seq\":{seq},{tail}");
                    let req = h2
                        .post(format!("{base}/v1/sessions/{id}/frames"))
                        .header("content-type", "application/json")
                        .body(body);
                    inflight.push_back(async move {
                        let t = Instant::now();
                        match req.send().await {
                            Ok(r) => {
                                let status = r.status().as_u16();
                                let retry_after = r.headers().get("retry-after").is_some();
                                let _ = r.bytes().await;
                                (status, retry_after, t.elapsed().as_secs_f64() * 1e3)
                            }
                            Err(_) => (0, false, 0.0),
                        }
                    });
                    // Keep the sending order on the wire.
                    tokio::task::yield_now().await;
                }
                let Some((status, retry_after, ms)) = inflight.next().await else {
                    break;
                };
                match status {
                    200 => {
                        st.ok += 1;
                        st.latencies_ms.push(ms);
                    }
                    429 => {
                        st.busy += 1;
                        st.busy_without_retry_after += u64::from(!retry_after);
                    }
                    409 => st.conflicts += 1,
                    _ => st.other += 1,
                }
            }
            st
        }));
    }
    let mut over = LoadStats::default();
    for t in streams {
        let st = t.await?;
        over.ok += st.ok;
        over.busy += st.busy;
        over.busy_without_retry_after += st.busy_without_retry_after;
        over.conflicts += st.conflicts;
        over.other += st.other;
        over.latencies_ms.extend(st.latencies_ms);
    }
    let elapsed = overload_started.elapsed().as_secs_f64();
    let s = summarize(std::mem::take(&mut over.latencies_ms));
    println!(
        "served {:.1} frames/s (p50 {:.1} ms, p99 {:.1} ms); ok {}, 429 {} ({} without Retry-After), 409 reordered {}, other errors {}",
        over.ok as f64 / elapsed,
        s.median,
        s.p99,
        over.ok,
        over.busy,
        over.busy_without_retry_after,
        over.conflicts,
        over.other
    );
    let _ = stop_tx.send(());
    server.await??;
    Ok(())
}

/// Runs the bench; `heap` reads the live heap when the binary counts allocations.
pub async fn run(args: BenchArgs, heap: Option<HeapProbe>) -> anyhow::Result<()> {
    if cfg!(debug_assertions) {
        println!(
            "note: debug build; use `cargo run --release -- bench` for representative numbers"
        );
    }
    if let Some(url) = &args.llm.llm_url {
        let ep = crate::sim_launch::llm_endpoint(url, &args.llm.llm_model, &args.llm.llm_dialect)?;
        return crate::bench_llm::run(crate::bench_llm::LlmBenchArgs {
            url: url.clone(),
            model: args.llm.llm_model.clone(),
            dialect: ep.dialect,
            batch_pairs: args.llm_batch_pairs,
            pair_sample: args.llm_pair_sample,
            episodes_suite: (args.llm_episodes != "none").then(|| args.llm_episodes.clone()),
            max_steps: args.llm_max_steps,
            skip_relations: args.llm_skip_relations,
        })
        .await;
    }
    if args.episode.episode_speed > 0 {
        return crate::bench_episode::run(&args.episode).await;
    }
    if args.skfmm.compare_skfmm {
        let a = args.clone();
        return tokio::task::spawn_blocking(move || {
            crate::bench_skfmm::run(&a.skfmm, a.explored_side_m)
        })
        .await?;
    }
    if !args.gpu.gpu_host.is_empty() {
        return crate::bench_gpu_host::run(&args.gpu).await;
    }
    if !args.capacity.sessions.is_empty() {
        return crate::bench_capacity::run(&args.capacity).await;
    }
    if args.isolation.isolation_only {
        return crate::bench_isolation::run(&args.isolation).await;
    }
    let a = args.clone();
    tokio::task::spawn_blocking(move || stage_bench(&a, heap)).await??;
    if !args.skip_load {
        load_bench(&args).await?;
    }
    if !args.skip_storage {
        crate::bench_storage::run(&args).await?;
    }
    if !args.isolation.skip_isolation {
        crate::bench_isolation::run(&args.isolation).await?;
    }
    Ok(())
}
