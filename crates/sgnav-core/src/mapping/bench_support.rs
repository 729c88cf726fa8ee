//! Deterministic synthetic inputs shared by the tests and the project's benchmarks, so timings
//! are measured on the same scenes the tests check for correctness.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::MappingError;
use super::grid::{Cell, GridSpec, OccupancyGrid};
use crate::geom::{Intrinsics, Pose};

/// The synthetic room spans `[-2, 2] x [-2, 2]` m around the world origin.
pub const ROOM_HALF_SIDE_M: f32 = 2.0;
pub const ROOM_WALL_HEIGHT_M: f32 = 2.5;
/// Camera height of the usual ObjectNav embodiment.
pub const CAMERA_HEIGHT_M: f32 = 0.88;
/// Horizontal field of view used for the synthetic frame.
pub const ROOM_HFOV_RAD: f32 = 79.0 * std::f32::consts::PI / 180.0;

/// A horizontal camera inside the 4x4 m room, off-centre and slightly rotated so that
/// the frame sees one wall head-on and parts of the two side walls.
pub fn room_frame(width: u32, height: u32) -> (Intrinsics, Pose, Vec<f32>) {
    let k = Intrinsics::from_hfov(width, height, ROOM_HFOV_RAD);
    let pose = Pose::horizontal([-1.0, -0.4, CAMERA_HEIGHT_M], 0.2);
    let depth = room_depth(&k, &pose, ROOM_HALF_SIDE_M, ROOM_WALL_HEIGHT_M);
    (k, pose, depth)
}

/// Exact depth image of an open-topped square room (floor at z = 0, walls at x, y = ±half
/// side): each pixel ray leaves the convex room through the nearest of its five planes; a ray
/// leaving over the top of a wall sees nothing and reads 0.0.
pub fn room_depth(k: &Intrinsics, pose: &Pose, half_side_m: f32, wall_height_m: f32) -> Vec<f32> {
    let o = pose.iso.translation.vector;
    let mut out = Vec::with_capacity(k.width as usize * k.height as usize);
    for v in 0..k.height {
        for u in 0..k.width {
            // Camera-frame ray with z = 1, so the exit parameter is the depth itself.
            let d = pose.iso.rotation * k.ray(u as f32, v as f32);
            let mut best = f32::INFINITY;
            let mut best_is_wall = false;
            if d.z < 0.0 {
                best = -o.z / d.z;
            }
            for (p, dp) in [(o.x, d.x), (o.y, d.y)] {
                for plane in [half_side_m, -half_side_m] {
                    if dp != 0.0 {
                        let t = (plane - p) / dp;
                        if t > 0.0 && t < best {
                            best = t;
                            best_is_wall = true;
                        }
                    }
                }
            }
            let z_hit = o.z + d.z * best;
            let seen = best.is_finite() && (!best_is_wall || z_hit <= wall_height_m);
            out.push(if seen { best } else { 0.0 });
        }
    }
    out
}

/// An 800x800 grid (5 cm cells, centred on the origin) whose central `explored_side_m` square
/// is explored: free floor with random box obstacles, walls on the south and west sides and
/// open frontiers to the north and east. The origin itself is kept clear for the planner's
/// source.
pub fn explored_grid(explored_side_m: f32, seed: u64) -> Result<OccupancyGrid, MappingError> {
    // An empty range would make the random box placement below panic.
    if !(explored_side_m.is_finite() && explored_side_m >= 1.0) {
        return Err(MappingError::InvalidParam(
            "explored_side_m must be at least 1 m",
        ));
    }
    let mut grid = OccupancyGrid::new(GridSpec::default(), [0.0, 0.0])?;
    let half = explored_side_m / 2.0;
    let (Some((x0, y0)), Some((x1, y1))) = (
        grid.world_to_cell([-half, -half]),
        grid.world_to_cell([half, half]),
    ) else {
        return Err(MappingError::InvalidParam(
            "explored_side_m must fit in the 40 m grid",
        ));
    };
    for iy in y0..=y1 {
        for ix in x0..=x1 {
            grid.set(ix, iy, Cell::Free);
        }
    }
    for i in x0..=x1 {
        grid.mark_obstacle(i, y0);
    }
    for i in y0..=y1 {
        grid.mark_obstacle(x0, i);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let boxes = (explored_side_m * explored_side_m / 8.0) as usize;
    for _ in 0..boxes {
        let cx = rng.gen_range(-half..half);
        let cy = rng.gen_range(-half..half);
        let w = rng.gen_range(0.2f32..1.5);
        let h = rng.gen_range(0.2f32..1.5);
        if cx.abs() < w / 2.0 + 1.0 && cy.abs() < h / 2.0 + 1.0 {
            continue;
        }
        let (Some((bx0, by0)), Some((bx1, by1))) = (
            grid.world_to_cell([cx - w / 2.0, cy - h / 2.0]),
            grid.world_to_cell([cx + w / 2.0, cy + h / 2.0]),
        ) else {
            continue;
        };
        for iy in by0..=by1 {
            for ix in bx0..=bx1 {
                grid.mark_obstacle(ix, iy);
            }
        }
    }
    Ok(grid)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn room_depth_hits_the_far_wall_ahead() {
        let k = Intrinsics::from_hfov(65, 49, ROOM_HFOV_RAD);
        let pose = Pose::horizontal([0.0, 0.0, CAMERA_HEIGHT_M], 0.0);
        let depth = room_depth(&k, &pose, 2.0, 2.5);
        // The centre pixel looks straight at the x = 2 wall.
        let centre = depth[24 * 65 + 32];
        assert!((centre - 2.0).abs() < 1e-4, "{centre}");
        // The bottom row sees the floor: the depth puts the point at z = 0.
        let v = 48.0f32;
        let b = (v - k.cy) / k.fy;
        let z = depth[48 * 65 + 32];
        assert!((CAMERA_HEIGHT_M - b * z).abs() < 1e-4);
    }

    #[test]
    fn explored_grid_has_frontier_sides_open() {
        let grid = explored_grid(20.0, 7).unwrap();
        let area = grid.explored_area_m2();
        assert!((area - 400.0).abs() < 10.0, "{area}");
        assert!(grid.obstacle_cells() > 1000);
        let (ix, iy) = grid.world_to_cell([0.0, 0.0]).unwrap();
        assert!(grid.traversable(ix, iy));
        assert!(explored_grid(100.0, 7).is_err());
        assert!(explored_grid(0.0, 7).is_err());
        assert!(explored_grid(f32::NAN, 7).is_err());
    }
}
