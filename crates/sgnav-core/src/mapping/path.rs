//! Paths from a distance field: steepest descent from the target back to the source, then
//! string-pulling and resampling into waypoints the controller can follow.

use super::fmm::DistanceField;
use super::ray2d::walk_cells;

/// Waypoint spacing matched to one forward step of the robot.
pub const DEFAULT_WAYPOINT_SPACING_M: f32 = 0.25;

/// 8-neighbour offsets with their lengths in cells.
const NEIGHBOURS: [(i64, i64, f32); 8] = [
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 1, std::f32::consts::SQRT_2),
    (1, -1, std::f32::consts::SQRT_2),
    (-1, 1, std::f32::consts::SQRT_2),
    (-1, -1, std::f32::consts::SQRT_2),
];

/// Dense path of cell centres from the field's source to `target_cell`, `None` if the target is
/// unreachable or the descent gets stuck. The walk follows the interpolated gradient of the
/// field from a continuous position, so it is not limited to 8 headings (a pure steepest-
/// neighbour walk zigzags several cells off a straight line); where that step is not
/// acceptable it falls back to the steepest neighbour. Every step must strictly decrease the
/// distance, so the walk cannot loop.
pub fn extract_path(field: &DistanceField, target_cell: (usize, usize)) -> Option<Vec<[f32; 2]>> {
    let mut current = target_cell;
    let mut t_current = field.distance_m(current.0, current.1)?;
    let region = field.region();
    let max_steps = region.width() * region.height();
    let source = field.source_cell();
    let mut cells = vec![current];
    let mut q = cell_centre_f(current);
    for _ in 0..max_steps {
        if current == source {
            cells.reverse();
            return Some(
                cells
                    .iter()
                    .map(|&(ix, iy)| field.cell_center_m(ix, iy))
                    .collect(),
            );
        }
        let (next, t_next) = match gradient_step(field, current, t_current, &mut q) {
            Some(step) => step,
            None => {
                let step = steepest_neighbour(field, current, t_current)?;
                q = cell_centre_f(step.0);
                step
            }
        };
        current = next;
        t_current = t_next;
        cells.push(current);
    }
    None
}

fn cell_centre_f((x, y): (usize, usize)) -> [f32; 2] {
    [x as f32 + 0.5, y as f32 + 0.5]
}

/// Downhill unit direction of the field at a cell, from central differences where both
/// neighbours are reached and one-sided ones next to walls.
fn descent_direction(
    field: &DistanceField,
    (x, y): (usize, usize),
    t_here: f32,
) -> Option<[f32; 2]> {
    let t = |dx: i64, dy: i64| -> Option<f32> {
        let nx = usize::try_from(x as i64 + dx).ok()?;
        let ny = usize::try_from(y as i64 + dy).ok()?;
        field.distance_m(nx, ny)
    };
    let diff = |plus: Option<f32>, minus: Option<f32>| match (plus, minus) {
        (Some(p), Some(m)) => 0.5 * (p - m),
        (Some(p), None) => p - t_here,
        (None, Some(m)) => t_here - m,
        (None, None) => 0.0,
    };
    let gx = diff(t(1, 0), t(-1, 0));
    let gy = diff(t(0, 1), t(0, -1));
    let norm = (gx * gx + gy * gy).sqrt();
    (norm > 1e-9 && norm.is_finite()).then(|| [-gx / norm, -gy / norm])
}

/// Advances the continuous position `q` downhill until it enters another cell, and accepts
/// that cell if it is a legal, strictly lower neighbour.
fn gradient_step(
    field: &DistanceField,
    current: (usize, usize),
    t_here: f32,
    q: &mut [f32; 2],
) -> Option<((usize, usize), f32)> {
    let dir = descent_direction(field, current, t_here)?;
    let mut p = *q;
    // Half-cell steps leave any cell within three steps and cannot jump past a neighbour.
    for _ in 0..3 {
        p = [p[0] + 0.5 * dir[0], p[1] + 0.5 * dir[1]];
        let cx = p[0].floor() as i64;
        let cy = p[1].floor() as i64;
        let dx = cx - current.0 as i64;
        let dy = cy - current.1 as i64;
        if (dx, dy) == (0, 0) {
            continue;
        }
        if dx.abs() > 1 || dy.abs() > 1 {
            return None;
        }
        let reached = |ox: i64, oy: i64| match (
            usize::try_from(current.0 as i64 + ox),
            usize::try_from(current.1 as i64 + oy),
        ) {
            (Ok(nx), Ok(ny)) => field.distance_m(nx, ny).map(|t| ((nx, ny), t)),
            _ => None,
        };
        if dx != 0 && dy != 0 && (reached(dx, 0).is_none() || reached(0, dy).is_none()) {
            return None;
        }
        let (cell, t) = reached(dx, dy)?;
        if t >= t_here {
            return None;
        }
        *q = p;
        return Some((cell, t));
    }
    None
}

