//! Unit tests of the in-memory history: paging, the decision ring, the graph-change cap,
//! map snapshot thinning and the recent-sessions bounds.

use super::*;
use sgnav_client::wire::{
    Action, Explanation, Mode, ReasoningStats, SessionOutcome, SessionState, Target, Timings,
};

fn decision(seq: u64) -> Arc<Decision> {
    Arc::new(Decision {
        seq,
        step: seq,
        action: Action::MoveForward,
        waypoint: None,
        path: vec![[seq as f64, 0.0]],
        mode: Mode::Explore,
        target: Target::none("test"),
        explanation: Explanation {
            summary: format!("decision {seq}"),
            subgraphs: Vec::new(),
        },
        goal_candidate: None,
        goal_rejections: Vec::new(),
        frontiers: Vec::new(),
        timings_ms: Timings::default(),
    })
}

fn place(seq: u64) -> AgentPlace {
    AgentPlace {
        position: [seq as f64 * 0.25, 0.0, 0.9],
        heading_rad: 0.5,
    }
}

fn map(step: u64) -> MapImage {
    MapImage {
        png: vec![step as u8],
        origin_x_m: 0.0,
        origin_y_m: 0.0,
        cell_m: 0.05,
    }
}

fn graph(version: u64) -> Arc<SceneGraph> {
    Arc::new(SceneGraph {
        session_id: "s".into(),
        version,
        nodes: Vec::new(),
        edges: Vec::new(),
    })
}

fn info(id: &str) -> SessionInfo {
    SessionInfo {
        session_id: id.into(),
        goal: "bed".into(),
        goal_label: "bed".into(),
        camera: sgnav_client::wire::CameraSpec {
            width: 4,
            height: 4,
            fx: 2.0,
            fy: 2.0,
            cx: 2.0,
            cy: 2.0,
        },
        agent: sgnav_client::wire::AgentSpec {
            height_m: 1.0,
            radius_m: 0.2,
            forward_step_m: 0.25,
            turn_deg: 30.0,
            camera_height_m: 0.9,
        },
        options: sgnav_client::wire::OptionsSpec {
            policy: "fbe".into(),
            reasoner: "embedded".into(),
            seed: 0,
            max_steps: 10,
            success_distance_m: 1.0,
            sync_llm: false,
        },
        state: SessionState::Closed,
        step: 3,
        frames: 3,
        mode: Mode::Done,
        last_seq: Some(3),
        created_at_s: 0.0,
        last_decision_at_s: None,
        error: None,
        reasoning: ReasoningStats::default(),
        outcome: SessionOutcome::Found,
        close_reason: Some("deleted".into()),
        closed_at_s: Some(1.0),
        owner: None,
    }
}

fn store(cfg: HistoryConfig) -> MemoryHistory {
    MemoryHistory::new(cfg)
}

#[test]
fn pages_follow_seq_and_end_without_a_next() {
    let h = store(HistoryConfig::default());
    h.open("s");
    for seq in [2, 4, 6, 8, 10] {
        h.record_decision("s", seq as f64, seq / 2, place(seq), decision(seq));
    }
    let p = h.decisions("s", None, 2).expect("page");
    let seqs: Vec<u64> = p.decisions.iter().map(|r| r.decision.seq).collect();
    assert_eq!(seqs, [2, 4]);
    assert_eq!(p.next_after_seq, Some(4));
    assert_eq!(p.decisions[1].graph_version, 2);
    let p = h.decisions("s", Some(4), 2).expect("page");
    assert_eq!(
        p.decisions
            .iter()
            .map(|r| r.decision.seq)
            .collect::<Vec<_>>(),
        [6, 8]
    );
    assert_eq!(p.next_after_seq, Some(8));
    let p = h.decisions("s", Some(8), 2).expect("page");
    assert_eq!(
        p.decisions
            .iter()
            .map(|r| r.decision.seq)
            .collect::<Vec<_>>(),
        [10]
    );
    assert_eq!(p.next_after_seq, None);
    // Between kept seqs, and past the end.
    let p = h.decisions("s", Some(5), 100).expect("page");
    assert_eq!(p.decisions.len(), 3);
    assert!(
        h.decisions("s", Some(10), 5)
            .expect("page")
            .decisions
            .is_empty()
    );
    assert!(h.decisions("other", None, 5).is_none());
}

#[test]
fn the_decision_ring_drops_the_oldest_and_counts_them() {
    let h = store(HistoryConfig {
        decisions: 3,
        ..HistoryConfig::default()
    });
    h.open("s");
    for seq in 1..=5 {
        h.record_decision("s", 0.0, 0, place(seq), decision(seq));
    }
    let p = h.decisions("s", None, 10).expect("page");
    assert_eq!(
        p.decisions
            .iter()
            .map(|r| r.decision.seq)
            .collect::<Vec<_>>(),
        [3, 4, 5]
    );
    assert_eq!(p.dropped, 2);
}

