//! The planner's bucketed march against the reference heap march, on grids chosen to stress
//! the bucket order: random obstacles (seeded), serpentine corridors, regions no path reaches,
//! and the bench's 800x800 grid. Both must reach exactly the same cells and agree on arrival
//! times within the bounds below (largest relative difference 0.2 %, 1 % on single-cell
//! noise; mean 1e-4, 1e-3 on noise; absolute: half a cell), and the paths extracted from either must reach the goal
//! without crossing obstacles, with lengths within [`MAX_PATH_LENGTH_ERROR`] of each other.
//!
//! The marches do not agree to rounding: both re-solve only the four orthogonal neighbours
//! of an accepted cell (see `exact.rs`), so a cell's last solve sees whichever diagonal
//! neighbours were accepted by then, and that depends on the order. The measured worst cases
//! (seeded, so they are stable) are 0.15 % on box obstacles, 0.07 % on the bench grid and
//! 0.9 % on single-cell noise at 25 % density, all within a dozen cells of an obstacle
//! corner near the source; the means are below 2e-5 (3e-4 on noise).

use super::*;
use crate::mapping::bench_support::explored_grid;
use crate::mapping::path::{DEFAULT_WAYPOINT_SPACING_M, extract_path, plan_path};
use crate::mapping::ray2d::walk_cells;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Bound on `|t_bucketed - t_exact| / max(t_exact, one cell)` over every reached cell, for
/// grids whose obstacles are boxes or walls (the occupancy grid's kind: obstacles there are
/// inflated by the agent radius).
const MAX_RELATIVE_ERROR: f32 = 2e-3;
/// Bound on the mean of the relative difference over the reached cells.
const MAX_MEAN_RELATIVE_ERROR: f32 = 1e-4;
/// The same two bounds for single-cell noise obstacles, the worst case for the order
/// dependence.
const MAX_RELATIVE_ERROR_NOISE: f32 = 1e-2;
const MAX_MEAN_RELATIVE_ERROR_NOISE: f32 = 1e-3;
/// Bound on the absolute difference anywhere, in cells, for every grid.
const MAX_ABS_ERROR_CELLS: f32 = 0.5;
/// Bound on the relative difference of the lengths of the planned (string-pulled) paths to
/// the same target; the issue asks for path lengths within 1 % of the exact field's.
const MAX_PATH_LENGTH_ERROR: f32 = 0.01;

const CELL_M: f32 = 0.05;

/// How two fields over the same mask compare.
#[derive(Debug, Default)]
struct Agreement {
    reached: usize,
    /// Cells one field reaches and the other does not.
    reach_mismatch: usize,
    max_relative: f32,
    mean_relative: f32,
    /// Largest absolute difference, in cells.
    max_abs_cells: f32,
}

fn agreement(n: usize, fast: &DistanceField, exact: &DistanceField) -> Agreement {
    let mut a = Agreement::default();
    let mut sum = 0.0f64;
    for iy in 0..n {
        for ix in 0..n {
            match (fast.distance_m(ix, iy), exact.distance_m(ix, iy)) {
                (Some(f), Some(e)) => {
                    let rel = (f - e).abs() / e.max(CELL_M);
                    a.max_relative = a.max_relative.max(rel);
                    a.max_abs_cells = a.max_abs_cells.max((f - e).abs() / CELL_M);
                    sum += f64::from(rel);
                    a.reached += 1;
                }
                (None, None) => {}
                _ => a.reach_mismatch += 1,
            }
        }
    }
    a.mean_relative = (sum / a.reached.max(1) as f64) as f32;
    a
}

fn random_cells(n: usize, density: f64, seed: u64) -> Vec<bool> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n * n).map(|_| !rng.gen_bool(density)).collect()
}

