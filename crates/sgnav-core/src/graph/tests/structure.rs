//! Tests of the graph's structure: edges and their verification, relation batches, subgraph
//! signatures, rooms and their types, groups, snapshots, and the bench scene.

use super::*;

fn table_scene() -> (Vec<SceneBox>, Vec<crate::perception::Frame>) {
    let boxes = vec![
        SceneBox::new("table", [2.0, -0.5, 0.0], [3.0, 0.5, 0.75]),
        SceneBox::new("box", [2.35, -0.15, 0.75], [2.65, 0.15, 1.0]),
    ];
    let frames = vec![
        view(1, looking_at([0.0, 0.0], [2.5, 0.0]), &boxes),
        view(2, looking_at([0.6, -1.9], [2.5, 0.0]), &boxes),
    ];
    (boxes, frames)
}

fn table_graph(reasoner: &dyn Reasoner) -> OnlineGraph {
    let (_, frames) = table_scene();
    let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
    for (i, f) in frames.iter().enumerate() {
        update_with(&mut g, f, &camera(), &empty_grid(), i as u64, reasoner);
        resolve_relations(&mut g, reasoner);
    }
    g
}

fn object_edges(g: &OnlineGraph) -> Vec<(String, String, String, EdgeRange, Provenance)> {
    let snap = g.snapshot("s");
    let label = |id: &str| {
        snap.nodes
            .iter()
            .find(|n| n.id == id)
            .map(|n| n.label.clone())
            .unwrap()
    };
    snap.edges
        .iter()
        .filter(|e| e.kind != EdgeKind::Affiliation)
        .map(|e| {
            (
                label(&e.source),
                e.relation.clone(),
                label(&e.target),
                e.range,
                e.provenance,
            )
        })
        .collect()
}

#[test]
fn box_on_a_table_is_on_it() {
    // The embedded reasoner knows nothing of "box" and says "near": the boxes say "on".
    let g = table_graph(&embedded());
    assert_eq!(labels(&g), vec!["table", "box"]);
    let edges = object_edges(&g);
    assert_eq!(
        edges,
        vec![(
            "table".into(),
            "under".into(),
            "box".into(),
            EdgeRange::Short,
            Provenance::Geometry
        )],
        "{edges:?}"
    );
    // A reasoner that agrees keeps its own word; one that the boxes contradict is overruled.
    let agrees = Fixed::new(Some("below"));
    let edges = object_edges(&table_graph(&agrees));
    assert_eq!(edges[0].1, "below");
    assert_eq!(edges[0].4, Provenance::Llm);
    let wrong = Fixed::new(Some("inside"));
    let edges = object_edges(&table_graph(&wrong));
    assert_eq!(
        (edges[0].1.as_str(), edges[0].4),
        ("under", Provenance::Geometry)
    );
}

#[test]
fn three_new_objects_with_five_old_make_one_batch_of_18() {
    let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
    let thing =
        |x: f32| SceneBox::new("chair", [x, 0.0, 0.0], [x + 0.4, 0.4, 0.8]).surface_points(0.02);
    let old: Vec<(String, _)> = (0..5)
        .map(|i| ("chair".to_string(), thing(i as f32)))
        .collect();
    g.seed_objects(&old, 1);
    let first = g.take_pending_relation_requests();
    assert_eq!(first.len(), 1);
    assert_eq!(
        first[0].request.pairs.len(),
        10,
        "5 * 4 / 2 among the first five"
    );
    for b in first {
        g.apply_relations(b.id, vec![None; 10]).unwrap();
    }
    let new: Vec<(String, _)> = (5..8)
        .map(|i| ("chair".to_string(), thing(i as f32)))
        .collect();
    g.seed_objects(&new, 2);
    let counting = Fixed::new(Some("next to"));
    assert_eq!(g.stats().pending_batches, 1);
    assert_eq!(resolve_relations(&mut g, &counting), 1);
    // 3 * (3 + 5) = 24 ordered pairs, less 3 self-pairs and 3 mirrored new-new duplicates.
    assert_eq!(counting.calls(), 1);
    let stats = g.stats();
    assert_eq!((stats.relation_requests, stats.pairs_asked), (2, 10 + 18));
    // Chunking splits large proposals, still never one request per pair.
    let cfg = GraphConfig {
        edges: EdgeConfig {
            chunk_pairs: 8,
            ..EdgeConfig::default()
        },
        ..GraphConfig::default()
    };
    let mut g = OnlineGraph::new(cfg).unwrap();
    g.seed_objects(&old, 1);
    resolve_relations(&mut g, &counting);
    g.seed_objects(&new, 2);
    let batches = g.take_pending_relation_requests();
    assert_eq!(
        batches
            .iter()
            .map(|b| b.request.pairs.len())
            .collect::<Vec<_>>(),
        vec![8, 8, 2]
    );
}

