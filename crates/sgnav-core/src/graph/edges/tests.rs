//! Tests of `edges`.

use super::*;
use crate::graph::config::{ObjectConfig, RoomConfig};
use crate::graph::objects::tests::box_points;
use crate::graph::rooms::segment_rooms;
use crate::graph::rooms::tests::two_rooms;
use crate::mapping::Cell;

/// 0.4 m boxes centred at the given floor points, as confirmed objects 1, 2, ...
fn objects_at(centres: &[[f32; 2]]) -> ObjectStore {
    let cfg = ObjectConfig::default();
    let mut s = ObjectStore::new(&cfg);
    for c in centres {
        let pts = box_points([c[0] - 0.2, c[1] - 0.2, 0.0], [c[0] + 0.2, c[1] + 0.2, 0.6]);
        s.seed_confirmed("thing", 0.9, &pts, &[1], 1, &cfg).unwrap();
    }
    s
}

fn veto(grid: &crate::mapping::OccupancyGrid, a: [f32; 2], b: [f32; 2]) -> Result<(), LongVeto> {
    let mut next = 1;
    let map = segment_rooms(grid, &RoomConfig::default(), &[], None, &mut next);
    let objects = objects_at(&[a, b]);
    let room_of: BTreeMap<u32, u32> = objects
        .confirmed()
        .filter_map(|t| {
            map.room_at([t.centroid_m[0], t.centroid_m[1]])
                .map(|r| (t.id, r))
        })
        .collect();
    let cfg = EdgeConfig::default();
    let ctx = Context {
        objects: &objects,
        room_of: &room_of,
        map: Some(&map),
        cfg: &cfg,
        relation_provenance: Provenance::Llm,
    };
    check_long(objects.get(1).unwrap(), objects.get(2).unwrap(), &ctx)
}

#[test]
fn long_edge_rules() {
    let grid = two_rooms();
    // Free, along the map axis, same room: kept (in both directions and along y).
    assert_eq!(veto(&grid, [-3.5, -1.5], [-1.0, -1.5]), Ok(()));
    assert_eq!(veto(&grid, [-1.0, -1.5], [-3.5, -1.5]), Ok(()));
    assert_eq!(veto(&grid, [2.0, -1.5], [2.0, 1.5]), Ok(()));
    // Diagonal: dropped.
    assert_eq!(
        veto(&grid, [-3.5, -1.5], [-1.5, 0.5]),
        Err(LongVeto::NotParallel)
    );
    // Different rooms (even level with each other through the doorway): dropped.
    assert_eq!(
        veto(&grid, [-2.0, 0.0], [2.0, 0.0]),
        Err(LongVeto::DifferentRooms)
    );
    // A cabinet between them: dropped.
    let mut blocked = grid.clone();
    for iy in 0..800 {
        for ix in 0..800 {
            let c = blocked.cell_center_m(ix, iy);
            if (-2.4..-2.1).contains(&c[0]) && (-1.8..-1.2).contains(&c[1]) {
                blocked.set(ix, iy, Cell::Obstacle);
            }
        }
    }
    assert_eq!(
        veto(&blocked, [-3.5, -1.5], [-1.0, -1.5]),
        Err(LongVeto::Blocked)
    );
    // No map yet: dropped until rooms exist.
    let objects = objects_at(&[[0.0, 0.0], [1.0, 0.0]]);
    let cfg = EdgeConfig::default();
    let none = BTreeMap::new();
    let ctx = Context {
        objects: &objects,
        room_of: &none,
        map: None,
        cfg: &cfg,
        relation_provenance: Provenance::Llm,
    };
    assert_eq!(
        check_long(objects.get(1).unwrap(), objects.get(2).unwrap(), &ctx),
        Err(LongVeto::RoomUnknown)
    );
}

#[test]
fn long_edges_follow_a_rotated_wall_axis() {
    use crate::graph::rooms::tests::rotated_room;
    let angle = 20f32.to_radians();
    let grid = rotated_room(angle);
    let (c, s) = (angle.cos(), angle.sin());
    // Along the room's own x axis: kept; along the map's x axis: not parallel to a wall.
    assert_eq!(
        veto(&grid, [-1.2 * c, -1.2 * s], [1.2 * c, 1.2 * s]),
        Ok(())
    );
    assert_eq!(
        veto(&grid, [-1.2, 0.0], [1.2, 0.0]),
        Err(LongVeto::NotParallel)
    );
}

#[test]
fn candidate_pairs_count_and_order() {
    let pairs = candidate_pairs(&[6, 7, 8], &[1, 2, 3, 4, 5]);
    // 3 new with 5 old: 3 * 5 new-old plus 3 * 2 / 2 new-new = 18.
    assert_eq!(pairs.len(), 18);
    assert_eq!(&pairs[..3], &[(6, 7), (6, 8), (6, 1)]);
    let unique: BTreeSet<_> = pairs.iter().map(|&(a, b)| key(a, b)).collect();
    assert_eq!(unique.len(), 18);
    assert!(pairs.iter().all(|(a, b)| a != b));
    assert!(candidate_pairs(&[], &[1, 2]).is_empty());
}

#[test]
fn batches_chunk_and_apply_by_id() {
    let mut s = EdgeStore::default();
    let pairs = candidate_pairs(&[100, 101], &(1..=40).collect::<Vec<_>>());
    assert_eq!(pairs.len(), 81);
    s.propose(&pairs, 32, |id| Some(format!("thing {id}")));
    let batches = s.take();
    assert_eq!(
        batches
            .iter()
            .map(|b| b.request.pairs.len())
            .collect::<Vec<_>>(),
        vec![32, 32, 17]
    );
    assert_eq!((s.requests, s.pairs_asked), (3, 81));
    assert!(s.take().is_empty());
    let (judged, report) = s
        .record(batches[2].id, &vec![Some("On top of".into()); 20])
        .unwrap();
    assert_eq!(
        (judged.len(), report.extra_answers, report.answered),
        (17, 3, 17)
    );
    assert!(matches!(
        s.record(batches[2].id, &[]),
        Err(GraphError::UnknownBatch(_))
    ));
    let (_, report) = s.record(batches[0].id, &[None]).unwrap();
    assert_eq!(report.missing_answers, 31);
    assert!(s.abandon(batches[1].id));
    assert_eq!(s.in_flight_batches(), 0);
}
