//! The goal tracker: which goal candidate the agent pursues, whether it believes it, and
//! when it gives it up. One state machine per session:
//!
//! - **Searching**: no candidate pursued (the navigator explores).
//! - **Pursuing** a candidate (the best one: most observed, then nearest, not rejected),
//!   with its counters: the approach watchdog (best distance so far and steps since it
//!   improved), the steps spent close to it without a new sighting, and for `sgnav` the
//!   re-perception evidence. Pursuing another candidate starts its counters afresh.
//!
//! A candidate is believed when the policy's rule holds (`sgnav`: credibility Σ S_k reaches
//! S_thres within N_max observations; the others: enough sightings). It is rejected, for
//! good, when re-perception fails, when it is not seen again within a few steps up close, or
//! when the approach makes no progress; the rejection is reported in that frame's decision.

use super::decision::{GoalCandidate, GoalRejection};
use super::goal::{GoalObject, best_candidate};
use super::policy::Policy;
use crate::graph::OnlineGraph;
use crate::reasoning::sgnav::{SubgraphScore, context_support};
use std::collections::BTreeSet;

/// Steps spent at a candidate without a new sighting before it is rejected.
const VERIFY_STEPS: u32 = 6;
/// Steps an approach may go without getting closer before the candidate is rejected.
const APPROACH_PATIENCE_STEPS: u32 = 40;
/// An approach counts as progress when it gets this much closer.
const APPROACH_PROGRESS_M: f32 = 0.05;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalParams {
    pub policy: Policy,
    /// Sightings a candidate needs to be believed (`fbe`, `random-frontier`, `sgnav-no-rp`).
    pub goal_min_observations: u32,
    /// Detections below this confidence do not make candidates.
    pub goal_min_score: f32,
    /// Re-perception (`sgnav`): credibility needed (S_thres) within N_max observations.
    pub credibility_threshold: f32,
    pub max_verify_observations: u32,
}

/// Re-perception evidence for one candidate: observations so far and Σ S_k.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Evidence {
    observations: u32,
    credibility: f32,
}

/// Approach progress: the best distance so far and the steps since it improved.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Watchdog {
    best_m: f32,
    since: u32,
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    Searching,
    Pursuing {
        id: u32,
        evidence: Option<Evidence>,
        approach: Option<Watchdog>,
        /// Steps spent within stop distance without a new sighting.
        waited_close: Option<u32>,
    },
}

/// What to do about the pursued candidate this frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Assessment {
    /// Believed and close enough: stop, with why.
    Stop { reason: String },
    /// Close but not believed yet: face it and look again.
    Verify { summary: String },
    /// Drive toward it.
    Approach,
    /// It was just rejected: explore instead.
    GiveUp,
}

pub struct GoalTracker {
    p: GoalParams,
    /// The goal as the graph labels objects (synonyms folded).
    goal_label: String,
    /// Goal-labelled objects this frame, from the graph.
    candidates: Vec<GoalObject>,
    /// Candidates given up, with why.
    rejected: Vec<(u32, String)>,
    /// Candidates given up at the frame being decided.
    rejected_this_frame: Vec<GoalRejection>,
    believed: BTreeSet<u32>,
    state: State,
    /// The frame being decided accumulated re-perception credibility.
    reperceived_this_frame: bool,
}

impl GoalTracker {
    pub fn new(p: GoalParams, goal_label: String) -> Self {
        Self {
            p,
            goal_label,
            candidates: Vec::new(),
            rejected: Vec::new(),
            rejected_this_frame: Vec::new(),
            believed: BTreeSet::new(),
            state: State::Searching,
            reperceived_this_frame: false,
        }
    }

    /// Reads this frame's goal-labelled objects (confirmed or not) from the graph.
    pub fn refresh(&mut self, graph: &OnlineGraph) {
        let goal = &self.goal_label;
        let min_score = self.p.goal_min_score;
        let confirmed = graph.objects();
        let unconfirmed = graph.unconfirmed_objects();
        self.candidates = confirmed
            .iter()
            .map(|o| (o, true))
            .chain(unconfirmed.iter().map(|o| (o, false)))
            .filter(|(o, _)| &o.label == goal && o.confidence >= min_score)
            .map(|(o, c)| GoalObject::from_view(o, c))
            .collect();
    }