fn random_boxes(n: usize, boxes: usize, seed: u64) -> Vec<bool> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut data = vec![true; n * n];
    for _ in 0..boxes {
        let (x, y) = (rng.gen_range(0..n), rng.gen_range(0..n));
        let (w, h) = (rng.gen_range(1..n / 6), rng.gen_range(1..n / 6));
        for yy in y..(y + h).min(n) {
            for xx in x..(x + w).min(n) {
                data[yy * n + xx] = false;
            }
        }
    }
    data
}

/// Horizontal walls every `pitch` rows, each with one gap at alternating ends: a single
/// corridor snaking up the grid, where the front turns 180 degrees at every gap.
fn serpentine(n: usize, pitch: usize, wall: usize) -> Vec<bool> {
    let mut data = vec![true; n * n];
    for (k, y0) in (pitch..n - wall).step_by(pitch).enumerate() {
        let gap = if k % 2 == 0 { n - 4..n } else { 0..4 };
        for y in y0..y0 + wall {
            for x in (0..n).filter(|x| !gap.contains(x)) {
                data[y * n + x] = false;
            }
        }
    }
    data
}

/// Random boxes plus a closed room whose inside no path reaches, and a diagonal wall one cell
/// thick (corners touching) that the front must not leak through.
fn with_unreachable(n: usize, seed: u64) -> Vec<bool> {
    let mut data = random_boxes(n, 12, seed);
    let (a, b) = (n / 2, n / 2 + n / 5);
    for i in a..=b {
        for (x, y) in [(i, a), (i, b), (a, i), (b, i)] {
            data[y * n + x] = false;
        }
    }
    for i in 0..n / 3 {
        data[(n - 1 - i) * n + i] = false;
    }
    data
}

/// Everything the tests check on one field pair, with the default bound and the paths.
fn check_pair(name: &str, n: usize, data: &[bool], src: (usize, usize)) -> Agreement {
    let bounds = (MAX_RELATIVE_ERROR, MAX_MEAN_RELATIVE_ERROR);
    let a = check_fields(name, n, data, src, bounds);
    let mask = BoolMask::new(n, n, CELL_M, [0.0, 0.0], data).unwrap();
    let fast = DistanceField::compute_with(FmmSolver::Bucketed, &mask, src, None).unwrap();
    let exact = DistanceField::compute_exact(&mask, src, None).unwrap();
    check_paths(name, n, data, &fast, &exact, src);
    a
}

/// Reachability and arrival times of the two marches on one mask.
fn check_fields(
    name: &str,
    n: usize,
    data: &[bool],
    src: (usize, usize),
    (max_relative, max_mean): (f32, f32),
) -> Agreement {
    let mask = BoolMask::new(n, n, CELL_M, [0.0, 0.0], data).unwrap();
    let fast = DistanceField::compute_with(FmmSolver::Bucketed, &mask, src, None).unwrap();
    let exact = DistanceField::compute_exact(&mask, src, None).unwrap();
    let a = agreement(n, &fast, &exact);
    println!("{name}: {a:?}");
    assert_eq!(a.reach_mismatch, 0, "{name}: reachability differs");
    assert!(a.reached > n, "{name}: too little reached to test");
    assert!(
        a.max_relative <= max_relative,
        "{name}: max relative error {} > {max_relative}",
        a.max_relative
    );
    assert!(
        a.mean_relative <= max_mean,
        "{name}: mean relative error {} > {max_mean}",
        a.mean_relative
    );
    assert!(
        a.max_abs_cells <= MAX_ABS_ERROR_CELLS,
        "{name}: max absolute error {} cells > {MAX_ABS_ERROR_CELLS}",
        a.max_abs_cells
    );
    a
}

