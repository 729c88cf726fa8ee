//! Ground-truth free space of a house, for sampling start poses and geodesic distances.
//!
//! A cell is traversable when its centre lies on some room's floor and is farther than the agent
//! radius from every blocking solid. Blocking solids are the full-height wall pieces and every
//! object whose bottom is below [`BLOCKING_BOTTOM_MAX_M`] (a robot of ~1 m passes under wall
//! cabinets and lamps hung higher) and whose top is above [`BLOCKING_TOP_MIN_M`] (flat things on
//! the floor can be driven over). Door lintels start at 2 m and so never block.

use super::scene::{House, OrientedBox, SceneError, point_in_polygon};
use std::collections::VecDeque;
use std::ops::Range;

/// Objects hanging higher than this above the floor do not block the agent.
pub const BLOCKING_BOTTOM_MAX_M: f64 = 1.5;
/// Objects lower than this can be driven over.
pub const BLOCKING_TOP_MIN_M: f64 = 0.05;
/// Bounds the allocation for a mistyped cell size or a huge house.
const MAX_CELLS: usize = 64_000_000;

/// Row-major traversability raster; cell (ix, iy) spans
/// `[origin + ix*cell, origin + (ix+1)*cell)` in x, likewise in y.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruthGrid {
    pub origin_m: [f64; 2],
    pub cell_m: f64,
    pub width: usize,
    pub height: usize,
    traversable: Vec<bool>,
}

impl GroundTruthGrid {
    pub fn traversable(&self, ix: usize, iy: usize) -> bool {
        ix < self.width && iy < self.height && self.traversable[iy * self.width + ix]
    }

    /// Row-major mask, index `iy * width + ix`.
    pub fn mask(&self) -> &[bool] {
        &self.traversable
    }

    pub fn world_to_cell(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let fx = ((p[0] - self.origin_m[0]) / self.cell_m).floor();
        let fy = ((p[1] - self.origin_m[1]) / self.cell_m).floor();
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.width as f64 && fy < self.height as f64) {
            return None;
        }
        Some((fx as usize, fy as usize))
    }

    pub fn cell_center(&self, ix: usize, iy: usize) -> [f64; 2] {
        [
            self.origin_m[0] + (ix as f64 + 0.5) * self.cell_m,
            self.origin_m[1] + (iy as f64 + 0.5) * self.cell_m,
        ]
    }

    pub fn traversable_count(&self) -> usize {
        self.traversable.iter().filter(|t| **t).count()
    }

    /// 4-connected components of the traversable cells: labels (0 = not traversable, then 1..)
    /// numbered in row-major order of their first cell, and the component count.
    pub fn connected_components(&self) -> (Vec<u32>, u32) {
        let mut labels = vec![0u32; self.traversable.len()];
        let mut count = 0u32;
        let mut queue = VecDeque::new();
        for start in 0..labels.len() {
            if !self.traversable[start] || labels[start] != 0 {
                continue;
            }
            count += 1;
            labels[start] = count;
            queue.push_back(start);
            while let Some(i) = queue.pop_front() {
                let (ix, iy) = (i % self.width, i / self.width);
                let mut visit = |j: usize| {
                    if self.traversable[j] && labels[j] == 0 {
                        labels[j] = count;
                        queue.push_back(j);
                    }
                };
                if ix > 0 {
                    visit(i - 1);
                }
                if ix + 1 < self.width {
                    visit(i + 1);
                }
                if iy > 0 {
                    visit(i - self.width);
                }
                if iy + 1 < self.height {
                    visit(i + self.width);
                }
            }
        }
        (labels, count)
    }
}

/// Whether a solid stops the agent, by its vertical extent alone.
pub fn blocks_agent(b: &OrientedBox) -> bool {
    b.bottom_m() < BLOCKING_BOTTOM_MAX_M && b.top_m() > BLOCKING_TOP_MIN_M
}

