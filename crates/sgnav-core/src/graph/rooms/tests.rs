//! Tests of `rooms`.

use super::*;
use crate::mapping::GridSpec;

/// Two 4 x 4 m rooms side by side (x in [-4, 0] and [0, 4], y in [-2, 2]) with 10 cm
/// walls, joined by a 0.9 m doorway centred on y = 0 in the shared wall.
pub(crate) fn two_rooms() -> OccupancyGrid {
    let mut g = OccupancyGrid::new(GridSpec::default(), [0.0, 0.0]).unwrap();
    let cell = |x: f32, y: f32| g.world_to_cell([x, y]).unwrap();
    let (x0, y0) = cell(-4.1, -2.1);
    let (x1, y1) = cell(4.1, 2.1);
    let (wx0, _) = cell(-0.05, 0.0);
    let (wx1, _) = cell(0.05, 0.0);
    let (_, dy0) = cell(0.0, -0.45);
    let (_, dy1) = cell(0.0, 0.45);
    let (ix0, iy0) = cell(-4.0, -2.0);
    let (ix1, iy1) = cell(4.0, 2.0);
    for iy in y0..=y1 {
        for ix in x0..=x1 {
            let outer = ix < ix0 || ix >= ix1 || iy < iy0 || iy >= iy1;
            let wall = (wx0..wx1).contains(&ix) && !(dy0..dy1).contains(&iy);
            if outer || wall {
                g.set(ix, iy, Cell::Obstacle);
            } else {
                g.set(ix, iy, Cell::Free);
            }
        }
    }
    g
}

/// A 4 x 4 m room centred on the origin, rotated by `angle_rad`, with 10 cm walls.
pub(crate) fn rotated_room(angle_rad: f32) -> OccupancyGrid {
    let mut g = OccupancyGrid::new(GridSpec::default(), [0.0, 0.0]).unwrap();
    let (c, s) = (angle_rad.cos(), angle_rad.sin());
    for iy in 300..500 {
        for ix in 300..500 {
            let [x, y] = g.cell_center_m(ix, iy);
            let (u, v) = (c * x + s * y, -s * x + c * y);
            let r = u.abs().max(v.abs());
            if r <= 2.0 {
                g.set(ix, iy, Cell::Free);
            } else if r <= 2.1 {
                g.set(ix, iy, Cell::Obstacle);
            }
        }
    }
    g
}

#[test]
fn wall_axis_of_a_rotated_room() {
    for deg in [0.0f32, 20.0, -30.0] {
        let mut next = 1;
        let map = segment_rooms(
            &rotated_room(deg.to_radians()),
            &RoomConfig::default(),
            &[],
            None,
            &mut next,
        );
        assert_eq!(map.rooms().len(), 1);
        let axis = map.rooms()[0].wall_axis_rad.to_degrees();
        assert!((axis - deg).abs() < 3.0, "{deg}: {axis}");
    }
}

#[test]
fn two_rooms_split_at_the_doorway() {
    let g = two_rooms();
    let mut next = 1;
    let map = segment_rooms(&g, &RoomConfig::default(), &[], None, &mut next);
    assert_eq!(map.rooms().len(), 2, "{:?}", map.rooms());
    let left = map.room_at([-2.0, 0.0]).unwrap();
    let right = map.room_at([2.0, 0.0]).unwrap();
    assert_ne!(left, right);
    for y in [-1.8, -1.0, 0.0, 1.0, 1.8] {
        assert_eq!(map.room_at([-0.3, y]), Some(left), "y {y}");
        assert_eq!(map.room_at([0.3, y]), Some(right), "y {y}");
    }
    // The split runs through the doorway, within a few cells of the wall line.
    let (_, iy) = g.world_to_cell([0.0, 0.0]).unwrap();
    let flips: Vec<usize> = (0..800)
        .filter(|&ix| {
            map.room_at_cell(ix, iy) == Some(left) && map.room_at_cell(ix + 1, iy) == Some(right)
        })
        .collect();
    assert_eq!(flips.len(), 1);
    let x = g.cell_center_m(flips[0], iy)[0];
    assert!(x.abs() < 0.15, "boundary at x = {x}");
    for r in map.rooms() {
        assert!((r.area_m2 - 16.0).abs() < 1.5, "{r:?}");
        assert!(r.wall_axis_rad.abs() < 0.05, "{r:?}");
    }
    // A wall cell is an obstacle in the snapshot; the doorway is not.
    let (wx, wy) = g.world_to_cell([-0.03, 1.0]).unwrap();
    assert!(map.obstacle_at_cell(wx as i64, wy as i64));
    assert!(!map.obstacle_at_cell(wx as i64, iy as i64));
}

#[test]
fn ids_survive_resegmentation_and_wide_openings_do_not_split() {
    let g = two_rooms();
    let mut next = 1;
    let cfg = RoomConfig::default();
    let first = segment_rooms(&g, &cfg, &[], None, &mut next);
    let again = segment_rooms(&g, &cfg, &[], Some(&first), &mut next);
    assert_eq!(first.rooms(), again.rooms());
    assert_eq!(next, 3);
    // Knock out the wall: one 8 x 4 m room.
    let mut open = g.clone();
    for iy in 0..800 {
        for ix in 0..800 {
            let c = open.cell_center_m(ix, iy);
            if c[0].abs() < 0.06 && c[1].abs() < 1.95 {
                open.set(ix, iy, Cell::Free);
            }
        }
    }
    let one = segment_rooms(&open, &cfg, &[], Some(&first), &mut next);
    assert_eq!(one.rooms().len(), 1, "{:?}", one.rooms());
}

#[test]
fn furniture_does_not_split_a_room() {
    let mut g = two_rooms();
    // A 2.6 x 0.6 m table across the middle of the left room leaves 0.7 m gaps.
    for iy in 0..800 {
        for ix in 0..800 {
            let c = g.cell_center_m(ix, iy);
            if (-3.3..-0.7).contains(&c[0]) && (-0.3..0.3).contains(&c[1]) {
                g.set(ix, iy, Cell::Obstacle);
            }
        }
    }
    let mut next = 1;
    let table = [([-3.3, -0.3], [-0.7, 0.3])];
    let map = segment_rooms(&g, &RoomConfig::default(), &table, None, &mut next);
    assert_eq!(map.rooms().len(), 2, "{:?}", map.rooms());
    assert_eq!(map.room_at([-2.0, 1.0]), map.room_at([-2.0, -1.0]));
    assert_ne!(map.room_at([-2.0, 1.0]), map.room_at([2.0, 1.0]));
    // The table's centre, an obstacle, is inside the room by the obstacle fill.
    assert_eq!(map.room_at([-2.0, 0.0]), map.room_at([-2.0, 1.0]));
}
