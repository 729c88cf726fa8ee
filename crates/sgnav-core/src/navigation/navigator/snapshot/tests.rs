//! Snapshot tests: a restored navigator continues exactly as the original (several cut
//! points, policies and reasoners), snapshots are stable, and bad bytes are refused.

use super::super::{NavParams, Navigator};
use super::{HEADER_BYTES, SNAPSHOT_FORMAT_VERSION, SavedNavigator, SnapshotError, checksum};
use crate::geom::Intrinsics;
use crate::graph::{GraphConfig, NodeKind, Provenance, Subgraph};
use crate::mapping::{FmmSolver, GridSpec, IntegrateParams};
use crate::navigation::{Decision, Mode, Policy, Timings};
use crate::perception::LiftParams;
use crate::reasoning::{CotAnswer, EmbeddedReasoner, Judged, Reasoner};
use proptest::prelude::*;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use world::World;

mod world;

fn params(policy: Policy, camera: Intrinsics) -> NavParams {
    NavParams {
        goal_label: "toilet".to_string(),
        policy,
        seed: 11,
        max_steps: 500,
        success_distance_m: 1.0,
        camera,
        agent_radius_m: 0.18,
        camera_height_m: crate::mapping::bench_support::CAMERA_HEIGHT_M,
        forward_step_m: 0.25,
        turn_rad: 30f32.to_radians(),
        grid: GridSpec::default(),
        integrate: IntegrateParams::default(),
        lift: LiftParams::default(),
        min_frontier_cells: 8,
        min_frontier_distance_m: 1.6,
        look_around: true,
        lookahead_m: 0.5,
        heading_tolerance_rad: 16f32.to_radians(),
        collision_threshold_m: 0.08,
        goal_min_observations: 2,
        goal_min_score: 0.3,
        credibility_threshold: 0.8,
        max_verify_observations: 10,
        reperception_min_views: 3,
        frontier_travel_weight: 0.5,
        frontier_room_weight: 1.0,
        graph: GraphConfig::default(),
        fmm_solver: FmmSolver::default(),
    }
}

fn world() -> World {
    World::new(0.25, 30f32.to_radians(), 0.18)
}

fn embedded() -> Arc<dyn Reasoner> {
    Arc::new(EmbeddedReasoner::builtin().unwrap())
}

/// The embedded reasoner, answering the way an LLM-backed reasoner does while requests are
/// in flight: until frame `settle_frame` (read from `clock`, which the test sets before
/// each frame) relation batches wait, and every room type and half of the
/// chains of thought (by signature) get a provisional stand-in that differs from the final
/// answer (another room type, twice the distance); from then on, the final answers. Two navigators sharing it and the clock see the same
/// answers.
struct Provisional {
    inner: EmbeddedReasoner,
    clock: Arc<AtomicU64>,
    settle_frame: u64,
}

impl Provisional {
    fn settled(&self) -> bool {
        self.clock.load(Ordering::SeqCst) >= self.settle_frame
    }
}

impl Reasoner for Provisional {
    fn relations(&self, pairs: &[(String, String)]) -> Vec<Option<String>> {
        self.inner.relations(pairs)
    }
    fn room_type(&self, object_labels: &[String]) -> Option<(String, f32)> {
        self.inner.room_type(object_labels)
    }
    fn distance_m(&self, object: &str, goal: &str) -> f32 {
        self.inner.distance_m(object, goal)
    }
    fn room_prior(&self, room_type: &str, goal: &str) -> f32 {
        self.inner.room_prior(room_type, goal)
    }
    fn relations_judged(&self, pairs: &[(String, String)]) -> Judged<Vec<Option<String>>> {
        Judged {
            value: self.inner.relations(pairs),
            settled: self.settled(),
            provenance: Provenance::Llm,
        }
    }
    fn room_type_judged(&self, object_labels: &[String]) -> Judged<Option<(String, f32)>> {
        if self.settled() {
            return Judged::settled(self.inner.room_type(object_labels), Provenance::Llm);
        }
        Judged {
            value: Some(("kitchen".to_string(), 0.4)),
            settled: false,
            provenance: Provenance::Rule,
        }
    }
    fn chain_of_thought(&self, subgraph: &Subgraph, goal: &str) -> Judged<CotAnswer> {
        let mut j = self.inner.chain_of_thought(subgraph, goal);
        if !self.settled() && subgraph.signature % 2 == 1 {
            j.settled = false;
            j.value.distance_m *= 2.0;
        }
        j
    }
}

/// What a continuation test runs: the policy, the goal and the reasoner, with the clock a
/// [`Provisional`] reasoner reads (set to the frame index before each frame).
struct Case {
    policy: Policy,
    goal: &'static str,
    reasoner: Arc<dyn Reasoner>,
    clock: Arc<AtomicU64>,
}

