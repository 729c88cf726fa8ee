//! The simulator's own ground-truth planner: geodesic distances on the free-space grid by
//! multi-source Dijkstra over a 32-neighbourhood.
//!
//! It is deliberately independent of the service's fast-marching planner, so that the
//! numbers the simulator scores the service with (optimal path length, success, SoftSPL
//! progress) never share a bug with what is scored.
//!
//! Moves go from a cell centre to the centre of any cell `(dx, dy)` with `max(|dx|, |dy|) ≤ 3`
//! and `gcd(|dx|, |dy|) = 1` (32 directions, at most 18.4° apart) and cost their Euclidean
//! length. A move is allowed only when every cell its segment passes through is traversable.
//! In open space the shortest move sequence is therefore at most `1 / cos(9.2°) − 1 ≈ 1.3 %`
//! longer than the straight line, and never shorter: every distance it reports is the
//! length of a path the agent's centre can really follow.

use super::grid::GroundTruthGrid;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// No predecessor: a source cell, or a cell not reached.
pub const NO_CELL: u32 = u32::MAX;

/// A move and the cells (relative to its start) its segment passes through, end included.
struct Move {
    dx: i32,
    dy: i32,
    length_cells: f32,
    cells: Vec<(i32, i32)>,
}

fn gcd(a: i32, b: i32) -> i32 {
    if b == 0 { a } else { gcd(b, a % b) }
}

fn moves() -> Vec<Move> {
    let mut out = Vec::new();
    for dy in -3i32..=3 {
        for dx in -3i32..=3 {
            if (dx, dy) == (0, 0) || gcd(dx.abs(), dy.abs()) != 1 {
                continue;
            }
            // Sample the segment densely; a cell counts once its interior is entered. The
            // start cell is left out, the end cell kept.
            let samples = 48;
            let mut cells: Vec<(i32, i32)> = Vec::new();
            for k in 1..=samples {
                let t = k as f32 / samples as f32;
                let (x, y) = (0.5 + t * dx as f32, 0.5 + t * dy as f32);
                let c = (x.floor() as i32, y.floor() as i32);
                if c != (0, 0) && !cells.contains(&c) {
                    cells.push(c);
                }
            }
            out.push(Move {
                dx,
                dy,
                length_cells: ((dx * dx + dy * dy) as f32).sqrt(),
                cells,
            });
        }
    }
    out
}

/// Distances to the nearest source, and for each reached cell the next cell of a shortest
/// path toward it.
#[derive(Debug, Clone)]
pub struct GeodesicField {
    width: usize,
    height: usize,
    dist_m: Vec<f32>,
    next: Vec<u32>,
}

impl GeodesicField {
    /// Solves from `seeds` (row-major cell index, initial cost in metres) over the grid's
    /// traversable cells, up to `max_m` (cells farther stay unreached). Seeds need not be
    /// traversable themselves, but paths only leave them through traversable cells.
    pub fn solve(grid: &GroundTruthGrid, seeds: &[(usize, f64)], max_m: f64) -> Self {
        Self::solve_weighted(grid, seeds, max_m, None)
    }