#[test]
fn every_graph_version_is_kept_within_the_change_cap() {
    let h = store(HistoryConfig {
        graph_changes: 4,
        ..HistoryConfig::default()
    });
    h.open("s");
    for v in 1..=9 {
        h.record_graph("s", graph(v));
    }
    // A version not newer than the last is ignored.
    h.record_graph("s", graph(9));
    assert_eq!(h.graph_at("s", None).expect("newest").version, 9);
    // Each unchanged version costs one change: the 4 newest changes are kept.
    let kept: Vec<u64> = (1..=9)
        .filter(|v| h.graph_at("s", Some(*v)).is_ok_and(|g| g.version == *v))
        .collect();
    assert_eq!(kept, [5, 6, 7, 8, 9]);
    assert_eq!(
        h.graph_at("s", Some(2)),
        Err(GraphLookupError::VersionGone {
            asked: 2,
            oldest: Some(5)
        })
    );
    assert!(matches!(
        h.graph_at("x", None),
        Err(GraphLookupError::UnknownSession(_))
    ));
}

#[test]
fn closed_sessions_are_kept_newest_first_up_to_the_count() {
    let h = store(HistoryConfig {
        recent_sessions: 2,
        ..HistoryConfig::default()
    });
    for id in ["a", "b", "c"] {
        h.open(id);
        h.record_decision(id, 0.0, 0, place(1), decision(1));
        h.close(id, info(id), None);
    }
    h.open("live");
    let ids: Vec<String> = h.recent().into_iter().map(|i| i.session_id).collect();
    assert_eq!(ids, ["c", "b"]);
    assert!(h.closed_info("a").is_none());
    assert!(
        h.decisions("a", None, 10).is_none(),
        "evicted with its history"
    );
    assert_eq!(
        h.closed_info("c").map(|i| i.outcome),
        Some(SessionOutcome::Found)
    );
    assert!(
        h.decisions("live", None, 10).is_some(),
        "live sessions are never evicted"
    );
    assert!(h.closed_info("live").is_none());
}

#[test]
fn closed_sessions_expire_after_their_time() {
    let h = store(HistoryConfig {
        recent_ttl_s: 0.0,
        ..HistoryConfig::default()
    });
    h.open("a");
    h.close(
        "a",
        info("a"),
        Some(MapImage {
            png: vec![1],
            origin_x_m: 0.0,
            origin_y_m: 0.0,
            cell_m: 0.05,
        }),
    );
    assert!(h.closed_map("a").is_none());
    assert!(h.recent().is_empty());
    assert!(h.decisions("a", None, 1).is_none());
}

#[test]
fn decisions_keep_where_the_agent_was() {
    let h = store(HistoryConfig::default());
    h.open("s");
    h.record_decision("s", 0.0, 0, place(4), decision(4));
    let p = h.decisions("s", None, 10).expect("page");
    assert_eq!(p.decisions[0].position, [1.0, 0.0, 0.9]);
    assert_eq!(p.decisions[0].heading_rad, 0.5);
}

#[test]
fn map_snapshots_stay_bounded_and_span_the_session() {
    let h = store(HistoryConfig {
        map_snapshots: 4,
        ..HistoryConfig::default()
    });
    h.open("s");
    let mut rendered = Vec::new();
    for step in 1..=100 {
        if h.wants_map("s", step) {
            h.record_map("s", step, map(step));
            rendered.push(step);
        }
    }
    // Every step at first, then ever further apart: few renders for a long session.
    assert_eq!(rendered[..4], [1, 2, 3, 4]);
    // About cap * (1 + log2(steps / cap) / 2): 4 * (1 + log2(25) / 2) ≈ 13.
    assert!(rendered.len() <= 16, "{rendered:?}");
    let kept: Vec<u64> = (1..=100)
        .filter_map(|s| h.map_at("s", s).map(|m| m.step))
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    assert!(kept.len() <= 4, "at most 4 kept: {kept:?}");
    assert_eq!(kept.first(), Some(&1), "the first is kept");
    assert!(
        kept.last().is_some_and(|&s| s > 50),
        "the newest is recent: {kept:?}"
    );
    // The newest at or before the step asked; none before the first.
    let at = h.map_at("s", 40).expect("a snapshot before step 40");
    assert!(at.step <= 40 && at.map.png == vec![at.step as u8]);
    assert!(h.map_at("s", 0).is_none());
    assert!(h.map_at("other", 10).is_none());
}

#[test]
fn no_map_snapshots_when_disabled() {
    let h = store(HistoryConfig {
        map_snapshots: 0,
        ..HistoryConfig::default()
    });
    h.open("s");
    assert!(!h.wants_map("s", 1));
    h.record_map("s", 1, map(1));
    assert!(h.map_at("s", 1).is_none());
}

#[test]
fn a_closing_session_reads_as_closed_until_its_final_state_arrives() {
    let h = store(HistoryConfig::default());
    h.open("s");
    let mut early = info("s");
    early.step = 1;
    h.closing("s", early.clone());
    assert_eq!(h.closed_info("s"), Some(early));
    assert!(h.closed_map("s").is_none());
    h.close("s", info("s"), Some(map(3)));
    assert_eq!(h.closed_info("s").map(|i| i.step), Some(3));
    // A late `closing` does not undo the final state.
    let mut late = info("s");
    late.step = 9;
    h.closing("s", late);
    assert_eq!(h.closed_info("s").map(|i| i.step), Some(3));
    assert!(h.closed_map("s").is_some());
}