impl Case {
    fn embedded(policy: Policy, goal: &'static str) -> Self {
        Self {
            policy,
            goal,
            reasoner: Arc::new(EmbeddedReasoner::builtin().unwrap()),
            clock: Arc::new(AtomicU64::new(0)),
        }
    }

    /// A [`Provisional`] reasoner whose answers settle at frame `settle_frame`.
    fn provisional(policy: Policy, goal: &'static str, settle_frame: u64) -> Self {
        let clock = Arc::new(AtomicU64::new(0));
        let reasoner = Provisional {
            inner: EmbeddedReasoner::builtin().unwrap(),
            clock: clock.clone(),
            settle_frame,
        };
        Self {
            policy,
            goal,
            reasoner: Arc::new(reasoner),
            clock,
        }
    }

    fn params(&self, w: &World) -> NavParams {
        let mut p = params(self.policy, w.camera);
        p.goal_label = self.goal.to_string();
        p
    }

    fn navigator(&self, w: &World) -> Navigator {
        Navigator::new(self.params(w), self.reasoner.clone()).unwrap()
    }

    /// The next frame, with the clock set to its index.
    fn frame(&self, w: &mut World, index: usize) -> crate::perception::Frame {
        self.clock.store(index as u64, Ordering::SeqCst);
        w.frame()
    }
}

/// A decision without its wall-clock timings, the one part that differs between runs.
fn comparable(mut d: Decision) -> Decision {
    d.timings_ms = Timings::default();
    d
}

fn object_count(nav: &Navigator) -> usize {
    let g = nav.graph("s");
    g.nodes
        .iter()
        .filter(|n| n.kind == NodeKind::Object)
        .count()
}

/// Drives a navigator for `cut` frames, snapshots it, restores a second one, then feeds
/// both the same `more` frames and requires identical decisions, graphs, map sketches,
/// counters and snapshots after every frame, a restored snapshot that encodes to the same
/// bytes as the one it came from, and identical map images at the end. Returns the original and its decisions after the cut.
fn check_continuation(case: &Case, cut: usize, more: usize) -> (Navigator, Vec<Decision>) {
    let mut w = world();
    let mut a = case.navigator(&w);
    for i in 0..cut {
        let d = a.step(&case.frame(&mut w, i));
        w.apply(d.action);
    }
    let bytes = a.snapshot().unwrap();
    let mut b = Navigator::restore(case.params(&w), case.reasoner.clone(), &bytes).unwrap();
    assert_eq!(
        b.snapshot().unwrap(),
        bytes,
        "restore then snapshot changes bytes"
    );
    let mut after = Vec::new();
    for i in cut..cut + more {
        let frame = case.frame(&mut w, i);
        let da = comparable(a.step(&frame));
        let db = comparable(b.step(&frame));
        let policy = case.policy;
        assert_eq!(
            da, db,
            "{policy:?}: decision {i} after a cut at {cut} differs"
        );
        assert_eq!(a.graph("s"), b.graph("s"), "graph after frame {i}");
        assert_eq!(a.map_sketch(), b.map_sketch(), "map after frame {i}");
        assert_eq!(a.graph_version(), b.graph_version());
        assert_eq!(a.reasoning_counts(), b.reasoning_counts());
        assert_eq!(
            a.uncached_protocol_requests(),
            b.uncached_protocol_requests()
        );
        assert_eq!(a.provisional_scores_in_use(), b.provisional_scores_in_use());
        // Everything saved, outputs or not, stays identical too.
        assert!(
            a.snapshot().unwrap() == b.snapshot().unwrap(),
            "state after frame {i}"
        );
        w.apply(da.action);
        after.push(da);
    }
    assert_eq!(a.map_image(), b.map_image());
    (a, after)
}

#[test]
fn restored_navigator_continues_exactly_from_start_look_around_and_mid_episode() {
    // Cuts: before the first frame, mid look-around, exploring, approaching the goal, and
    // after it was found. The episode finds the toilet at frame 61.
    let case = Case::embedded(Policy::Sgnav, "toilet");
    let mut modes_after_cuts = Vec::new();
    for cut in [0, 6, 30, 45, 64] {
        let (nav, after) = check_continuation(&case, cut, 40);
        assert_eq!(nav.steps(), (cut + 40) as u64);
        modes_after_cuts.extend(after.iter().map(|d| d.mode));
        if cut == 30 {
            // The cut is past the look-around, with a non-trivial graph behind it.
            assert!(after.iter().all(|d| d.mode != Mode::LookAround));
            assert!(object_count(&nav) >= 4, "objects: {}", object_count(&nav));
            let (nodes, edges) = nav.graph_size();
            assert!(
                nodes > object_count(&nav) && edges >= 3,
                "{nodes} nodes, {edges} edges"
            );
        }
    }
    for mode in [Mode::LookAround, Mode::Explore, Mode::Approach, Mode::Done] {
        assert!(
            modes_after_cuts.contains(&mode),
            "no {mode:?} after any cut"
        );
    }
}

