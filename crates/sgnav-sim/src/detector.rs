//! A noisy open-vocabulary detector simulated from the instance image, so that navigation is
//! tested against the failure modes of real detectors rather than perfect perception.
//!
//! Model, per frame, for every object with at least `min_pixels` visible pixels:
//!
//! * **Miss.** With `d` the median depth of its pixels (m) and `a` its share of the image,
//!   `p_miss = clamp(miss_base + miss_per_m * d + miss_small * a_ref / (a + a_ref), 0, miss_max)`
//!   with `a_ref = area_ref_frac`: misses grow linearly with distance and fall off with apparent
//!   size (an object covering `a_ref` of the image gets half of `miss_small`).
//! * **Confusion.** With probability `confusion_rate` a detected object whose category is in a
//!   look-alike group (`confusion_groups`, e.g. sofa/armchair) is labelled as another member of
//!   its groups, uniformly.
//! * **Score.** Normal(`score_mean`, `score_sd`) for correct labels and
//!   Normal(`confused_score_mean`, `confused_score_sd`) for confused ones, clamped to
//!   [0.05, 0.99], so a score threshold trades misses against confusions as with real detectors.
//! * **Goal false positive.** With probability `false_positive_rate` per frame one visible object
//!   that is not of the goal category is reported *as the goal*, with a score uniform in
//!   `false_positive_score_range` (replacing its own detection, if any). Which one: with
//!   probability `sticky_prob` the visible object with the highest *lure* for this goal (a fixed
//!   seeded hash of seed, object id and goal), otherwise a uniformly drawn visible one. The lure
//!   makes hallucinations sticky: the same distractor is reported as the goal again and again
//!   whenever it is in view, as real detectors keep mistaking the same chair for a sofa. At
//!   0.05 and ~300-500 steps per episode that is 15-25 false goal frames per episode, mostly on
//!   a few instances: enough to fool a navigator that trusts one detection a few times.
//!
//! * **Persistent look-alike.** Per episode, with probability `lookalike_episode_prob`, up to
//!   `lookalike_instances` objects of the house whose category looks like the goal
//!   (`lookalikes`, data in `lookalikes.json` with the reason for each pair) are chosen by a
//!   seeded hash. In every frame where such an object is visible and not missed, it is reported
//!   *as the goal* with probability `lookalike_frame_prob`, at a true-like score
//!   (Normal(`score_mean`, `score_sd`)): the paper's own failure case, a detector that keeps
//!   calling the same stool a chair.
//! * **Burst.** A burst starts at a frame with probability `burst_rate` and lasts
//!   `burst_frames` (a seeded length in that range); in each of its frames the visible non-goal
//!   object ranked first by a hash of (seed, burst start) is reported as the goal at a true-like
//!   score. A burst is a short run of hallucinations that does not come back.
//!
//! All draws of a frame come from a ChaCha8 stream seeded by (seed, step) and objects are visited
//! in id order; look-alike and burst draws are hashes of (seed, step, object), and the look-alike
//! choice a hash of (seed, goal, object). A frame's output therefore depends only on the seed,
//! the step and the frame itself, never on which frames were detected before; frames can be
//! replayed out of order.
//!
//! Profiles (`--detector-profile`): `clean` has no false positives and no confusions (it bounds
//! what search alone can do); `default` is the model above with a small rate of persistent
//! look-alikes; `hard` adds look-alikes in every episode and bursts. `--detector` JSON overrides
//! single fields of the chosen profile.

