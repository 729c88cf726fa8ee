//! Goal tracker rules, frame by frame: sightings, misses, views, belief, rejection and
//! re-opening, per policy.

use super::*;

fn params(policy: Policy) -> GoalParams {
    GoalParams {
        policy,
        goal_min_observations: 2,
        goal_min_score: 0.3,
        credibility_threshold: 0.8,
        max_verify_observations: 10,
        min_views: 3,
    }
}

/// A bed 2 m ahead, seen as a bed at `seen` (if any) with `score`.
fn bed(id: u32, seen: Option<u64>, score: f32) -> GoalObject {
    GoalObject {
        id,
        node_id: format!("obj-{id}"),
        label: "bed".into(),
        centroid_m: [2.0, 0.0, 0.3],
        min_m: [1.5, -0.5, 0.0],
        max_m: [2.5, 0.5, 0.6],
        observations: 1,
        confidence: score,
        last_step: seen.unwrap_or(0),
        confirmed: true,
        goal_seen_step: seen,
        goal_score: score,
        other_label_step: None,
    }
}

fn pose(x_m: f32) -> PlanarPose {
    PlanarPose {
        xy_m: [x_m, 0.0],
        yaw_rad: 0.0,
    }
}

/// Where the agent stands at `distance_m` from a candidate in plain sight, as the navigator
/// would measure it with a 0.5 m stand-off and a 0.85 m stop distance.
fn reach(distance_m: f32) -> Reach {
    let range = if distance_m <= 0.5 {
        Range::AtGoal
    } else if distance_m <= 0.85 {
        Range::Close
    } else {
        Range::Far
    };
    Reach {
        distance_m,
        range,
        progress_m: Some(distance_m),
        within_stop: distance_m <= 0.85,
    }
}

struct Script {
    t: GoalTracker,
    step: u64,
}

impl Script {
    fn new(policy: Policy) -> Self {
        Self {
            t: GoalTracker::new(params(policy), "bed".into()),
            step: 0,
        }
    }

    /// One frame: the bed is `seen` (with `score`) or not, should be `visible` or not, the
    /// agent at `x_m`; returns the assessment at `distance_m` (stop within 0.85 m).
    fn frame(
        &mut self,
        seen: bool,
        score: f32,
        visible: bool,
        x_m: f32,
        distance_m: f32,
    ) -> Assessment {
        self.step += 1;
        let step = self.step;
        let o = bed(1, seen.then_some(step), score);
        self.t.candidates = vec![o.clone()];
        self.t.note_visibility(step, |_| visible);
        self.t.observe(step, pose(x_m), &[]);
        self.t.assess(&o, reach(distance_m), step)
    }
}

#[test]
fn sightings_rule_stops_only_when_believed_and_close() {
    let mut s = Script::new(Policy::Fbe);
    assert_eq!(s.frame(true, 0.9, true, 0.0, 3.0), Assessment::Approach);
    assert!(matches!(
        s.frame(false, 0.0, false, 0.0, 0.5),
        Assessment::Verify { .. }
    ));
    assert!(matches!(
        s.frame(true, 0.9, true, 0.0, 0.5),
        Assessment::Stop { .. }
    ));
}

#[test]
fn a_label_seen_briefly_and_then_never_while_in_view_is_rejected_without_rp() {
    for policy in [Policy::Fbe, Policy::SgnavNoRp, Policy::RandomFrontier] {
        let mut s = Script::new(policy);
        // Three sightings from afar, then the object stays in view, never detected again.
        for x in 0..3 {
            assert_eq!(
                s.frame(true, 0.9, true, x as f32 * 0.25, 3.0),
                Assessment::Approach
            );
        }
        let outcomes: Vec<Assessment> = (0..STALE_MISSES)
            .map(|i| s.frame(false, 0.0, true, 1.0 + i as f32 * 0.25, 0.5))
            .collect();
        assert!(
            outcomes
                .iter()
                .all(|a| !matches!(a, Assessment::Stop { .. })),
            "{policy:?}: {outcomes:?}"
        );
        assert_eq!(outcomes.last(), Some(&Assessment::GiveUp), "{policy:?}");
        let r = s.t.take_rejections();
        assert_eq!(r.len(), 1, "{policy:?}");
        assert_eq!(r[0].cause, RejectionCause::Verification);
        assert!(r[0].reason.contains("should be visible"), "{}", r[0].reason);
        assert!(s.t.best([0.0, 0.0]).is_none(), "rejected");
        let (active, gone) = s.t.positions();
        assert!(active.is_empty() && gone.len() == 1);
    }
}