#[test]
fn restored_navigator_continues_exactly_with_provisional_answers() {
    // Cut while answers are provisional and questions wait (the room behind the door has
    // just been segmented), so only the waiting questions bring the final answers in.
    let case = Case::provisional(Policy::Sgnav, "toilet", 44);
    let (nav, _) = check_continuation(&case, 40, 30);
    let mut w = world();
    let mut probe = case.navigator(&w);
    for i in 0..40 {
        let d = probe.step(&case.frame(&mut w, i));
        w.apply(d.action);
    }
    assert!(
        !probe.waiting_rooms.is_empty(),
        "no room question waits at the cut"
    );
    assert!(
        !probe.waiting_batches.is_empty(),
        "no relation batch waits at the cut"
    );
    assert!(probe.provisional_scores_in_use() > 0 && probe.cot.has_provisional());
    assert!(nav.waiting_rooms.is_empty() && nav.waiting_batches.is_empty());
    assert_eq!(
        nav.provisional_scores_in_use(),
        0,
        "the answers settled after the cut"
    );
}

#[test]
fn restored_navigator_continues_exactly_with_a_random_frontier_policy() {
    // No refrigerator in the world: the policy keeps drawing frontiers from its generator
    // (at frames 12 and 35 before the cut, 56, 59, 68, 69 and 90 after it).
    let case = Case::embedded(Policy::RandomFrontier, "refrigerator");
    check_continuation(&case, 40, 60);
}

#[test]
fn restored_navigator_continues_exactly_with_the_other_policies() {
    check_continuation(&Case::embedded(Policy::Fbe, "refrigerator"), 25, 40);
    check_continuation(&Case::provisional(Policy::SgnavNoRp, "toilet", 40), 35, 40);
}

#[test]
fn taking_a_snapshot_changes_nothing_and_state_matters() {
    let case = Case::embedded(Policy::Sgnav, "toilet");
    let mut w = world();
    let mut a = case.navigator(&w);
    let mut c = case.navigator(&w);
    for i in 0..30 {
        let frame = case.frame(&mut w, i);
        let da = comparable(a.step(&frame));
        assert_eq!(da, comparable(c.step(&frame)));
        w.apply(da.action);
    }
    let first = a.snapshot().unwrap();
    assert_eq!(a.snapshot().unwrap(), first, "a second snapshot differs");
    // The control: a navigator that starts blank at the cut decides differently, so the
    // continuation tests would notice lost state.
    let mut blank = case.navigator(&w);
    let mut differs = false;
    for i in 30..60 {
        let frame = case.frame(&mut w, i);
        let da = comparable(a.step(&frame));
        assert_eq!(
            da,
            comparable(c.step(&frame)),
            "a snapshot changed the navigator"
        );
        differs |= comparable(blank.step(&frame)) != da;
        w.apply(da.action);
    }
    assert!(
        differs,
        "a blank navigator decided like the one with 30 frames behind it"
    );
}

#[test]
fn snapshot_sizes_on_the_default_map() {
    let case = Case::embedded(Policy::Sgnav, "toilet");
    let mut w = world();
    let mut nav = case.navigator(&w);
    let mut done = 0;
    for frames in [0, 12, 30, 60] {
        for i in done..frames {
            let d = nav.step(&case.frame(&mut w, i));
            w.apply(d.action);
        }
        done = frames;
        let started = std::time::Instant::now();
        let bytes = nav.snapshot().unwrap();
        let snapshot_ms = started.elapsed().as_secs_f64() * 1000.0;
        let started = std::time::Instant::now();
        Navigator::restore(case.params(&w), case.reasoner.clone(), &bytes).unwrap();
        let restore_ms = started.elapsed().as_secs_f64() * 1000.0;
        let (nodes, edges) = nav.graph_size();
        println!(
            "snapshot after {frames} frames, {0}x{0} map: {1} bytes ({2} objects, {nodes} nodes, \
             {edges} edges); snapshot {snapshot_ms:.1} ms, restore {restore_ms:.1} ms",
            GridSpec::default().size_cells,
            bytes.len(),
            object_count(&nav),
        );
        assert!(bytes.len() < 4 << 20);
    }
}

