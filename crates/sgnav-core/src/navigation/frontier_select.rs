//! Which frontier to explore next, per policy. `fbe` takes the nearest, `random-frontier` a
//! seeded random one kept until reached (the paper's "w/o SG" baseline), and the scene-graph
//! policies the highest utility
//!
//! U_i = P_fro,i / max_k P_fro,k + w · T(d_i),  P_fro,i = Σ_j P_sub_j / D_ij,
//!
//! with D_ij from subgraph j's centre to frontier i's centroid (the paper's form), d_i the
//! agent's path distance to the frontier and T(d) = 2 · (1 − (clip(d, 0, 11.6) − 1.6) / 10)
//! the travel term of the authors' released code. P_fro is normalised over every reachable
//! frontier so that the two terms are on one scale whatever the graph's size; the weight w
//! is `navigation.frontier_travel_weight` (0.5 by default; 0 gives the paper's pure
//! P_fro ranking). Frontiers nearer than the minimum distance are used only when nothing
//! else is left, and a chosen frontier is kept while it still exists and is not reached,
//! so the agent does not dither between two.

use super::planning::Candidate;
use super::policy::Policy;
use crate::geom::distance_m;
use crate::reasoning::sgnav::{SubgraphScore, frontier_score};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Reaching this close to a frontier target counts as arrival.
pub const TARGET_REACHED_M: f32 = 0.35;
/// A frontier whose cell or centroid is this close to the kept target is still it.
const SAME_TARGET_M: f32 = 0.5;

/// The frontier being driven to.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrontierTarget {
    pub point_m: [f32; 2],
    pub reason: String,
}

/// The authors' travel term T(d): 2 at 1.6 m, falling by 0.2 per metre to 0 at 11.6 m.
pub fn travel_term(distance_m: f32) -> f32 {
    2.0 * (1.0 - (distance_m.clamp(0.0, 11.6) - 1.6) / 10.0)
}

#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct FrontierSelector {
    policy: Policy,
    travel_weight: f32,
    min_frontier_distance_m: f32,
    /// Saved as its seed, stream and word position (see [`rng_state`]).
    #[serde(with = "rng_state")]
    rng: ChaCha8Rng,
    target: Option<FrontierTarget>,
    /// Targets given up (no path, or stuck on the way); frontier cells near them are skipped.
    blacklist: Vec<[f32; 2]>,
}

/// Serde for the selector's generator as its exact position: the 32-byte seed, the stream
/// and the word position (32-bit words consumed since the start of the stream). A generator
/// rebuilt from them yields the same numbers the saved one would have yielded next.
mod rng_state {
    use rand_chacha::ChaCha8Rng;
    use rand_chacha::rand_core::SeedableRng;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(rng: &ChaCha8Rng, s: S) -> Result<S::Ok, S::Error> {
        (rng.get_seed(), rng.get_stream(), rng.get_word_pos()).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<ChaCha8Rng, D::Error> {
        let (seed, stream, word_pos) = <([u8; 32], u64, u128)>::deserialize(d)?;
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(stream);
        rng.set_word_pos(word_pos);
        Ok(rng)
    }
}

impl FrontierSelector {
    pub fn new(
        policy: Policy,
        seed: u64,
        min_frontier_distance_m: f32,
        travel_weight: f32,
    ) -> Self {
        Self {
            policy,
            travel_weight,
            min_frontier_distance_m,
            rng: ChaCha8Rng::seed_from_u64(seed),
            target: None,
            blacklist: Vec::new(),
        }
    }

    /// Whether a selector rebuilt from a snapshot has the policy, weights and generator seed
    /// of `fresh`, a new one from the same navigator parameters (its generator's position
    /// and its target and blacklist are state, not setup).
    pub(crate) fn same_setup(&self, fresh: &FrontierSelector) -> bool {
        self.policy == fresh.policy
            && self.travel_weight.to_bits() == fresh.travel_weight.to_bits()
            && self.min_frontier_distance_m.to_bits() == fresh.min_frontier_distance_m.to_bits()
            && self.rng.get_seed() == fresh.rng.get_seed()
            && self.rng.get_stream() == fresh.rng.get_stream()
    }