use super::render::RenderedView;
use super::scene::{House, SceneError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sgnav_client::codec::fnv1a64;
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
struct LookAlikePair {
    goal: String,
    looks_like: String,
    #[allow(dead_code)]
    why: String,
}

#[derive(Debug, Clone, Deserialize)]
struct LookAlikeFile {
    pairs: Vec<LookAlikePair>,
}

/// The look-alike pairs shipped in `lookalikes.json`. The file is part of the binary, and a
/// test parses it, so an empty map only ever means a broken build.
pub fn builtin_lookalikes() -> BTreeMap<String, Vec<String>> {
    let mut out: BTreeMap<String, Vec<String>> = BTreeMap::new();
    if let Ok(file) = serde_json::from_str::<LookAlikeFile>(include_str!("lookalikes.json")) {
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

/// Why a detection exists; ground truth for evaluation and reports, not for the navigator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DetectionKind {
    Correct,
    Confused,
    FalseGoal,
    /// A persistent look-alike reported as the goal.
    LookAlike,
    /// A frame of a burst of hallucinated goals.
    Burst,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SimDetection {
    pub label: String,
    pub score: f64,
    /// `[u_min, v_min, u_max, v_max]` in pixels, edges (the max is one past the last pixel).
    pub bbox: [f64; 4],
    /// `height * width`, row-major, true on the object's pixels.
    pub mask_rowmajor: Vec<bool>,
    /// Ground truth: the object the detection came from.
    pub object_id: u32,
    pub kind: DetectionKind,
}

/// Running counts, for reports; they never influence the output.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct DetectorStats {
    pub frames: u64,
    pub visible: u64,
    pub missed: u64,
    pub correct: u64,
    pub confused: u64,
    pub false_goal: u64,
    pub lookalike: u64,
    pub burst: u64,
}

#[derive(Debug, Clone)]
pub struct NoisyDetector {
    config: DetectorConfig,
    seed: u64,
    stats: DetectorStats,
    /// The look-alikes chosen for a goal: a pure function of seed, house and goal, kept so
    /// that it is computed once per episode.
    lookalike_choice: Option<(String, Vec<u32>)>,
}

/// Salts that keep the hash-derived draws of different features independent.
const LOOKALIKE_EPISODE_SALT: u64 = 0x6c6f_6f6b_616c_696b;
const LOOKALIKE_PICK_SALT: u64 = 0x7069_636b_6c6f_6f6b;
const LOOKALIKE_FRAME_SALT: u64 = 0x6672_616d_656c_6b61;
const BURST_SALT: u64 = 0x6275_7273_7473_7461;
const BURST_PICK_SALT: u64 = 0x6275_7273_7470_6963;
const SCORE_SALT: u64 = 0x7363_6f72_6573_616c;

/// Pixels of one instance in the frame.
#[derive(Debug, Clone)]
struct Blob {
    pixels: usize,
    lo: [u32; 2],
    hi: [u32; 2],
    depths: Vec<f32>,
}

impl NoisyDetector {
    pub fn new(config: DetectorConfig, seed: u64) -> Result<Self, SceneError> {
        config.validate()?;
        Ok(Self {
            config,
            seed,
            stats: DetectorStats::default(),
            lookalike_choice: None,
        })
    }

    /// The objects of `house` that this episode's detector reports as `goal` whenever it
    /// sees them (at its per-frame rate), in id order.
    pub fn lookalike_objects(&mut self, house: &House, goal: &str) -> Vec<u32> {
        if let Some((g, ids)) = &self.lookalike_choice
            && g == goal
        {
            return ids.clone();
        }
        let cfg = &self.config;
        let goal_hash = fnv1a64(goal.as_bytes());
        let mut ids: Vec<u32> = Vec::new();
        if let Some(categories) = cfg.lookalikes.get(goal)
            && unit(mix(self.seed ^ goal_hash, LOOKALIKE_EPISODE_SALT)) < cfg.lookalike_episode_prob
        {
            let mut ranked: Vec<(u64, u32)> = house
                .objects
                .iter()
                .filter(|o| o.category != goal && categories.contains(&o.category))
                .map(|o| {
                    (
                        mix(self.seed ^ goal_hash ^ LOOKALIKE_PICK_SALT, u64::from(o.id)),
                        o.id,
                    )
                })
                .collect();
            ranked.sort_unstable_by(|a, b| b.cmp(a));
            ids = ranked
                .into_iter()
                .take(cfg.lookalike_instances as usize)
                .map(|(_, id)| id)
                .collect();
            ids.sort_unstable();
        }
        self.lookalike_choice = Some((goal.to_string(), ids.clone()));
        ids
    }

    /// The start step of the burst covering `step`, if any.
    fn burst_at(&self, step: u64) -> Option<u64> {
        let cfg = &self.config;
        if cfg.burst_rate <= 0.0 {
            return None;
        }
        let [lo, hi] = cfg.burst_frames;
        (0..u64::from(hi))
            .filter_map(|back| step.checked_sub(back))
            .find(|&start| {
                let h = mix(self.seed ^ BURST_SALT, start);
                if unit(h) >= cfg.burst_rate {
                    return false;
                }
                let span = u64::from(hi - lo + 1);
                let len = u64::from(lo) + (unit(mix(h, 1)) * span as f64) as u64;
                step - start < len.min(u64::from(hi))
            })
    }

    /// A true-like score drawn from a hash, for detections outside the frame's stream.
    fn true_like_score(&self, step: u64, id: u32) -> f64 {
        let h = mix(mix(self.seed ^ SCORE_SALT, step), u64::from(id));
        let (u1, u2) = (1.0 - unit(h), unit(mix(h, 7)));
        let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        (self.config.score_mean + self.config.score_sd * z).clamp(0.05, 0.99)
    }

    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    pub fn stats(&self) -> &DetectorStats {
        &self.stats
    }

    /// A view whose buffers do not match its size yields no detections rather than a panic.
    pub fn detect(
        &mut self,
        view: &RenderedView,
        house: &House,
        goal_category: &str,
        step: u64,
    ) -> Vec<SimDetection> {
        let (w, h) = (view.width as usize, view.height as usize);
        let n = w * h;
        if n == 0 || view.instance.len() != n || view.depth_m.len() != n {
            return Vec::new();
        }
        self.stats.frames += 1;
        let blobs = collect_blobs(view);
        let categories: BTreeMap<u32, &str> = house
            .objects
            .iter()
            .map(|o| (o.id, o.category.as_str()))
            .collect();
        let lookalikes = self.lookalike_objects(house, goal_category);
        let burst = self.burst_at(step);
        let cfg = &self.config;
        let mut rng = ChaCha8Rng::seed_from_u64(mix(self.seed, step));
        let mut out: Vec<SimDetection> = Vec::new();
        let mut lure_candidates: Vec<u32> = Vec::new();
        for (&id, blob) in &blobs {
            let Some(&category) = categories.get(&id) else {
                continue;
            };
            if blob.pixels < cfg.min_pixels as usize {
                continue;
            }
            // A fixed number of draws per visible object keeps the other objects' draws stable.
            let (u_miss, u_conf, u_pick) =
                (rng.r#gen::<f64>(), rng.r#gen::<f64>(), rng.r#gen::<f64>());
            let z = standard_normal(&mut rng);
            self.stats.visible += 1;
            if category != goal_category {
                lure_candidates.push(id);
            }
            let distance = median(&blob.depths);
            let p_miss = cfg.miss_probability(distance, blob.pixels as f64 / n as f64);
            if u_miss < p_miss {
                self.stats.missed += 1;
                continue;
            }
            let alikes = cfg.look_alikes(category);
            let confused = !alikes.is_empty() && u_conf < cfg.confusion_rate;
            let posing = lookalikes.contains(&id)
                && unit(mix(
                    mix(self.seed ^ LOOKALIKE_FRAME_SALT, step),
                    u64::from(id),
                )) < cfg.lookalike_frame_prob;
            let (label, kind, score) = if posing {
                self.stats.lookalike += 1;
                let s = cfg.score_mean + cfg.score_sd * z;
                (goal_category.to_string(), DetectionKind::LookAlike, s)
            } else if confused {
                let k = ((u_pick * alikes.len() as f64) as usize).min(alikes.len() - 1);
                self.stats.confused += 1;
                let s = cfg.confused_score_mean + cfg.confused_score_sd * z;
                (alikes[k].to_string(), DetectionKind::Confused, s)
            } else {
                self.stats.correct += 1;
                let s = cfg.score_mean + cfg.score_sd * z;
                (category.to_string(), DetectionKind::Correct, s)
            };
            out.push(detection(
                view,
                id,
                blob,
                label,
                score.clamp(0.05, 0.99),
                kind,
            ));
        }
        let (u_event, u_sticky, u_pick, u_score) = (
            rng.r#gen::<f64>(),
            rng.r#gen::<f64>(),
            rng.r#gen::<f64>(),
            rng.r#gen::<f64>(),
        );
        if u_event < cfg.false_positive_rate && !lure_candidates.is_empty() {
            let chosen = if u_sticky < cfg.sticky_prob {
                let goal_hash = fnv1a64(goal_category.as_bytes());
                lure_candidates.iter().copied().max_by_key(|&id| {
                    (mix(self.seed ^ goal_hash, id as u64), std::cmp::Reverse(id))
                })
            } else {
                let k = ((u_pick * lure_candidates.len() as f64) as usize)
                    .min(lure_candidates.len() - 1);
                lure_candidates.get(k).copied()
            };
            if let Some(id) = chosen
                && let Some(blob) = blobs.get(&id)
            {
                let [lo, hi] = cfg.false_positive_score_range;
                let score = lo + (hi - lo) * u_score;
                self.stats.false_goal += 1;
                let fake = detection(
                    view,
                    id,
                    blob,
                    goal_category.to_string(),
                    score,
                    DetectionKind::FalseGoal,
                );
                match out.iter_mut().find(|d| d.object_id == id) {
                    Some(existing) => *existing = fake,
                    None => out.push(fake),
                }
            }
        }
        if let Some(start) = burst {
            let pick = mix(self.seed ^ BURST_PICK_SALT, start);
            let chosen = lure_candidates
                .iter()
                .copied()
                .max_by_key(|&id| (mix(pick, u64::from(id)), std::cmp::Reverse(id)));
            if let Some(id) = chosen
                && let Some(blob) = blobs.get(&id)
            {
                self.stats.burst += 1;
                let fake = detection(
                    view,
                    id,
                    blob,
                    goal_category.to_string(),
                    self.true_like_score(step, id),
                    DetectionKind::Burst,
                );
                match out.iter_mut().find(|d| d.object_id == id) {
                    Some(existing) => *existing = fake,
                    None => out.push(fake),
                }
            }
        }
        out
    }
}

fn collect_blobs(view: &RenderedView) -> BTreeMap<u32, Blob> {
    let w = view.width as usize;
    let mut blobs: BTreeMap<u32, Blob> = BTreeMap::new();
    for (i, (&id, &d)) in view.instance.iter().zip(&view.depth_m).enumerate() {
        if id == 0 {
            continue;
        }
        let (u, v) = ((i % w) as u32, (i / w) as u32);
        let blob = blobs.entry(id).or_insert(Blob {
            pixels: 0,
            lo: [u, v],
            hi: [u, v],
            depths: Vec::new(),
        });
        blob.pixels += 1;
        blob.lo = [blob.lo[0].min(u), blob.lo[1].min(v)];
        blob.hi = [blob.hi[0].max(u), blob.hi[1].max(v)];
        blob.depths.push(d);
    }
    blobs
}

fn detection(
    view: &RenderedView,
    id: u32,
    blob: &Blob,
    label: String,
    score: f64,
    kind: DetectionKind,
) -> SimDetection {
    let w = view.width as usize;
    let mut mask = vec![false; view.instance.len()];
    for v in blob.lo[1]..=blob.hi[1] {
        let row = v as usize * w;
        for u in blob.lo[0]..=blob.hi[0] {
            let i = row + u as usize;
            mask[i] = view.instance[i] == id;
        }
    }
    SimDetection {
        label,
        score,
        bbox: [
            blob.lo[0] as f64,
            blob.lo[1] as f64,
            blob.hi[0] as f64 + 1.0,
            blob.hi[1] as f64 + 1.0,
        ],
        mask_rowmajor: mask,
        object_id: id,
        kind,
    }
}

fn median(values: &[f32]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f32::total_cmp);
    *m as f64
}

/// Box-Muller, because the allowed `rand` has no normal distribution.
fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1 = 1.0 - rng.r#gen::<f64>();
    let u2 = rng.r#gen::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// SplitMix64 finaliser over two words: decorrelates nearby seeds and steps.
fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(31);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform draw in [0, 1) from a hash.
fn unit(h: u64) -> f64 {
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Multiplicative Gaussian depth noise, `d * (1 + sigma * N(0, 1))`, as stereo and ToF error
/// grows with range; invalid (0) pixels stay invalid and no depth turns negative.
pub fn add_depth_noise(depth_m: &mut [f32], sigma_m_per_m: f32, rng: &mut impl Rng) {
    for d in depth_m.iter_mut().filter(|d| **d > 0.0) {
        let z = standard_normal(rng) as f32;
        *d = (*d * (1.0 + sigma_m_per_m * z)).max(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Room, SceneObject};

    fn house(objects: &[(u32, &str)]) -> House {
        House {
            id: "h".into(),
            rooms: vec![Room {
                id: "r".into(),
                room_type: "living_room".into(),
                floor_polygon_m: vec![[0.0, 0.0], [5.0, 0.0], [5.0, 5.0]],
            }],
            walls: vec![],
            objects: objects
                .iter()
                .map(|&(id, category)| SceneObject {
                    id,
                    category: category.into(),
                    center_m: [1.0, 1.0, 0.5],
                    half_extents_m: [0.5; 3],
                    yaw_rad: 0.0,
                })
                .collect(),
        }
    }

    /// A 160x120 view with rectangles `(id, u0, v0, u1, v1, depth)` painted in.
    fn view(rects: &[(u32, u32, u32, u32, u32, f32)]) -> RenderedView {
        let (w, h) = (160u32, 120u32);
        let mut v = RenderedView {
            width: w,
            height: h,
            depth_m: vec![5.0; (w * h) as usize],
            instance: vec![0; (w * h) as usize],
        };
        for &(id, u0, v0, u1, v1, d) in rects {
            for y in v0..v1 {
                for x in u0..u1 {
                    v.instance[(y * w + x) as usize] = id;
                    v.depth_m[(y * w + x) as usize] = d;
                }
            }
        }
        v
    }

    fn quiet() -> DetectorConfig {
        DetectorConfig {
            false_positive_rate: 0.0,
            confusion_rate: 0.0,
            ..DetectorConfig::default()
        }
    }

    #[test]
    fn same_seed_and_step_same_output_in_any_order() {
        let h = house(&[(1, "sofa"), (2, "chair"), (3, "tv")]);
        let v = view(&[
            (1, 0, 0, 60, 60, 2.0),
            (2, 70, 10, 90, 40, 4.0),
            (3, 100, 50, 150, 110, 3.0),
        ]);
        let mut a = NoisyDetector::new(DetectorConfig::default(), 11).unwrap();
        let mut b = NoisyDetector::new(DetectorConfig::default(), 11).unwrap();
        let forward: Vec<_> = (0..50).map(|s| a.detect(&v, &h, "sofa", s)).collect();
        let backward: Vec<_> = (0..50).rev().map(|s| b.detect(&v, &h, "sofa", s)).collect();
        for (s, dets) in forward.iter().enumerate() {
            assert_eq!(dets, &backward[49 - s]);
        }
        let mut c = NoisyDetector::new(DetectorConfig::default(), 12).unwrap();
        let other: Vec<_> = (0..50).map(|s| c.detect(&v, &h, "sofa", s)).collect();
        assert_ne!(forward, other);
    }

    #[test]
    fn far_small_objects_are_missed_more_than_near_large_ones() {
        let h = house(&[(1, "bed"), (2, "plant")]);
        // Bed: 6000 px (31% of the image) at 1.5 m; plant: 64 px at 7 m.
        let v = view(&[(1, 0, 0, 100, 60, 1.5), (2, 140, 100, 148, 108, 7.0)]);
        let mut det = NoisyDetector::new(quiet(), 3).unwrap();
        let (mut bed, mut plant) = (0, 0);
        let frames = 2000;
        for s in 0..frames {
            for d in det.detect(&v, &h, "bed", s) {
                match d.object_id {
                    1 => bed += 1,
                    _ => plant += 1,
                }
            }
        }
        let cfg = quiet();
        let p_bed = 1.0 - cfg.miss_probability(1.5, 6000.0 / 19200.0);
        let p_plant = 1.0 - cfg.miss_probability(7.0, 64.0 / 19200.0);
        let (r_bed, r_plant) = (bed as f64 / frames as f64, plant as f64 / frames as f64);
        assert!((r_bed - p_bed).abs() < 0.03, "bed {r_bed} vs {p_bed}");
        assert!(
            (r_plant - p_plant).abs() < 0.04,
            "plant {r_plant} vs {p_plant}"
        );
        assert!(r_bed > r_plant + 0.3);
    }

    #[test]
    fn confusion_happens_at_the_configured_rate() {
        let h = house(&[(1, "sofa")]);
        let v = view(&[(1, 0, 0, 120, 100, 1.0)]);
        let cfg = DetectorConfig {
            confusion_rate: 0.2,
            false_positive_rate: 0.0,
            ..DetectorConfig::default()
        };
        let mut det = NoisyDetector::new(cfg, 5).unwrap();
        let (mut total, mut confused) = (0, 0);
        let (mut score_ok, mut score_conf) = (0.0, 0.0);
        for s in 0..4000 {
            for d in det.detect(&v, &h, "tv", s) {
                total += 1;
                if d.label != "sofa" {
                    assert!(["armchair", "bed"].contains(&d.label.as_str()));
                    assert_eq!(d.kind, DetectionKind::Confused);
                    confused += 1;
                    score_conf += d.score;
                } else {
                    score_ok += d.score;
                }
            }
        }
        let rate = confused as f64 / total as f64;
        assert!((rate - 0.2).abs() < 0.02, "confusion rate {rate}");
        assert!(score_conf / (confused as f64) < score_ok / ((total - confused) as f64) - 0.15);
    }

    #[test]
    fn false_goals_are_rare_and_sticky() {
        let objects: Vec<(u32, &str)> = (1..=6).map(|i| (i, "box")).chain([(7, "bed")]).collect();
        let h = house(&objects);
        let rects: Vec<_> = (1..=7)
            .map(|i| (i, (i - 1) * 22, 10, (i - 1) * 22 + 20, 60, 2.0))
            .collect();
        let v = view(&rects);
        let cfg = DetectorConfig {
            confusion_rate: 0.0,
            ..DetectorConfig::default()
        };
        let mut det = NoisyDetector::new(cfg.clone(), 9).unwrap();
        let frames = 4000;
        let mut per_object: BTreeMap<u32, usize> = BTreeMap::new();
        for s in 0..frames {
            for d in det.detect(&v, &h, "bed", s) {
                if d.label == "bed" && d.object_id != 7 {
                    assert_eq!(d.kind, DetectionKind::FalseGoal);
                    assert!((0.4..=0.8).contains(&d.score));
                    *per_object.entry(d.object_id).or_default() += 1;
                }
            }
        }
        let total: usize = per_object.values().sum();
        let rate = total as f64 / frames as f64;
        assert!(
            (rate - cfg.false_positive_rate).abs() < 0.012,
            "false goal rate {rate}"
        );
        let top = per_object.values().max().copied().unwrap_or(0) as f64 / total as f64;
        let expected = cfg.sticky_prob + (1.0 - cfg.sticky_prob) / 6.0;
        assert!(
            (top - expected).abs() < 0.1,
            "top distractor share {top} vs {expected}"
        );
        assert_eq!(det.stats().false_goal as usize, total);
    }

    #[test]
    fn mask_and_box_match_the_instance_pixels() {
        let h = house(&[(4, "tv")]);
        let v = view(&[(4, 10, 20, 30, 50, 1.0)]);
        let mut det = NoisyDetector::new(quiet(), 1).unwrap();
        let d = (0..20)
            .flat_map(|s| det.detect(&v, &h, "tv", s))
            .next()
            .unwrap();
        assert_eq!(d.bbox, [10.0, 20.0, 30.0, 50.0]);
        assert_eq!(d.mask_rowmajor.iter().filter(|m| **m).count(), 600);
        assert!(d.mask_rowmajor[25 * 160 + 15] && !d.mask_rowmajor[25 * 160 + 35]);
    }

    #[test]
    fn bad_config_and_bad_view_do_not_panic() {
        let cfg = DetectorConfig {
            confusion_rate: 1.5,
            ..DetectorConfig::default()
        };
        assert!(NoisyDetector::new(cfg, 0).is_err());
        let mut det = NoisyDetector::new(DetectorConfig::default(), 0).unwrap();
        let mut v = view(&[]);
        v.instance.pop();
        assert!(det.detect(&v, &house(&[]), "tv", 0).is_empty());
        let json = serde_json::to_string(det.config()).unwrap();
        let back: DetectorConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(&back, det.config());
    }

    #[test]
    fn depth_noise_is_multiplicative_and_keeps_invalid_pixels() {
        let mut depth = vec![2.0f32; 20_000];
        depth[0] = 0.0;
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        add_depth_noise(&mut depth, 0.01, &mut rng);
        assert_eq!(depth[0], 0.0);
        let vals = &depth[1..];
        let mean = vals.iter().map(|&d| d as f64).sum::<f64>() / vals.len() as f64;
        let sd = (vals.iter().map(|&d| (d as f64 - mean).powi(2)).sum::<f64>() / vals.len() as f64)
            .sqrt();
        assert!(
            (mean - 2.0).abs() < 1e-3 && (sd - 0.02).abs() < 1e-3,
            "mean {mean} sd {sd}"
        );
    }

    #[test]
    fn builtin_lookalikes_are_data_with_reasons() {
        let pairs = builtin_lookalikes();
        assert!(pairs["chair"].contains(&"stool".to_string()));
        assert!(pairs["toilet"].contains(&"sink".to_string()));
        assert_eq!(pairs.len(), 6, "one entry per HM3D goal: {pairs:?}");
        let file: LookAlikeFile = serde_json::from_str(include_str!("lookalikes.json")).unwrap();
        assert!(
            file.pairs
                .iter()
                .all(|p| p.why.len() > 10 && p.goal != p.looks_like)
        );
    }

    #[test]
    fn persistent_lookalikes_pose_as_the_goal_at_true_like_scores() {
        let h = house(&[(1, "stool"), (2, "bed"), (3, "chair")]);
        let v = view(&[(1, 0, 0, 60, 60, 1.5), (2, 70, 0, 150, 60, 2.0)]);
        let cfg = DetectorConfig {
            confusion_rate: 0.0,
            false_positive_rate: 0.0,
            burst_rate: 0.0,
            ..DetectorProfile::Hard.config()
        };
        let mut det = NoisyDetector::new(cfg.clone(), 4).unwrap();
        assert_eq!(det.lookalike_objects(&h, "chair"), vec![1]);
        assert!(
            det.lookalike_objects(&h, "tv").is_empty(),
            "no tv look-alike here"
        );
        let frames = 2000;
        let (mut posing, mut own, mut scores) = (0, 0, 0.0);
        for s in 0..frames {
            for d in det.detect(&v, &h, "chair", s) {
                match (d.object_id, d.kind) {
                    (1, DetectionKind::LookAlike) => {
                        assert_eq!(d.label, "chair");
                        posing += 1;
                        scores += d.score;
                    }
                    (1, DetectionKind::Correct) => own += 1,
                    (2, kind) => assert_eq!(kind, DetectionKind::Correct),
                    other => panic!("unexpected {other:?}"),
                }
            }
        }
        let seen = 1.0 - cfg.miss_probability(1.5, 3600.0 / 19200.0);
        let rate = posing as f64 / frames as f64;
        assert!((rate - 0.8 * seen).abs() < 0.04, "posing rate {rate}");
        assert!(own > 0, "it is still seen as itself in the other frames");
        assert!((scores / posing as f64 - cfg.score_mean).abs() < 0.02);
        // Without the episode draw nothing poses.
        let none = DetectorConfig {
            lookalike_episode_prob: 0.0,
            ..cfg
        };
        let mut det = NoisyDetector::new(none, 4).unwrap();
        assert!(det.lookalike_objects(&h, "chair").is_empty());
    }

    #[test]
    fn bursts_are_short_runs_on_one_object() {
        let objects: Vec<(u32, &str)> = (1..=5).map(|i| (i, "box")).collect();
        let h = house(&objects);
        let rects: Vec<_> = (1..=5)
            .map(|i| (i, (i - 1) * 30, 10, (i - 1) * 30 + 25, 60, 2.0))
            .collect();
        let v = view(&rects);
        let cfg = DetectorConfig {
            burst_rate: 0.03,
            ..DetectorProfile::Clean.config()
        };
        let mut det = NoisyDetector::new(cfg, 21).unwrap();
        let frames = 3000u64;
        let burst: Vec<Option<u32>> = (0..frames)
            .map(|s| {
                let hits: Vec<u32> = det
                    .detect(&v, &h, "bed", s)
                    .into_iter()
                    .filter(|d| d.label == "bed")
                    .inspect(|d| assert_eq!(d.kind, DetectionKind::Burst))
                    .map(|d| d.object_id)
                    .collect();
                assert!(hits.len() <= 1);
                hits.first().copied()
            })
            .collect();
        let mut runs = Vec::new();
        let mut i = 0;
        while i < burst.len() {
            if let Some(id) = burst[i] {
                let mut j = i;
                while j < burst.len() && burst[j] == Some(id) {
                    j += 1;
                }
                runs.push(j - i);
                i = j;
            } else {
                i += 1;
            }
        }
        assert!(runs.len() > 40, "{} bursts", runs.len());
        // Alone each burst lasts 2 or 3 frames; the rare overlapping ones cut or chain.
        let short = runs.iter().filter(|&&r| (2..=3).contains(&r)).count();
        assert!(short * 10 >= runs.len() * 8, "runs {runs:?}");
    }

    #[test]
    fn profiles_and_overrides() {
        let clean = DetectorProfile::Clean.config();
        assert_eq!(clean.false_positive_rate, 0.0);
        assert_eq!(clean.confusion_rate, 0.0);
        assert_eq!(clean.lookalike_episode_prob, 0.0);
        assert_eq!(clean.burst_rate, 0.0);
        let hard = DetectorProfile::Hard.config();
        assert!(hard.burst_rate > 0.0 && hard.lookalike_episode_prob == 1.0);
        let c = DetectorProfile::Hard
            .config_with(Some(r#"{"false_positive_rate": 0.1}"#))
            .unwrap();
        assert_eq!(c.false_positive_rate, 0.1);
        assert_eq!(c.burst_rate, hard.burst_rate);
        let e = DetectorProfile::Default
            .config_with(Some(r#"{"fp_rate": 0.1}"#))
            .unwrap_err();
        assert!(e.to_string().contains("fp_rate"), "{e}");
        assert!(DetectorProfile::Default.config_with(Some("[1]")).is_err());
    }
}