/// Targets: the farthest reached cell and a dozen random reached ones. For each, both fields'
/// dense and planned paths must run from the source to the target over free cells, and the
/// planned lengths must agree.
fn check_paths(
    name: &str,
    n: usize,
    data: &[bool],
    fast: &DistanceField,
    exact: &DistanceField,
    src: (usize, usize),
) {
    let reached: Vec<((usize, usize), f32)> = (0..n * n)
        .filter_map(|i| exact.distance_m(i % n, i / n).map(|t| ((i % n, i / n), t)))
        .collect();
    let far = reached.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    let mut targets = vec![far];
    targets.extend((0..12).map(|_| reached[rng.gen_range(0..reached.len())].0));
    for target in targets {
        let mut lengths = [0.0f32; 2];
        for (k, field) in [fast, exact].into_iter().enumerate() {
            let dense = extract_path(field, target)
                .unwrap_or_else(|| panic!("{name}: no dense path to {target:?} (field {k})"));
            assert_eq!(
                dense.first(),
                Some(&centre(src)),
                "{name}: starts off source"
            );
            assert_eq!(dense.last(), Some(&centre(target)), "{name}: misses target");
            assert_segments_free(name, &dense, data, n);
            let planned = plan_path(field, target, DEFAULT_WAYPOINT_SPACING_M).unwrap();
            assert_eq!(
                planned.last(),
                Some(&centre(target)),
                "{name}: misses target"
            );
            assert_segments_free(name, &planned, data, n);
            lengths[k] = planned
                .windows(2)
                .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
                .sum();
        }
        let [fast_m, exact_m] = lengths;
        let rel = (fast_m - exact_m).abs() / exact_m.max(CELL_M);
        assert!(
            rel <= MAX_PATH_LENGTH_ERROR,
            "{name}: path to {target:?} {fast_m} m (bucketed) vs {exact_m} m (exact)"
        );
    }
}

fn centre((ix, iy): (usize, usize)) -> [f32; 2] {
    [(ix as f32 + 0.5) * CELL_M, (iy as f32 + 0.5) * CELL_M]
}

/// Every cell each segment passes through (both cells beside a corner) is free.
fn assert_segments_free(name: &str, path: &[[f32; 2]], data: &[bool], n: usize) {
    for w in path.windows(2) {
        let a = [w[0][0] / CELL_M, w[0][1] / CELL_M];
        let b = [w[1][0] / CELL_M, w[1][1] / CELL_M];
        walk_cells(a, b, |x, y| {
            let free = x >= 0
                && y >= 0
                && (x as usize) < n
                && (y as usize) < n
                && data[y as usize * n + x as usize];
            assert!(
                free,
                "{name}: segment {a:?} -> {b:?} crosses blocked ({x},{y})"
            );
            true
        });
    }
}

/// A free cell near `want`, so random grids always have a usable source.
fn free_near(data: &[bool], n: usize, want: (usize, usize)) -> (usize, usize) {
    (0..n * n)
        .map(|i| (i % n, i / n))
        .filter(|&(x, y)| data[y * n + x])
        .min_by_key(|&(x, y)| x.abs_diff(want.0).pow(2) + y.abs_diff(want.1).pow(2))
        .unwrap()
}

#[test]
fn open_grid_agrees() {
    let n = 120;
    let data = vec![true; n * n];
    check_pair("open", n, &data, (37, 81));
}

/// Single-cell noise: arrival times only. Paths are not compared here because the path
/// extractor (`path.rs`) refuses diagonal steps past a blocked cell that the stencils allow,
/// and so stops on plateaus behind isolated cells for both fields alike (5-10 % of cells at
/// these densities); the occupancy grid never has isolated obstacle cells (inflation).
#[test]
fn random_cells_agree() {
    let n = 150;
    for (seed, density) in [(1, 0.05), (2, 0.15), (3, 0.25), (4, 0.35)] {
        let data = random_cells(n, density, seed);
        let src = free_near(&data, n, (n / 2, n / 2));
        let name = format!("cells {density} seed {seed}");
        let bounds = (MAX_RELATIVE_ERROR_NOISE, MAX_MEAN_RELATIVE_ERROR_NOISE);
        check_fields(&name, n, &data, src, bounds);
    }
}

