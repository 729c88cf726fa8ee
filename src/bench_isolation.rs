//! `sgnav bench`'s isolation run: whether one flooding robot slows the others. Well-behaved
//! sessions send 640×480 frames at a fixed rate, first alone, then while one more session
//! floods at the highest rate the service takes (its mailbox kept full over HTTP/2); a
//! probe asks `/healthz` throughout. It prints the well-behaved sessions' latency in both
//! phases, their p99 ratio, what the flood got, and the health probe's worst answers.
//! Server and clients share this process (and machine), so the clients' own work is part
//! of the load.

use crate::bench::{
    HEIGHT, Summary, WIDTH, bench_request, frame_body_tails, summarize, synthetic_frames,
};
use crate::bench_storage::{Running, create_sessions};
use crate::config::Config;
use futures::StreamExt;
use sgnav_core::geom::Intrinsics;
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, clap::Args)]
pub struct IsolationArgs {
    /// Skip the isolation run (well-behaved sessions, then the same with one flooding).
    #[arg(long)]
    pub skip_isolation: bool,
    /// Run only the isolation measurement.
    #[arg(long)]
    pub isolation_only: bool,
    /// Well-behaved sessions in the isolation run.
    #[arg(long, default_value_t = 20)]
    pub isolation_sessions: usize,
    /// Frames per second each well-behaved session sends.
    #[arg(long, default_value_t = 2.0)]
    pub isolation_hz: f64,
    /// Seconds of each phase (alone, then under flood).
    #[arg(long, default_value_t = 15.0)]
    pub isolation_seconds: f64,
    /// The server's `compute.threads` in the isolation run (0: its default).
    #[arg(long, default_value_t = 0)]
    pub isolation_compute_threads: usize,
    /// Also run the whole measurement with `compute.background = false` (the heavy-session
    /// lane off), after the run with it on, for a side-by-side ratio.
    #[arg(long)]
    pub isolation_compare_lane: bool,
}

/// Which phase a sample belongs to.
const WARMUP: u8 = 0;
const ALONE: u8 = 1;
const FLOOD: u8 = 2;
const DONE: u8 = 3;

#[derive(Default)]
struct Samples {
    alone_ms: Vec<f64>,
    flood_ms: Vec<f64>,
    errors: u64,
}

impl Samples {
    fn push(&mut self, phase: u8, ms: f64) {
        match phase {
            ALONE => self.alone_ms.push(ms),
            FLOOD => self.flood_ms.push(ms),
            _ => {}
        }
    }

    fn merge(&mut self, other: Samples) {
        self.alone_ms.extend(other.alone_ms);
        self.flood_ms.extend(other.flood_ms);
        self.errors += other.errors;
    }
}

#[derive(Default)]
struct FloodStats {
    ok: u64,
    busy: u64,
    /// 409: a frame that arrived after a later one (HTTP/2 streams race) and was refused.
    reordered: u64,
    other: u64,
}

fn worst(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NAN, f64::max)
}

fn line(name: &str, s: Summary, max_ms: f64) {
    println!(
        "{name:<34} p50 {:>7.1} ms   p99 {:>7.1} ms   max {:>7.1} ms   (n={})",
        s.median, s.p99, max_ms, s.n
    );
}

pub async fn run(args: &IsolationArgs) -> anyhow::Result<()> {
    let with_lane = run_once(args, true).await?;
    if args.isolation_compare_lane {
        let without = run_once(args, false).await?;
        println!(
            "heavy-session lane on / off: p99 ratio {with_lane:.2} / {without:.2} (target <= 2)"
        );
    }
    Ok(())
}

