//! Which frontier to explore next, per policy. `fbe` takes the nearest, `random-frontier` a
//! seeded random one kept until reached (the paper's "w/o SG" baseline), and the scene-graph
//! policies the highest utility
//!
//! U_i = P_fro,i / max_k P_fro,k + w · T(d_i) + w_room · R_i / max_k R_k,
//! P_fro,i = Σ_j P_sub_j / D_ij,
//!
//! with D_ij from subgraph j's centre to frontier i's centroid (the paper's form), d_i the
//! agent's path distance to the frontier and T(d) = 2 · (1 − (clip(d, 0, 11.6) − 1.6) / 10)
//! the travel term of the authors' released code. P_fro is normalised over every reachable
//! frontier so that the terms are on one scale whatever the graph's size; the weight w
//! is `navigation.frontier_travel_weight` (0.5 by default). R_i is the room-level choice the
//! authors' code makes first (which room to search): the goal's prior in the room the
//! frontier lies in or borders, so frontiers in rooms that predict the goal rank up and those
//! in typed rooms that rule it out (a kitchen, for a bed) rank down against untyped space;
//! w_room is `navigation.frontier_room_weight` (1.0 by default). Both weights 0 give the
//! paper's pure P_fro ranking. Frontiers nearer than the minimum distance are used only when nothing
//! else is left, and a chosen frontier is kept while it still exists and is not reached,
//! so the agent does not dither between two, unless the agent has not come nearer to it for
//! [`TARGET_PATIENCE_STEPS`] choices. A frontier still there once the agent has arrived at
//! it ranks after all others from then on (cells within [`REVISIT_RADIUS_M`] of the arrival),
//! for every policy: arriving did not reveal it, so going back would not either.

use super::planning::{BLACKLIST_RADIUS_M, Candidate, FrontierRoom};
use super::policy::Policy;
use crate::geom::distance_m;
use crate::reasoning::sgnav::{SubgraphScore, frontier_score};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Reaching this close to a frontier target counts as arrival.
pub const TARGET_REACHED_M: f32 = 0.35;
/// A frontier whose cell or centroid is this close to the kept target is still it.
const SAME_TARGET_M: f32 = 0.5;

/// A kept target is given up after this many choices in a row that did not bring the agent
/// [`TARGET_PROGRESS_M`] nearer (by path) than it has been: the agent can shuttle between two
/// spots without ever turning two full circles on one, when the planner's path runs where the
/// controller will not step, and would otherwise do so until the step budget ran out. Far
/// more than driving needs: a forward step makes 0.25 m, a half turn is 6 steps, and a path
/// that grows because the map changed is made up in a few steps.
pub const TARGET_PATIENCE_STEPS: u32 = 60;
/// Progress that resets the patience count.
pub const TARGET_PROGRESS_M: f32 = 0.25;

/// Frontier cells this close to a spot where the agent arrived at a target that was still a
/// frontier after the arrival rank after every other frontier. Standing on a frontier does
/// not always reveal it: a level camera sees no floor near its feet (within 1.4 m for the
/// simulator's), and space under or behind furniture stays unknown from every spot, so such
/// a frontier would draw the agent back each time it ranked first from afar, and two of
/// them make it shuttle between them until the budget runs out.
pub const REVISIT_RADIUS_M: f32 = 1.0;

/// The frontier being driven to.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrontierTarget {
    pub point_m: [f32; 2],
    pub reason: String,
    /// Shortest path distance to it so far.
    pub best_distance_m: f32,
    /// Choices since `best_distance_m` last fell by [`TARGET_PROGRESS_M`].
    pub stalled_steps: u32,
}

impl FrontierTarget {
    /// Best distance and stalled count after a choice at path distance `distance_m`.
    fn progress(&self, distance_m: f32) -> (f32, u32) {
        if distance_m <= self.best_distance_m - TARGET_PROGRESS_M {
            (distance_m, 0)
        } else {
            (self.best_distance_m, self.stalled_steps.saturating_add(1))
        }
    }
}

/// The authors' travel term T(d): 2 at 1.6 m, falling by 0.2 per metre to 0 at 11.6 m.
pub fn travel_term(distance_m: f32) -> f32 {
    2.0 * (1.0 - (distance_m.clamp(0.0, 11.6) - 1.6) / 10.0)
}

