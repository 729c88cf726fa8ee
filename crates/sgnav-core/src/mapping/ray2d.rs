//! Exact 2D grid traversal (Amanatides–Woo), shared by ray clearing and line-of-sight checks.
//!
//! Every cell the segment passes through is visited, and both cells beside a corner it passes
//! through, so a line-of-sight check built on it can never step diagonally through a wall
//! corner the way Bresenham can.

const MAX_COORD_CELLS: f32 = 1.0e9;

/// Segment-parameter tolerance for treating a crossing as passing through a corner.
const CORNER_EPS: f32 = 1e-5;

/// Visits the cells crossed by the segment `start -> end`, both in continuous cell coordinates
/// (cell `(i, j)` spans `[i, i + 1) x [j, j + 1)`), in order from `start`. Coordinates may be
/// negative or beyond the grid; the visitor decides what that means. It returns `false` to stop.
/// Returns `true` if the walk reached `end`, `false` if the visitor stopped it or the input was
/// not finite (or absurdly far), so line-of-sight checks fail closed.
pub(crate) fn walk_cells(
    start: [f32; 2],
    end: [f32; 2],
    mut visit: impl FnMut(i64, i64) -> bool,
) -> bool {
    // Beyond this, cell indices lose meaning in f32 and step arithmetic could overflow.
    if !(start
        .iter()
        .chain(end.iter())
        .all(|v| v.abs() < MAX_COORD_CELLS))
    {
        return false;
    }
    let mut ix = start[0].floor() as i64;
    let mut iy = start[1].floor() as i64;
    let ex = end[0].floor() as i64;
    let ey = end[1].floor() as i64;
    let dx = end[0] - start[0];
    let dy = end[1] - start[1];
    let (step_x, mut t_max_x, t_delta_x) = axis_setup(start[0], dx, ix);
    let (step_y, mut t_max_y, t_delta_y) = axis_setup(start[1], dy, iy);
    // Cells still to cross per axis: an exact bound, so rounding can never make the loop
    // run away.
    let mut left_x = (ex - ix).unsigned_abs();
    let mut left_y = (ey - iy).unsigned_abs();
    if !visit(ix, iy) {
        return false;
    }
    while left_x > 0 || left_y > 0 {
        let gap = t_max_x - t_max_y;
        if left_x > 0 && left_y > 0 && gap.abs() <= CORNER_EPS {
            // Through (or within rounding of) a cell corner: visit both cells beside the
            // corner, so that a check built on this never slips between two blocked cells.
            if !visit(ix + step_x, iy) || !visit(ix, iy + step_y) {
                return false;
            }
            ix += step_x;
            iy += step_y;
            t_max_x += t_delta_x;
            t_max_y += t_delta_y;
            left_x -= 1;
            left_y -= 1;
        } else if left_y == 0 || (left_x > 0 && gap < 0.0) {
            ix += step_x;
            t_max_x += t_delta_x;
            left_x -= 1;
        } else {
            iy += step_y;
            t_max_y += t_delta_y;
            left_y -= 1;
        }
        if !visit(ix, iy) {
            return false;
        }
    }
    true
}

/// Per-axis step direction, parameter of the first boundary crossing, and parameter per cell.
fn axis_setup(p: f32, d: f32, cell: i64) -> (i64, f32, f32) {
    if d > 0.0 {
        (1, ((cell + 1) as f32 - p) / d, 1.0 / d)
    } else if d < 0.0 {
        (-1, (p - cell as f32) / -d, -1.0 / d)
    } else {
        (0, f32::INFINITY, f32::INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(a: [f32; 2], b: [f32; 2]) -> Vec<(i64, i64)> {
        let mut v = Vec::new();
        walk_cells(a, b, |x, y| {
            v.push((x, y));
            true
        });
        v
    }

    #[test]
    fn horizontal_and_diagonal() {
        assert_eq!(
            cells([0.5, 0.5], [3.5, 0.5]),
            vec![(0, 0), (1, 0), (2, 0), (3, 0)]
        );
        let d = cells([0.5, 0.2], [2.5, 2.9]);
        assert_eq!(d.first(), Some(&(0, 0)));
        assert_eq!(d.last(), Some(&(2, 2)));
        // 4-connected: each step changes exactly one coordinate by one.
        for w in d.windows(2) {
            let man = (w[0].0 - w[1].0).abs() + (w[0].1 - w[1].1).abs();
            assert_eq!(man, 1);
        }
    }

    #[test]
    fn corners_visit_both_side_cells() {
        let d = cells([0.5, 0.5], [2.5, 2.5]);
        assert_eq!(
            d,
            vec![(0, 0), (1, 0), (0, 1), (1, 1), (2, 1), (1, 2), (2, 2)]
        );
    }

    #[test]
    fn negative_direction_and_stop() {
        assert_eq!(cells([2.5, 1.5], [0.2, 1.5]), vec![(2, 1), (1, 1), (0, 1)]);
        let mut n = 0;
        assert!(!walk_cells([0.5, 0.5], [10.5, 0.5], |_, _| {
            n += 1;
            n < 3
        }));
        assert_eq!(n, 3);
        assert!(!walk_cells([f32::NAN, 0.0], [1.0, 1.0], |_, _| true));
        assert!(!walk_cells([1e30, 0.0], [-1e30, 1.0], |_, _| true));
    }
}
