//! ObjectNav metrics: SR, SPL, SoftSPL, final distance, per-category SR, false-positive
//! stops. Aggregates are rounded so that the same run reproduces byte-identical JSON.

use super::episode::Episode;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub episode: Episode,
    pub policy: String,
    pub success: bool,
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
    pub mean_final_distance_m: f64,
    pub mean_steps: f64,
    pub false_positive_stops: u32,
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
    Aggregate {
        policy: policy.to_string(),
        episodes: results.len() as u32,
        sr: round4(sum(&|r| f64::from(u8::from(r.success))) / n),
        spl: round4(sum(&|r| r.spl) / n),
        soft_spl: round4(sum(&|r| r.soft_spl) / n),
        mean_final_distance_m: round4(sum(&|r| r.final_distance_m) / n),
        mean_steps: round4(sum(&|r| f64::from(r.steps)) / n),
        false_positive_stops: results.iter().filter(|r| r.false_positive_stop).count() as u32,
        collisions: results.iter().map(|r| r.collisions).sum(),
        service_errors: results.iter().map(|r| r.service_errors).sum(),
        per_category,
    }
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
}
