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

mod config;

pub use config::{DetectorConfig, DetectorProfile, builtin_lookalikes};

#[cfg(test)]
mod tests;