    /// Like [`GeodesicField::solve`], with each move's length multiplied by the largest
    /// `weight` (≥ 1, row-major per cell) of the cells it passes through, so that paths
    /// avoid costly cells where a detour is cheaper. Distances are then weighted lengths.
    pub fn solve_weighted(
        grid: &GroundTruthGrid,
        seeds: &[(usize, f64)],
        max_m: f64,
        weight: Option<&[f32]>,
    ) -> Self {
        let (w, h) = (grid.width, grid.height);
        let n = w * h;
        let mut dist_m = vec![f32::INFINITY; n];
        let mut next = vec![NO_CELL; n];
        let mut heap: BinaryHeap<Reverse<(u32, u32)>> = BinaryHeap::new();
        for &(i, cost) in seeds {
            let c = cost as f32;
            if let Some(d) = dist_m.get_mut(i)
                && c.is_finite()
                && c >= 0.0
                && c < *d
            {
                *d = c;
                heap.push(Reverse((c.to_bits(), i as u32)));
            }
        }
        let cell_m = grid.cell_m as f32;
        let max_m = max_m as f32;
        let moves = moves();
        let traversable = grid.mask();
        while let Some(Reverse((bits, i))) = heap.pop() {
            let i = i as usize;
            let d = f32::from_bits(bits);
            if d > dist_m[i] {
                continue;
            }
            let (x, y) = ((i % w) as i32, (i / w) as i32);
            'moves: for m in &moves {
                let (tx, ty) = (x + m.dx, y + m.dy);
                if tx < 0 || ty < 0 || tx >= w as i32 || ty >= h as i32 {
                    continue;
                }
                let j = ty as usize * w + tx as usize;
                let base = d + m.length_cells * cell_m;
                if base >= dist_m[j] || base > max_m {
                    continue;
                }
                let mut factor = 1.0f32;
                for &(cx, cy) in &m.cells {
                    let (px, py) = (x + cx, y + cy);
                    if px < 0 || py < 0 || px >= w as i32 || py >= h as i32 {
                        continue 'moves;
                    }
                    let k = py as usize * w + px as usize;
                    if !traversable[k] {
                        continue 'moves;
                    }
                    if let Some(cost) = weight.and_then(|c| c.get(k)) {
                        factor = factor.max(*cost);
                    }
                }
                let nd = d + m.length_cells * cell_m * factor;
                if nd >= dist_m[j] || nd > max_m {
                    continue;
                }
                dist_m[j] = nd;
                next[j] = i as u32;
                heap.push(Reverse((nd.to_bits(), j as u32)));
            }
        }
        Self {
            width: w,
            height: h,
            dist_m,
            next,
        }
    }

    /// Distance in metres from cell `(ix, iy)` to the nearest source; `None` if unreached.
    pub fn distance_m(&self, ix: usize, iy: usize) -> Option<f64> {
        if ix >= self.width || iy >= self.height {
            return None;
        }
        let d = self.dist_m[iy * self.width + ix];
        d.is_finite().then_some(f64::from(d))
    }

    /// The next cell on a shortest path from `(ix, iy)` toward the sources.
    pub fn next_cell(&self, ix: usize, iy: usize) -> Option<(usize, usize)> {
        if ix >= self.width || iy >= self.height {
            return None;
        }
        let j = self.next[iy * self.width + ix];
        (j != NO_CELL).then(|| (j as usize % self.width, j as usize / self.width))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{House, Room, SceneObject, Wall};

    fn room(w: f64, h: f64, objects: Vec<SceneObject>, walls: Vec<Wall>) -> GroundTruthGrid {
        House {
            id: "g".into(),
            rooms: vec![Room {
                id: "r".into(),
                room_type: "bedroom".into(),
                floor_polygon_m: vec![[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]],
            }],
            walls,
            objects,
        }
        .free_space_grid(0.05, 0.0)
        .unwrap()
    }

    #[test]
    fn open_space_distance_is_within_the_stated_bound() {
        let grid = room(6.0, 6.0, vec![], vec![]);
        let (sx, sy) = grid.world_to_cell([0.5, 0.5]).unwrap();
        let f = GeodesicField::solve(&grid, &[(sy * grid.width + sx, 0.0)], f64::INFINITY);
        let src = grid.cell_center(sx, sy);
        let mut worst: f64 = 0.0;
        for (ix, iy) in [(100, 100), (100, 30), (40, 110), (90, 57), (11, 60)] {
            let c = grid.cell_center(ix, iy);
            let straight = (c[0] - src[0]).hypot(c[1] - src[1]);
            let d = f.distance_m(ix, iy).unwrap();
            assert!(d >= straight - 1e-4, "({ix},{iy}): {d} < {straight}");
            worst = worst.max(d / straight - 1.0);
        }
        assert!(worst <= 0.014, "worst relative excess {worst}");
        // Axis and diagonal directions are exact.
        let d = f.distance_m(sx + 40, sy).unwrap();
        assert!((d - 2.0).abs() < 1e-4);
        let d = f.distance_m(sx + 40, sy + 40).unwrap();
        assert!((d - 2.0 * 2f64.sqrt()).abs() < 1e-3);
    }

    #[test]
    fn paths_go_around_walls_and_follow_next_cells() {
        // A wall across the room at x = 3 with a gap only at the top.
        let wall = Wall {
            from_m: [3.0, -0.1],
            to_m: [3.0, 5.0],
            height_m: 2.5,
            thickness_m: 0.1,
            doors: vec![],
        };
        let grid = room(6.0, 6.0, vec![], vec![wall]);
        let (sx, sy) = grid.world_to_cell([5.0, 1.0]).unwrap();
        let f = GeodesicField::solve(&grid, &[(sy * grid.width + sx, 0.0)], f64::INFINITY);
        let (ax, ay) = grid.world_to_cell([1.0, 1.0]).unwrap();
        let d = f.distance_m(ax, ay).unwrap();
        // Up to the gap above y = 5 and back down: about 2 * hypot(2, 4) = 8.9 m, where the
        // straight line through the wall is 4 m.
        assert!(d > 8.8 && d < 9.2, "distance {d}");
        // Following next cells reaches the source with non-increasing distance.
        let mut cell = (ax, ay);
        let mut hops = 0;
        while let Some(n) = f.next_cell(cell.0, cell.1) {
            assert!(f.distance_m(n.0, n.1).unwrap() < f.distance_m(cell.0, cell.1).unwrap());
            cell = n;
            hops += 1;
            assert!(hops < 10_000);
        }
        assert_eq!(cell, (sx, sy));
    }

    #[test]
    fn distance_cap_and_seed_costs() {
        let grid = room(4.0, 4.0, vec![], vec![]);
        let (ax, ay) = grid.world_to_cell([0.5, 2.0]).unwrap();
        let (bx, by) = grid.world_to_cell([3.5, 2.0]).unwrap();
        let seeds = [(ay * grid.width + ax, 0.0), (by * grid.width + bx, 1.0)];
        let f = GeodesicField::solve(&grid, &seeds, 1.2);
        // Nearer to b but b starts 1 m behind: a wins up to its 1.2 m cap.
        let (cx, cy) = grid.world_to_cell([1.6, 2.0]).unwrap();
        assert!((f.distance_m(cx, cy).unwrap() - 1.1).abs() < 1e-3);
        assert!(f.distance_m(bx, by).is_some());
        let (fx, fy) = grid.world_to_cell([2.4, 2.0]).unwrap();
        assert_eq!(f.distance_m(fx, fy), None, "beyond both caps");
    }
}