    pub fn target(&self) -> Option<&FrontierTarget> {
        self.target.as_ref()
    }

    pub fn blacklist(&self) -> &[[f32; 2]] {
        &self.blacklist
    }

    /// Gives up the current target (the agent got stuck on the way to it).
    pub fn give_up_target(&mut self) {
        if let Some(t) = self.target.take() {
            self.blacklist.push(t.point_m);
        }
    }

    /// Gives up a chosen frontier no path reaches.
    pub fn blacklist_unreachable(&mut self, point_m: [f32; 2]) {
        self.blacklist.push(point_m);
        self.target = None;
    }

    /// Whether `policy` ranks frontiers by the scene graph (and has scores to do it).
    pub fn uses_scores(&self, scores: &[SubgraphScore]) -> bool {
        matches!(self.policy, Policy::Sgnav | Policy::SgnavNoRp) && !scores.is_empty()
    }

    /// The score a frontier is ranked by among `pool`: the utility U for the scene-graph
    /// policies, 1 / distance otherwise.
    pub fn score(&self, scores: &[SubgraphScore], pool: &[Candidate], c: &Candidate) -> f64 {
        let max = self
            .uses_scores(scores)
            .then(|| max_p_fro(scores, pool.iter()));
        self.score_with(scores, max, c)
    }

    /// [`FrontierSelector::score`] for every frontier of `pool`, in order, normalising once.
    pub fn scores(&self, scores: &[SubgraphScore], pool: &[Candidate]) -> Vec<f64> {
        let max = self
            .uses_scores(scores)
            .then(|| max_p_fro(scores, pool.iter()));
        pool.iter()
            .map(|c| self.score_with(scores, max, c))
            .collect()
    }

    /// The score given the pool's largest P_fro (`None` when the graph is not used).
    fn score_with(&self, scores: &[SubgraphScore], max_p_fro: Option<f32>, c: &Candidate) -> f64 {
        match max_p_fro {
            Some(max) => f64::from(self.utility(scores, max, c)),
            None => 1.0 / f64::from(c.distance_m.max(0.05)),
        }
    }

    /// U for `c` given the pool's largest P_fro.
    fn utility(&self, scores: &[SubgraphScore], max_p_fro: f32, c: &Candidate) -> f32 {
        let p = frontier_score(scores, c.centroid_m);
        let graph = if max_p_fro > 0.0 { p / max_p_fro } else { 0.0 };
        graph + self.travel_weight * travel_term(c.distance_m)
    }

    /// Chooses among reachable `candidates` (non-empty for a choice) and makes it the target;
    /// `None` when there is none.
    pub fn choose(
        &mut self,
        candidates: &[Candidate],
        agent_xy_m: [f32; 2],
        scores: &[SubgraphScore],
    ) -> Option<(Candidate, String)> {
        let kept = self.target.as_ref().and_then(|t| {
            candidates
                .iter()
                .filter(|c| {
                    distance_m(c.cell_m, t.point_m) <= SAME_TARGET_M
                        || distance_m(c.centroid_m, t.point_m) <= SAME_TARGET_M
                })
                .min_by(|a, b| {
                    distance_m(a.cell_m, t.point_m).total_cmp(&distance_m(b.cell_m, t.point_m))
                })
                .filter(|c| distance_m(c.cell_m, agent_xy_m) > TARGET_REACHED_M)
                .cloned()
        });
        let chosen = match kept {
            Some(c) => c,
            None => {
                let far: Vec<&Candidate> = candidates
                    .iter()
                    .filter(|c| c.distance_m >= self.min_frontier_distance_m)
                    .collect();
                let pool: Vec<&Candidate> = if far.is_empty() {
                    candidates.iter().collect()
                } else {
                    far
                };
                let scene_graph = self.uses_scores(scores);
                let pick = match self.policy {
                    Policy::RandomFrontier => {
                        let i = self.rng.gen_range(0..pool.len().max(1));
                        pool.get(i).copied()
                    }
                    // U from P_fro and travel; ties fall back to distance.
                    _ if scene_graph => {
                        // Normalised over every reachable frontier, as the reported scores are.
                        let max = max_p_fro(scores, candidates.iter());
                        pool.iter().copied().max_by(|a, b| {
                            self.utility(scores, max, a)
                                .total_cmp(&self.utility(scores, max, b))
                                .then(b.distance_m.total_cmp(&a.distance_m))
                        })
                    }
                    _ => pool
                        .iter()
                        .copied()
                        .min_by(|a, b| a.distance_m.total_cmp(&b.distance_m)),
                };
                pick?.clone()
            }
        };
        let reason = self.reason(&chosen, scores, candidates);
        self.target = Some(FrontierTarget {
            point_m: chosen.cell_m,
            reason: reason.clone(),
        });
        Some((chosen, reason))
    }