#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct FrontierSelector {
    policy: Policy,
    travel_weight: f32,
    room_weight: f32,
    min_frontier_distance_m: f32,
    /// Saved as its seed, stream and word position (see [`rng_state`]).
    #[serde(with = "rng_state")]
    rng: ChaCha8Rng,
    target: Option<FrontierTarget>,
    /// Targets given up (no path, or stuck on the way); frontier cells near them are skipped.
    blacklist: Vec<[f32; 2]>,
    /// Targets arrived at that were still frontiers after the arrival (see
    /// [`REVISIT_RADIUS_M`]).
    #[serde(default)]
    arrived_unrevealed: Vec<[f32; 2]>,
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
        room_weight: f32,
    ) -> Self {
        Self {
            policy,
            travel_weight,
            room_weight,
            min_frontier_distance_m,
            rng: ChaCha8Rng::seed_from_u64(seed),
            target: None,
            blacklist: Vec::new(),
            arrived_unrevealed: Vec::new(),
        }
    }

    /// Whether a selector rebuilt from a snapshot has the policy, weights and generator seed
    /// of `fresh`, a new one from the same navigator parameters (its generator's position
    /// and its target and blacklist are state, not setup).
    pub(crate) fn same_setup(&self, fresh: &FrontierSelector) -> bool {
        self.policy == fresh.policy
            && self.travel_weight.to_bits() == fresh.travel_weight.to_bits()
            && self.room_weight.to_bits() == fresh.room_weight.to_bits()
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

    /// Spots where the agent arrived at a frontier target that was still there afterwards.
    pub fn arrived_unrevealed(&self) -> &[[f32; 2]] {
        &self.arrived_unrevealed
    }

    /// Whether `c` lies beside a spot arrived at without revealing the frontier there.
    fn near_arrival(&self, c: &Candidate) -> bool {
        self.arrived_unrevealed
            .iter()
            .any(|p| distance_m(c.cell_m, *p) <= REVISIT_RADIUS_M)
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
        let norms = self
            .uses_scores(scores)
            .then(|| Norms::of(scores, pool.iter()));
        self.score_with(scores, norms, c)
    }

    /// [`FrontierSelector::score`] for every frontier of `pool`, in order, normalising once.
    pub fn scores(&self, scores: &[SubgraphScore], pool: &[Candidate]) -> Vec<f64> {
        let norms = self
            .uses_scores(scores)
            .then(|| Norms::of(scores, pool.iter()));
        pool.iter()
            .map(|c| self.score_with(scores, norms, c))
            .collect()
    }

    /// The score given the pool's normalisers (`None` when the graph is not used).
    fn score_with(&self, scores: &[SubgraphScore], norms: Option<Norms>, c: &Candidate) -> f64 {
        match norms {
            Some(n) => f64::from(self.utility(scores, n, c)),
            None => 1.0 / f64::from(c.distance_m.max(0.05)),
        }
    }

    /// U for `c` given the pool's normalisers.
    fn utility(&self, scores: &[SubgraphScore], norms: Norms, c: &Candidate) -> f32 {
        let p = frontier_score(scores, c.centroid_m);
        let graph = if norms.max_p_fro > 0.0 {
            p / norms.max_p_fro
        } else {
            0.0
        };
        graph
            + self.travel_weight * travel_term(c.distance_m)
            + self.room_weight * room_term(norms, c)
    }

    /// Chooses among reachable `candidates` (non-empty for a choice) and makes it the target;
    /// `None` when there is none, or when the kept target has just been given up for want of
    /// progress and every candidate lies within [`BLACKLIST_RADIUS_M`] of it.
    pub fn choose(
        &mut self,
        candidates: &[Candidate],
        agent_xy_m: [f32; 2],
        scores: &[SubgraphScore],
    ) -> Option<(Candidate, String)> {
        let still_there = self.target.as_ref().and_then(|t| {
            candidates
                .iter()
                .filter(|c| {
                    distance_m(c.cell_m, t.point_m) <= SAME_TARGET_M
                        || distance_m(c.centroid_m, t.point_m) <= SAME_TARGET_M
                })
                .min_by(|a, b| {
                    distance_m(a.cell_m, t.point_m).total_cmp(&distance_m(b.cell_m, t.point_m))
                })
        });
        let kept = match still_there {
            Some(c) if distance_m(c.cell_m, agent_xy_m) <= TARGET_REACHED_M => {
                // Arrived, and the frontier is still there.
                self.arrived_unrevealed.push(c.cell_m);
                None
            }
            other => other.cloned(),
        };
        let progress = match (&kept, &self.target) {
            (Some(c), Some(t)) => Some(t.progress(c.distance_m)),
            _ => None,
        };
        let (kept, progress, dropped) = match progress {
            Some((_, stalled)) if stalled >= TARGET_PATIENCE_STEPS => {
                let dropped = self.target.as_ref().map(|t| t.point_m);
                self.give_up_target();
                (None, None, dropped)
            }
            p => (kept, p, None),
        };
        // The caller left out frontiers near earlier given-up targets; this one's are left
        // out here.
        let fresh =
            |c: &Candidate| dropped.is_none_or(|d| distance_m(c.cell_m, d) > BLACKLIST_RADIUS_M);
        let chosen = match kept {
            Some(c) => c,
            None => {
                // In order of preference: far enough and not beside an unrevealing arrival;
                // not beside one; any.
                let far = |c: &Candidate| c.distance_m >= self.min_frontier_distance_m;
                let tiers: [&dyn Fn(&Candidate) -> bool; 3] = [
                    &|c| fresh(c) && far(c) && !self.near_arrival(c),
                    &|c| fresh(c) && !self.near_arrival(c),
                    &|c| fresh(c),
                ];
                let pool: Vec<&Candidate> = tiers
                    .iter()
                    .map(|keep| candidates.iter().filter(|c| keep(c)).collect::<Vec<_>>())
                    .find(|p| !p.is_empty())
                    .unwrap_or_default();
                let scene_graph = self.uses_scores(scores);
                let pick = match self.policy {
                    Policy::RandomFrontier => {
                        let i = self.rng.gen_range(0..pool.len().max(1));
                        pool.get(i).copied()
                    }
                    // U from P_fro and travel; ties fall back to distance.
                    _ if scene_graph => {
                        // Normalised over every reachable frontier, as the reported scores are.
                        let norms = Norms::of(scores, candidates.iter());
                        pool.iter().copied().max_by(|a, b| {
                            self.utility(scores, norms, a)
                                .total_cmp(&self.utility(scores, norms, b))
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
        let (best_distance_m, stalled_steps) = progress.unwrap_or((chosen.distance_m, 0));
        self.target = Some(FrontierTarget {
            point_m: chosen.cell_m,
            reason: reason.clone(),
            best_distance_m,
            stalled_steps,
        });
        Some((chosen, reason))
    }

    /// Why this frontier, in a sentence.
    fn reason(&self, c: &Candidate, scores: &[SubgraphScore], pool: &[Candidate]) -> String {
        match self.policy {
            Policy::RandomFrontier => format!("random frontier, {:.1} m", c.distance_m),
            Policy::Sgnav | Policy::SgnavNoRp if !scores.is_empty() => {
                let room = match &c.room {
                    Some(FrontierRoom {
                        label: Some(label),
                        goal_prior,
                    }) if self.room_weight > 0.0 => {
                        format!(", in or beside a {label} (goal prior {goal_prior:.2})")
                    }
                    _ => String::new(),
                };
                format!(
                    "frontier scored {:.2} by the scene graph (P_fro {:.2}{room}), {:.1} m",
                    self.score(scores, pool, c),
                    frontier_score(scores, c.centroid_m),
                    c.distance_m
                )
            }
            _ => format!("nearest frontier, {:.1} m", c.distance_m),
        }
    }
}

/// The pool's largest P_fro and R, for normalising.
#[derive(Debug, Clone, Copy)]
struct Norms {
    max_p_fro: f32,
    max_room: f32,
}

impl Norms {
    fn of<'a>(scores: &[SubgraphScore], pool: impl Iterator<Item = &'a Candidate>) -> Self {
        pool.fold(
            Norms {
                max_p_fro: 0.0,
                max_room: 0.0,
            },
            |n, c| Norms {
                max_p_fro: n.max_p_fro.max(frontier_score(scores, c.centroid_m)),
                max_room: n
                    .max_room
                    .max(c.room.as_ref().map_or(0.0, |r| r.goal_prior)),
            },
        )
    }
}

/// R_i / max_k R_k; 0 without room information.
fn room_term(norms: Norms, c: &Candidate) -> f32 {
    match &c.room {
        Some(r) if norms.max_room > 0.0 && r.goal_prior.is_finite() => {
            (r.goal_prior / norms.max_room).clamp(0.0, 1.0)
        }
        _ => 0.0,
    }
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
            room: None,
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
        let mut s = FrontierSelector::new(Policy::Fbe, 0, 1.6, 0.0, 0.0);
        let cs = [cand(0, 1.0, 1.0), cand(1, 3.0, 3.0), cand(2, -2.0, 2.0)];
        let (c, reason) = s.choose(&cs, [0.0, 0.0], &[]).unwrap();
        assert_eq!(c.id, 2, "the 1 m frontier is below the minimum");
        assert_eq!(reason, "nearest frontier, 2.0 m");
        // Only near frontiers left: the nearest of them.
        let mut s = FrontierSelector::new(Policy::Fbe, 0, 1.6, 0.0, 0.0);
        assert_eq!(s.choose(&cs[..1], [0.0, 0.0], &[]).unwrap().0.id, 0);
        assert!(s.choose(&[], [0.0, 0.0], &[]).is_none());
    }

    #[test]
    fn a_chosen_frontier_is_kept_until_reached_or_gone() {
        let mut s = FrontierSelector::new(Policy::Fbe, 0, 0.0, 0.0, 0.0);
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
    fn a_frontier_still_there_after_arriving_ranks_after_the_others() {
        let pick = |s: &mut FrontierSelector, cs: &[Candidate], at: [f32; 2]| {
            s.choose(cs, at, &[]).map(|(c, _)| c.id)
        };
        let near = |d: f32| cand(0, 2.0, d);
        let far = |d: f32| cand(1, -6.0, d);
        let mut s = FrontierSelector::new(Policy::Fbe, 0, 0.0, 0.0, 0.0);
        assert_eq!(pick(&mut s, &[near(2.0), far(6.0)], [0.0, 0.0]), Some(0));
        // Arrived beside it and it is still a frontier: the other is chosen.
        assert_eq!(pick(&mut s, &[near(0.1), far(8.0)], [1.9, 0.0]), Some(1));
        assert_eq!(s.arrived_unrevealed(), &[[2.0, 0.0]]);
        // With no target kept, the unrevealed one is nearest but ranks after the other;
        // once the other is gone it is all there is.
        let mut fresh = FrontierSelector::new(Policy::Fbe, 0, 0.0, 0.0, 0.0);
        fresh.arrived_unrevealed = s.arrived_unrevealed.clone();
        assert_eq!(
            pick(&mut fresh, &[near(2.0), far(6.0)], [0.0, 0.0]),
            Some(1)
        );
        fresh.target = None;
        assert_eq!(pick(&mut fresh, &[near(2.0)], [0.0, 0.0]), Some(0));
        // A frontier that vanished on arrival leaves nothing behind.
        let mut s = FrontierSelector::new(Policy::Fbe, 0, 0.0, 0.0, 0.0);
        assert_eq!(pick(&mut s, &[near(2.0), far(6.0)], [0.0, 0.0]), Some(0));
        assert_eq!(pick(&mut s, &[far(8.0)], [1.9, 0.0]), Some(1));
        assert!(s.arrived_unrevealed().is_empty());
    }

    #[test]
    fn a_target_not_come_nearer_to_is_given_up() {
        let mut s = FrontierSelector::new(Policy::Fbe, 0, 0.0, 0.0, 0.0);
        let cs = |d: f32| [cand(0, 3.0, d), cand(1, -5.0, 5.0)];
        assert_eq!(s.choose(&cs(3.0), [0.0, 0.0], &[]).unwrap().0.id, 0);
        // Shuttling: the path distance swings between 2.9 m and 3.2 m, never 0.25 m below
        // the best, so the patience runs out and the other frontier is chosen.
        let mut ids = Vec::new();
        for k in 0..TARGET_PATIENCE_STEPS {
            let d = if k % 2 == 0 { 3.2 } else { 2.9 };
            ids.push(s.choose(&cs(d), [0.0, 0.0], &[]).unwrap().0.id);
        }
        assert!(ids[..ids.len() - 1].iter().all(|&id| id == 0), "{ids:?}");
        assert_eq!(ids.last(), Some(&1));
        assert_eq!(s.blacklist(), &[[3.0, 0.0]]);
        // Progress resets the count: a target approached 0.25 m at a time is kept.
        let mut s = FrontierSelector::new(Policy::Fbe, 0, 0.0, 0.0, 0.0);
        let far = |d: f32| [cand(0, 3.0, d), cand(1, -5.0, 50.0)];
        for k in 0..3 * TARGET_PATIENCE_STEPS {
            let d = 40.0 - 0.25 * (k / 50) as f32;
            assert_eq!(
                s.choose(&far(d), [0.0, 0.0], &[]).unwrap().0.id,
                0,
                "step {k}"
            );
        }
        assert!(s.blacklist().is_empty());
    }

    #[test]
    fn scene_graph_policies_follow_the_score() {
        let mut s = FrontierSelector::new(Policy::SgnavNoRp, 0, 0.0, 0.0, 0.0);
        let cs = [cand(0, 1.0, 1.0), cand(1, 6.0, 6.0)];
        // A likely subgraph right next to the far frontier.
        let scores = [score_at(6.2, 0.9), score_at(0.0, 0.05)];
        let (c, reason) = s.choose(&cs, [0.0, 0.0], &scores).unwrap();
        assert_eq!(c.id, 1);
        assert!(reason.starts_with("frontier scored"), "{reason}");
        assert!(s.score(&scores, &cs, &cs[1]) > s.score(&scores, &cs, &cs[0]));
        // Without scores it is nearest-first.
        let mut s = FrontierSelector::new(Policy::Sgnav, 0, 0.0, 0.0, 0.0);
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
            let mut s = FrontierSelector::new(Policy::Sgnav, 0, 0.0, w, 0.0);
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
    fn the_room_term_leaves_rooms_that_rule_the_goal_out() {
        let room = |label: Option<&str>, goal_prior: f32| {
            Some(FrontierRoom {
                label: label.map(str::to_string),
                goal_prior,
            })
        };
        // Looking for a bed: frontier 0 is 2 m away inside a kitchen (prior 0.01, typed with
        // confidence 0.8, so R = 0.8 · 0.01 + 0.2 · 0.1), frontier 1 is 4 m away in untyped
        // space (R = 0.1).
        let mut kitchen = cand(0, 2.0, 2.0);
        kitchen.room = room(Some("kitchen"), 0.028);
        let mut open = cand(1, -4.0, 4.0);
        open.room = room(None, 0.1);
        let cs = [kitchen, open];
        // One subgraph far off, about as far from every frontier.
        let mut far = score_at(0.0, 0.5);
        far.center_xy_m = [0.0, 100.0];
        let scores = [far];
        let pick = |room_weight: f32| {
            let mut s = FrontierSelector::new(Policy::SgnavNoRp, 0, 0.0, 0.5, room_weight);
            s.choose(&cs, [0.0, 0.0], &scores).unwrap()
        };
        assert_eq!(
            pick(0.0).0.id,
            0,
            "without the room term the nearer one wins"
        );
        let (c, _) = pick(1.0);
        assert_eq!(c.id, 1, "the room term outweighs 2 m of travel");
        // A frontier beside a bedroom beats untyped space, and the reason names the room.
        let mut bedroom = cand(2, 6.0, 6.0);
        bedroom.room = room(Some("bedroom"), 0.8);
        let cs = [cs[0].clone(), cs[1].clone(), bedroom];
        let mut s = FrontierSelector::new(Policy::SgnavNoRp, 0, 0.0, 0.5, 1.0);
        let (c, reason) = s.choose(&cs, [0.0, 0.0], &scores).unwrap();
        assert_eq!(c.id, 2);
        assert!(
            reason.contains("beside a bedroom (goal prior 0.80)"),
            "{reason}"
        );
        // fbe ignores rooms.
        let mut s = FrontierSelector::new(Policy::Fbe, 0, 0.0, 0.5, 1.0);
        assert_eq!(s.choose(&cs, [0.0, 0.0], &scores).unwrap().0.id, 0);
    }

    #[test]
    fn random_frontier_is_seeded() {
        let cs: Vec<Candidate> = (0..8)
            .map(|i| cand(i, i as f32 * 2.0, 2.0 + i as f32))
            .collect();
        let picks = |seed| {
            let mut s = FrontierSelector::new(Policy::RandomFrontier, seed, 0.0, 0.0, 0.0);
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
            let mut a = FrontierSelector::new(Policy::RandomFrontier, 9, 0.0, 0.0, 0.0);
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
            assert!(b.same_setup(&FrontierSelector::new(
                Policy::RandomFrontier,
                9,
                0.0,
                0.0,
                0.0
            )));
        }
    }
}
