//! Depth frame to occupancy: floor points free their cell, obstacle-height points mark theirs,
//! and one 2D ray per image column clears the floor the camera cannot see below its field of
//! view, up to the nearest obstacle of that column.
//!
//! A pixel ray depends only on its column and row, (`(u - cx) / fx`, `(v - cy) / fy`, 1), so the
//! world direction of every pixel is a column term plus a row term: the cache holds those two
//! short vectors instead of one ray per pixel, and the per-pixel work is three multiply-adds.

use nalgebra::Vector3;

use super::MappingError;
use super::grid::{Cell, OccupancyGrid};
use super::ray2d::walk_cells;
use crate::geom::{Intrinsics, Pose};

/// One depth frame, borrowed from whoever decoded it.
#[derive(Debug, Clone, Copy)]
pub struct DepthView<'a> {
    pub intrinsics: Intrinsics,
    pub pose: Pose,
    /// Row-major `width * height` depths along the optical axis; 0.0 or non-finite = no reading.
    pub depth_m: &'a [f32],
    /// World z of the floor the robot stands on.
    pub floor_z_m: f32,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IntegrateParams {
    pub min_depth_m: f32,
    /// Readings at or beyond this are dropped: a sensor clipped at its range reports its maximum
    /// for "nothing seen", and projecting that value would invent obstacles.
    pub max_depth_m: f32,
    /// Height above the floor from which a point blocks the robot.
    pub obstacle_min_height_m: f32,
    /// Points higher than this are ceiling or overhangs the robot passes under.
    pub obstacle_max_height_m: f32,
    /// Points within this band around the floor are floor.
    pub floor_tolerance_m: f32,
    /// Use every n-th column and row; 2 keeps cell coverage at 5 cm cells while quartering work.
    pub pixel_stride: usize,
}

impl Default for IntegrateParams {
    fn default() -> Self {
        Self {
            min_depth_m: 0.1,
            max_depth_m: 5.0,
            obstacle_min_height_m: 0.1,
            obstacle_max_height_m: 1.5,
            floor_tolerance_m: 0.05,
            pixel_stride: 2,
        }
    }
}

impl IntegrateParams {
    fn validate(&self) -> Result<(), MappingError> {
        let finite = [
            self.min_depth_m,
            self.max_depth_m,
            self.obstacle_min_height_m,
            self.obstacle_max_height_m,
            self.floor_tolerance_m,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite {
            return Err(MappingError::InvalidParam(
                "integrate params must be finite",
            ));
        }
        if !(self.min_depth_m >= 0.0 && self.max_depth_m > self.min_depth_m) {
            return Err(MappingError::InvalidParam(
                "need 0 <= min_depth_m < max_depth_m",
            ));
        }
        if !(self.floor_tolerance_m >= 0.0
            && self.obstacle_min_height_m > self.floor_tolerance_m
            && self.obstacle_max_height_m >= self.obstacle_min_height_m)
        {
            return Err(MappingError::InvalidParam(
                "need 0 <= floor_tolerance_m < obstacle_min_height_m <= obstacle_max_height_m",
            ));
        }
        if self.pixel_stride == 0 {
            return Err(MappingError::InvalidParam("pixel_stride must be >= 1"));
        }
        Ok(())
    }
}

/// What one frame contributed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IntegrateStats {
    /// Sampled pixels classified as floor or obstacle.
    pub points_used: usize,
    pub floor_points: usize,
    pub obstacle_points: usize,
    /// Cells that went from Unknown to Free or Obstacle.
    pub cells_newly_explored: usize,
    /// Cells that became Obstacle (including formerly Free ones).
    pub new_obstacle_cells: usize,
}

/// Normalised pixel coordinates of the sampled columns and rows for one intrinsics + stride.
#[derive(Debug, Clone, PartialEq)]
pub struct RayCache {
    intrinsics: Intrinsics,
    stride: usize,
    /// `(u - cx) / fx` per sampled column.
    col_x: Vec<f32>,
    /// `(v - cy) / fy` per sampled row.
    row_y: Vec<f32>,
}