#[test]
fn random_boxes_agree() {
    let n = 200;
    for seed in 10..16 {
        let data = random_boxes(n, 40, seed);
        let src = free_near(&data, n, (n / 3, n / 4));
        check_pair(&format!("boxes seed {seed}"), n, &data, src);
    }
}

#[test]
fn corridors_agree() {
    for (n, pitch, wall) in [(160, 8, 2), (120, 5, 1), (200, 20, 3)] {
        let data = serpentine(n, pitch, wall);
        check_pair(&format!("serpentine {n}/{pitch}/{wall}"), n, &data, (2, 2));
    }
}

#[test]
fn unreachable_cells_agree() {
    let n = 160;
    for seed in [20, 21, 22] {
        let data = with_unreachable(n, seed);
        let src = free_near(&data, n, (n / 5, n / 5));
        let a = check_pair(&format!("unreachable seed {seed}"), n, &data, src);
        let free = data.iter().filter(|&&f| f).count();
        assert!(a.reached < free, "seed {seed}: the closed room was reached");
        let mask = BoolMask::new(n, n, CELL_M, [0.0, 0.0], &data).unwrap();
        let fast = DistanceField::compute(&mask, src, None).unwrap();
        let inside = n / 2 + n / 10;
        assert_eq!(fast.distance_m(inside, inside), None);
    }
}

#[test]
fn distance_cap_agrees() {
    let n = 150;
    let data = random_boxes(n, 30, 5);
    let src = free_near(&data, n, (n / 2, n / 2));
    let mask = BoolMask::new(n, n, CELL_M, [0.0, 0.0], &data).unwrap();
    for cap_m in [0.5, 2.0, 4.0] {
        let fast = DistanceField::compute_with(FmmSolver::Bucketed, &mask, src, Some(cap_m));
        let exact = DistanceField::compute_exact(&mask, src, Some(cap_m)).unwrap();
        let a = agreement(n, &fast.unwrap(), &exact);
        assert_eq!(a.reach_mismatch, 0, "cap {cap_m}: {a:?}");
        assert!(a.max_relative <= MAX_RELATIVE_ERROR, "cap {cap_m}: {a:?}");
    }
}

/// The bench's full grid (800x800, 20x20 m explored): the case the speed target is set on.
#[test]
fn bench_grid_agrees() {
    let grid = explored_grid(20.0, 7).unwrap();
    let src = grid.world_to_cell([0.0, 0.0]).unwrap();
    let mut fast_ws = FmmWorkspace::with_solver(FmmSolver::Bucketed);
    let mut exact_ws = FmmWorkspace::with_solver(FmmSolver::Exact);
    let fast = fast_ws.compute(&grid, src, None).unwrap();
    let exact = exact_ws.compute(&grid, src, None).unwrap();
    let a = agreement(grid.geometry().width_cells, fast, exact);
    println!("bench grid: {a:?}, {:?}", fast_ws.stats());
    assert_eq!(a.reach_mismatch, 0);
    assert!(a.reached > 100_000, "{a:?}");
    assert!(a.max_relative <= MAX_RELATIVE_ERROR, "{a:?}");
    assert!(a.mean_relative <= MAX_MEAN_RELATIVE_ERROR, "{a:?}");
    assert!(a.max_abs_cells <= MAX_ABS_ERROR_CELLS, "{a:?}");
    // Repairs stay a small share of the work, or the bucket queue buys nothing.
    let s = fast_ws.stats();
    assert_eq!(s.accepted, a.reached);
    assert!(s.reopened * 10 < s.accepted, "{s:?}");
}

#[test]
fn solver_names_round_trip() {
    for s in FmmSolver::ALL {
        assert_eq!(FmmSolver::parse(s.as_str()), Some(s));
    }
    assert_eq!(FmmSolver::parse("heap"), None);
    assert_eq!(FmmWorkspace::new().solver(), FmmSolver::Bucketed);
}
