//! Property tests of depth integration into the occupancy grid (`mapping::integrate` and
//! `mapping::grid`) on random frames: what the mapping code promises, checked on poses and
//! depth images no hand-written test thought of.
//!
//! - obstacles are sticky and explored cells stay explored: integrating a frame only ever
//!   moves a cell Unknown → Free, Unknown → Obstacle or Free → Obstacle;
//! - the grid's counters and explored box agree with its cells, and a frame's
//!   `cells_newly_explored` is exactly how many cells it explored;
//! - a cell is traversable exactly when it is free with no obstacle within the inflation
//!   radius;
//! - a frame changes nothing beyond its reach (maximum depth along the widest ray);
//! - integrating the same frame again changes nothing;
//! - only points in the obstacle height band make obstacles: floor points and clearing rays
//!   never block a cell (the camera's own included), and `force_free_disk` frees the
//!   robot's cell.
// Test helpers, outside `#[test]` functions, fail loudly too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use sgnav_core::geom::{Intrinsics, Pose};
use sgnav_core::mapping::{Cell, DepthView, GridSpec, IntegrateParams, Integrator, OccupancyGrid};

const SIZE_CELLS: usize = 48;
const CELL_M: f32 = 0.1;
const W: u32 = 12;
const H: u32 = 9;

fn cells(grid: &OccupancyGrid) -> Vec<Cell> {
    (0..SIZE_CELLS)
        .flat_map(|iy| (0..SIZE_CELLS).map(move |ix| (ix, iy)))
        .map(|(ix, iy)| grid.get(ix, iy).unwrap())
        .collect()
}

/// A frame: camera position inside the grid, heading, pitch, floor height and depths with
/// some holes and non-finite values.
#[derive(Debug, Clone)]
struct FrameCase {
    position: [f32; 3],
    yaw_rad: f32,
    pitch_rad: f32,
    floor_z_m: f32,
    depth_m: Vec<f32>,
}

fn depth_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => 0.05f32..6.0,
        1 => Just(0.0f32),
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
    ]
}

fn frame_case() -> impl Strategy<Value = FrameCase> {
    let half_m = SIZE_CELLS as f32 * CELL_M / 2.0;
    (
        (-half_m..half_m, -half_m..half_m, 0.3f32..1.5),
        -3.2f32..3.2,
        -0.8f32..0.3,
        -0.1f32..0.1,
        proptest::collection::vec(depth_value(), (W * H) as usize),
    )
        .prop_map(
            |((x, y, z), yaw_rad, pitch_rad, floor_z_m, depth_m)| FrameCase {
                position: [x, y, z],
                yaw_rad,
                pitch_rad,
                floor_z_m,
                depth_m,
            },
        )
}

fn camera() -> Intrinsics {
    Intrinsics::from_hfov(W, H, 1.4)
}

fn pose(case: &FrameCase) -> Pose {
    let mut pose = Pose::horizontal(case.position, case.yaw_rad);
    // Pitch about the camera's own x axis (positive looks down, with y pointing down).
    let pitch =
        nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), -case.pitch_rad);
    pose.iso.rotation *= pitch;
    pose
}

fn view(case: &FrameCase) -> DepthView<'_> {
    DepthView {
        intrinsics: camera(),
        pose: pose(case),
        depth_m: &case.depth_m,
        floor_z_m: case.floor_z_m,
    }
}

fn new_grid() -> OccupancyGrid {
    OccupancyGrid::new(
        GridSpec {
            size_cells: SIZE_CELLS,
            cell_m: CELL_M,
        },
        [0.0, 0.0],
    )
    .unwrap()
}

/// The grid's bookkeeping must agree with its cells.
fn check_bookkeeping(grid: &OccupancyGrid) -> Result<(), TestCaseError> {
    let all = cells(grid);
    let explored = all.iter().filter(|c| c.is_explored()).count();
    let obstacles = all.iter().filter(|c| **c == Cell::Obstacle).count();
    prop_assert_eq!(grid.explored_cells(), explored);
    prop_assert_eq!(grid.obstacle_cells(), obstacles);
    // The grid's own inflation disk: integer offsets within the radius, in cells.
    let radius_cells = grid.inflation_radius_m() / grid.cell_m();
    let reach = radius_cells.floor() as i64;
    let n = SIZE_CELLS as i64;
    for iy in 0..SIZE_CELLS {
        for ix in 0..SIZE_CELLS {
            let cell = all[iy * SIZE_CELLS + ix];
            if cell.is_explored() {
                let bbox = grid.explored_bbox();
                prop_assert!(
                    bbox.is_some_and(|b| b.contains(ix, iy)),
                    "{:?} outside {:?}",
                    (ix, iy),
                    bbox
                );
            }
            let mut near_obstacle = false;
            for dy in -reach..=reach {
                for dx in -reach..=reach {
                    let (ox, oy) = (ix as i64 + dx, iy as i64 + dy);
                    let inside = (0..n).contains(&ox) && (0..n).contains(&oy);
                    if inside
                        && ((dx * dx + dy * dy) as f32) <= radius_cells * radius_cells
                        && all[(oy * n + ox) as usize] == Cell::Obstacle
                    {
                        near_obstacle = true;
                    }
                }
            }
            prop_assert_eq!(
                grid.traversable(ix, iy),
                cell == Cell::Free && !near_obstacle,
                "traversability of {:?}",
                (ix, iy)
            );
        }
    }
    Ok(())
}