#[test]
fn answers_land_later_and_bad_ids_are_refused() {
    let (_, frames) = table_scene();
    let r = embedded();
    let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
    update_with(&mut g, &frames[0], &camera(), &empty_grid(), 0, &r);
    let report = update_with(&mut g, &frames[1], &camera(), &empty_grid(), 1, &r);
    assert_eq!((report.confirmed, report.pending_batches), (2, 1));
    let batches = g.take_pending_relation_requests();
    let v = g.version();
    assert!(
        object_edges(&g).is_empty(),
        "nothing before the answer lands"
    );
    let applied = g
        .apply_relations(batches[0].id, vec![Some("on top of".into())])
        .unwrap();
    assert_eq!((applied.answered, applied.edges_kept), (1, 1));
    assert!(g.version() > v);
    assert_eq!(
        g.apply_relations(batches[0].id, vec![]),
        Err(GraphError::UnknownBatch(batches[0].id))
    );
    // Asked as (table, box): "table on top of box" is what the boxes contradict.
    assert_eq!(object_edges(&g)[0].1, "under");
}

fn signatures(g: &OnlineGraph) -> Vec<(String, u64)> {
    g.subgraphs()
        .into_iter()
        .map(|s| (s.center, s.signature))
        .collect()
}

#[test]
fn subgraph_signatures_are_stable_and_track_edges() {
    let build = || {
        let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
        let table = SceneBox::new("table", [2.0, -0.5, 0.0], [3.0, 0.5, 0.75]);
        let lamp = SceneBox::new("lamp", [2.4, -0.1, 0.75], [2.6, 0.1, 1.3]);
        let ids = g.seed_objects(
            &[
                ("table".into(), table.surface_points(0.02)),
                ("lamp".into(), lamp.surface_points(0.02)),
            ],
            1,
        );
        resolve_relations(&mut g, &embedded());
        (g, ids)
    };
    let (mut g, ids) = build();
    let before = signatures(&g);
    assert_eq!(before.len(), 2);
    // Never seen together, no rooms: the long-range edge is pruned.
    assert!(object_edges(&g).is_empty());
    g.mark_seen_together(&ids);
    let after = signatures(&g);
    assert_eq!(object_edges(&g).len(), 1);
    assert_ne!(before[0].1, after[0].1);
    assert_ne!(before[1].1, after[1].1);
    let (mut again, ids) = build();
    assert_eq!(signatures(&again), before);
    again.mark_seen_together(&ids);
    assert_eq!(signatures(&again), after);
    // Fixed across processes and machines, not only within one run.
    let sub = &again.subgraphs()[0];
    assert_eq!(sub.center_label, "table");
    assert_eq!(sub.nodes.len(), 2);
    assert_eq!(
        sub.signature, EXPECTED_TABLE_SIGNATURE,
        "{:#x}",
        sub.signature
    );
}

/// Signature of the table subgraph above, fixed by the definition in `subgraph.rs`: a change
/// here means every reasoning cache keyed by signatures is invalidated.
const EXPECTED_TABLE_SIGNATURE: u64 = 0x6e64_ec88_2e42_4e60;

