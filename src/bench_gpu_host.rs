//! `sgnav bench --gpu-host 8,32,128`: how many robots one shared GPU LLM host serves, measured
//! against a **simulated** host ([`standin`]: latencies from a published vLLM sweep, since no
//! GPU is available here).
//!
//! For each robot count the bench runs twice, each time on a fresh host and a fresh
//! in-process service:
//! - `pool`: the LLM pool as shipped, with edge pairs merged into batched prompts, answers
//!   cached, and decision-path questions served before edge questions;
//! - `bare`: the same pool with those three off (`llm.batch_max_pairs = 1`,
//!   `llm.cache_answers = false`, `llm.prioritize_decisions = false`); identical questions
//!   in flight still share one request in both.
//!
//! The robots are simulator episodes of the standard suite (one per robot, spread over its
//! houses) under policy `sgnav` with `reasoner: llm`, each sending a 160x120 frame on its own
//! clock (`--gpu-host-rate-hz`, phases spread over one period). A frame waits for its
//! decision-path answers up to `--gpu-host-decision-deadline-ms` (5 s here, not the service's
//! 300 ms default, so that the frame's time measures the host); the service's per-frame total
//! is the decision latency reported. Robots, service and host share this process and its
//! cores, so at high robot counts the machine's CPU adds to the latency; the achieved frame
//! rate is printed beside it.

pub mod standin;

use crate::bench::summarize;
use sgnav_sim::client::{NavClient, Transport};
use sgnav_sim::metrics::EpisodeResult;
use sgnav_sim::play::run_episode;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::task::JoinSet;

#[derive(Debug, Clone, clap::Args)]
pub struct GpuHostArgs {
    /// Run only the simulated shared-GPU-host measurement, for these robot counts.
    #[arg(long = "gpu-host", value_delimiter = ',')]
    pub gpu_host: Vec<usize>,
    /// Frames per second each robot sends.
    #[arg(long, default_value_t = 2.0)]
    pub gpu_host_rate_hz: f64,
    /// Frames per robot (its episode's step budget; an episode that stops earlier ends the
    /// robot's run).
    #[arg(long, default_value_t = 120)]
    pub gpu_host_steps: u32,
    /// Requests the pool keeps in flight to the host (the sweep's knee is about 16).
    #[arg(long, default_value_t = 16)]
    pub gpu_host_max_concurrent: usize,
    /// How long a frame waits for its decision-path answers.
    #[arg(long, default_value_t = 5_000)]
    pub gpu_host_decision_deadline_ms: u64,
    /// Seed of the suite's houses and of the host's latency draws.
    #[arg(long, default_value_t = 0)]
    pub gpu_host_seed: u64,
}

/// The two pool configurations compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Variant {
    Pool,
    Bare,
}

impl Variant {
    fn name(self) -> &'static str {
        match self {
            Self::Pool => "pool",
            Self::Bare => "bare",
        }
    }

    fn apply(self, llm: &mut crate::llm::LlmConfig) {
        if self == Self::Bare {
            llm.batch_max_pairs = 1;
            llm.cache_answers = false;
            llm.prioritize_decisions = false;
        }
    }
}

/// One measured point.
#[derive(Debug, Clone)]
struct Point {
    robots: usize,
    variant: Variant,
    decision_p50_ms: f64,
    decision_p95_ms: f64,
    frames_per_robot_s: f64,
    questions_per_robot_min: f64,
    cache_share: f64,
    fallback_share: f64,
    host: standin::HostStats,
    host_requests_per_robot_min: f64,
    errors: u32,
}

/// One episode per robot, taken across the houses in turn (episode 0 of every house, then
/// episode 1, ...), so that robots share houses only when there are more robots than houses.
pub(crate) fn pick_episodes(
    suites: &sgnav_sim::runner::Suites,
    robots: usize,
) -> Vec<(
    Arc<sgnav_sim::episode::HouseEnv>,
    sgnav_sim::episode::Episode,
)> {
    let longest = suites.iter().map(|(_, e)| e.len()).max().unwrap_or(0);
    let mut out = Vec::new();
    for k in 0..longest {
        for (env, eps) in suites {
            if out.len() == robots {
                return out;
            }
            if let Some(ep) = eps.get(k) {
                out.push((env.clone(), ep.clone()));
            }
        }
    }
    out
}

