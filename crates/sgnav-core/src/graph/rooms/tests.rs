//! Tests of `rooms`.

use super::merge::merge_regions;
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

/// Marks the cells whose centres lie in `x_m` x `y_m` as obstacles.
fn mark_obstacles(g: &mut OccupancyGrid, x_m: std::ops::Range<f32>, y_m: std::ops::Range<f32>) {
    let n = g.size_cells();
    for iy in 0..n {
        for ix in 0..n {
            let c = g.cell_center_m(ix, iy);
            if x_m.contains(&c[0]) && y_m.contains(&c[1]) {
                g.set(ix, iy, Cell::Obstacle);
            }
        }
    }
}

#[test]
fn furniture_does_not_split_a_room() {
    let mut g = two_rooms();
    // A 2.6 x 0.6 m table across the middle of the left room leaves 0.7 m gaps.
    mark_obstacles(&mut g, -3.3..-0.7, -0.3..0.3);
    let mut next = 1;
    let table = [([-3.3, -0.3], [-0.7, 0.3])];
    let map = segment_rooms(&g, &RoomConfig::default(), &table, None, &mut next);
    assert_eq!(map.rooms().len(), 2, "{:?}", map.rooms());
    assert_eq!(map.room_at([-2.0, 1.0]), map.room_at([-2.0, -1.0]));
    assert_ne!(map.room_at([-2.0, 1.0]), map.room_at([2.0, 1.0]));
    // The table's centre, an obstacle, is inside the room by the obstacle fill.
    assert_eq!(map.room_at([-2.0, 0.0]), map.room_at([-2.0, 1.0]));
}

#[test]
fn furniture_reaching_into_a_wall_does_not_widen_the_door() {
    let mut g = two_rooms();
    // A bathtub against the shared wall, next to the doorway, in the right room; the wall goes
    // on 0.7 m beyond it. Its footprint from the map reaches across the wall (noisy depth, a
    // one-cell wall): painted as floor, 0.8 m of wall beside the door would be gone, and the
    // rooms would merge through an opening of 1.7 m.
    mark_obstacles(&mut g, 0.05..1.0, -1.3..-0.5);
    let bathtub = [([-0.07, -1.3], [1.0, -0.5])];
    let mut next = 1;
    let map = segment_rooms(&g, &RoomConfig::default(), &bathtub, None, &mut next);
    assert_eq!(map.rooms().len(), 2, "{:?}", map.rooms());
    assert_ne!(map.room_at([-2.0, -1.0]), map.room_at([2.0, -1.0]));
    // The bathtub itself still counts as floor of its room: the room has its full area.
    let right = map.room_at([2.0, 1.0]).and_then(|id| map.room(id)).unwrap();
    assert!((right.area_m2 - 16.0).abs() < 1.5, "{right:?}");
}

/// Two regions side by side on a `w` x `h` raster, split where `x < split(y)`.
fn two_regions(w: usize, h: usize, split: impl Fn(usize) -> usize) -> Pad<u32> {
    let mut label = Pad::new(w, h, 0u32);
    for y in 0..h {
        for x in 0..w {
            let i = label.at(x, y);
            label.set(i, if x < split(y) { 1 } else { 2 });
        }
    }
    label
}

#[test]
fn a_staircase_boundary_counts_its_length_not_its_steps() {
    let cfg = RoomConfig::default();
    let cell_m = 0.05;
    // Fronts meeting on a 45° diagonal across a 1.0 m doorway (20 rows): 2 neighbouring pairs
    // per row, 1 boundary cell per row and side. The boundary is 1.4 m long, under the 1.5 m
    // that merges; counted by pairs it would be 2.0 m.
    let diagonal = two_regions(80, 20, |y| 30 + y);
    let roots = merge_regions(&diagonal, 2, &cfg, cell_m);
    assert_ne!(roots[1], roots[2], "{roots:?}");
    // A straight 2.0 m contact is furniture splitting one room: it merges.
    let straight = two_regions(80, 40, |_| 40);
    let roots = merge_regions(&straight, 2, &cfg, cell_m);
    assert_eq!(roots[1], roots[2], "{roots:?}");
}