#[test]
fn with_rp_a_brief_label_loses_its_credibility_before_arrival() {
    let mut s = Script::new(Policy::Sgnav);
    for x in 0..3 {
        s.frame(true, 0.9, true, x as f32 * 0.25, 3.0);
    }
    // Believed from afar (1.35 from three views), but every frame of the approach that
    // should see it and does not takes 0.25 away: not believed on arrival, then rejected.
    let outcomes: Vec<Assessment> = (0..7)
        .map(|i| {
            s.frame(
                false,
                0.0,
                true,
                1.0 + i as f32 * 0.25,
                3.0 - i as f32 * 0.4,
            )
        })
        .collect();
    assert!(
        outcomes
            .iter()
            .all(|a| !matches!(a, Assessment::Stop { .. })),
        "{outcomes:?}"
    );
    assert_eq!(outcomes.last(), Some(&Assessment::GiveUp), "{outcomes:?}");
    assert!(
        s.t.take_rejections()[0]
            .reason
            .contains("after 10 observations")
    );
}

#[test]
fn frames_that_cannot_see_it_say_nothing() {
    let mut s = Script::new(Policy::Fbe);
    s.frame(true, 0.9, true, 0.0, 3.0);
    // Out of view for many frames: no miss is charged, so it is still a candidate.
    for _ in 0..20 {
        assert_eq!(s.frame(false, 0.0, false, 0.0, 3.0), Assessment::Approach);
    }
    assert!(s.t.take_rejections().is_empty());
}

#[test]
fn a_candidate_not_seen_again_up_close_is_rejected_and_reported() {
    let mut s = Script::new(Policy::SgnavNoRp);
    s.frame(true, 0.9, true, 0.0, 0.5);
    let outcomes: Vec<Assessment> = (0..VERIFY_STEPS)
        .map(|_| s.frame(false, 0.0, false, 0.0, 0.5))
        .collect();
    assert_eq!(outcomes.last(), Some(&Assessment::GiveUp));
    assert_eq!(
        outcomes
            .iter()
            .filter(|a| **a == Assessment::GiveUp)
            .count(),
        1
    );
    let r = s.t.take_rejections();
    assert!(r[0].reason.contains("not seen again"), "{}", r[0].reason);
    assert!(s.t.take_rejections().is_empty());
}

#[test]
fn an_approach_without_progress_gives_up_as_unreachable() {
    let mut s = Script::new(Policy::Fbe);
    let mut last = Assessment::Approach;
    for _ in 0..=APPROACH_PATIENCE_STEPS + 1 {
        last = s.frame(false, 0.0, false, 0.0, 4.0);
    }
    assert_eq!(last, Assessment::GiveUp);
    assert_eq!(s.t.take_rejections()[0].cause, RejectionCause::Unreachable);
}