async fn start_service(
    args: &GpuHostArgs,
    variant: Variant,
    host_url: &str,
    robots: usize,
) -> anyhow::Result<(
    String,
    tokio::sync::oneshot::Sender<()>,
    tokio::task::JoinHandle<anyhow::Result<()>>,
)> {
    let mut cfg = crate::config::Config::default();
    cfg.server.listen = "127.0.0.1:0".to_string();
    cfg.session.max_sessions = cfg.session.max_sessions.max(robots + 8);
    cfg.storage.url = "none".to_string();
    cfg.llm.endpoints = vec![crate::llm::EndpointConfig {
        name: Some("stand-in".into()),
        base_url: host_url.to_string(),
        model: "stand-in".into(),
        api_key: None,
        dialect: crate::llm::Dialect::JsonSchema,
        max_concurrent: args.gpu_host_max_concurrent.max(1),
    }];
    cfg.llm.decision_deadline_ms = args.gpu_host_decision_deadline_ms;
    variant.apply(&mut cfg.llm);
    let cfg = Arc::new(cfg);
    let (listener, addr) = crate::api::bind(&cfg).await?;
    let (stop, rx) = tokio::sync::oneshot::channel::<()>();
    let done = tokio::spawn(crate::api::serve(cfg, listener, async move {
        let _ = rx.await;
    }));
    Ok((format!("http://{addr}"), stop, done))
}

async fn measure(
    args: &GpuHostArgs,
    sim: &sgnav_sim::runner::SimArgs,
    suites: &sgnav_sim::runner::Suites,
    robots: usize,
    variant: Variant,
) -> anyhow::Result<Point> {
    let host = standin::RunningHost::start(args.gpu_host_seed).await?;
    let (base, stop, done) = start_service(args, variant, &host.base_url, robots).await?;
    let client = NavClient::connect(Transport::Http, &base).await?;
    let period = Duration::from_secs_f64(1.0 / args.gpu_host_rate_hz.max(0.01));
    let mut settings = sgnav_sim::runner::bench_settings(sim, Some(period))?;
    settings.reasoner = "llm".to_string();
    settings.sync_llm = false;
    settings.max_steps = args.gpu_host_steps;
    let settings = Arc::new(settings);
    let picked = pick_episodes(suites, robots);
    let n = picked.len();
    let mut tasks: JoinSet<anyhow::Result<(EpisodeResult, Duration)>> = JoinSet::new();
    for (i, (env, ep)) in picked.into_iter().enumerate() {
        let (client, settings) = (client.clone(), settings.clone());
        let phase = period.mul_f64(i as f64 / n.max(1) as f64);
        tasks.spawn(async move {
            tokio::time::sleep(phase).await;
            let started = Instant::now();
            let r = run_episode(&client, env, ep, "sgnav", &settings).await?;
            Ok((r, started.elapsed()))
        });
    }
    let mut latencies = Vec::new();
    let (mut frames, mut robot_s, mut questions, mut hits, mut fallbacks, mut errors) =
        (0u64, 0.0f64, 0u64, 0u64, 0u64, 0u32);
    while let Some(joined) = tasks.join_next().await {
        let (r, wall) = joined??;
        latencies.extend(r.service_ms.iter().map(|m| m[2]));
        frames += u64::from(r.steps);
        robot_s += wall.as_secs_f64();
        errors += r.service_errors;
        if let Some(t) = &r.reasoner_traffic {
            questions += t.llm_questions;
            hits += t.llm_cache_hits;
            fallbacks += t.llm_fallbacks;
        }
    }
    let host_stats = host.host.stats();
    let _ = stop.send(());
    done.await??;
    host.stop().await;
    let s = summarize(latencies);
    let robot_min = (robot_s / 60.0).max(f64::MIN_POSITIVE);
    let share = |x: u64| {
        if questions == 0 {
            0.0
        } else {
            x as f64 / questions as f64
        }
    };
    Ok(Point {
        robots: n,
        variant,
        decision_p50_ms: s.median,
        decision_p95_ms: s.p95,
        frames_per_robot_s: frames as f64 / robot_s.max(f64::MIN_POSITIVE),
        questions_per_robot_min: questions as f64 / robot_min,
        cache_share: share(hits),
        fallback_share: share(fallbacks),
        host_requests_per_robot_min: host_stats.requests as f64 / robot_min,
        host: host_stats,
        errors,
    })
}