    fn rejected_ids(&self) -> Vec<u32> {
        self.rejected.iter().map(|(id, _)| *id).collect()
    }

    /// The candidate to go for: most observed, then nearest; rejected ones are skipped.
    pub fn best(&self, xy: [f32; 2]) -> Option<&GoalObject> {
        best_candidate(&self.candidates, &self.rejected_ids(), xy)
    }

    /// Rejections of the frame being decided, taken for its decision.
    pub fn take_rejections(&mut self) -> Vec<GoalRejection> {
        std::mem::take(&mut self.rejected_this_frame)
    }

    /// Whether this frame's decision accumulated re-perception credibility (resets it).
    pub fn take_reperceived(&mut self) -> bool {
        std::mem::take(&mut self.reperceived_this_frame)
    }

    /// `(active, rejected)` candidate positions, for the map image.
    pub fn positions(&self) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
        let rejected = self.rejected_ids();
        let xy = |o: &GoalObject| [o.centroid_m[0], o.centroid_m[1]];
        let (gone, active): (Vec<&GoalObject>, Vec<&GoalObject>) = self
            .candidates
            .iter()
            .partition(|o| rejected.contains(&o.id));
        (
            active.into_iter().map(xy).collect(),
            gone.into_iter().map(xy).collect(),
        )
    }

    fn reject(&mut self, id: u32, reason: String) {
        if !self.rejected.iter().any(|(r, _)| *r == id) {
            if let Some(o) = self.candidates.iter().find(|o| o.id == id) {
                self.rejected_this_frame.push(GoalRejection {
                    node_id: o.node_id.clone(),
                    label: o.label.clone(),
                    position: [f64::from(o.centroid_m[0]), f64::from(o.centroid_m[1])],
                    reason: reason.clone(),
                });
            }
            self.rejected.push((id, reason));
        }
        if matches!(self.state, State::Pursuing { id: p, .. } if p == id) {
            self.state = State::Searching;
        }
    }

    /// The pursuit state for `id`, fresh when another candidate was pursued.
    fn pursue(&mut self, id: u32) -> &mut State {
        if !matches!(self.state, State::Pursuing { id: p, .. } if p == id) {
            self.state = State::Pursuing {
                id,
                evidence: None,
                approach: None,
                waited_close: None,
            };
        }
        &mut self.state
    }

    /// Re-perception (`sgnav`): every frame spent on a candidate is one observation; a frame
    /// that sees it adds S_k = C_k · (context support of the scene graph around it).
    /// `Some(true)` once the sum reaches S_thres, `None` when N_max observations did not get
    /// there (rejected).
    fn reperceive(
        &mut self,
        obj: &GoalObject,
        scores: &[SubgraphScore],
        step: u64,
    ) -> Option<bool> {
        if self.believed.contains(&obj.id) {
            return Some(true);
        }
        self.reperceived_this_frame = true;
        let threshold = self.p.credibility_threshold;
        let max_n = self.p.max_verify_observations;
        let State::Pursuing { evidence, .. } = self.pursue(obj.id) else {
            return None;
        };
        let e = evidence.unwrap_or(Evidence {
            observations: 0,
            credibility: 0.0,
        });
        let n = e.observations + 1;
        let s_k = if obj.last_step == step {
            obj.confidence
                * context_support(scores, [obj.centroid_m[0], obj.centroid_m[1]], &obj.node_id)
        } else {
            0.0
        };
        let credibility = e.credibility + s_k;
        if credibility >= threshold {
            *evidence = None;
            self.believed.insert(obj.id);
            return Some(true);
        }
        if n >= max_n {
            self.reject(
                obj.id,
                format!("credibility {credibility:.2} below {threshold:.2} after {n} observations"),
            );
            return None;
        }
        *evidence = Some(Evidence {
            observations: n,
            credibility,
        });
        Some(false)
    }

    /// Decides about `obj` (the best candidate) at `distance_m` from the agent, stopping
    /// within `stop_m`.
    pub fn assess(
        &mut self,
        obj: &GoalObject,
        distance_m: f32,
        stop_m: f32,
        step: u64,
        scores: &[SubgraphScore],
    ) -> Assessment {
        let sgnav = self.p.policy == Policy::Sgnav;
        let (confirmed, verifying) = if sgnav {
            match self.reperceive(obj, scores, step) {
                Some(believed) => (believed, !believed),
                None => return Assessment::GiveUp,
            }
        } else {
            (obj.observations >= self.p.goal_min_observations, false)
        };
        let threshold = self.p.credibility_threshold;
        let min_obs = self.p.goal_min_observations;
        let State::Pursuing {
            approach,
            waited_close,
            ..
        } = self.pursue(obj.id)
        else {
            return Assessment::GiveUp;
        };
        if distance_m <= stop_m {
            if confirmed {
                let reason = if sgnav {
                    format!(
                        "found {}: credibility reached {threshold:.2} (scene context), {distance_m:.2} m away",
                        obj.label
                    )
                } else {
                    format!(
                        "found {}: seen in {} frames, {distance_m:.2} m away",
                        obj.label, obj.observations
                    )
                };
                return Assessment::Stop { reason };
            }
            let waited = match *waited_close {
                Some(_) if obj.last_step == step => 0,
                Some(n) => n + 1,
                None => 0,
            };
            *waited_close = Some(waited);
            if waited >= VERIFY_STEPS && !verifying {
                self.reject(
                    obj.id,
                    format!("not seen again in {VERIFY_STEPS} steps at {distance_m:.2} m"),
                );
                return Assessment::GiveUp;
            }
            let summary = if verifying {
                format!("re-perceiving {}: accumulating credibility", obj.label)
            } else {
                format!(
                    "re-observing {} ({} of {min_obs} sightings needed)",
                    obj.label, obj.observations
                )
            };
            return Assessment::Verify { summary };
        }
        let w = match *approach {
            Some(w) if distance_m < w.best_m - APPROACH_PROGRESS_M => Watchdog {
                best_m: distance_m,
                since: 0,
            },
            Some(w) => Watchdog {
                best_m: w.best_m,
                since: w.since + 1,
            },
            None => Watchdog {
                best_m: distance_m,
                since: 0,
            },
        };
        *approach = Some(w);
        if w.since > APPROACH_PATIENCE_STEPS {
            self.reject(
                obj.id,
                format!("no progress toward it for {APPROACH_PATIENCE_STEPS} steps"),
            );
            return Assessment::GiveUp;
        }
        Assessment::Approach
    }

    /// The best candidate as the decision reports it, with its belief state.
    pub fn candidate_info(&self, xy: [f32; 2]) -> Option<GoalCandidate> {
        let o = self.best(xy)?;
        let (credibility, threshold, observations) = match self.p.policy {
            Policy::Sgnav => {
                let (n, c) = match &self.state {
                    State::Pursuing {
                        id,
                        evidence: Some(e),
                        ..
                    } if *id == o.id => (e.observations, e.credibility),
                    _ if self.believed.contains(&o.id) => (0, self.p.credibility_threshold),
                    _ => (0, 0.0),
                };
                (f64::from(c), f64::from(self.p.credibility_threshold), n)
            }
            _ => (
                f64::from(o.observations),
                f64::from(self.p.goal_min_observations),
                o.observations,
            ),
        };
        Some(GoalCandidate {
            node_id: o.node_id.clone(),
            label: o.label.clone(),
            credibility,
            threshold,
            observations,
            position: [f64::from(o.centroid_m[0]), f64::from(o.centroid_m[1])],
            distance_m: f64::from(o.footprint_distance_m(xy)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(policy: Policy) -> GoalParams {
        GoalParams {
            policy,
            goal_min_observations: 2,
            goal_min_score: 0.3,
            credibility_threshold: 0.8,
            max_verify_observations: 10,
        }
    }

    fn bed(id: u32, observations: u32, last_step: u64) -> GoalObject {
        GoalObject {
            id,
            node_id: format!("obj-{id}"),
            label: "bed".into(),
            centroid_m: [2.0, 0.0, 0.3],
            min_m: [1.5, -0.5, 0.0],
            max_m: [2.5, 0.5, 0.6],
            observations,
            confidence: 0.9,
            last_step,
            confirmed: true,
        }
    }

    fn tracker(policy: Policy, objects: Vec<GoalObject>) -> GoalTracker {
        let mut t = GoalTracker::new(params(policy), "bed".into());
        t.candidates = objects;
        t
    }

    #[test]
    fn sightings_rule_stops_only_when_believed_and_close() {
        let mut t = tracker(Policy::Fbe, vec![bed(1, 1, 5)]);
        let o = t.best([0.0, 0.0]).cloned().unwrap();
        assert_eq!(t.assess(&o, 3.0, 0.85, 5, &[]), Assessment::Approach);
        assert!(matches!(
            t.assess(&o, 0.5, 0.85, 5, &[]),
            Assessment::Verify { .. }
        ));
        let seen_twice = bed(1, 2, 6);
        assert!(matches!(
            t.assess(&seen_twice, 0.5, 0.85, 6, &[]),
            Assessment::Stop { .. }
        ));
    }

    #[test]
    fn a_candidate_not_seen_again_up_close_is_rejected_and_reported() {
        let mut t = tracker(Policy::SgnavNoRp, vec![bed(1, 1, 5)]);
        let o = t.best([0.0, 0.0]).cloned().unwrap();
        let outcomes: Vec<Assessment> = (6..=12).map(|s| t.assess(&o, 0.5, 0.85, s, &[])).collect();
        assert_eq!(outcomes.last(), Some(&Assessment::GiveUp));
        assert_eq!(
            outcomes
                .iter()
                .filter(|a| **a == Assessment::GiveUp)
                .count(),
            1
        );
        let r = t.take_rejections();
        assert_eq!(r.len(), 1);
        assert!(r[0].reason.contains("not seen again"), "{}", r[0].reason);
        assert!(t.take_rejections().is_empty());
        assert!(t.best([0.0, 0.0]).is_none(), "rejected for good");
        let (active, gone) = t.positions();
        assert!(active.is_empty() && gone.len() == 1);
    }

    #[test]
    fn an_approach_without_progress_gives_up() {
        let mut t = tracker(Policy::Fbe, vec![bed(1, 3, 1)]);
        let o = t.best([0.0, 0.0]).cloned().unwrap();
        let mut last = Assessment::Approach;
        for s in 0..=APPROACH_PATIENCE_STEPS + 1 {
            last = t.assess(&o, 4.0, 0.85, u64::from(s), &[]);
        }
        assert_eq!(last, Assessment::GiveUp);
    }

    #[test]
    fn reperception_accumulates_and_rejects_after_n_max() {
        // No scene context: each sighting adds C_k times the neutral support (1/3).
        let mut t = tracker(Policy::Sgnav, vec![bed(1, 1, 0)]);
        let mut outcomes = Vec::new();
        for step in 1..=10 {
            let o = bed(1, 1, step);
            outcomes.push(t.assess(&o, 3.0, 0.85, step, &[]));
            // Until it is believed (third sighting), every frame re-perceives it.
            assert_eq!(t.take_reperceived(), step <= 3, "step {step}");
            if step == 1 {
                let c = t.candidate_info([0.0, 0.0]).unwrap();
                assert!(
                    (c.credibility - 0.9 / 3.0).abs() < 1e-6,
                    "{}",
                    c.credibility
                );
                assert_eq!(c.observations, 1);
            }
        }
        // 0.3 per frame reaches 0.8 on the third sighting.
        assert_eq!(outcomes[0], Assessment::Approach);
        assert_eq!(outcomes[2], Assessment::Approach);
        let o = bed(1, 1, 11);
        assert!(matches!(
            t.assess(&o, 0.5, 0.85, 11, &[]),
            Assessment::Stop { .. }
        ));
        // A candidate never seen again runs out of observations.
        let mut t = tracker(Policy::Sgnav, vec![bed(2, 1, 0)]);
        let o = bed(2, 1, 0);
        let last = (1..=10).map(|s| t.assess(&o, 3.0, 0.85, s, &[])).last();
        assert_eq!(last, Some(Assessment::GiveUp));
        assert!(
            t.take_rejections()[0]
                .reason
                .contains("after 10 observations")
        );
    }
}
