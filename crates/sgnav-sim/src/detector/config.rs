//! The detector's settings: the miss, confusion and false-positive model of the module
//! above, the look-alike pairs (data in `lookalikes.json`, each with its reason), and the
//! named profiles `clean`, `default` and `hard`.

use crate::scene::SceneError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    pub min_pixels: u32,
    pub miss_base: f64,
    pub miss_per_m: f64,
    pub miss_small: f64,
    pub area_ref_frac: f64,
    pub miss_max: f64,
    pub confusion_rate: f64,
    pub confusion_groups: Vec<Vec<String>>,
    pub score_mean: f64,
    pub score_sd: f64,
    pub confused_score_mean: f64,
    pub confused_score_sd: f64,
    pub false_positive_rate: f64,
    pub sticky_prob: f64,
    pub false_positive_score_range: [f64; 2],
    /// Goal category -> categories detectors report as that goal (from `lookalikes.json`).
    pub lookalikes: BTreeMap<String, Vec<String>>,
    pub lookalike_episode_prob: f64,
    pub lookalike_instances: u32,
    pub lookalike_frame_prob: f64,
    pub burst_rate: f64,
    /// Inclusive range of a burst's length in frames.
    pub burst_frames: [u32; 2],
}

/// One persistent look-alike pair and why it is one.
#[derive(Debug, Clone, Deserialize)]
pub(super) struct LookAlikePair {
    pub(super) goal: String,
    pub(super) looks_like: String,
    #[allow(dead_code)]
    pub(super) why: String,
}

#[derive(Debug, Clone, Deserialize)]
pub(super) struct LookAlikeFile {
    pub(super) pairs: Vec<LookAlikePair>,
}

/// The look-alike pairs shipped in `lookalikes.json`. The file is part of the binary, and a
/// test parses it, so an empty map only ever means a broken build.
pub fn builtin_lookalikes() -> BTreeMap<String, Vec<String>> {
    let mut out: BTreeMap<String, Vec<String>> = BTreeMap::new();
    if let Ok(file) = serde_json::from_str::<LookAlikeFile>(include_str!("../lookalikes.json")) {
        for p in file.pairs {
            out.entry(p.goal).or_default().push(p.looks_like);
        }
    }
    out
}

/// Named detector settings (`--detector-profile`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum DetectorProfile {
    /// Misses and depth noise only: no false positives, no confusions.
    Clean,
    /// Misses, confusions, sticky goal false positives and a small rate of persistent
    /// look-alikes.
    Default,
    /// The default model plus persistent look-alikes in every episode and bursts.
    Hard,
}

impl DetectorProfile {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Clean => "clean",
            Self::Default => "default",
            Self::Hard => "hard",
        }
    }

    pub fn config(self) -> DetectorConfig {
        let base = DetectorConfig::default();
        match self {
            Self::Clean => DetectorConfig {
                confusion_rate: 0.0,
                false_positive_rate: 0.0,
                lookalike_episode_prob: 0.0,
                burst_rate: 0.0,
                ..base
            },
            Self::Default => base,
            Self::Hard => DetectorConfig {
                lookalike_episode_prob: 1.0,
                lookalike_instances: 2,
                lookalike_frame_prob: 0.8,
                burst_rate: 0.01,
                ..base
            },
        }
    }

    /// The profile with the fields of `overrides` (a JSON object of [`DetectorConfig`]
    /// fields) replaced.
    pub fn config_with(self, overrides: Option<&str>) -> anyhow::Result<DetectorConfig> {
        let mut value = serde_json::to_value(self.config())?;
        if let Some(text) = overrides {
            let patch: serde_json::Value = serde_json::from_str(text)?;
            let (Some(obj), Some(fields)) = (value.as_object_mut(), patch.as_object()) else {
                anyhow::bail!("--detector must be a JSON object");
            };
            for (k, v) in fields {
                if !obj.contains_key(k) {
                    anyhow::bail!("--detector: unknown field {k:?}");
                }
                obj.insert(k.clone(), v.clone());
            }
        }
        Ok(serde_json::from_value(value)?)
    }
}