/// `bytes` with the checksum recomputed, as if they had been written that way.
fn resealed(mut bytes: Vec<u8>) -> Vec<u8> {
    let sum = checksum(&bytes[HEADER_BYTES..]);
    bytes[4..HEADER_BYTES].copy_from_slice(&sum.to_le_bytes());
    bytes
}

fn snapshot_after(frames: usize) -> (NavParams, Vec<u8>) {
    let case = Case::embedded(Policy::Sgnav, "toilet");
    let mut w = world();
    let mut nav = case.navigator(&w);
    for i in 0..frames {
        let d = nav.step(&case.frame(&mut w, i));
        w.apply(d.action);
    }
    (case.params(&w), nav.snapshot().unwrap())
}

#[test]
fn wrong_version_changed_params_and_bad_bytes_are_refused() {
    let (p, bytes) = snapshot_after(14);
    let restore = |p: &NavParams, b: &[u8]| Navigator::restore(p.clone(), embedded(), b).err();
    assert_eq!(restore(&p, &bytes), None);

    let mut other = bytes.clone();
    other[0..4].copy_from_slice(&(SNAPSHOT_FORMAT_VERSION + 1).to_le_bytes());
    assert_eq!(
        restore(&p, &other),
        Some(SnapshotError::Version {
            found: SNAPSHOT_FORMAT_VERSION + 1,
            expected: SNAPSHOT_FORMAT_VERSION
        })
    );

    let changes: [fn(&mut NavParams); 4] = [
        |p| p.seed += 1,
        |p| p.goal_label = "sofa".to_string(),
        |p| p.agent_radius_m = f32::from_bits(p.agent_radius_m.to_bits() + 1),
        |p| p.graph.rooms.room_height_m += 0.5,
    ];
    for change in changes {
        let mut q = p.clone();
        change(&mut q);
        assert_eq!(restore(&q, &bytes), Some(SnapshotError::ParamsMismatch));
    }

    assert!(
        SnapshotError::Truncated { len: 3 }
            .to_string()
            .contains("3 bytes is shorter than its 12-byte header")
    );
    for len in [0, 3, 11] {
        assert_eq!(
            restore(&p, &bytes[..len]),
            Some(SnapshotError::Truncated { len })
        );
    }
    assert_eq!(
        restore(&p, &bytes[..bytes.len() - 1]),
        Some(SnapshotError::Checksum)
    );
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 2] ^= 0x10;
    assert_eq!(restore(&p, &flipped), Some(SnapshotError::Checksum));

    // Truncated payloads with a valid checksum (written that way) fail to decode.
    let step = (bytes.len() / 200).max(1);
    for len in (HEADER_BYTES..bytes.len()).step_by(step) {
        let cut = resealed(bytes[..len].to_vec());
        assert!(
            matches!(restore(&p, &cut), Some(SnapshotError::Decode(_))),
            "{len} of {} bytes",
            bytes.len()
        );
    }
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(matches!(
        restore(&p, &resealed(longer)),
        Some(SnapshotError::Decode(_))
    ));
}

#[test]
fn a_state_that_does_not_fit_its_params_is_refused() {
    // A navigator's state whose recorded params are rewritten to others: the params check
    // passes, the parts built from the old params do not fit the new ones.
    let (p, bytes) = snapshot_after(14);
    let mut saved: SavedNavigator<'_> = postcard::from_bytes(&bytes[HEADER_BYTES..]).unwrap();
    let mut q = p.clone();
    q.collision_threshold_m = 0.1;
    saved.params = std::borrow::Cow::Owned(q.clone());
    let mut forged = bytes[..HEADER_BYTES].to_vec();
    forged.extend(postcard::to_allocvec(&saved).unwrap());
    let err = Navigator::restore(q, embedded(), &resealed(forged)).err();
    assert!(
        matches!(err, Some(SnapshotError::Inconsistent(_))),
        "{err:?}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_are_refused(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let p = params(Policy::Sgnav, world().camera);
        prop_assert!(Navigator::restore(p, embedded(), &bytes).is_err());
    }

    #[test]
    fn random_payloads_with_a_valid_header_are_refused(
        payload in proptest::collection::vec(any::<u8>(), 0..4096),
    ) {
        let p = params(Policy::Sgnav, world().camera);
        let mut bytes = SNAPSHOT_FORMAT_VERSION.to_le_bytes().to_vec();
        bytes.extend_from_slice(&[0; 8]);
        bytes.extend_from_slice(&payload);
        let err = Navigator::restore(p, embedded(), &resealed(bytes)).err();
        prop_assert!(matches!(err, Some(SnapshotError::Decode(_) | SnapshotError::ParamsMismatch)), "{:?}", err);
    }
}