fn steepest_neighbour(
    field: &DistanceField,
    (x, y): (usize, usize),
    t_here: f32,
) -> Option<((usize, usize), f32)> {
    let at = |dx: i64, dy: i64| -> Option<((usize, usize), f32)> {
        let nx = usize::try_from(x as i64 + dx).ok()?;
        let ny = usize::try_from(y as i64 + dy).ok()?;
        field.distance_m(nx, ny).map(|t| ((nx, ny), t))
    };
    let mut best: Option<((usize, usize), f32, f32)> = None;
    for (dx, dy, len) in NEIGHBOURS {
        let Some((cell, t)) = at(dx, dy) else {
            continue;
        };
        // A diagonal step past a blocked cell would graze its corner; going around costs
        // little and keeps the dense path inside the cells that line-of-sight checks accept.
        if dx != 0 && dy != 0 && (at(dx, 0).is_none() || at(0, dy).is_none()) {
            continue;
        }
        if t >= t_here {
            continue;
        }
        let slope = (t_here - t) / len;
        if best.is_none_or(|(_, _, s)| slope > s) {
            best = Some((cell, t, slope));
        }
    }
    best.map(|(cell, t, _)| (cell, t))
}

/// Whether the straight segment between two world points stays on reached cells of the field.
pub fn segment_is_clear(field: &DistanceField, a_m: [f32; 2], b_m: [f32; 2]) -> bool {
    let g = field.geometry();
    walk_cells(
        g.world_to_cell_f(a_m),
        g.world_to_cell_f(b_m),
        |x, y| match (usize::try_from(x), usize::try_from(y)) {
            (Ok(ix), Ok(iy)) => field.distance_m(ix, iy).is_some(),
            _ => false,
        },
    )
}

/// Drops intermediate points wherever a straight segment over reached cells can replace them,
/// removing the staircase of the 8-neighbour descent.
pub fn simplify_path(field: &DistanceField, path: &[[f32; 2]]) -> Vec<[f32; 2]> {
    let (Some(&first), Some(&last)) = (path.first(), path.last()) else {
        return Vec::new();
    };
    let mut out = vec![first];
    let mut anchor = 0;
    while anchor + 1 < path.len() {
        let mut reach = anchor + 1;
        for (j, &p) in path.iter().enumerate().skip(anchor + 2) {
            let Some(&a) = path.get(anchor) else {
                break;
            };
            if !segment_is_clear(field, a, p) {
                break;
            }
            reach = j;
        }
        if let Some(&p) = path.get(reach) {
            out.push(p);
        }
        anchor = reach;
    }
    if out.last() != Some(&last) {
        out.push(last);
    }
    out
}

/// Splits every segment into equal parts no longer than `spacing_m`. Vertices are kept: they
/// are where string-pulling bent the path around an obstacle, and a resampled path that cut
/// them would clip that obstacle. Invalid spacing returns the path unchanged.
pub fn resample_path(path: &[[f32; 2]], spacing_m: f32) -> Vec<[f32; 2]> {
    let Some(&first) = path.first() else {
        return Vec::new();
    };
    if !(spacing_m.is_finite() && spacing_m > 0.0) {
        return path.to_vec();
    }
    let mut out = vec![first];
    for w in path.windows(2) {
        let &[a, b] = w else {
            continue;
        };
        let seg = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        if !seg.is_finite() || seg <= 0.0 {
            continue;
        }
        // Bounded by the segment length, which for world paths is a few hundred steps.
        let parts = (seg / spacing_m).ceil().clamp(1.0, 1e6) as usize;
        for i in 1..=parts {
            let f = i as f32 / parts as f32;
            out.push([a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f]);
        }
        // Land exactly on the vertex, not on a rounded copy of it.
        if let Some(last) = out.last_mut() {
            *last = b;
        }
    }
    out
}

