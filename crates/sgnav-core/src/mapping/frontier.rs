//! Frontiers: free cells bordering unknown space, grouped into clusters the explorer can drive
//! to.
//!
//! Only the explored bounding box can hold frontier cells (a frontier is Free, and every Free
//! cell is inside it), so the scan never touches the rest of the grid.

use super::grid::{Cell, CellRect, OccupancyGrid};

#[derive(Debug, Clone, PartialEq)]
pub struct Frontier {
    /// Position in the returned list; stable for the same grid, not across map updates.
    pub id: u32,
    /// Member cells in row-major order.
    pub cells: Vec<(usize, usize)>,
    pub centroid_m: [f32; 2],
    /// Member cell nearest the centroid, preferring traversable ones: a frontier is often a
    /// thin curved line whose centroid lies off the line, or inside the inflation margin.
    pub target_cell: (usize, usize),
    /// Whether `target_cell` is traversable; when no member is, the planner must approach it
    /// from a neighbouring cell or skip it.
    pub target_traversable: bool,
    pub size_cells: usize,
}

const NOT_FRONTIER: u8 = 0;
const FRONTIER: u8 = 1;
const CLAIMED: u8 = 2;

/// Clusters (8-connected) of frontier cells (Free with a 4-adjacent Unknown), dropping clusters
/// smaller than `min_cluster_cells`, ordered by their first cell in row-major order.
pub fn find_frontiers(grid: &OccupancyGrid, min_cluster_cells: usize) -> Vec<Frontier> {
    let Some(bbox) = grid.explored_bbox() else {
        return Vec::new();
    };
    let mut marks = mark_frontier_cells(grid, bbox);
    let w = bbox.width();
    let h = bbox.height();
    let mut out = Vec::new();
    let mut stack = Vec::new();
    let mut members = Vec::new();
    for start in 0..marks.len() {
        if marks.get(start) != Some(&FRONTIER) {
            continue;
        }
        members.clear();
        stack.clear();
        stack.push(start);
        if let Some(m) = marks.get_mut(start) {
            *m = CLAIMED;
        }
        while let Some(i) = stack.pop() {
            members.push(i);
            let (x, y) = (i % w, i / w);
            for dy in [-1i64, 0, 1] {
                for dx in [-1i64, 0, 1] {
                    let nx = x as i64 + dx;
                    let ny = y as i64 + dy;
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if let Some(m) = marks.get_mut(j)
                        && *m == FRONTIER
                    {
                        *m = CLAIMED;
                        stack.push(j);
                    }
                }
            }
        }
        if members.len() < min_cluster_cells.max(1) {
            continue;
        }
        members.sort_unstable();
        let cells: Vec<(usize, usize)> = members
            .iter()
            .map(|&i| (bbox.x0 + i % w, bbox.y0 + i / w))
            .collect();
        out.push(build_frontier(grid, out.len() as u32, cells));
    }
    out
}

/// One byte per bbox cell: whether it is a frontier cell.
fn mark_frontier_cells(grid: &OccupancyGrid, bbox: CellRect) -> Vec<u8> {
    let w = bbox.width();
    let mut marks = vec![NOT_FRONTIER; w * bbox.height()];
    let unknown = |x: usize, y: usize| grid.get(x, y) == Some(Cell::Unknown);
    for iy in bbox.y0..bbox.y1 {
        for ix in bbox.x0..bbox.x1 {
            if grid.get(ix, iy) != Some(Cell::Free) {
                continue;
            }
            // wrapping_sub turns "left of column 0" into an index `get` rejects.
            let borders_unknown = unknown(ix.wrapping_sub(1), iy)
                || unknown(ix + 1, iy)
                || unknown(ix, iy.wrapping_sub(1))
                || unknown(ix, iy + 1);
            if borders_unknown && let Some(m) = marks.get_mut((iy - bbox.y0) * w + (ix - bbox.x0)) {
                *m = FRONTIER;
            }
        }
    }
    marks
}