impl RayCache {
    pub fn new(intrinsics: Intrinsics, stride: usize) -> Result<Self, MappingError> {
        if !(intrinsics.fx.is_finite()
            && intrinsics.fy.is_finite()
            && intrinsics.fx.abs() > f32::EPSILON
            && intrinsics.fy.abs() > f32::EPSILON
            && intrinsics.cx.is_finite()
            && intrinsics.cy.is_finite())
        {
            return Err(MappingError::InvalidParam(
                "intrinsics must be finite with non-zero focal lengths",
            ));
        }
        let stride = stride.max(1);
        let col_x = (0..intrinsics.width as usize)
            .step_by(stride)
            .map(|u| (u as f32 - intrinsics.cx) / intrinsics.fx)
            .collect();
        let row_y = (0..intrinsics.height as usize)
            .step_by(stride)
            .map(|v| (v as f32 - intrinsics.cy) / intrinsics.fy)
            .collect();
        Ok(Self {
            intrinsics,
            stride,
            col_x,
            row_y,
        })
    }

    pub fn matches(&self, intrinsics: &Intrinsics, stride: usize) -> bool {
        self.intrinsics == *intrinsics && self.stride == stride
    }
}

/// Holds the ray cache and per-column scratch between frames, so a steady stream of frames
/// allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct Integrator {
    cache: Option<RayCache>,
    /// World direction (z = 1 in camera frame) of each sampled column at the principal row.
    col_dir: Vec<Vector3<f32>>,
    /// World contribution of each sampled row.
    row_dir: Vec<Vector3<f32>>,
    /// Squared horizontal distance of the nearest obstacle point per column.
    nearest_obstacle_d2: Vec<f32>,
    /// Squared horizontal distance of the farthest floor or obstacle point per column.
    farthest_d2: Vec<f32>,
}

impl Integrator {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn integrate(
        &mut self,
        grid: &mut OccupancyGrid,
        depth: &DepthView<'_>,
        params: &IntegrateParams,
    ) -> Result<IntegrateStats, MappingError> {
        params.validate()?;
        let k = depth.intrinsics;
        let expected = (k.width as usize).saturating_mul(k.height as usize);
        if depth.depth_m.len() != expected {
            return Err(MappingError::DepthSizeMismatch {
                expected,
                got: depth.depth_m.len(),
            });
        }
        let cam = depth.pose.iso.translation.vector;
        if !(cam.iter().all(|v| v.is_finite()) && depth.floor_z_m.is_finite()) {
            return Err(MappingError::InvalidParam(
                "pose and floor height must be finite",
            ));
        }
        let cache = match self.cache.take() {
            Some(c) if c.matches(&k, params.pixel_stride) => c,
            _ => RayCache::new(k, params.pixel_stride)?,
        };
        self.prepare(&cache, depth);

        let explored_before = grid.explored_cells();
        let mut stats = IntegrateStats::default();
        self.classify_points(grid, depth, params, &cache, &mut stats);
        self.clear_columns(grid, depth, params);
        stats.cells_newly_explored = grid.explored_cells().saturating_sub(explored_before);
        self.cache = Some(cache);
        Ok(stats)
    }

    fn prepare(&mut self, cache: &RayCache, depth: &DepthView<'_>) {
        let rot = depth.pose.iso.rotation.to_rotation_matrix();
        let m = rot.matrix();
        let c0 = m.column(0).into_owned();
        let c1 = m.column(1).into_owned();
        let c2 = m.column(2).into_owned();
        self.col_dir.clear();
        self.col_dir
            .extend(cache.col_x.iter().map(|&a| c0 * a + c2));
        self.row_dir.clear();
        self.row_dir.extend(cache.row_y.iter().map(|&b| c1 * b));
        let n = cache.col_x.len();
        self.nearest_obstacle_d2.clear();
        self.nearest_obstacle_d2.resize(n, f32::INFINITY);
        self.farthest_d2.clear();
        self.farthest_d2.resize(n, 0.0);
    }