#[test]
fn rooms_affiliations_and_room_types() {
    let grid = two_rooms();
    // A toilet and a sink in the right room, a chair in the left.
    let boxes = [
        SceneBox::new("toilet", [3.0, -1.6, 0.0], [3.6, -1.1, 0.8]),
        SceneBox::new("sink", [3.0, 1.0, 0.6], [3.5, 1.5, 0.9]),
        SceneBox::new("chair", [-3.0, 1.0, 0.0], [-2.5, 1.5, 0.9]),
    ];
    let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
    let seeded: Vec<(String, _)> = boxes
        .iter()
        .map(|b| (b.label.clone(), b.surface_points(0.02)))
        .collect();
    g.seed_objects(&seeded, 0);
    let r = embedded();
    resolve_relations(&mut g, &r);
    // A frame with no detections still brings in the map.
    let k = camera();
    let pose = Pose::horizontal([-2.0, 0.0, CAMERA_HEIGHT_M], std::f32::consts::PI);
    let (depth, _) = render_boxes(&k, &pose, &[]);
    let report = update_with(
        &mut g,
        &frame(1, &k, pose, depth.clone(), vec![]),
        &k,
        &grid,
        1,
        &r,
    );
    assert!(report.rooms_recomputed);
    assert!(report.rooms_duration.is_some());
    let rooms = g.rooms();
    assert_eq!(rooms.len(), 2);
    let bathroom = rooms
        .iter()
        .find(|r| r.label == "bathroom")
        .expect("typed from toilet and sink");
    assert_eq!(bathroom.objects, vec![1, 2]);
    let other = rooms.iter().find(|r| r.label != "bathroom").unwrap();
    assert_eq!(other.objects, vec![3]);
    // A "Kitchen" room detection, looking at the left room's far wall, names it.
    let wall = SceneBox::new("Kitchen", [-4.0, -2.0, 0.0], [-3.95, 2.0, 2.5]);
    let (depth, hits) = render_boxes(&k, &pose, std::slice::from_ref(&wall));
    let dets = detections_from_hits(&k, std::slice::from_ref(&wall), &hits, 50, 0.9);
    let report = update_with(&mut g, &frame(2, &k, pose, depth, dets), &k, &grid, 2, &r);
    assert_eq!(report.room_detections, 1);
    let left = g
        .rooms()
        .into_iter()
        .find(|r| r.objects == vec![3])
        .unwrap();
    assert_eq!(left.label, "kitchen");
    assert!(left.confidence > 0.99);
    // Affiliations: room → each object; the toilet and sink are not related, so no group.
    let snap = g.snapshot("s");
    let aff: Vec<(String, String)> = snap
        .edges
        .iter()
        .filter(|e| e.kind == EdgeKind::Affiliation)
        .map(|e| (e.source.clone(), e.target.clone()))
        .collect();
    assert_eq!(aff.len(), 3, "{aff:?}");
    assert!(aff.contains(&(bathroom.node_id.clone(), "obj-1".into())));
    assert!(aff.iter().all(|(s, _)| s.starts_with("room-")));
    assert_eq!(
        snap.nodes
            .iter()
            .filter(|n| n.kind == NodeKind::Room)
            .count(),
        2
    );
    assert!(g.stats().room_type_requests >= 1);
}

#[test]
fn related_objects_form_a_group_with_room_and_membership_edges() {
    let grid = two_rooms();
    let boxes = [
        SceneBox::new("bed", [-3.8, -1.8, 0.0], [-1.8, -0.2, 0.6]),
        SceneBox::new("nightstand", [-1.7, -1.8, 0.0], [-1.3, -1.4, 0.6]),
    ];
    let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
    let seeded: Vec<(String, _)> = boxes
        .iter()
        .map(|b| (b.label.clone(), b.surface_points(0.02)))
        .collect();
    g.seed_objects(&seeded, 0);
    let r = embedded();
    resolve_relations(&mut g, &r);
    let k = camera();
    let pose = Pose::horizontal([2.0, 0.0, CAMERA_HEIGHT_M], 0.0);
    let (depth, _) = render_boxes(&k, &pose, &[]);
    update_with(&mut g, &frame(1, &k, pose, depth, vec![]), &k, &grid, 1, &r);
    let snap = g.snapshot("s");
    let group = snap
        .nodes
        .iter()
        .find(|n| n.kind == NodeKind::Group)
        .expect("a group");
    assert_eq!(
        (group.id.as_str(), group.label.as_str()),
        ("grp-1", "bed + nightstand")
    );
    let pairs: Vec<(&str, &str)> = snap
        .edges
        .iter()
        .map(|e| (e.source.as_str(), e.target.as_str()))
        .collect();
    assert!(pairs.contains(&("grp-1", "obj-1")) && pairs.contains(&("grp-1", "obj-2")));
    assert!(
        pairs
            .iter()
            .any(|(s, t)| s.starts_with("room-") && *t == "grp-1")
    );
    let sub = g
        .subgraphs()
        .into_iter()
        .find(|s| s.center == "obj-2")
        .unwrap();
    let kinds: Vec<NodeKind> = sub.nodes.iter().map(|n| n.kind).collect();
    assert_eq!(kinds[0], NodeKind::Object);
    assert!(kinds.contains(&NodeKind::Group) && kinds.contains(&NodeKind::Room));
    assert_eq!(g.objects()[1].group, Some(1));
}

