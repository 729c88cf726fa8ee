//! Compiled only under #[cfg(test)], from `mod.rs`.
//! End-to-end tests of the online graph on rendered frames.

use std::sync::Mutex;

use super::rooms::tests::two_rooms;
use super::*;
use crate::geom::{Intrinsics, Pose};
use crate::mapping::bench_support::{CAMERA_HEIGHT_M, ROOM_HFOV_RAD};
use crate::mapping::{GridSpec, OccupancyGrid};
use crate::perception::{LiftParams, lift_detection};
use crate::reasoning::{EmbeddedReasoner, Reasoner};
use crate::scenes::{SceneBox, bench_scene, detections_from_hits, frame, render_boxes};

/// One update followed by answering its room-type questions: the graph's update as seen by
/// a caller that answers them at once.
fn update_with(
    g: &mut OnlineGraph,
    frame: &crate::perception::Frame,
    camera: &Intrinsics,
    grid: &OccupancyGrid,
    step: u64,
    reasoner: &dyn Reasoner,
) -> UpdateReport {
    let report = g.update(frame, camera, grid, step);
    for q in g.take_room_questions() {
        let judged = reasoner.room_type_judged(&q.labels);
        g.apply_room_answer(&q, judged.value, judged.settled);
    }
    report
}

/// Answers the queued relation batches; returns how many.
fn resolve_relations(g: &mut OnlineGraph, reasoner: &dyn Reasoner) -> usize {
    g.set_relation_provenance(reasoner.provenance());
    let mut done = 0;
    for b in g.take_pending_relation_requests() {
        let answers = reasoner.relations_judged(&b.request.pairs).value;
        if g.apply_relations(b.id, answers).is_ok() {
            done += 1;
        }
    }
    done
}

fn camera() -> Intrinsics {
    Intrinsics::from_hfov(640, 480, ROOM_HFOV_RAD)
}

fn embedded() -> EmbeddedReasoner {
    EmbeddedReasoner::builtin().unwrap()
}

fn empty_grid() -> OccupancyGrid {
    OccupancyGrid::new(GridSpec::default(), [0.0, 0.0]).unwrap()
}

/// A horizontal camera at `xy` looking at `target`.
fn looking_at(xy: [f32; 2], target: [f32; 2]) -> Pose {
    let yaw = (target[1] - xy[1]).atan2(target[0] - xy[0]);
    Pose::horizontal([xy[0], xy[1], CAMERA_HEIGHT_M], yaw)
}

/// Renders `boxes` from `pose` and detects each visible one under its own label.
fn view(seq: u64, pose: Pose, boxes: &[SceneBox]) -> crate::perception::Frame {
    let k = camera();
    let (depth, hits) = render_boxes(&k, &pose, boxes);
    let dets = detections_from_hits(&k, boxes, &hits, 50, 0.8);
    frame(seq, &k, pose, depth, dets)
}

fn run(graph: &mut OnlineGraph, frames: &[crate::perception::Frame], grid: &OccupancyGrid) {
    let graph = &mut *graph;
    let r = embedded();
    for (i, f) in frames.iter().enumerate() {
        update_with(graph, f, &camera(), grid, i as u64, &r);
        resolve_relations(graph, &r);
    }
}

fn labels(graph: &OnlineGraph) -> Vec<String> {
    graph.objects().into_iter().map(|o| o.label).collect()
}

/// A reasoner that answers every pair with one fixed relation and counts its calls.
struct Fixed {
    answer: Option<&'static str>,
    calls: Mutex<usize>,
}

impl Fixed {
    fn new(answer: Option<&'static str>) -> Self {
        Self {
            answer,
            calls: Mutex::new(0),
        }
    }

    fn calls(&self) -> usize {
        *self.calls.lock().unwrap()
    }
}

impl Reasoner for Fixed {
    fn relations(&self, pairs: &[(String, String)]) -> Vec<Option<String>> {
        *self.calls.lock().unwrap() += 1;
        pairs
            .iter()
            .map(|_| self.answer.map(str::to_string))
            .collect()
    }
    fn room_type(&self, _: &[String]) -> Option<(String, f32)> {
        None
    }
    fn distance_m(&self, _: &str, _: &str) -> f32 {
        3.0
    }
    fn room_prior(&self, _: &str, _: &str) -> f32 {
        0.1
    }
}

