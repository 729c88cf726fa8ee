//! `sgnav bench --episode-speed N`: how fast the simulator plays ObjectNav episodes through
//! the service with the embedded reasoner, at 160x120 and at 640x480 (issue 15: at most 2 s
//! per 500-step episode at 160x120).
//!
//! The first N episodes of the standard suite (seed 0, one per house in turn, policy sgnav,
//! 500-step budget) run one at a time against an in-process server over loopback HTTP, so
//! the wall time of an episode is its latency, not a share of a batch. Episodes that stop
//! early are shorter than 500 steps, so the time per 500 steps is read off the time per
//! step. Then the same episodes run two at a time (this machine's cores) for the rate a
//! suite run gets.

use crate::bench::summarize;
use sgnav_sim::client::{NavClient, Transport};
use sgnav_sim::metrics::EpisodeResult;
use sgnav_sim::play::{EpisodeSettings, run_episode};
use std::sync::Arc;
use std::time::Instant;
use tokio::task::JoinSet;

/// The target at 160x120.
const TARGET_S_PER_500_STEPS: f64 = 2.0;
/// The step budget the target is stated for (the suite's default).
const STEPS: u32 = 500;
/// Episodes at once in the throughput pass.
const PARALLEL: usize = 2;

#[derive(Debug, Clone, clap::Args)]
pub struct EpisodeSpeedArgs {
    /// Run only the episode-speed measurement, with this many standard-suite episodes per
    /// resolution (0: off).
    #[arg(long, default_value_t = 0)]
    pub episode_speed: usize,
}

/// What one pass measured.
struct Pass {
    episodes: usize,
    wall_s: f64,
    episode_s: Vec<f64>,
    steps: u64,
    service_ms: f64,
    successes: usize,
    errors: u32,
}

pub async fn run(args: &EpisodeSpeedArgs) -> anyhow::Result<()> {
    use clap::Parser;
    let n = args.episode_speed;
    println!(
        "episode speed: {n} standard-suite episodes (seed 0), policy sgnav, embedded reasoner, \
         {STEPS}-step budget, in-process server over loopback HTTP; one at a time, then {PARALLEL} at a time"
    );
    println!(
        "| resolution | episodes | steps per episode | wall s per episode median / p95 | ms per step | of which service | s per 500 steps | episodes/min, 1 at a time | episodes/min, {PARALLEL} at a time | successes | errors |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (w, h) in [(160u32, 120u32), (640, 480)] {
        let (ws, hs) = (w.to_string(), h.to_string());
        let steps = STEPS.to_string();
        let cli = crate::bench::SimCli::try_parse_from([
            "sim",
            "--suite",
            "standard",
            "--seed",
            "0",
            "--width",
            &ws,
            "--height",
            &hs,
            "--max-steps",
            &steps,
            "--reasoner",
            "embedded",
        ])?;
        let (suites, _) = sgnav_sim::runner::prepare_suite(&cli.sim, 0).await?;
        let picked = crate::bench_gpu_host::pick_episodes(&suites, n);
        let settings = Arc::new(sgnav_sim::runner::bench_settings(&cli.sim, None)?);
        let one = pass(&picked, &settings, 1).await?;
        let two = pass(&picked, &settings, PARALLEL).await?;
        let ms_per_step = 1e3 * one.episode_s.iter().sum::<f64>() / one.steps.max(1) as f64;
        let per_500_s = ms_per_step * f64::from(STEPS) / 1e3;
        let e = summarize(one.episode_s.clone());
        println!(
            "| {w}x{h} | {} | {:.0} | {:.2} / {:.2} | {ms_per_step:.2} | {:.2} | {per_500_s:.2} | {:.1} | {:.1} | {} | {} |",
            one.episodes,
            one.steps as f64 / one.episodes.max(1) as f64,
            e.median,
            e.p95,
            one.service_ms / one.steps.max(1) as f64,
            60.0 * one.episodes as f64 / one.wall_s.max(f64::MIN_POSITIVE),
            60.0 * two.episodes as f64 / two.wall_s.max(f64::MIN_POSITIVE),
            one.successes,
            one.errors + two.errors,
        );
        if w == 160 {
            let verdict = if per_500_s <= TARGET_S_PER_500_STEPS {
                "met"
            } else {
                "missed"
            };
            println!(
                "|  | target <= {TARGET_S_PER_500_STEPS} s per 500 steps at 160x120: {verdict} |  |  |  |  |  |  |  |  |  |"
            );
        }
    }
    println!(
        "ms per step: episode wall time over its steps (render, detector, HTTP and service); \
         of which service: the service's own time per frame (decode, map, graph, plan)"
    );
    Ok(())
}

/// Plays the episodes, `at_once` at a time, on a fresh in-process server.
async fn pass(
    picked: &[(
        Arc<sgnav_sim::episode::HouseEnv>,
        sgnav_sim::episode::Episode,
    )],
    settings: &Arc<EpisodeSettings>,
    at_once: usize,
) -> anyhow::Result<Pass> {
    let mut cfg = crate::config::Config::default();
    cfg.server.listen = "127.0.0.1:0".to_string();
    cfg.storage.url = "none".to_string();
    let cfg = Arc::new(cfg);
    let (listener, addr) = crate::api::bind(&cfg).await?;
    let (stop, rx) = tokio::sync::oneshot::channel::<()>();
    let done = tokio::spawn(crate::api::serve(cfg, listener, async move {
        let _ = rx.await;
    }));
    let client = NavClient::connect(Transport::Http, &format!("http://{addr}")).await?;
    let started = Instant::now();
    let mut out = Pass {
        episodes: 0,
        wall_s: 0.0,
        episode_s: Vec::new(),
        steps: 0,
        service_ms: 0.0,
        successes: 0,
        errors: 0,
    };
    let mut queue = picked.iter().cloned();
    let mut tasks: JoinSet<anyhow::Result<(EpisodeResult, f64)>> = JoinSet::new();
    let spawn = |tasks: &mut JoinSet<_>, (env, ep)| {
        let (client, settings) = (client.clone(), settings.clone());
        tasks.spawn(async move {
            let t = Instant::now();
            let r = run_episode(&client, env, ep, "sgnav", &settings).await?;
            Ok((r, t.elapsed().as_secs_f64()))
        });
    };
    for next in queue.by_ref().take(at_once.max(1)) {
        spawn(&mut tasks, next);
    }
    while let Some(joined) = tasks.join_next().await {
        let (r, wall_s) = joined??;
        out.episodes += 1;
        out.episode_s.push(wall_s);
        out.steps += u64::from(r.steps);
        out.service_ms += r.service_ms.iter().map(|m| m[2]).sum::<f64>();
        out.successes += usize::from(r.success);
        out.errors += r.service_errors;
        if let Some(next) = queue.next() {
            spawn(&mut tasks, next);
        }
    }
    out.wall_s = started.elapsed().as_secs_f64();
    let _ = stop.send(());
    done.await??;
    Ok(out)
}