fn print_point(p: &Point) {
    println!(
        "| {} | {} | {:.0} | {:.0} | {:.2} | {:.1} | {:.1} | {:.2} / {} | {:.0} | {:.1}% | {:.1}% | {:.1}% | {} |",
        p.robots,
        p.variant.name(),
        p.decision_p50_ms,
        p.decision_p95_ms,
        p.frames_per_robot_s,
        p.questions_per_robot_min,
        p.host_requests_per_robot_min,
        p.host.mean_in_flight,
        p.host.max_in_flight,
        p.host.mean_service_ms,
        100.0 * p.host.requests_past_knee as f64 / p.host.requests.max(1) as f64,
        100.0 * p.cache_share,
        100.0 * p.fallback_share,
        p.errors,
    );
}

pub async fn run(args: &GpuHostArgs) -> anyhow::Result<()> {
    use clap::Parser;
    let seed = args.gpu_host_seed.to_string();
    let cli =
        crate::bench::SimCli::try_parse_from(["sim", "--suite", "standard", "--seed", &seed])?;
    let (suites, source) = sgnav_sim::runner::prepare_suite(&cli.sim, args.gpu_host_seed).await?;
    println!(
        "Shared GPU host, SIMULATED (vLLM, Llama-3.1-8B on one H100: TTFT/TPOT 14/6.5 ms at 1, \
         42/10.9 at 16, 87/46.9 at 64 requests in flight): robots = standard-suite episodes \
         (seed {seed}, {source}), policy sgnav, reasoner llm, {}x{} frames at {} Hz, {} frames \
         each, pool -> host at most {} requests in flight, decision deadline {} ms",
        cli.sim.width,
        cli.sim.height,
        args.gpu_host_rate_hz,
        args.gpu_host_steps,
        args.gpu_host_max_concurrent,
        args.gpu_host_decision_deadline_ms,
    );
    println!(
        "\n| robots | pool | decision p50 ms | decision p95 ms | frames/s per robot | questions per robot-min | host requests per robot-min | host in flight mean / max | host ms per request | requests past knee | from cache | fallbacks | errors |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut points = Vec::new();
    for &robots in &args.gpu_host {
        for variant in [Variant::Pool, Variant::Bare] {
            let p = measure(args, &cli.sim, &suites, robots, variant).await?;
            print_point(&p);
            points.push(p);
        }
    }
    for variant in [Variant::Pool, Variant::Bare] {
        let best = points
            .iter()
            .filter(|p| p.variant == variant && p.decision_p95_ms <= 2_000.0 && p.errors == 0)
            .map(|p| p.robots)
            .max();
        match best {
            Some(n) => println!(
                "{}: the largest robot count measured with decision p95 <= 2 s: {n}",
                variant.name()
            ),
            None => println!(
                "{}: no measured robot count had decision p95 <= 2 s",
                variant.name()
            ),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bare_pool_turns_batching_caching_and_priority_off() {
        let mut llm = crate::llm::LlmConfig::default();
        Variant::Pool.apply(&mut llm);
        assert_eq!(llm, crate::llm::LlmConfig::default());
        Variant::Bare.apply(&mut llm);
        assert_eq!(llm.batch_max_pairs, 1);
        assert!(!llm.cache_answers && !llm.prioritize_decisions);
    }
}