#[test]
fn lifted_box_mask_lands_on_the_box() {
    let chair = SceneBox::new("chair", [2.0, -0.25, 0.0], [2.5, 0.25, 0.9]);
    let pose = Pose::horizontal([0.0, 0.0, CAMERA_HEIGHT_M], 0.0);
    let f = view(1, pose, std::slice::from_ref(&chair));
    assert_eq!(f.detections.len(), 1);
    let lifted = lift_detection(
        &f.detections[0],
        &f.depth,
        &camera(),
        &f.pose,
        &LiftParams::default(),
    );
    let cfg = ObjectConfig::default();
    let obs = super::objects::Observation::from_points("chair".into(), 0.8, &lifted.points, &cfg)
        .unwrap();
    let v = cfg.voxel_m;
    for [x, y, z] in obs.voxels.iter() {
        let c = [
            (x as f32 + 0.5) * v,
            (y as f32 + 0.5) * v,
            (z as f32 + 0.5) * v,
        ];
        for a in 0..3 {
            assert!(
                c[a] >= chair.min[a] - v && c[a] <= chair.max[a] + v,
                "voxel {c:?} is off the box"
            );
        }
    }
    // The front face is seen whole: its extent matches the box to about a voxel.
    let (lo, hi) = obs.bounds.aabb_m(v);
    assert!((lo[0] - 2.0).abs() <= v, "{lo:?}");
    assert!(
        (lo[1] + 0.25).abs() <= 1.5 * v && (hi[1] - 0.25).abs() <= 1.5 * v,
        "{lo:?} {hi:?}"
    );
    assert!(
        lo[2] <= 2.0 * v && (hi[2] - 0.9).abs() <= 1.5 * v,
        "{lo:?} {hi:?}"
    );
    assert!(obs.voxels.len() > 300, "{}", obs.voxels.len());
}

#[test]
fn two_views_of_one_chair_are_one_node() {
    let chair = [SceneBox::new("chair", [2.0, -0.25, 0.0], [2.5, 0.25, 0.9])];
    let a = view(1, looking_at([0.0, 0.0], [2.25, 0.0]), &chair);
    let b = view(2, looking_at([0.8, -1.6], [2.25, 0.0]), &chair);
    let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
    run(&mut g, &[a], &empty_grid());
    assert!(g.objects().is_empty(), "one view is not enough to confirm");
    assert_eq!(g.unconfirmed_objects().len(), 1);
    run(&mut g, &[b], &empty_grid());
    let objects = g.objects();
    assert_eq!(objects.len(), 1, "{objects:?}");
    assert_eq!(objects[0].observations, 2);
    assert!(g.unconfirmed_objects().is_empty());
    let snap = g.snapshot("s");
    assert_eq!(snap.nodes.len(), 1);
    assert_eq!(snap.nodes[0].id, "obj-1");
    assert_eq!(snap.nodes[0].kind, NodeKind::Object);
    // The second view saw the side: the box now spans both faces.
    let o = &objects[0];
    assert!(o.aabb_max_m[0] > 2.4 && o.aabb_min_m[1] < -0.2, "{o:?}");
}

#[test]
fn two_chairs_side_by_side_stay_two() {
    // Centres 0.6 m apart, 15 cm between them.
    let chairs = [
        SceneBox::new("chair", [2.0, -0.525, 0.0], [2.45, -0.075, 0.9]),
        SceneBox::new("chair", [2.0, 0.075, 0.0], [2.45, 0.525, 0.9]),
    ];
    let frames = [
        view(1, looking_at([0.0, 0.0], [2.2, 0.0]), &chairs),
        view(2, looking_at([0.2, 0.3], [2.2, 0.0]), &chairs),
    ];
    assert_eq!(frames[0].detections.len(), 2);
    let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
    run(&mut g, &frames, &empty_grid());
    assert_eq!(labels(&g), vec!["chair", "chair"]);
    let o = g.objects();
    assert!(o[0].aabb_max_m[1] < o[1].aabb_min_m[1], "{o:?}");
}

#[test]
fn detector_confusions_merge_but_unrelated_labels_do_not() {
    let pose = looking_at([0.0, 0.0], [2.4, 0.0]);
    let as_label = |seq: u64, label: &str| {
        view(
            seq,
            pose,
            &[SceneBox::new(label, [2.0, -0.4, 0.0], [2.8, 0.4, 1.2])],
        )
    };
    let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
    run(
        &mut g,
        &[as_label(1, "shelf"), as_label(2, "cabinet")],
        &empty_grid(),
    );
    assert_eq!(g.objects().len(), 1);
    assert!(g.unconfirmed_objects().is_empty());

    let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
    run(
        &mut g,
        &[as_label(1, "chair"), as_label(2, "bed")],
        &empty_grid(),
    );
    assert!(g.objects().is_empty());
    let mut seen: Vec<String> = g
        .unconfirmed_objects()
        .into_iter()
        .map(|o| o.label)
        .collect();
    seen.sort();
    assert_eq!(seen, vec!["bed", "chair"]);
}

/// A table with a box on its middle, seen from the front and from 40 degrees to the side
/// (views that share no surface at all cannot be associated by overlap).
mod structure;