#[test]
fn reperception_needs_distinct_views_and_the_threshold() {
    // No scene context: each sighting adds 0.9 · (1/3) / (1/3 + 1/3) = 0.45.
    let mut s = Script::new(Policy::Sgnav);
    // Two sightings reach 0.9 ≥ 0.8, but from two views only: not believed, even up close.
    assert!(matches!(
        s.frame(true, 0.9, true, 0.0, 0.5),
        Assessment::Verify { .. }
    ));
    assert!(s.t.take_reperceived());
    assert!(matches!(
        s.frame(true, 0.9, true, 0.25, 0.5),
        Assessment::Verify { .. }
    ));
    let c = s.t.candidate_info([0.0, 0.0]).unwrap();
    assert!((c.credibility - 0.9).abs() < 1e-5, "{}", c.credibility);
    assert_eq!(c.observations, 2);
    // A third sighting from the same place is not a new view.
    assert!(matches!(
        s.frame(true, 0.9, true, 0.25, 0.5),
        Assessment::Verify { .. }
    ));
    // From a new place it is: believed.
    assert!(matches!(
        s.frame(true, 0.9, true, 0.5, 0.5),
        Assessment::Stop { .. }
    ));
}

#[test]
fn reperception_misses_lower_credibility_and_n_max_rejects() {
    let mut s = Script::new(Policy::Sgnav);
    // Sighted at score 0.4 (weight 0.2) from new views, missed in between.
    let mut last = Assessment::Approach;
    for i in 0..10 {
        last = s.frame(i % 2 == 0, 0.4, true, i as f32 * 0.25, 3.0);
    }
    assert_eq!(last, Assessment::GiveUp);
    let r = s.t.take_rejections();
    assert_eq!(r[0].cause, RejectionCause::Verification);
    assert!(
        r[0].reason.contains("after 10 observations"),
        "{}",
        r[0].reason
    );
}

#[test]
fn a_goal_seen_clearly_from_five_views_is_believed_whatever_the_context() {
    // A context that rules the goal out: every subgraph puts it 30 m away.
    let scores = vec![SubgraphScore {
        center: "obj-9".into(),
        center_label: "stove".into(),
        center_xy_m: [2.5, 0.0],
        distance_m: 30.0,
        p_sub: 1.0 / 30.0,
        reason: String::new(),
        steps: Vec::new(),
        nodes: Vec::new(),
        edges: Vec::new(),
        signature: 9,
        provenance: crate::graph::Provenance::Rule,
        settled: true,
    }];
    let mut t = GoalTracker::new(params(Policy::Sgnav), "bed".into());
    let mut outcomes = Vec::new();
    for step in 1..=5u64 {
        let o = bed(1, Some(step), 0.85);
        t.candidates = vec![o.clone()];
        t.note_visibility(step, |_| true);
        t.observe(step, pose(step as f32 * 0.25), &scores);
        outcomes.push(t.assess(&o, reach(0.5), step));
    }
    assert!(
        outcomes[..4]
            .iter()
            .all(|a| matches!(a, Assessment::Verify { .. })),
        "{outcomes:?}"
    );
    let c = t.candidate_info([0.0, 0.0]).unwrap();
    assert!(
        c.credibility < 0.8,
        "context alone would not get there: {}",
        c.credibility
    );
    assert!(
        matches!(&outcomes[4], Assessment::Stop { reason } if reason.contains("clearly")),
        "{outcomes:?}"
    );
}

#[test]
fn a_rejected_candidate_seen_clearly_again_is_reopened() {
    let mut s = Script::new(Policy::SgnavNoRp);
    s.frame(true, 0.9, true, 0.0, 3.0);
    for _ in 0..STALE_MISSES {
        s.frame(false, 0.0, true, 0.0, 3.0);
    }
    assert_eq!(s.t.take_rejections().len(), 1);
    assert!(s.t.best([0.0, 0.0]).is_none());
    // Two clear views, a miss (which resets), then three clear views: re-opened.
    s.frame(true, 0.9, true, 0.25, 3.0);
    s.frame(true, 0.9, true, 0.5, 3.0);
    s.frame(false, 0.0, true, 0.5, 3.0);
    for i in 0..REOPEN_VIEWS - 1 {
        s.frame(true, 0.9, true, 1.0 + i as f32 * 0.25, 3.0);
        assert!(s.t.best([0.0, 0.0]).is_none(), "not yet");
    }
    s.frame(true, 0.9, true, 2.0, 3.0);
    assert!(s.t.best([0.0, 0.0]).is_some(), "re-opened");
    assert!(matches!(
        s.frame(true, 0.9, true, 2.25, 0.5),
        Assessment::Stop { .. }
    ));
}

