//! ObjectNav metrics: SR (geodesic success, and the straight-line rule as an extra column),
//! SPL, SoftSPL, final distance, per-category SR, false-positive stops, true goals rejected,
//! steps until the goal was first seen, and SR given that it was seen; and their mean and
//! spread over seeds. Aggregates are rounded so that the same run reproduces byte-identical
//! JSON.

use super::episode::Episode;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub episode: Episode,
    pub policy: String,
    /// Stopped within the success distance, geodesically (see `episode::SUCCESS_RULE`).
    pub success: bool,
    /// Stopped within the success distance in a straight line (through walls too).
    pub success_straight_line: bool,
    pub spl: f64,
    pub soft_spl: f64,
    pub steps: u32,
    pub path_length_m: f64,
    /// Geodesic distance to the nearest goal viewpoint where the episode ended.
    pub final_geodesic_m: f64,
    /// Top-down distance to the nearest goal footprint where the episode ended.
    pub final_distance_m: f64,
    pub stop_called: bool,
    /// The agent stopped at an object it believed to be the goal, and it was not.
    pub false_positive_stop: bool,
    /// The agent stopped at a real goal instance but outside the geodesic success distance.
    pub unreached_goal_stop: bool,
    /// First step at which the detector reported a real goal instance with the goal label.
    pub goal_seen_step: Option<u32>,
    /// Candidates the service gave up on, and whether each was a real goal instance.
    pub rejections: Vec<RejectionRecord>,
    /// A real goal instance was seen and then given up by the service's verification.
    pub true_goal_rejected: bool,
    pub collisions: u32,
    /// What each blocked forward step ran into: "wall" or an object category.
    pub collided_with: Vec<String>,
    /// Frames the service rejected or could not answer.
    pub service_errors: u32,
    pub end_reason: String,
    /// World `[x, y]` of every step, for plots.
    pub trajectory: Vec<[f64; 2]>,
    /// `[map, plan, total]` milliseconds the service reported per frame (timing.json only:
    /// wall times would break reproducibility of results.json).
    pub service_ms: Vec<[f64; 3]>,
    /// With `--reasoner llm`: the session's LLM traffic and what the paper's per-step
    /// uncached protocol would have sent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reasoner_traffic: Option<super::client::ReasonerTraffic>,
}

/// One candidate the service gave up on, judged against the ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RejectionRecord {
    pub step: u32,
    pub reason: String,
    /// `verification` (the evidence did not convince) or `unreachable`.
    pub cause: String,
    /// The object nearest the candidate, among those reported with the goal label, is a real
    /// goal instance.
    pub real_goal: bool,
}

/// Success weighted by (normalised inverse) path length.
pub fn spl(success: bool, optimal_m: f64, path_m: f64) -> f64 {
    if !success {
        return 0.0;
    }
    let denom = path_m.max(optimal_m);
    if denom <= 0.0 { 1.0 } else { optimal_m / denom }
}

/// Progress toward the goal weighted by path efficiency; non-zero for failures that got close.
pub fn soft_spl(start_geodesic_m: f64, final_geodesic_m: f64, optimal_m: f64, path_m: f64) -> f64 {
    let progress = if start_geodesic_m <= 0.0 {
        1.0
    } else {
        (1.0 - final_geodesic_m / start_geodesic_m).clamp(0.0, 1.0)
    };
    let denom = path_m.max(optimal_m);
    let efficiency = if denom <= 0.0 { 1.0 } else { optimal_m / denom };
    progress * efficiency
}

fn round4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CategoryStats {
    pub episodes: u32,
    pub successes: u32,
    pub sr: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Aggregate {
    pub policy: String,
    pub episodes: u32,
    pub sr: f64,
    pub spl: f64,
    pub soft_spl: f64,
    /// SR under the old straight-line rule, for comparison.
    pub sr_straight_line: f64,
    pub mean_final_distance_m: f64,
    pub mean_steps: f64,
    pub false_positive_stops: u32,
    pub unreached_goal_stops: u32,
    /// Episodes in which a real goal instance was seen and then given up.
    pub true_goals_rejected: u32,
    /// Episodes in which the detector reported a real goal instance.
    pub goal_seen_episodes: u32,
    /// Mean steps until the goal was first seen, over those episodes.
    pub mean_steps_to_goal_seen: f64,
    /// SR over the episodes in which the goal was seen.
    pub sr_given_seen: f64,
    pub collisions: u32,
    pub service_errors: u32,
    pub per_category: BTreeMap<String, CategoryStats>,
}

pub fn aggregate(policy: &str, results: &[&EpisodeResult]) -> Aggregate {
    let n = results.len().max(1) as f64;
    let mut per_category: BTreeMap<String, CategoryStats> = BTreeMap::new();
    for r in results {
        let c = per_category
            .entry(r.episode.goal.clone())
            .or_insert(CategoryStats {
                episodes: 0,
                successes: 0,
                sr: 0.0,
            });
        c.episodes += 1;
        c.successes += u32::from(r.success);
    }
    for c in per_category.values_mut() {
        c.sr = round4(f64::from(c.successes) / f64::from(c.episodes.max(1)));
    }
    let sum = |f: &dyn Fn(&EpisodeResult) -> f64| results.iter().map(|r| f(r)).sum::<f64>();
    let seen: Vec<&&EpisodeResult> = results
        .iter()
        .filter(|r| r.goal_seen_step.is_some())
        .collect();
    let n_seen = seen.len().max(1) as f64;
    Aggregate {
        policy: policy.to_string(),
        episodes: results.len() as u32,
        sr: round4(sum(&|r| f64::from(u8::from(r.success))) / n),
        spl: round4(sum(&|r| r.spl) / n),
        soft_spl: round4(sum(&|r| r.soft_spl) / n),
        sr_straight_line: round4(sum(&|r| f64::from(u8::from(r.success_straight_line))) / n),
        mean_final_distance_m: round4(sum(&|r| r.final_distance_m) / n),
        mean_steps: round4(sum(&|r| f64::from(r.steps)) / n),
        false_positive_stops: results.iter().filter(|r| r.false_positive_stop).count() as u32,
        unreached_goal_stops: results.iter().filter(|r| r.unreached_goal_stop).count() as u32,
        true_goals_rejected: results.iter().filter(|r| r.true_goal_rejected).count() as u32,
        goal_seen_episodes: seen.len() as u32,
        mean_steps_to_goal_seen: round4(
            seen.iter()
                .filter_map(|r| r.goal_seen_step)
                .map(f64::from)
                .sum::<f64>()
                / n_seen,
        ),
        sr_given_seen: round4(seen.iter().filter(|r| r.success).count() as f64 / n_seen),
        collisions: results.iter().map(|r| r.collisions).sum(),
        service_errors: results.iter().map(|r| r.service_errors).sum(),
        per_category,
    }
}

/// Mean and spread of one metric over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    pub mean: f64,
    /// Sample standard deviation over seeds (0 for one seed).
    pub sd: f64,
    pub min: f64,
    pub max: f64,
}

