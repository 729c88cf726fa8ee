//! `sgnav bench --llm-url URL`: what the LLM costs against a real OpenAI-compatible server.
//!
//! 1. The paper's "time cost of connecting edges": relations for m new and n existing
//!    objects with the batched edge prompt versus one prompt per pair.
//! 2. LLM requests per episode: simulator episodes under `reasoner: llm` (sync, so every
//!    answer is the LLM's) with the pool's caches and incremental re-evaluation, against
//!    the count the paper's protocol would send without a cache. It runs twice: every
//!    episode on its own in-process server (a cold pool: nothing cached by an earlier
//!    session), then all episodes on one server (the pool's caches shared across episodes),
//!    so the share of the reduction that comes from sharing is visible.

use crate::llm::client::complete;
use crate::llm::prompts::{edge_prompt, parse_edge_reply};
use crate::llm::{Dialect, EndpointConfig};
use std::time::{Duration, Instant};

/// Categories for the synthetic objects (common indoor ones, in a fixed order).
const CATEGORIES: [&str; 24] = [
    "chair",
    "table",
    "sofa",
    "tv",
    "bed",
    "lamp",
    "plant",
    "sink",
    "toilet",
    "shelf",
    "desk",
    "cabinet",
    "refrigerator",
    "oven",
    "microwave",
    "pillow",
    "rug",
    "mirror",
    "towel",
    "bathtub",
    "book",
    "clock",
    "vase",
    "painting",
];

#[derive(Debug, Clone)]
pub struct LlmBenchArgs {
    pub url: String,
    pub model: String,
    pub dialect: Dialect,
    pub batch_pairs: usize,
    /// Per-pair prompts actually sent per (m, n) cell; the rest is extrapolated from their
    /// mean, since 5 x 104 single prompts per cell would take most of an hour on a CPU.
    pub pair_sample: usize,
    pub episodes_suite: Option<String>,
    pub max_steps: u32,
    /// Skip the edge-relation table (it takes the longest on a CPU model).
    pub skip_relations: bool,
}

fn label(i: usize) -> String {
    let base = CATEGORIES[i % CATEGORIES.len()];
    if i < CATEGORIES.len() {
        base.to_string()
    } else {
        // Distinct text per object keeps the server's prompt cache from helping one mode.
        format!("{base} {}", i / CATEGORIES.len() + 1)
    }
}

/// The pairs incremental connection asks for m new objects after n existing ones: every
/// new object with every existing one and with each other.
fn pairs(m: usize, n: usize) -> Vec<(String, String)> {
    let old: Vec<String> = (0..n).map(label).collect();
    let new: Vec<String> = (n..n + m).map(label).collect();
    let mut out = Vec::new();
    for (i, a) in new.iter().enumerate() {
        for b in &old {
            out.push((a.clone(), b.clone()));
        }
        for b in &new[i + 1..] {
            out.push((a.clone(), b.clone()));
        }
    }
    out
}

async fn ask(
    http: &reqwest::Client,
    ep: &EndpointConfig,
    pairs: &[(String, String)],
) -> anyhow::Result<(f64, bool)> {
    let prompt = edge_prompt(pairs);
    let started = Instant::now();
    let max_tokens = (24 * pairs.len() as u32 + 16).min(4096);
    let c = complete(http, ep, &prompt, max_tokens, Duration::from_secs(300)).await?;
    let valid = parse_edge_reply(&c.content, pairs.len()).is_ok();
    Ok((started.elapsed().as_secs_f64(), valid))
}

