//! The report of a multi-seed run (`--seeds`): every metric's mean and spread per policy
//! over the seeds, written as `results.json` and `summary.md` beside each seed's own outputs
//! (`seed_N/`). `--summarize-only` rebuilds it from the seed directories of an earlier run.

use super::detector::DetectorConfig;
use super::episode::SUCCESS_RULE;
use super::metrics::{Aggregate, SEED_METRICS, Spread, summarise_seeds};
use super::report::detector_md;
use super::runner::{RunConfig, Suite};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// What a multi-seed report says about the run.
#[derive(Debug, Clone)]
pub struct SeedRun {
    pub suite: Suite,
    pub policies: Vec<String>,
    pub detector_profile: String,
    pub detector: DetectorConfig,
    pub width: u32,
    pub height: u32,
}

impl SeedRun {
    pub fn from_config(c: &RunConfig) -> Self {
        Self {
            suite: c.suite,
            policies: c.policies.clone(),
            detector_profile: c.detector_profile.as_str().to_string(),
            detector: c.detector.clone(),
            width: c.width,
            height: c.height,
        }
    }
}

#[derive(Serialize)]
struct SeedResults<'a> {
    suite: Suite,
    seeds: Vec<u64>,
    policies: &'a [String],
    success_rule: &'a str,
    detector_profile: &'a str,
    detector: &'a DetectorConfig,
    spread: &'static str,
    summary: Vec<super::metrics::SeedSummary>,
    per_seed: Vec<SeedAggregates<'a>>,
}

#[derive(Serialize)]
struct SeedAggregates<'a> {
    seed: u64,
    aggregates: &'a [Aggregate],
}

/// Metrics that describe the episodes in which the goal was seen; shown as "-" for a policy
/// that never saw it (the oracle has no detector).
const SEEN_METRICS: [&str; 2] = ["mean_steps_to_goal_seen", "sr_given_seen"];
/// Counts, printed with one decimal.
const COUNT_METRICS: [&str; 4] = [
    "false_positive_stops",
    "true_goals_rejected",
    "collisions",
    "goal_seen_episodes",
];

fn cell(name: &str, v: &Spread) -> String {
    if COUNT_METRICS.contains(&name) || v.mean.abs() >= 10.0 {
        format!("{:.1} ± {:.1}", v.mean, v.sd)
    } else {
        format!("{:.3} ± {:.3}", v.mean, v.sd)
    }
}

/// Writes `results.json` and `summary.md` over all seeds into `dir`; returns the Markdown.
pub fn write_seed_summary(
    dir: &Path,
    run: &SeedRun,
    per_seed: &[(u64, Vec<Aggregate>)],
    wall_s: Option<f64>,
) -> anyhow::Result<String> {
    std::fs::create_dir_all(dir)?;
    let summary = summarise_seeds(&run.policies, per_seed);
    let seeds: Vec<u64> = per_seed.iter().map(|(s, _)| *s).collect();
    let results = SeedResults {
        suite: run.suite,
        seeds: seeds.clone(),
        policies: &run.policies,
        success_rule: SUCCESS_RULE,
        detector_profile: &run.detector_profile,
        detector: &run.detector,
        spread: "sd: sample standard deviation over seeds; min and max over seeds",
        summary: summary.clone(),
        per_seed: per_seed
            .iter()
            .map(|(seed, aggregates)| SeedAggregates {
                seed: *seed,
                aggregates,
            })
            .collect(),
    };
    std::fs::write(
        dir.join("results.json"),
        serde_json::to_string_pretty(&results)?,
    )?;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## sgnav sim: {:?} suite, seeds {:?}, detector profile `{}`, {}x{} camera\n",
        run.suite, seeds, run.detector_profile, run.width, run.height
    );
    let _ = writeln!(
        s,
        "Mean ± sample standard deviation over {} seeds ({} episodes per policy per seed).\n",
        seeds.len(),
        summary
            .first()
            .and_then(|p| p.episodes_per_seed.first())
            .copied()
            .unwrap_or(0)
    );
    let names = [
        "SR",
        "SPL",
        "SoftSPL",
        "SR (straight line)",
        "FP stops",
        "true goals rejected",
        "true-goal rejection rate",
        "steps to goal seen",
        "SR given seen",
        "steps",
        "collisions",
        "episodes goal seen",
    ];
    let _ = writeln!(s, "| policy | {} |", names.join(" | "));
    let _ = writeln!(s, "|---|{}", "---|".repeat(names.len()));
    for p in &summary {
        let never_seen = p
            .metrics
            .get("goal_seen_episodes")
            .is_none_or(|v| v.max <= 0.0);
        let cells: Vec<String> = SEED_METRICS
            .iter()
            .map(|m| match p.metrics.get(*m) {
                Some(_) if never_seen && SEEN_METRICS.contains(m) => "-".to_string(),
                Some(v) => cell(m, v),
                None => "-".to_string(),
            })
            .collect();
        let _ = writeln!(s, "| {} | {} |", p.policy, cells.join(" | "));
    }
    let _ = writeln!(
        s,
        "\nSuccess: {SUCCESS_RULE}.\n\n{}",
        detector_md(&run.detector_profile, &run.detector)
    );
    if let Some(wall_s) = wall_s {
        let _ = writeln!(s, "\nWall time {wall_s:.0} s.");
    }
    std::fs::write(dir.join("summary.md"), &s)?;
    Ok(s)
}

#[derive(Deserialize)]
struct SeedFile {
    config: RunConfig,
    aggregates: Vec<Aggregate>,
}

/// Rebuilds the multi-seed report of `dir` from its `seed_N/results.json` files (for example
/// after the report's format changed); returns the Markdown.
pub fn resummarize(dir: &Path) -> anyhow::Result<String> {
    let mut per_seed: Vec<(u64, Vec<Aggregate>)> = Vec::new();
    let mut run: Option<SeedRun> = None;
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        let is_seed_dir = path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with("seed_"));
        if !is_seed_dir {
            continue;
        }
        let file: SeedFile =
            serde_json::from_str(&std::fs::read_to_string(path.join("results.json"))?)?;
        run.get_or_insert_with(|| SeedRun::from_config(&file.config));
        per_seed.push((file.config.seed, file.aggregates));
    }
    per_seed.sort_by_key(|(s, _)| *s);
    let Some(run) = run else {
        anyhow::bail!("{} holds no seed_N/results.json", dir.display());
    };
    write_seed_summary(dir, &run, &per_seed, None)
}