impl House {
    /// All solids that stop the agent: wall pieces and low objects.
    pub fn blocking_boxes(&self) -> Vec<OrientedBox> {
        self.walls
            .iter()
            .flat_map(|w| w.solid_boxes())
            .chain(self.objects.iter().map(|o| o.as_box()))
            .filter(blocks_agent)
            .collect()
    }

    pub fn free_space_grid(
        &self,
        cell_m: f64,
        agent_radius_m: f64,
    ) -> Result<GroundTruthGrid, SceneError> {
        if !(cell_m.is_finite() && cell_m > 0.0) {
            return Err(SceneError::Config {
                what: format!("grid cell size {cell_m} m must be finite and > 0"),
            });
        }
        if !(agent_radius_m.is_finite() && agent_radius_m >= 0.0) {
            return Err(SceneError::Config {
                what: format!("agent radius {agent_radius_m} m must be finite and >= 0"),
            });
        }
        let Some((lo, hi)) = self.floor_bounds_m() else {
            return Err(SceneError::Invalid {
                house: self.id.clone(),
                what: "no floor polygon to rasterise".into(),
            });
        };
        let origin_m = [lo[0] - cell_m, lo[1] - cell_m];
        let width_f = ((hi[0] - origin_m[0]) / cell_m).ceil() + 1.0;
        let height_f = ((hi[1] - origin_m[1]) / cell_m).ceil() + 1.0;
        let cells = width_f * height_f;
        if cells.is_nan() || cells > MAX_CELLS as f64 {
            return Err(SceneError::Config {
                what: format!(
                    "grid of {width_f} x {height_f} cells at {cell_m} m is too large (max {MAX_CELLS})"
                ),
            });
        }
        let mut grid = GroundTruthGrid {
            origin_m,
            cell_m,
            width: width_f as usize,
            height: height_f as usize,
            traversable: vec![false; width_f as usize * height_f as usize],
        };
        for room in &self.rooms {
            let (rlo, rhi) = polygon_bounds(&room.floor_polygon_m);
            let (xs, ys) = cell_ranges(&grid, rlo, rhi);
            for iy in ys {
                for ix in xs.clone() {
                    if point_in_polygon(grid.cell_center(ix, iy), &room.floor_polygon_m) {
                        grid.traversable[iy * grid.width + ix] = true;
                    }
                }
            }
        }
        let r = agent_radius_m;
        for b in self.blocking_boxes() {
            let (blo, bhi) = b.footprint_bounds_m();
            let (xs, ys) = cell_ranges(&grid, [blo[0] - r, blo[1] - r], [bhi[0] + r, bhi[1] + r]);
            for iy in ys {
                for ix in xs.clone() {
                    if b.footprint_distance_m(grid.cell_center(ix, iy)) <= r {
                        grid.traversable[iy * grid.width + ix] = false;
                    }
                }
            }
        }
        Ok(grid)
    }
}

fn polygon_bounds(points: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in points {
        lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        hi = [hi[0].max(p[0]), hi[1].max(p[1])];
    }
    (lo, hi)
}