/// One measurement with `compute.background = lane`; returns the p99 ratio.
async fn run_once(args: &IsolationArgs, lane: bool) -> anyhow::Result<f64> {
    let defaults = Config::default();
    let server = Running::with(|cfg| {
        // The navigator's isolation, not the store's (measured on its own in the storage
        // run).
        cfg.storage.url = "none".to_string();
        cfg.compute.threads = args.isolation_compute_threads;
        cfg.compute.background = lane;
    })
    .await?;
    let base = server.base.clone();
    let client = reqwest::Client::builder()
        .pool_max_idle_per_host(256)
        .build()?;
    let k = Intrinsics::from_hfov(WIDTH, HEIGHT, 79f32.to_radians());
    let frames = synthetic_frames(&k)?;
    let detections = serde_json::to_value(crate::bench::detection_json(WIDTH, HEIGHT))?;
    let tails = Arc::new(frame_body_tails(&frames, |_| detections.clone()));
    let mut request = bench_request();
    if let Some(options) = request.options.as_mut() {
        options.policy = Some("sgnav".to_string());
    }
    let mut ids =
        create_sessions(&client, &base, args.isolation_sessions + 1, Some(&request)).await?;
    let flood_id = ids
        .pop()
        .ok_or_else(|| anyhow::anyhow!("no flood session"))?;
    let threads = match args.isolation_compute_threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    let depth = defaults.session.mailbox_capacity + 1;
    println!(
        "== isolation: {} sessions at {} Hz ({WIDTH}x{HEIGHT} png16, 10 detections, policy sgnav), {:.0} s alone, then {:.0} s with one more session flooding ({depth} frames in flight over HTTP/2); {threads} compute threads, heavy-session lane {}; /healthz probed every 20 ms",
        ids.len(),
        args.isolation_hz,
        args.isolation_seconds,
        args.isolation_seconds,
        if lane { "on" } else { "off" }
    );
    let phase = Arc::new(AtomicU8::new(WARMUP));
    let period = Duration::from_secs_f64(1.0 / args.isolation_hz);
    let started = tokio::time::Instant::now();
    let mut robots = Vec::new();
    for (i, id) in ids.iter().enumerate() {
        let (client, base, tails, phase, id) = (
            client.clone(),
            base.clone(),
            tails.clone(),
            phase.clone(),
            id.clone(),
        );
        // Spread the sessions over the period, so they do not all send at once.
        let offset = period.mul_f64(i as f64 / ids.len() as f64);
        robots.push(tokio::spawn(async move {
            let mut samples = Samples::default();
            let mut next = started + offset;
            let mut seq = 0u64;
            while phase.load(Ordering::Relaxed) != DONE {
                tokio::time::sleep_until(next).await;
                next += period;
                seq += 1;
                let tail = &tails[(seq as usize) % tails.len()];
                let sent_in = phase.load(Ordering::Relaxed);
                let t = Instant::now();
                let res = client
                    .post(format!("{base}/v1/sessions/{id}/frames"))
                    .header("content-type", "application/json")
                    .body(format!("{{\"seq\":{seq},{tail}"))
                    .send()
                    .await;
                match res {
                    Ok(r) if r.status().is_success() => {
                        let _ = r.bytes().await;
                        samples.push(sent_in, t.elapsed().as_secs_f64() * 1e3);
                    }
                    _ => samples.errors += 1,
                }
            }
            samples
        }));
    }
    let probe = {
        let (client, base, phase) = (client.clone(), base.clone(), phase.clone());
        tokio::spawn(async move {
            let mut samples = Samples::default();
            let mut tick = tokio::time::interval(Duration::from_millis(20));
            while phase.load(Ordering::Relaxed) != DONE {
                tick.tick().await;
                let sent_in = phase.load(Ordering::Relaxed);
                let t = Instant::now();
                match client.get(format!("{base}/healthz")).send().await {
                    Ok(r) if r.status().is_success() => {
                        let _ = r.bytes().await;
                        samples.push(sent_in, t.elapsed().as_secs_f64() * 1e3);
                    }
                    _ => samples.errors += 1,
                }
            }
            samples
        })
    };
    // A warm-up period lets every session's first frames (look-around, first map) pass.
    tokio::time::sleep(period * 4).await;
    phase.store(ALONE, Ordering::Relaxed);
    tokio::time::sleep(Duration::from_secs_f64(args.isolation_seconds)).await;
    phase.store(FLOOD, Ordering::Relaxed);
    let flood_until = Instant::now() + Duration::from_secs_f64(args.isolation_seconds);
    let flood = tokio::spawn(flood(
        base.clone(),
        flood_id,
        tails.clone(),
        depth,
        flood_until,
    ));
    let flood_started = Instant::now();
    let flood_stats = flood.await??;
    let flood_s = flood_started.elapsed().as_secs_f64();
    phase.store(DONE, Ordering::Relaxed);
    let mut robot = Samples::default();
    for r in robots {
        robot.merge(r.await?);
    }
    let health = probe.await?;
    let alone = summarize(robot.alone_ms.clone());
    let flooded = summarize(robot.flood_ms.clone());
    line("well-behaved, alone", alone, worst(&robot.alone_ms));
    line("well-behaved, under flood", flooded, worst(&robot.flood_ms));
    let ratio = flooded.p99 / alone.p99;
    println!(
        "p99 under flood / p99 alone: {ratio:.2} (target <= 2); well-behaved errors {}",
        robot.errors
    );
    println!(
        "flood: {:.1} frames/s answered; ok {}, 429 {}, 409 reordered {}, other {}",
        flood_stats.ok as f64 / flood_s,
        flood_stats.ok,
        flood_stats.busy,
        flood_stats.reordered,
        flood_stats.other
    );
    line(
        "/healthz, alone",
        summarize(health.alone_ms.clone()),
        worst(&health.alone_ms),
    );
    line(
        "/healthz, under flood",
        summarize(health.flood_ms.clone()),
        worst(&health.flood_ms),
    );
    println!(
        "/healthz worst {:.1} ms (target <= 50); probe errors {}",
        worst(&health.alone_ms).max(worst(&health.flood_ms)),
        health.errors
    );
    server.stop().await?;
    Ok(ratio)
}

/// One session sending as fast as it is answered: `depth` frames in flight, in order, on
/// one HTTP/2 connection, until `until`.
async fn flood(
    base: String,
    id: String,
    tails: Arc<Vec<String>>,
    depth: usize,
    until: Instant,
) -> anyhow::Result<FloodStats> {
    let h2 = reqwest::Client::builder().http2_prior_knowledge().build()?;
    let mut st = FloodStats::default();
    let mut inflight = futures::stream::FuturesOrdered::new();
    let mut seq = 0u64;
    loop {
        while inflight.len() < depth && Instant::now() < until {
            seq += 1;
            let tail = &tails[(seq as usize) % tails.len()];
            let req = h2
                .post(format!("{base}/v1/sessions/{id}/frames"))
                .header("content-type", "application/json")
                .body(format!("{{\"seq\":{seq},{tail}"));
            inflight.push_back(async move {
                match req.send().await {
                    Ok(r) => {
                        let status = r.status().as_u16();
                        let _ = r.bytes().await;
                        status
                    }
                    Err(_) => 0,
                }
            });
            // Keep the sending order on the wire.
            tokio::task::yield_now().await;
        }
        let Some(status) = inflight.next().await else {
            break;
        };
        match status {
            200 => st.ok += 1,
            429 => st.busy += 1,
            409 => st.reordered += 1,
            _ => st.other += 1,
        }
    }
    Ok(st)
}