    fn classify_points(
        &mut self,
        grid: &mut OccupancyGrid,
        depth: &DepthView<'_>,
        params: &IntegrateParams,
        cache: &RayCache,
        stats: &mut IntegrateStats,
    ) {
        let cam = depth.pose.iso.translation.vector;
        let width = depth.intrinsics.width as usize;
        let stride = cache.stride;
        for (j, row_dir) in self.row_dir.iter().enumerate() {
            let v = j * stride;
            let Some(row) = depth.depth_m.get(v * width..(v + 1) * width) else {
                continue;
            };
            let samples = row.iter().step_by(stride);
            let per_col = self
                .col_dir
                .iter()
                .zip(self.nearest_obstacle_d2.iter_mut())
                .zip(self.farthest_d2.iter_mut());
            for (&z, ((col_dir, near_d2), far_d2)) in samples.zip(per_col) {
                // NaN fails both comparisons, so this also drops non-finite readings.
                if !(z >= params.min_depth_m && z < params.max_depth_m) || z <= 0.0 {
                    continue;
                }
                let dir = col_dir + row_dir;
                let p = cam + dir * z;
                let height = p.z - depth.floor_z_m;
                let is_floor = height.abs() <= params.floor_tolerance_m;
                let is_obstacle = height >= params.obstacle_min_height_m
                    && height <= params.obstacle_max_height_m;
                if !(is_floor || is_obstacle) {
                    continue;
                }
                let dx = p.x - cam.x;
                let dy = p.y - cam.y;
                let d2 = dx * dx + dy * dy;
                *far_d2 = far_d2.max(d2);
                stats.points_used += 1;
                let Some((ix, iy)) = grid.world_to_cell([p.x, p.y]) else {
                    continue;
                };
                if is_floor {
                    stats.floor_points += 1;
                    grid.mark_free_if_unknown(ix, iy);
                } else {
                    stats.obstacle_points += 1;
                    *near_d2 = near_d2.min(d2);
                    if grid.mark_obstacle(ix, iy) {
                        stats.new_obstacle_cells += 1;
                    }
                }
            }
        }
    }

    fn clear_columns(
        &self,
        grid: &mut OccupancyGrid,
        depth: &DepthView<'_>,
        params: &IntegrateParams,
    ) {
        let cam = depth.pose.iso.translation.vector;
        let geometry = grid.geometry();
        let start = geometry.world_to_cell_f([cam.x, cam.y]);
        let half_cell_m = 0.5 * geometry.cell_m;
        let n = geometry.width_cells as i64;
        let columns = self
            .col_dir
            .iter()
            .zip(&self.nearest_obstacle_d2)
            .zip(&self.farthest_d2);
        for ((dir, &near_d2), &far_d2) in columns {
            let ground_norm = (dir.x * dir.x + dir.y * dir.y).sqrt();
            // A column looking (almost) straight down has no ground direction to clear along.
            if ground_norm < 1e-3 {
                continue;
            }
            let length_m = if near_d2.is_finite() {
                // Stop half a cell short so a ray grazing past the wall's cells cannot free
                // the cell just behind the wall surface.
                (near_d2.sqrt() - half_cell_m).min(params.max_depth_m)
            } else {
                far_d2.sqrt().min(params.max_depth_m)
            };
            if length_m <= 0.0 {
                continue;
            }
            let scale = length_m / (ground_norm * geometry.cell_m);
            let end = [start[0] + dir.x * scale, start[1] + dir.y * scale];
            walk_cells(start, end, |x, y| {
                if x < 0 || y < 0 || x >= n || y >= n {
                    return true;
                }
                let (ix, iy) = (x as usize, y as usize);
                match grid.get(ix, iy) {
                    // Something already seen as solid ends the ray: free space beyond it
                    // cannot be vouched for by this column.
                    Some(Cell::Obstacle) => false,
                    Some(Cell::Unknown) => {
                        grid.set(ix, iy, Cell::Free);
                        true
                    }
                    _ => true,
                }
            });
        }
    }
}