proptest! {
    // Few cases and no regression files, so the suite stays fast and the tree clean.
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn integration_is_monotone_bounded_and_idempotent(frames in proptest::collection::vec(frame_case(), 1..4)) {
        let mut grid = new_grid();
        let mut integrator = Integrator::new();
        let params = IntegrateParams { pixel_stride: 1, ..IntegrateParams::default() };
        let k = camera();
        // The widest ray of the camera, per metre of depth.
        let corner = ((W as f32 / 2.0 / k.fx).powi(2) + (H as f32 / 2.0 / k.fy).powi(2) + 1.0).sqrt();
        let reach_m = params.max_depth_m * corner + 2.0 * CELL_M;
        for case in &frames {
            let before = cells(&grid);
            let explored_before = grid.explored_cells();
            let stats = integrator.integrate(&mut grid, &view(case), &params).unwrap();
            let after = cells(&grid);
            prop_assert_eq!(stats.cells_newly_explored, grid.explored_cells() - explored_before);
            // Points landing outside the grid are used but mark nothing.
            prop_assert!(stats.floor_points + stats.obstacle_points <= stats.points_used);
            prop_assert!(stats.new_obstacle_cells <= stats.obstacle_points);
            for (i, (b, a)) in before.iter().zip(&after).enumerate() {
                let allowed = b == a
                    || matches!((b, a), (Cell::Unknown, Cell::Free | Cell::Obstacle) | (Cell::Free, Cell::Obstacle));
                prop_assert!(allowed, "cell {} went {:?} -> {:?}", i, b, a);
                if b != a {
                    let c = grid.cell_center_m(i % SIZE_CELLS, i / SIZE_CELLS);
                    let d = ((c[0] - case.position[0]).powi(2) + (c[1] - case.position[1]).powi(2)).sqrt();
                    prop_assert!(d <= reach_m, "cell {} changed {} m away, reach {} m", i, d, reach_m);
                }
            }
            check_bookkeeping(&grid)?;
            // The same frame again: nothing left to explore or mark.
            let again = integrator.integrate(&mut grid, &view(case), &params).unwrap();
            prop_assert_eq!(again.cells_newly_explored, 0);
            prop_assert_eq!(again.new_obstacle_cells, 0);
            prop_assert_eq!(cells(&grid), after);
        }
    }

    #[test]
    fn only_obstacle_height_points_make_obstacles(case in frame_case()) {
        // With the obstacle band above anything a 6 m reading can reach, floor points and
        // clearing rays are all that act: they free cells and never mark one, so the
        // camera's cell in particular is never blocked.
        let params = IntegrateParams {
            obstacle_min_height_m: 50.0,
            obstacle_max_height_m: 60.0,
            ..IntegrateParams::default()
        };
        let mut grid = new_grid();
        let stats = Integrator::new().integrate(&mut grid, &view(&case), &params).unwrap();
        prop_assert_eq!(stats.obstacle_points, 0);
        prop_assert_eq!(grid.obstacle_cells(), 0);
        if let Some((ix, iy)) = grid.world_to_cell([case.position[0], case.position[1]]) {
            prop_assert_ne!(grid.get(ix, iy), Some(Cell::Obstacle));
        }
        check_bookkeeping(&grid)?;
        // With real obstacles, the robot's footprint is freed where it stands.
        let mut grid = new_grid();
        Integrator::new().integrate(&mut grid, &view(&case), &IntegrateParams::default()).unwrap();
        grid.force_free_disk([case.position[0], case.position[1]], 0.18);
        let (ix, iy) = grid.world_to_cell([case.position[0], case.position[1]]).unwrap();
        prop_assert_eq!(grid.get(ix, iy), Some(Cell::Free));
        check_bookkeeping(&grid)?;
    }
}