/// Ready-to-follow waypoints from the source to `target_cell`: descent, string-pulling, then
/// resampling at `spacing_m`.
pub fn plan_path(
    field: &DistanceField,
    target_cell: (usize, usize),
    spacing_m: f32,
) -> Option<Vec<[f32; 2]>> {
    let dense = extract_path(field, target_cell)?;
    Some(resample_path(&simplify_path(field, &dense), spacing_m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::fmm::BoolMask;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const CELL_M: f32 = 0.05;

    fn dist_to_line(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        ((p[0] - a[0]) * dy - (p[1] - a[1]) * dx).abs() / (dx * dx + dy * dy).sqrt()
    }

    fn center(ix: usize, iy: usize) -> [f32; 2] {
        [(ix as f32 + 0.5) * CELL_M, (iy as f32 + 0.5) * CELL_M]
    }

    fn assert_path_stays_free(path: &[[f32; 2]], data: &[bool], n: usize) {
        for w in path.windows(2) {
            let a = [w[0][0] / CELL_M, w[0][1] / CELL_M];
            let b = [w[1][0] / CELL_M, w[1][1] / CELL_M];
            walk_cells(a, b, |x, y| {
                assert!(
                    data[y as usize * n + x as usize],
                    "segment crosses blocked ({x},{y})"
                );
                true
            });
        }
    }

    #[test]
    fn open_space_path_is_straight() {
        let n = 100;
        let data = vec![true; n * n];
        let mask = BoolMask::new(n, n, CELL_M, [0.0, 0.0], &data).unwrap();
        let field = DistanceField::compute(&mask, (10, 10), None).unwrap();
        let (a, b) = (center(10, 10), center(85, 50));
        let dense = extract_path(&field, (85, 50)).unwrap();
        assert_eq!(dense.first(), Some(&a));
        assert_eq!(dense.last(), Some(&b));
        let dense_dev = dense
            .iter()
            .map(|&p| dist_to_line(p, a, b))
            .fold(0.0, f32::max);
        assert!(dense_dev < 1.5 * CELL_M);
        let path = plan_path(&field, (85, 50), DEFAULT_WAYPOINT_SPACING_M).unwrap();
        assert!(path.iter().all(|&p| dist_to_line(p, a, b) < 0.5 * CELL_M));
        for w in path.windows(2) {
            let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
            assert!(d <= 0.25 + 1e-4 && d > 0.2, "{d}");
        }
    }

    #[test]
    fn path_goes_through_the_gap() {
        let n = 120;
        let mut data = vec![true; n * n];
        for y in 0..n {
            if !(80..86).contains(&y) {
                data[y * n + 60] = false;
                data[y * n + 61] = false;
            }
        }
        let mask = BoolMask::new(n, n, CELL_M, [0.0, 0.0], &data).unwrap();
        let field = DistanceField::compute(&mask, (20, 30), None).unwrap();
        let dense = extract_path(&field, (100, 30)).unwrap();
        let crossing: Vec<_> = dense
            .iter()
            .filter(|p| (p[0] / CELL_M) as usize == 60)
            .collect();
        assert!(!crossing.is_empty());
        assert!(
            crossing
                .iter()
                .all(|p| (80..86).contains(&((p[1] / CELL_M) as usize)))
        );
        let path = plan_path(&field, (100, 30), DEFAULT_WAYPOINT_SPACING_M).unwrap();
        assert_path_stays_free(&path, &data, n);
        assert_eq!(path.last(), Some(&center(100, 30)));
    }

    #[test]
    fn random_clutter_paths_never_enter_blocked_cells() {
        let n = 90;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut data = vec![true; n * n];
        for _ in 0..40 {
            let (x, y) = (rng.gen_range(0..n - 6), rng.gen_range(0..n - 6));
            let (w, h) = (rng.gen_range(1..6), rng.gen_range(1..6));
            for yy in y..y + h {
                for xx in x..x + w {
                    data[yy * n + xx] = false;
                }
            }
        }
        data[0] = true;
        let mask = BoolMask::new(n, n, CELL_M, [0.0, 0.0], &data).unwrap();
        let field = DistanceField::compute(&mask, (0, 0), None).unwrap();
        let mut planned = 0;
        for _ in 0..30 {
            let t = (rng.gen_range(0..n), rng.gen_range(0..n));
            match plan_path(&field, t, DEFAULT_WAYPOINT_SPACING_M) {
                Some(path) => {
                    planned += 1;
                    assert_path_stays_free(&path, &data, n);
                    let dense = extract_path(&field, t).unwrap();
                    assert!(
                        dense
                            .iter()
                            .all(|p| data[(p[1] / CELL_M) as usize * n + (p[0] / CELL_M) as usize])
                    );
                }
                None => assert!(field.distance_m(t.0, t.1).is_none()),
            }
        }
        assert!(planned > 10);
    }

    #[test]
    fn resample_keeps_ends_and_spacing() {
        let path = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.6]];
        let r = resample_path(&path, 0.25);
        assert_eq!(r.first(), Some(&[0.0, 0.0]));
        assert_eq!(r.last(), Some(&[1.0, 0.6]));
        assert_eq!(r.len(), 8);
        assert!(resample_path(&[], 0.25).is_empty());
        assert_eq!(resample_path(&path, f32::NAN), path.to_vec());
        assert_eq!(resample_path(&[[1.0, 2.0]], 0.25), vec![[1.0, 2.0]]);
    }
}