fn build_frontier(grid: &OccupancyGrid, id: u32, cells: Vec<(usize, usize)>) -> Frontier {
    let size_cells = cells.len();
    let mut sum = [0.0f64; 2];
    for &(ix, iy) in &cells {
        let c = grid.cell_center_m(ix, iy);
        sum[0] += f64::from(c[0]);
        sum[1] += f64::from(c[1]);
    }
    let inv = 1.0 / size_cells.max(1) as f64;
    let centroid_m = [(sum[0] * inv) as f32, (sum[1] * inv) as f32];
    let dist2 = |&(ix, iy): &(usize, usize)| {
        let c = grid.cell_center_m(ix, iy);
        (c[0] - centroid_m[0]).powi(2) + (c[1] - centroid_m[1]).powi(2)
    };
    let nearest = |only_traversable: bool| {
        cells
            .iter()
            .filter(|&&(ix, iy)| !only_traversable || grid.traversable(ix, iy))
            .min_by(|a, b| dist2(a).total_cmp(&dist2(b)))
            .copied()
    };
    let (target_cell, target_traversable) = match nearest(true) {
        Some(c) => (c, true),
        None => (nearest(false).unwrap_or((0, 0)), false),
    };
    Frontier {
        id,
        cells,
        centroid_m,
        target_cell,
        target_traversable,
        size_cells,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::grid::GridSpec;

    fn grid() -> OccupancyGrid {
        OccupancyGrid::new(GridSpec::default(), [0.0, 0.0]).unwrap()
    }

    #[test]
    fn empty_grid_has_no_frontiers() {
        assert!(find_frontiers(&grid(), 1).is_empty());
    }

    #[test]
    fn free_square_is_one_ring_frontier() {
        let mut g = grid();
        for iy in 100..120 {
            for ix in 200..230 {
                g.set(ix, iy, Cell::Free);
            }
        }
        let f = find_frontiers(&g, 1);
        assert_eq!(f.len(), 1);
        let ring = 2 * 30 + 2 * 20 - 4;
        assert_eq!(f[0].size_cells, ring);
        assert_eq!(f[0].cells[0], (200, 100));
        let c = g.cell_center_m(214, 109);
        assert!((f[0].centroid_m[0] - (c[0] + 0.025)).abs() < 1e-3);
        assert!((f[0].centroid_m[1] - (c[1] + 0.025)).abs() < 1e-3);
        // No obstacles anywhere, so the nearest ring cell is a traversable target.
        assert!(f[0].target_traversable);
        assert!(f[0].cells.contains(&f[0].target_cell));
        // With an obstacle ring around it, no member is traversable: fall back to the nearest.
        for ix in 199..231 {
            g.set(ix, 99, Cell::Obstacle);
        }
        for iy in 99..121 {
            g.set(199, iy, Cell::Obstacle);
        }
        let f = find_frontiers(&g, 1);
        assert!(f.iter().all(|fr| fr.cells.contains(&fr.target_cell)));
    }

    #[test]
    fn separate_clusters_are_ordered_and_filtered() {
        let mut g = grid();
        // Room with walls, two doorways opening to unknown space: one wide, one tiny.
        for iy in 100..140 {
            for ix in 100..140 {
                let wall = iy == 100 || iy == 139 || ix == 100 || ix == 139;
                g.set(ix, iy, if wall { Cell::Obstacle } else { Cell::Free });
            }
        }
        for ix in 110..130 {
            g.set(ix, 139, Cell::Free); // wide opening on the north wall
        }
        g.set(100, 120, Cell::Free); // one-cell hole in the west wall
        let all = find_frontiers(&g, 1);
        assert_eq!(all.len(), 2);
        assert!(
            all[0].cells[0].1 * 800 + all[0].cells[0].0
                < all[1].cells[0].1 * 800 + all[1].cells[0].0
        );
        assert_eq!(all[0].cells, vec![(100, 120)]);
        // The hole is flanked by wall cells, so it cannot host the robot's centre.
        assert!(!all[0].target_traversable);
        assert_eq!(all[0].target_cell, (100, 120));
        assert_eq!(all[1].size_cells, 20);
        assert_eq!((all[0].id, all[1].id), (0, 1));
        let big = find_frontiers(&g, 5);
        assert_eq!(big.len(), 1);
        assert_eq!(big[0].id, 0);
        assert_eq!(big[0].size_cells, 20);
        assert!(big[0].cells.iter().all(|&(_, iy)| iy == 139));
    }

    #[test]
    fn traversable_target_is_preferred() {
        let mut g = grid();
        // A wide free area whose east edge faces unknown space, far from any obstacle.
        for iy in 300..340 {
            for ix in 300..320 {
                g.set(ix, iy, Cell::Free);
            }
        }
        // Only the east edge is open; others are walled off with explored obstacles.
        for iy in 299..341 {
            g.set(299, iy, Cell::Obstacle);
        }
        for ix in 299..321 {
            g.set(ix, 299, Cell::Obstacle);
            g.set(ix, 340, Cell::Obstacle);
        }
        let f = find_frontiers(&g, 1);
        assert_eq!(f.len(), 1);
        assert!(f[0].cells.iter().all(|&(ix, _)| ix == 319));
        let (tx, ty) = f[0].target_cell;
        assert!(f[0].target_traversable && g.traversable(tx, ty));
        assert!((ty as i64 - 319).abs() <= 1);
    }
}