#[test]
fn a_believed_candidate_within_the_stop_distance_is_approached_to_the_standoff() {
    let mut s = Script::new(Policy::Fbe);
    s.frame(true, 0.9, true, 0.0, 3.0);
    s.frame(true, 0.9, true, 0.25, 2.0);
    // Believed, in sight at 0.8 m: drive on rather than stop at the edge.
    assert_eq!(s.frame(true, 0.9, true, 0.5, 0.8), Assessment::Approach);
    assert!(matches!(
        s.frame(true, 0.9, true, 0.75, 0.45),
        Assessment::Stop { .. }
    ));
}

#[test]
fn a_believed_candidate_whose_standoff_is_out_of_reach_is_stopped_at_from_close() {
    let mut s = Script::new(Policy::Fbe);
    s.frame(true, 0.9, true, 0.0, 3.0);
    s.frame(true, 0.9, true, 0.0, 2.0);
    let mut outcomes = Vec::new();
    for _ in 0..=CLOSE_PATIENCE_STEPS + 1 {
        outcomes.push(s.frame(true, 0.9, true, 0.5, 0.8));
    }
    let last = outcomes.pop();
    assert!(
        outcomes.iter().all(|a| *a == Assessment::Approach),
        "{outcomes:?}"
    );
    assert!(
        matches!(&last, Some(Assessment::Stop { reason }) if reason.contains("no nearer spot")),
        "{last:?}"
    );
    assert!(s.t.take_rejections().is_empty());
}

#[test]
fn an_approach_that_shortens_its_path_is_progress_even_as_the_straight_line_grows() {
    let mut t = GoalTracker::new(params(Policy::Fbe), "bed".into());
    let mut outcomes = Vec::new();
    // Round a wall: 60 steps with the straight line growing from 2 m to 5 m while the
    // planner's path falls from 12 m to 6 m.
    for step in 1..=60u64 {
        let o = bed(1, Some(step), 0.9);
        t.candidates = vec![o.clone()];
        t.note_visibility(step, |_| false);
        t.observe(step, pose(0.0), &[]);
        let k = step as f32;
        let r = Reach {
            distance_m: 2.0 + k * 0.05,
            range: Range::Far,
            progress_m: Some(12.0 - k * 0.1),
            within_stop: false,
        };
        outcomes.push(t.assess(&o, r, step));
    }
    assert!(
        outcomes.iter().all(|a| *a == Assessment::Approach),
        "{outcomes:?}"
    );
    // The same approach with a path that stops shrinking is given up.
    for step in 61..=61 + u64::from(APPROACH_PATIENCE_STEPS) {
        let o = bed(1, Some(step), 0.9);
        t.candidates = vec![o.clone()];
        t.observe(step, pose(0.0), &[]);
        let r = Reach {
            distance_m: 5.0,
            range: Range::Far,
            progress_m: Some(6.0),
            within_stop: false,
        };
        outcomes.push(t.assess(&o, r, step));
    }
    assert_eq!(outcomes.last(), Some(&Assessment::GiveUp));
    let r = t.take_rejections();
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].cause, RejectionCause::Unreachable);
}

#[test]
fn a_believed_candidate_behind_something_is_stopped_at_when_no_spot_in_sight_is_reached() {
    let mut s = Script::new(Policy::Fbe);
    s.frame(true, 0.9, true, 0.0, 3.0);
    s.frame(true, 0.9, true, 0.0, 2.0);
    let mut outcomes = Vec::new();
    for step in 0..=APPROACH_PATIENCE_STEPS {
        s.step += 1;
        let o = bed(1, Some(s.step), 0.9);
        s.t.candidates = vec![o.clone()];
        s.t.note_visibility(s.step, |_| true);
        s.t.observe(s.step, pose(0.5), &[]);
        let r = Reach {
            distance_m: 0.7,
            range: Range::Far,
            progress_m: Some(3.0),
            within_stop: true,
        };
        outcomes.push((step, s.t.assess(&o, r, s.step)));
    }
    let (_, last) = outcomes.pop().unwrap();
    assert!(outcomes.iter().all(|(_, a)| *a == Assessment::Approach));
    assert!(
        matches!(&last, Assessment::Stop { reason } if reason.contains("no spot in sight")),
        "{last:?}"
    );
}