#[test]
fn identical_inputs_give_identical_snapshots_and_versions_only_grow() {
    let (_, frames) = table_scene();
    let build = || {
        let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
        let mut versions = vec![g.version()];
        let r = embedded();
        for (i, f) in frames.iter().enumerate() {
            update_with(&mut g, f, &camera(), &empty_grid(), i as u64, &r);
            resolve_relations(&mut g, &r);
            versions.push(g.version());
        }
        (g.snapshot("s"), versions)
    };
    let (a, va) = build();
    let (b, vb) = build();
    assert_eq!(a, b);
    assert_eq!(va, vb);
    assert!(va.windows(2).all(|w| w[0] <= w[1]));
    assert!(va.last() > va.first());
    assert!(a.nodes.iter().any(|n| n.kind == NodeKind::Object));
}

#[test]
fn bench_scene_builds_a_200_object_graph() {
    let scene = bench_scene(200, 10).unwrap();
    assert_eq!(scene.frame.detections.len(), 10);
    let stats = scene.graph.stats();
    assert_eq!(stats.objects, 200);
    assert_eq!(stats.rooms, 18);
    assert_eq!(stats.pairs_asked, 200 * 199 / 2);
    let mut g = scene.graph.clone();
    let report = update_with(
        &mut g,
        &scene.frame,
        &scene.camera,
        &scene.grid,
        5,
        &scene.reasoner,
    );
    assert_eq!(
        (report.lifted, report.matched, report.new_objects),
        (10, 10, 0)
    );
}

#[test]
fn rooms_are_recomputed_only_when_the_explored_area_grows() {
    let mut grid = two_rooms();
    let r = embedded();
    let k = camera();
    let pose = Pose::horizontal([2.0, 0.0, CAMERA_HEIGHT_M], 0.0);
    let (depth, _) = render_boxes(&k, &pose, &[]);
    let mut g = OnlineGraph::new(GraphConfig::default()).unwrap();
    let f = frame(1, &k, pose, depth, vec![]);
    assert!(update_with(&mut g, &f, &k, &grid, 1, &r).rooms_recomputed);
    assert!(!update_with(&mut g, &f, &k, &grid, 2, &r).rooms_recomputed);
    // 1 m² more floor is under the 2 m² threshold; 3 m² is over it.
    let grow = |grid: &mut OccupancyGrid, x0: f32, width_m: f32| {
        for iy in 0..800 {
            for ix in 0..800 {
                let c = grid.cell_center_m(ix, iy);
                if (x0..x0 + width_m).contains(&c[0]) && (-0.5..0.5).contains(&c[1]) {
                    grid.set(ix, iy, crate::mapping::Cell::Free);
                }
            }
        }
    };
    grow(&mut grid, 4.2, 1.0);
    assert!(!update_with(&mut g, &f, &k, &grid, 3, &r).rooms_recomputed);
    grow(&mut grid, 5.2, 3.0);
    let report = update_with(&mut g, &f, &k, &grid, 4, &r);
    assert!(report.rooms_recomputed && report.rooms_duration.is_some());
}