    /// Why this frontier, in a sentence.
    fn reason(&self, c: &Candidate, scores: &[SubgraphScore], pool: &[Candidate]) -> String {
        match self.policy {
            Policy::RandomFrontier => format!("random frontier, {:.1} m", c.distance_m),
            Policy::Sgnav | Policy::SgnavNoRp if !scores.is_empty() => format!(
                "frontier scored {:.2} by the scene graph (P_fro {:.2}), {:.1} m",
                self.score(scores, pool, c),
                frontier_score(scores, c.centroid_m),
                c.distance_m
            ),
            _ => format!("nearest frontier, {:.1} m", c.distance_m),
        }
    }
}

/// The largest P_fro among `pool`, for normalising.
fn max_p_fro<'a>(scores: &[SubgraphScore], pool: impl Iterator<Item = &'a Candidate>) -> f32 {
    pool.map(|c| frontier_score(scores, c.centroid_m))
        .fold(0.0, f32::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Provenance;

    fn cand(id: u32, x: f32, distance_m: f32) -> Candidate {
        Candidate {
            id,
            cell: (0, 0),
            cell_m: [x, 0.0],
            centroid_m: [x, 0.3],
            distance_m,
        }
    }

    fn score_at(x: f32, p_sub: f32) -> SubgraphScore {
        SubgraphScore {
            center: format!("o{x}"),
            center_label: "sink".into(),
            center_xy_m: [x, 0.0],
            distance_m: 1.0 / p_sub,
            p_sub,
            reason: String::new(),
            steps: Vec::new(),
            nodes: vec![],
            edges: vec![],
            signature: 0,
            provenance: Provenance::Rule,
            settled: true,
        }
    }

    #[test]
    fn fbe_takes_the_nearest_beyond_the_minimum_distance() {
        let mut s = FrontierSelector::new(Policy::Fbe, 0, 1.6, 0.0);
        let cs = [cand(0, 1.0, 1.0), cand(1, 3.0, 3.0), cand(2, -2.0, 2.0)];
        let (c, reason) = s.choose(&cs, [0.0, 0.0], &[]).unwrap();
        assert_eq!(c.id, 2, "the 1 m frontier is below the minimum");
        assert_eq!(reason, "nearest frontier, 2.0 m");
        // Only near frontiers left: the nearest of them.
        let mut s = FrontierSelector::new(Policy::Fbe, 0, 1.6, 0.0);
        assert_eq!(s.choose(&cs[..1], [0.0, 0.0], &[]).unwrap().0.id, 0);
        assert!(s.choose(&[], [0.0, 0.0], &[]).is_none());
    }

    #[test]
    fn a_chosen_frontier_is_kept_until_reached_or_gone() {
        let mut s = FrontierSelector::new(Policy::Fbe, 0, 0.0, 0.0);
        let cs = [cand(0, 2.0, 2.0), cand(1, 5.0, 5.0)];
        assert_eq!(s.choose(&cs, [0.0, 0.0], &[]).unwrap().0.id, 0);
        // A nearer frontier appears; the kept one still exists and is not reached.
        let more = [cand(0, 2.0, 2.0), cand(1, 5.0, 5.0), cand(2, -1.0, 1.0)];
        assert_eq!(s.choose(&more, [0.0, 0.0], &[]).unwrap().0.id, 0);
        // Reached: choose again.
        assert_eq!(s.choose(&more, [1.9, 0.0], &[]).unwrap().0.id, 2);
        s.give_up_target();
        assert_eq!(s.blacklist().len(), 1);
        assert!(s.target().is_none());
    }

    #[test]
    fn scene_graph_policies_follow_the_score() {
        let mut s = FrontierSelector::new(Policy::SgnavNoRp, 0, 0.0, 0.0);
        let cs = [cand(0, 1.0, 1.0), cand(1, 6.0, 6.0)];
        // A likely subgraph right next to the far frontier.
        let scores = [score_at(6.2, 0.9), score_at(0.0, 0.05)];
        let (c, reason) = s.choose(&cs, [0.0, 0.0], &scores).unwrap();
        assert_eq!(c.id, 1);
        assert!(reason.starts_with("frontier scored"), "{reason}");
        assert!(s.score(&scores, &cs, &cs[1]) > s.score(&scores, &cs, &cs[0]));
        // Without scores it is nearest-first.
        let mut s = FrontierSelector::new(Policy::Sgnav, 0, 0.0, 0.0);
        assert_eq!(s.choose(&cs, [0.0, 0.0], &[]).unwrap().0.id, 0);
    }

    #[test]
    fn the_travel_term_trades_graph_preference_for_distance() {
        assert!((travel_term(1.6) - 2.0).abs() < 1e-6);
        assert!((travel_term(11.6) - 0.0).abs() < 1e-6);
        assert!((travel_term(50.0) - 0.0).abs() < 1e-6);
        assert!((travel_term(6.6) - 1.0).abs() < 1e-6);
        // The far frontier has the better graph score (1.0 normalised against ~0.3).
        let cs = [cand(0, 1.0, 1.0), cand(1, 9.0, 9.0)];
        let scores = [score_at(9.2, 0.9), score_at(0.0, 0.3)];
        let pick = |w: f32| {
            let mut s = FrontierSelector::new(Policy::Sgnav, 0, 0.0, w);
            s.choose(&cs, [0.0, 0.0], &scores).unwrap().0.id
        };
        assert_eq!(pick(0.0), 1, "the paper's form follows the graph alone");
        assert_eq!(
            pick(0.5),
            0,
            "8 m farther costs 0.8 at w = 0.5, more than the graph gains"
        );
        assert_eq!(pick(0.05), 1);
    }

    #[test]
    fn random_frontier_is_seeded() {
        let cs: Vec<Candidate> = (0..8)
            .map(|i| cand(i, i as f32 * 2.0, 2.0 + i as f32))
            .collect();
        let picks = |seed| {
            let mut s = FrontierSelector::new(Policy::RandomFrontier, seed, 0.0, 0.0);
            (0..5)
                .map(|_| {
                    let id = s.choose(&cs, [0.0, 0.0], &[]).unwrap().0.id;
                    s.give_up_target();
                    id
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(picks(3), picks(3));
        assert_ne!(picks(3), picks(4));
    }

    #[test]
    fn a_saved_generator_continues_where_it_stopped() {
        // One-word draws before the save, so the saved position can be any word of the
        // generator's buffered blocks (odd ones and block ends included); the draws after
        // it mix one-word (`u32`) and two-word (`u64`) reads.
        for words in [0usize, 1, 7, 16, 33, 64, 65, 1001] {
            let mut a = FrontierSelector::new(Policy::RandomFrontier, 9, 0.0, 0.0);
            for _ in 0..words {
                let _: u32 = a.rng.r#gen();
            }
            let bytes = postcard::to_allocvec(&a).unwrap();
            let mut b: FrontierSelector = postcard::from_bytes(&bytes).unwrap();
            let next = |s: &mut FrontierSelector| {
                (0..100)
                    .map(|i| {
                        if i % 3 == 0 {
                            u64::from(s.rng.r#gen::<u32>())
                        } else {
                            s.rng.r#gen::<u64>()
                        }
                    })
                    .collect::<Vec<_>>()
            };
            assert_eq!(next(&mut a), next(&mut b), "after {words} words");
            assert!(b.same_setup(&FrontierSelector::new(Policy::RandomFrontier, 9, 0.0, 0.0)));
        }
    }
}