/// Index ranges of the cells whose centres may fall in `[lo, hi]`, so that rasterising a shape
/// touches only its neighbourhood rather than the whole grid.
fn cell_ranges(grid: &GroundTruthGrid, lo: [f64; 2], hi: [f64; 2]) -> (Range<usize>, Range<usize>) {
    let index = |v: f64, origin: f64, n: usize| -> usize {
        let i = ((v - origin) / grid.cell_m).floor();
        if i <= 0.0 {
            0
        } else if i >= n as f64 {
            n
        } else {
            i as usize
        }
    };
    let x0 = index(lo[0], grid.origin_m[0], grid.width);
    let x1 = (index(hi[0], grid.origin_m[0], grid.width) + 1).min(grid.width);
    let y0 = index(lo[1], grid.origin_m[1], grid.height);
    let y1 = (index(hi[1], grid.origin_m[1], grid.height) + 1).min(grid.height);
    (x0..x1, y0..y1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{DoorGap, Room, SceneObject, Wall};

    fn two_rooms() -> House {
        let wall = |from_m: [f64; 2], to_m: [f64; 2], doors: Vec<DoorGap>| Wall {
            from_m,
            to_m,
            height_m: 2.5,
            thickness_m: 0.1,
            doors,
        };
        House {
            id: "t".into(),
            rooms: vec![
                Room {
                    id: "a".into(),
                    room_type: "kitchen".into(),
                    floor_polygon_m: vec![[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [0.0, 3.0]],
                },
                Room {
                    id: "b".into(),
                    room_type: "bedroom".into(),
                    floor_polygon_m: vec![[3.0, 0.0], [6.0, 0.0], [6.0, 3.0], [3.0, 3.0]],
                },
            ],
            walls: vec![
                wall([0.0, 0.0], [6.0, 0.0], vec![]),
                wall([6.0, 0.0], [6.0, 3.0], vec![]),
                wall([6.0, 3.0], [0.0, 3.0], vec![]),
                wall([0.0, 3.0], [0.0, 0.0], vec![]),
                wall(
                    [3.0, 0.0],
                    [3.0, 3.0],
                    vec![DoorGap {
                        offset_m: 1.0,
                        width_m: 0.9,
                    }],
                ),
            ],
            objects: vec![
                SceneObject {
                    id: 1,
                    category: "table".into(),
                    center_m: [1.5, 1.5, 0.4],
                    half_extents_m: [0.5, 0.5, 0.4],
                    yaw_rad: 0.3,
                },
                SceneObject {
                    id: 2,
                    category: "wall cabinet".into(),
                    center_m: [4.5, 1.5, 2.0],
                    half_extents_m: [0.5, 0.5, 0.3],
                    yaw_rad: 0.0,
                },
            ],
        }
    }

    #[test]
    fn door_connects_rooms_and_obstacles_block() {
        let house = two_rooms();
        let grid = house.free_space_grid(0.05, 0.18).unwrap();
        let cell = |p| grid.world_to_cell(p).unwrap();
        let (ax, ay) = cell([0.6, 0.6]);
        let (bx, by) = cell([5.0, 2.5]);
        assert!(grid.traversable(ax, ay) && grid.traversable(bx, by));
        let (labels, _) = grid.connected_components();
        assert_eq!(
            labels[ay * grid.width + ax],
            labels[by * grid.width + bx],
            "the door must connect the rooms"
        );
        let (tx, ty) = cell([1.5, 1.5]);
        assert!(!grid.traversable(tx, ty), "the table blocks");
        let (hx, hy) = cell([4.5, 1.5]);
        assert!(grid.traversable(hx, hy), "the high cabinet does not");
        let (wx, wy) = cell([3.0, 0.5]);
        assert!(!grid.traversable(wx, wy), "the wall blocks");
        let (ox, oy) = cell([0.1, 1.5]);
        assert!(
            !grid.traversable(ox, oy),
            "walls are inflated by the radius"
        );
    }

    #[test]
    fn closed_wall_separates_rooms() {
        let mut house = two_rooms();
        house.walls[4].doors.clear();
        let grid = house.free_space_grid(0.05, 0.18).unwrap();
        let (labels, count) = grid.connected_components();
        assert_eq!(count, 2);
        let (ax, ay) = grid.world_to_cell([0.6, 0.6]).unwrap();
        let (bx, by) = grid.world_to_cell([5.0, 2.5]).unwrap();
        assert_ne!(labels[ay * grid.width + ax], labels[by * grid.width + bx]);
    }

    #[test]
    fn bad_cell_size_is_an_error() {
        assert!(two_rooms().free_space_grid(0.0, 0.18).is_err());
        assert!(two_rooms().free_space_grid(f64::NAN, 0.18).is_err());
    }

    #[test]
    fn cell_round_trip() {
        let grid = two_rooms().free_space_grid(0.1, 0.2).unwrap();
        let c = grid.cell_center(7, 9);
        assert_eq!(grid.world_to_cell(c), Some((7, 9)));
        assert_eq!(grid.world_to_cell([-100.0, 0.0]), None);
    }
}