async fn relation_table(args: &LlmBenchArgs, ep: &EndpointConfig) -> anyhow::Result<()> {
    let http = reqwest::Client::new();
    // One warm-up request so model loading is not billed to the first cell.
    ask(&http, ep, &pairs(1, 1)).await?;
    println!(
        "\nLLM edge relations ({}, dialect {}): m new objects, n existing; batched = {} pairs per prompt, per-pair = one prompt per pair (first {} sent, the rest extrapolated from their mean)",
        ep.base_url,
        ep.dialect.as_str(),
        args.batch_pairs,
        args.pair_sample
    );
    println!(
        "| m | n | pairs | batched requests | batched s | valid | per-pair requests | per-pair s | speed-up |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for n in [1usize, 10, 50, 100] {
        for m in 1usize..=5 {
            let all = pairs(m, n);
            let mut batched_s = 0.0;
            let (mut valid, mut chunks) = (0usize, 0usize);
            for chunk in all.chunks(args.batch_pairs.max(1)) {
                let (s, ok) = ask(&http, ep, chunk).await?;
                batched_s += s;
                chunks += 1;
                valid += usize::from(ok);
            }
            let sample = all.len().min(args.pair_sample.max(1));
            let mut sampled_s = 0.0;
            for p in &all[..sample] {
                sampled_s += ask(&http, ep, std::slice::from_ref(p)).await?.0;
            }
            let per_pair_s = sampled_s / sample as f64 * all.len() as f64;
            let extrapolated = if sample < all.len() { " (extrap.)" } else { "" };
            println!(
                "| {m} | {n} | {} | {chunks} | {batched_s:.1} | {valid}/{chunks} | {} | {per_pair_s:.1}{extrapolated} | {:.1}x |",
                all.len(),
                all.len(),
                per_pair_s / batched_s.max(1e-9)
            );
        }
    }
    Ok(())
}

async fn episodes(args: &LlmBenchArgs, suite: &str, cold: bool) -> anyhow::Result<()> {
    use clap::Parser;
    let out = std::env::temp_dir().join(format!(
        "sgnav-bench-llm-{}-{}",
        std::process::id(),
        if cold { "cold" } else { "shared" }
    ));
    let max_steps = args.max_steps.to_string();
    let mut argv = vec![
        "sim",
        "--suite",
        suite,
        "--policies",
        "sgnav",
        "--reasoner",
        "llm",
        "--sync-llm",
        "--llm-url",
        &args.url,
        "--llm-model",
        &args.model,
        "--llm-dialect",
        args.dialect.as_str(),
        "--max-steps",
        &max_steps,
        "--concurrency",
        "2",
        "--quiet",
        "--out",
        out.to_str().unwrap_or("sgnav-bench-llm"),
    ];
    if cold {
        argv.push("--server-per-episode");
    }
    let cli = crate::bench::SimCli::try_parse_from(argv)?;
    println!(
        "\nLLM requests per episode, {}: `sgnav sim --suite {suite} --policies sgnav --reasoner llm --sync-llm --max-steps {max_steps}{}` against {}",
        if cold {
            "cold pool (one server per episode, no cache shared with earlier episodes)"
        } else {
            "shared pool (one server for all episodes)"
        },
        if cold { " --server-per-episode" } else { "" },
        args.url
    );
    sgnav_sim::runner::run(cli.sim, Some(crate::sim_launch::launcher())).await?;
    let summary = std::fs::read_to_string(out.join("summary.md"))?;
    let traffic = summary
        .split_once("\nLLM traffic")
        .map(|(_, t)| format!("LLM traffic{t}"))
        .unwrap_or_else(|| "no LLM traffic reported".to_string());
    println!("{traffic}");
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}

pub async fn run(args: LlmBenchArgs) -> anyhow::Result<()> {
    let ep = EndpointConfig {
        name: Some("bench".into()),
        base_url: args.url.clone(),
        model: args.model.clone(),
        api_key: None,
        dialect: args.dialect,
        max_concurrent: 1,
    };
    if !args.skip_relations {
        relation_table(&args, &ep).await?;
    }
    if let Some(suite) = &args.episodes_suite {
        episodes(&args, suite, true).await?;
        episodes(&args, suite, false).await?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn incremental_pairs_count() {
        assert_eq!(pairs(1, 1).len(), 1);
        assert_eq!(pairs(5, 100).len(), 5 * 100 + 10);
        let p = pairs(2, 1);
        assert_eq!(p.len(), 3);
        assert!(p.iter().all(|(a, b)| a != b));
        assert_eq!(label(30), "plant 2");
    }
}