impl Default for DetectorConfig {
    fn default() -> Self {
        let groups: &[&[&str]] = &[
            &["shelf", "cabinet", "dresser"],
            &["sofa", "armchair"],
            &["chair", "stool", "armchair"],
            &["ottoman", "footstool", "stool"],
            &[
                "desk",
                "table",
                "dining table",
                "coffee table",
                "side table",
            ],
            &["tv", "laptop", "desktop computer"],
            &["floor lamp", "desk lamp"],
            &["painting", "poster"],
            &["bed", "sofa"],
        ];
        Self {
            min_pixels: 50,
            miss_base: 0.02,
            miss_per_m: 0.04,
            miss_small: 0.6,
            area_ref_frac: 0.005,
            miss_max: 0.95,
            confusion_rate: 0.1,
            confusion_groups: groups
                .iter()
                .map(|g| g.iter().map(|s| s.to_string()).collect())
                .collect(),
            score_mean: 0.82,
            score_sd: 0.08,
            confused_score_mean: 0.55,
            confused_score_sd: 0.1,
            false_positive_rate: 0.05,
            sticky_prob: 0.7,
            false_positive_score_range: [0.4, 0.8],
            lookalikes: builtin_lookalikes(),
            lookalike_episode_prob: 0.25,
            lookalike_instances: 1,
            lookalike_frame_prob: 0.5,
            burst_rate: 0.0,
            burst_frames: [2, 3],
        }
    }
}

impl DetectorConfig {
    pub fn validate(&self) -> Result<(), SceneError> {
        let bad = |what: String| Err(SceneError::Config { what });
        let probabilities = [
            ("miss_base", self.miss_base),
            ("miss_max", self.miss_max),
            ("confusion_rate", self.confusion_rate),
            ("false_positive_rate", self.false_positive_rate),
            ("sticky_prob", self.sticky_prob),
            ("lookalike_episode_prob", self.lookalike_episode_prob),
            ("lookalike_frame_prob", self.lookalike_frame_prob),
            ("burst_rate", self.burst_rate),
        ];
        for (name, p) in probabilities {
            if !(0.0..=1.0).contains(&p) {
                return bad(format!("detector {name} = {p} must be within [0, 1]"));
            }
        }
        let non_negative = [
            ("miss_per_m", self.miss_per_m),
            ("miss_small", self.miss_small),
            ("score_sd", self.score_sd),
            ("confused_score_sd", self.confused_score_sd),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("detector {name} = {v} must be finite and >= 0"));
            }
        }
        if !(self.area_ref_frac.is_finite() && self.area_ref_frac > 0.0) {
            return bad(format!(
                "detector area_ref_frac = {} must be > 0",
                self.area_ref_frac
            ));
        }
        if !(self.score_mean.is_finite() && self.confused_score_mean.is_finite()) {
            return bad("detector score means must be finite".into());
        }
        let [lo, hi] = self.false_positive_score_range;
        if !(0.0 <= lo && lo <= hi && hi <= 1.0) {
            return bad(format!(
                "detector false_positive_score_range [{lo}, {hi}] is not within [0, 1]"
            ));
        }
        let [b0, b1] = self.burst_frames;
        if !(1 <= b0 && b0 <= b1 && b1 <= 100) {
            return bad(format!(
                "detector burst_frames [{b0}, {b1}] must satisfy 1 <= min <= max <= 100"
            ));
        }
        Ok(())
    }

    /// The miss probability of the module doc.
    pub fn miss_probability(&self, distance_m: f64, area_frac: f64) -> f64 {
        let a_ref = self.area_ref_frac;
        let p = self.miss_base
            + self.miss_per_m * distance_m.max(0.0)
            + self.miss_small * a_ref / (area_frac.max(0.0) + a_ref);
        p.clamp(0.0, self.miss_max)
    }

    /// Other members of every group containing `category`, sorted, without duplicates.
    pub fn look_alikes(&self, category: &str) -> Vec<&str> {
        let mut out: Vec<&str> = self
            .confusion_groups
            .iter()
            .filter(|g| g.iter().any(|c| c == category))
            .flatten()
            .map(String::as_str)
            .filter(|c| *c != category)
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }
}