impl Spread {
    pub fn of(values: &[f64]) -> Self {
        let n = values.len().max(1) as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = if values.len() > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Self {
            mean: round4(mean),
            sd: round4(var.sqrt()),
            min: round4(values.iter().copied().fold(f64::INFINITY, f64::min)),
            max: round4(values.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
        }
    }
}

/// One policy's aggregates over several seeds: each metric's mean and spread.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedSummary {
    pub policy: String,
    pub seeds: Vec<u64>,
    pub episodes_per_seed: Vec<u32>,
    pub metrics: BTreeMap<String, Spread>,
}

/// The metrics summarised over seeds, in the order reports print them.
pub const SEED_METRICS: [&str; 12] = [
    "sr",
    "spl",
    "soft_spl",
    "sr_straight_line",
    "false_positive_stops",
    "true_goals_rejected",
    "true_goal_rejection_rate",
    "mean_steps_to_goal_seen",
    "sr_given_seen",
    "mean_steps",
    "collisions",
    "goal_seen_episodes",
];

fn metric(a: &Aggregate, name: &str) -> f64 {
    match name {
        "sr" => a.sr,
        "spl" => a.spl,
        "soft_spl" => a.soft_spl,
        "sr_straight_line" => a.sr_straight_line,
        "false_positive_stops" => f64::from(a.false_positive_stops),
        "true_goals_rejected" => f64::from(a.true_goals_rejected),
        "true_goal_rejection_rate" => {
            round4(f64::from(a.true_goals_rejected) / f64::from(a.episodes.max(1)))
        }
        "mean_steps_to_goal_seen" => a.mean_steps_to_goal_seen,
        "sr_given_seen" => a.sr_given_seen,
        "mean_steps" => a.mean_steps,
        "collisions" => f64::from(a.collisions),
        "goal_seen_episodes" => f64::from(a.goal_seen_episodes),
        _ => f64::NAN,
    }
}

/// Per policy, every [`SEED_METRICS`] entry over the seeds' aggregates.
pub fn summarise_seeds(
    policies: &[String],
    per_seed: &[(u64, Vec<Aggregate>)],
) -> Vec<SeedSummary> {
    policies
        .iter()
        .map(|p| {
            let aggs: Vec<(u64, &Aggregate)> = per_seed
                .iter()
                .filter_map(|(seed, aggs)| aggs.iter().find(|a| &a.policy == p).map(|a| (*seed, a)))
                .collect();
            let metrics = SEED_METRICS
                .iter()
                .map(|m| {
                    let values: Vec<f64> = aggs.iter().map(|(_, a)| metric(a, m)).collect();
                    (m.to_string(), Spread::of(&values))
                })
                .collect();
            SeedSummary {
                policy: p.clone(),
                seeds: aggs.iter().map(|(s, _)| *s).collect(),
                episodes_per_seed: aggs.iter().map(|(_, a)| a.episodes).collect(),
                metrics,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spl_by_hand() {
        assert_eq!(spl(false, 5.0, 6.0), 0.0);
        assert!((spl(true, 5.0, 10.0) - 0.5).abs() < 1e-12);
        // A path shorter than the optimum (grid rounding) is capped at 1.
        assert!((spl(true, 5.0, 4.9) - 1.0).abs() < 1e-12);
        // Halfway there on a path twice the optimum: 0.5 progress x 0.5 efficiency.
        assert!((soft_spl(8.0, 4.0, 8.0, 16.0) - 0.25).abs() < 1e-12);
        assert_eq!(soft_spl(8.0, 9.0, 8.0, 8.0), 0.0);
    }

    #[test]
    fn spread_by_hand() {
        let s = Spread::of(&[0.4, 0.5, 0.6]);
        assert_eq!((s.mean, s.min, s.max), (0.5, 0.4, 0.6));
        assert!((s.sd - 0.1).abs() < 1e-9);
        assert_eq!(Spread::of(&[0.7]).sd, 0.0);
    }
}