/// One-shot integration; keep an [`Integrator`] instead when frames keep coming, to reuse its
/// cache and buffers.
pub fn integrate_depth(
    grid: &mut OccupancyGrid,
    depth: &DepthView<'_>,
    params: &IntegrateParams,
) -> Result<IntegrateStats, MappingError> {
    Integrator::new().integrate(grid, depth, params)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::bench_support::{ROOM_HALF_SIDE_M, room_depth, room_frame};
    use crate::mapping::grid::GridSpec;

    fn view<'a>(k: Intrinsics, pose: Pose, depth: &'a [f32]) -> DepthView<'a> {
        DepthView {
            intrinsics: k,
            pose,
            depth_m: depth,
            floor_z_m: 0.0,
        }
    }

    fn cell_x_m(grid: &OccupancyGrid, ix: usize) -> f32 {
        grid.cell_center_m(ix, 0)[0]
    }

    #[test]
    fn room_walls_floor_and_nothing_behind() {
        let (k, pose, depth) = room_frame(640, 480);
        let mut grid = OccupancyGrid::new(GridSpec::default(), [0.0, 0.0]).unwrap();
        let stats = integrate_depth(
            &mut grid,
            &view(k, pose, &depth),
            &IntegrateParams::default(),
        )
        .unwrap();
        assert!(stats.points_used > 10_000, "{stats:?}");
        assert!(stats.obstacle_points > 1000, "{stats:?}");
        assert_eq!(stats.cells_newly_explored, grid.explored_cells());

        let cam = pose.position();
        let wall = ROOM_HALF_SIDE_M;
        let cell = grid.cell_m();
        let n = grid.size_cells();
        let mut wall_cells = 0;
        for iy in 0..n {
            for ix in 0..n {
                let [x, y] = grid.cell_center_m(ix, iy);
                let state = grid.get(ix, iy).unwrap();
                let outside = x.abs() > wall + cell || y.abs() > wall + cell;
                if outside {
                    assert_eq!(state, Cell::Unknown, "behind the wall at ({x}, {y})");
                }
                if state == Cell::Obstacle {
                    wall_cells += 1;
                    let to_wall = (wall - x.abs()).min(wall - y.abs()).abs();
                    assert!(to_wall <= 1.5 * cell, "obstacle off the wall at ({x}, {y})");
                }
            }
        }
        assert!(wall_cells > 50, "{wall_cells}");

        // The wall straight ahead (+x) is an obstacle within one cell of x = wall.
        let (_, iy) = grid.world_to_cell([0.0, cam.y]).unwrap();
        let hit = (0..n).find(|&ix| grid.get(ix, iy) == Some(Cell::Obstacle));
        let hit_x = cell_x_m(&grid, hit.unwrap());
        assert!((hit_x - wall).abs() <= cell, "{hit_x}");
        // Floor between camera and that wall is free, including the blind spot at the feet.
        let mut x = cam.x + 0.1;
        while x < wall - 2.0 * cell {
            let (ix, iy) = grid.world_to_cell([x, cam.y]).unwrap();
            assert_eq!(grid.get(ix, iy), Some(Cell::Free), "x = {x}");
            x += cell;
        }
    }

    #[test]
    fn rotated_camera_sees_the_side_wall() {
        let k = Intrinsics::from_hfov(320, 240, 79f32.to_radians());
        let pose = Pose::horizontal([0.5, -0.3, 0.88], 1.9);
        let depth = room_depth(&k, &pose, ROOM_HALF_SIDE_M, 2.5);
        let mut grid = OccupancyGrid::new(GridSpec::default(), [0.3, 0.2]).unwrap();
        integrate_depth(
            &mut grid,
            &view(k, pose, &depth),
            &IntegrateParams::default(),
        )
        .unwrap();
        // Ray along the heading hits y = +wall; the cell there is an obstacle, before it free.
        let (s, c) = 1.9f32.sin_cos();
        let t_wall = (ROOM_HALF_SIDE_M - (-0.3)) / s;
        let at = |t: f32| grid.world_to_cell([0.5 + c * t, -0.3 + s * t]).unwrap();
        let near_wall = [-0.06f32, -0.03, 0.0, 0.03].iter().any(|d| {
            let (ix, iy) = at(t_wall + d);
            grid.get(ix, iy) == Some(Cell::Obstacle)
        });
        assert!(near_wall);
        for i in 1..((t_wall - 0.15) / 0.05) as usize {
            let (ix, iy) = at(i as f32 * 0.05);
            assert_eq!(
                grid.get(ix, iy),
                Some(Cell::Free),
                "t = {}",
                i as f32 * 0.05
            );
        }
        let (ix, iy) = at(t_wall + 0.2);
        assert_eq!(grid.get(ix, iy), Some(Cell::Unknown));
    }

    #[test]
    fn ceiling_and_invalid_readings_are_ignored() {
        let k = Intrinsics::from_hfov(8, 6, 1.0);
        let pose = Pose::horizontal([0.0, 0.0, 0.88], 0.0);
        // Looking up at a ceiling 2 m above the floor: every reading is above obstacle height.
        let mut depth = vec![0.0f32; 48];
        for v in 0..6 {
            for u in 0..8 {
                let b = (v as f32 - k.cy) / k.fy;
                depth[v * 8 + u] = if b < -0.05 {
                    (2.0 - 0.88) / -b
                } else if u % 2 == 0 {
                    f32::NAN
                } else {
                    0.0
                };
            }
        }
        let mut grid = OccupancyGrid::new(GridSpec::default(), [0.0, 0.0]).unwrap();
        let params = IntegrateParams {
            pixel_stride: 1,
            ..Default::default()
        };
        let stats = integrate_depth(&mut grid, &view(k, pose, &depth), &params).unwrap();
        assert_eq!(stats.points_used, 0);
        assert_eq!(grid.explored_cells(), 0);
    }

    #[test]
    fn obstacles_survive_later_frames() {
        let (k, pose, depth) = room_frame(160, 120);
        let mut grid = OccupancyGrid::new(GridSpec::default(), [0.0, 0.0]).unwrap();
        let mut integrator = Integrator::new();
        let params = IntegrateParams::default();
        integrator
            .integrate(&mut grid, &view(k, pose, &depth), &params)
            .unwrap();
        let obstacles = grid.obstacle_cells();
        // A frame seeing nothing but far floor must not clear anything.
        let empty = vec![0.0f32; depth.len()];
        let stats = integrator
            .integrate(&mut grid, &view(k, pose, &empty), &params)
            .unwrap();
        assert_eq!(stats.cells_newly_explored, 0);
        assert_eq!(grid.obstacle_cells(), obstacles);
        let again = integrator
            .integrate(&mut grid, &view(k, pose, &depth), &params)
            .unwrap();
        assert_eq!(again.cells_newly_explored, 0);
        assert_eq!(grid.obstacle_cells(), obstacles);
    }

    #[test]
    fn rejects_mismatched_buffers() {
        let (k, pose, depth) = room_frame(64, 48);
        let mut grid = OccupancyGrid::new(GridSpec::default(), [0.0, 0.0]).unwrap();
        let short = &depth[..depth.len() - 1];
        let err = integrate_depth(
            &mut grid,
            &view(k, pose, short),
            &IntegrateParams::default(),
        );
        assert!(matches!(err, Err(MappingError::DepthSizeMismatch { .. })));
        let bad = IntegrateParams {
            pixel_stride: 0,
            ..Default::default()
        };
        assert!(integrate_depth(&mut grid, &view(k, pose, &depth), &bad).is_err());
    }
}
