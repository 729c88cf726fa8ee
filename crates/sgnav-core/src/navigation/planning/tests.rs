//! Sight lines to a goal's footprint, and the approach cell they steer, on small hand-drawn
//! maps: a wall between agent and object blocks, the object's own cells do not, unexplored
//! space does not.

use super::*;
use crate::mapping::{FmmWorkspace, GridSpec};

/// A 4 m square map at 5 cm, centred on the origin, all free.
fn open_grid() -> OccupancyGrid {
    let spec = GridSpec {
        size_cells: 80,
        cell_m: 0.05,
    };
    let mut g = OccupancyGrid::with_inflation(spec, [0.0, 0.0], 0.1).unwrap();
    for iy in 0..80 {
        for ix in 0..80 {
            g.set(ix, iy, Cell::Free);
        }
    }
    g
}

/// A wall along x = `x_m`, from y = `y0_m` to `y1_m`.
fn wall(g: &mut OccupancyGrid, x_m: f32, y0_m: f32, y1_m: f32) {
    let mut y = y0_m;
    while y <= y1_m {
        g.mark_obstacle_at([x_m, y]);
        y += 0.025;
    }
}

/// A 0.4 m box centred at (`x_m`, 0), its cells marked as obstacles.
fn object(g: &mut OccupancyGrid, x_m: f32) -> GoalObject {
    let (min_m, max_m) = ([x_m - 0.2, -0.2, 0.0], [x_m + 0.2, 0.2, 0.5]);
    let mut x = min_m[0];
    while x <= max_m[0] {
        let mut y = min_m[1];
        while y <= max_m[1] {
            g.mark_obstacle_at([x, y]);
            y += 0.025;
        }
        x += 0.025;
    }
    GoalObject {
        id: 1,
        node_id: "obj-1".into(),
        label: "toilet".into(),
        centroid_m: [x_m, 0.0, 0.25],
        min_m,
        max_m,
        observations: 3,
        confidence: 0.9,
        last_step: 1,
        confirmed: true,
        goal_seen_step: Some(1),
        goal_score: 0.9,
        other_label_step: None,
    }
}

#[test]
fn open_floor_and_the_objects_own_cells_leave_the_line_clear() {
    let mut g = open_grid();
    let obj = object(&mut g, 1.0);
    assert!(clear_line_to(&g, [0.0, 0.0], &obj));
    assert!(clear_line_to(&g, [0.3, 0.5], &obj));
    // Standing inside the box (a bump can put the agent there): nothing in between.
    assert!(clear_line_to(&g, [1.0, 0.0], &obj));
}

#[test]
fn a_wall_between_agent_and_object_blocks_the_line() {
    let mut g = open_grid();
    let obj = object(&mut g, 1.0);
    wall(&mut g, 0.6, -1.0, 1.0);
    // 0.55 m from the box in a straight line, behind a wall.
    assert!(obj.footprint_distance_m([0.25, 0.0]) < 0.6);
    assert!(!clear_line_to(&g, [0.25, 0.0], &obj));
    // On the object's side of the wall it is in sight.
    assert!(clear_line_to(&g, [0.7, 0.0], &obj));
}

#[test]
fn a_wall_the_object_stands_against_blocks_from_the_far_side() {
    let mut g = open_grid();
    let obj = object(&mut g, 1.0);
    // The object stands against a 10 cm wall; from the far side the map holds the wall's
    // near face, 10 cm from the box, and the agent stands 0.3 m from the box.
    wall(&mut g, 0.7, -1.0, 1.0);
    assert!(!clear_line_to(&g, [0.5, 0.0], &obj));
    assert!(clear_line_to(&g, [1.0, 0.5], &obj));
}

#[test]
fn unexplored_space_does_not_block() {
    let mut g = open_grid();
    let obj = object(&mut g, 1.0);
    for ix in 30..34 {
        for iy in 35..45 {
            g.set(ix, iy, Cell::Unknown);
        }
    }
    assert!(clear_line_to(&g, [-0.5, 0.0], &obj));
}

#[test]
fn the_approach_cell_is_on_the_objects_side_of_a_wall() {
    let mut g = open_grid();
    let obj = object(&mut g, 1.0);
    // A wall just left of the object with a gap at its top: the cells left of the wall are
    // within reach of the box in a straight line and nearer the agent by path.
    wall(&mut g, 0.6, -2.0, 1.2);
    let agent = [0.2, 0.0];
    let source = g.world_to_cell(agent).unwrap();
    let mask = PlanningMask::new(&g, source, 0.1);
    let mut ws = FmmWorkspace::new();
    let field = ws.compute(&mask, source, None).unwrap();
    let spot = approach_cell(&g, field, &obj, 0.45).unwrap();
    assert!(spot.in_sight);
    let c = g.cell_center_m(spot.cell.0, spot.cell.1);
    assert!(c[0] > 0.6, "approach cell {c:?} behind the wall");
    assert!(obj.footprint_distance_m(c) <= 0.45);
    assert!(clear_line_to(&g, c, &obj));
}

#[test]
fn with_no_spot_in_sight_the_approach_goes_to_the_nearest_reachable_one() {
    let mut g = open_grid();
    let obj = object(&mut g, 1.0);
    // A cabinet boxes the object in on every side (a television on its stand): no reachable
    // cell sees the footprint past it.
    for (x0, y0, x1, y1) in [
        (0.65, -0.35, 1.35, -0.3),
        (0.65, 0.3, 1.35, 0.35),
        (0.65, -0.35, 0.7, 0.35),
        (1.3, -0.35, 1.35, 0.35),
    ] {
        let mut x = x0;
        while x <= x1 {
            wall(&mut g, x, y0, y1);
            x += 0.025;
        }
    }
    let source = g.world_to_cell([0.0, 0.0]).unwrap();
    let mask = PlanningMask::new(&g, source, 0.1);
    let mut ws = FmmWorkspace::new();
    let field = ws.compute(&mask, source, None).unwrap();
    let spot = approach_cell(&g, field, &obj, 0.3).unwrap();
    assert!(!spot.in_sight);
    let c = g.cell_center_m(spot.cell.0, spot.cell.1);
    assert!(obj.footprint_distance_m(c) < 0.45, "{c:?}");
}