/// A believed bed approached from `step` at `progress_m` (the planner's path), far away.
fn approach_far(t: &mut GoalTracker, step: u64, progress_m: Option<f32>) -> Assessment {
    let o = bed(1, Some(step), 0.9);
    t.candidates = vec![o.clone()];
    t.note_visibility(step, |_| false);
    t.observe(step, pose(0.0), &[]);
    let r = Reach {
        distance_m: 2.5,
        range: Range::Far,
        progress_m,
        within_stop: false,
    };
    t.assess(&o, r, step)
}

#[test]
fn steps_with_no_known_path_to_it_do_not_count_against_the_approach() {
    let mut t = GoalTracker::new(params(Policy::SgnavNoRp), "bed".into());
    // Seen through a door 2.5 m away, nothing near it mapped as reachable for 60 steps
    // while the agent explores; then a path of 8 m round the wall appears and shortens.
    let mut outcomes: Vec<Assessment> = (1..=60).map(|s| approach_far(&mut t, s, None)).collect();
    outcomes.extend((61..=90).map(|s| approach_far(&mut t, s, Some(8.0 - (s - 60) as f32 * 0.2))));
    assert!(
        outcomes.iter().all(|a| *a == Assessment::Approach),
        "{outcomes:?}"
    );
    assert!(t.take_rejections().is_empty());
    assert!(t.unreachable().is_empty());
}

#[test]
fn a_goal_given_up_as_unreachable_is_reopened_by_a_path_shorter_than_any_it_had() {
    let mut t = GoalTracker::new(params(Policy::Fbe), "bed".into());
    let patience = u64::from(APPROACH_PATIENCE_STEPS);
    let outcomes: Vec<Assessment> = (1..=patience + 2)
        .map(|s| approach_far(&mut t, s, Some(6.0)))
        .collect();
    assert_eq!(outcomes.last(), Some(&Assessment::GiveUp));
    assert_eq!(t.take_rejections()[0].cause, RejectionCause::Unreachable);
    let given_up = t.unreachable();
    assert_eq!(given_up.len(), 1);
    assert_eq!(given_up[0].1, Some(6.0));
    assert!(t.best([0.0, 0.0]).is_none());
    // From about as far as it was given up: still given up.
    assert!(!t.reopen_nearer(1, 6.0 - REOPEN_NEARER_M + 0.1));
    assert!(t.best([0.0, 0.0]).is_none());
    // A way nearer than the approach ever got: pursued again, its sightings kept.
    assert!(t.reopen_nearer(1, 6.0 - REOPEN_NEARER_M - 0.1));
    assert!(t.unreachable().is_empty());
    assert_eq!(t.best([0.0, 0.0]).map(|o| o.id), Some(1));
    assert_eq!(
        approach_far(&mut t, patience + 3, Some(4.5)),
        Assessment::Approach
    );
}

#[test]
fn a_goal_rejected_by_verification_is_not_reopened_by_a_path() {
    let mut s = Script::new(Policy::Fbe);
    s.frame(true, 0.9, true, 0.0, 3.0);
    for i in 0..STALE_MISSES {
        s.frame(false, 0.0, true, 0.25 * i as f32, 3.0);
    }
    assert_eq!(s.t.take_rejections()[0].cause, RejectionCause::Verification);
    assert!(s.t.unreachable().is_empty());
    assert!(!s.t.reopen_nearer(1, 0.1));
    assert!(s.t.best([0.0, 0.0]).is_none());
}
