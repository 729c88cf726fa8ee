//! Unit tests of the occupancy grid (`super`).

use super::*;

fn grid() -> OccupancyGrid {
    OccupancyGrid::new(GridSpec::default(), [1.0, -2.0]).unwrap()
}

#[test]
fn world_cell_round_trip() {
    let g = grid();
    let (ix, iy) = g.world_to_cell([1.0, -2.0]).unwrap();
    assert_eq!((ix, iy), (400, 400));
    let c = g.cell_center_m(ix, iy);
    assert!((c[0] - 1.025).abs() < 1e-4 && (c[1] + 1.975).abs() < 1e-4);
    assert_eq!(g.world_to_cell(c), Some((ix, iy)));
    assert_eq!(g.world_to_cell([1.0 + 20.01, 0.0]), None);
    assert_eq!(g.world_to_cell([1.0 - 20.01, -2.0]), None);
    assert_eq!(g.world_to_cell([f32::NAN, 0.0]), None);
    assert!(g.world_to_cell([1.0 - 19.99, -2.0 + 19.99]).is_some());
}

#[test]
fn cell_codes_copy_a_clipped_rectangle_row_by_row() {
    let mut g = grid();
    assert!(g.set(10, 10, Cell::Free));
    assert!(g.set(11, 11, Cell::Obstacle));
    let rect = CellRect {
        x0: 10,
        y0: 10,
        x1: 12,
        y1: 12,
    };
    let (r, codes) = g.cell_codes(rect);
    assert_eq!(r, rect);
    assert_eq!(codes, vec![1, 0, 0, 2]);
    let (r, codes) = g.cell_codes(CellRect {
        x0: 799,
        y0: 799,
        x1: 900,
        y1: 900,
    });
    assert_eq!((r.width(), r.height(), codes), (1, 1, vec![0]));
}

#[test]
fn counters_and_area() {
    let mut g = grid();
    assert!(g.set(10, 10, Cell::Free));
    assert!(!g.set(10, 10, Cell::Free));
    assert!(g.set(11, 10, Cell::Obstacle));
    assert!(g.set(10, 10, Cell::Obstacle));
    assert_eq!(g.explored_cells(), 2);
    assert_eq!(g.obstacle_cells(), 2);
    assert!((g.explored_area_m2() - 2.0 * 0.0025).abs() < 1e-6);
    assert!(!g.set(800, 0, Cell::Free));
    assert_eq!(g.get(800, 0), None);
    let b = g.explored_bbox().unwrap();
    assert_eq!((b.x0, b.x1, b.y0, b.y1), (10, 12, 10, 11));
}

#[test]
fn obstacles_are_sticky_for_free_marking() {
    let mut g = grid();
    g.mark_obstacle(5, 5);
    assert!(!g.mark_free_if_unknown(5, 5));
    assert_eq!(g.get(5, 5), Some(Cell::Obstacle));
}

#[test]
fn inflation_layer_follows_obstacles() {
    let mut g = grid();
    for ix in 380..420 {
        for iy in 380..420 {
            g.set(ix, iy, Cell::Free);
        }
    }
    assert!(g.traversable(400, 400));
    g.mark_obstacle(400, 400);
    // 0.18 m radius = 3.6 cells: 3 cells away is blocked, 4 is not.
    assert!(!g.traversable(403, 400));
    assert!(g.traversable(404, 400));
    let run: Vec<bool> = g.traversable_run(400, 395, 406).collect();
    let single: Vec<bool> = (395..406).map(|ix| g.traversable(ix, 400)).collect();
    assert_eq!(run, single);
    assert_eq!(g.traversable_run(400, 795, 801).count(), 0);
    assert!(!g.traversable(402, 402));
    assert!(g.traversable(403, 403));
    // The robot standing there clears the obstacle and its inflation.
    g.force_free_disk(g.cell_center_m(400, 400), 0.1);
    assert_eq!(g.get(400, 400), Some(Cell::Free));
    assert!(g.traversable(401, 400));
    assert_eq!(g.obstacle_cells(), 0);
}

#[test]
fn footprint_is_freed_even_when_tiny() {
    let mut g = grid();
    assert_eq!(g.force_free_disk([1.0, -2.0], 0.0), 1);
    assert_eq!(g.force_free_disk([100.0, 0.0], 0.5), 0);
    let changed = g.force_free_disk([1.0, -2.0], 0.18);
    assert!(changed > 30, "{changed}");
}

#[test]
fn memory_stays_small() {
    let g = grid();
    assert!(
        g.bytes_used() < 2 * 1024 * 1024 + 4096,
        "{}",
        g.bytes_used()
    );
}

#[test]
fn rejects_bad_specs() {
    let bad = GridSpec {
        size_cells: 0,
        cell_m: 0.05,
    };
    assert!(OccupancyGrid::new(bad, [0.0, 0.0]).is_err());
    let bad = GridSpec {
        size_cells: 10,
        cell_m: f32::NAN,
    };
    assert!(OccupancyGrid::new(bad, [0.0, 0.0]).is_err());
    assert!(OccupancyGrid::with_inflation(GridSpec::default(), [0.0, 0.0], 50.0).is_err());
}
