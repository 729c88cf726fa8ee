//! Property tests of the fast-marching distance field (`mapping::fmm`) on random masks: what
//! the planner relies on, checked for both marches on shapes no hand-written test thought of.
//!
//! - the source has arrival time 0, every reached cell a finite non-negative one;
//! - exactly the cells 4-connected to the source through traversable cells are reached
//!   (both marches reach the same cells), and a distance cap leaves the rest unreached;
//! - the field is 1-Lipschitz along the grid: a reached cell's orthogonal neighbour is at
//!   most one cell step later, and no cell is earlier than its straight-line distance allows;
//! - an extracted path runs from the source to the target through reached cells with
//!   arrival times that never decrease.
// Test helpers, outside `#[test]` functions, fail loudly too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::VecDeque;

use proptest::prelude::*;
use sgnav_core::mapping::{BoolMask, DistanceField, FmmSolver, extract_path};

const CELL_M: f32 = 0.1;

/// A random mask of 4..=20 cells each way with a source cell inside it.
fn mask_and_source() -> impl Strategy<Value = (usize, usize, Vec<bool>, (usize, usize))> {
    (4usize..=20, 4usize..=20, 0.5f64..0.95).prop_flat_map(|(w, h, open)| {
        (
            Just(w),
            Just(h),
            proptest::collection::vec(proptest::bool::weighted(open), w * h),
            (0..w, 0..h),
        )
    })
}

/// Cells 4-connected to `source` through traversable cells; the source itself always counts,
/// as the solver seeds it even when the mask blocks it.
fn reachable(w: usize, h: usize, open: &[bool], source: (usize, usize)) -> Vec<bool> {
    let mut seen = vec![false; w * h];
    let mut queue = VecDeque::from([source]);
    seen[source.1 * w + source.0] = true;
    while let Some((x, y)) = queue.pop_front() {
        let neighbours = [
            (x.wrapping_sub(1), y),
            (x + 1, y),
            (x, y.wrapping_sub(1)),
            (x, y + 1),
        ];
        for (nx, ny) in neighbours {
            if nx < w && ny < h && open[ny * w + nx] && !seen[ny * w + nx] {
                seen[ny * w + nx] = true;
                queue.push_back((nx, ny));
            }
        }
    }
    seen
}

proptest! {
    // Few cases and no regression files, so the suite stays fast and the tree clean.
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn arrival_times_are_a_connected_lipschitz_field((w, h, open, source) in mask_and_source()) {
        let mask = BoolMask::new(w, h, CELL_M, [0.0, 0.0], &open).unwrap();
        let expected = reachable(w, h, &open, source);
        let mut reached_by = Vec::new();
        for solver in FmmSolver::ALL {
            let field = DistanceField::compute_with(solver, &mask, source, None).unwrap();
            prop_assert_eq!(field.distance_m(source.0, source.1), Some(0.0));
            let mut reached = vec![false; w * h];
            for iy in 0..h {
                for ix in 0..w {
                    let t = field.distance_m(ix, iy);
                    reached[iy * w + ix] = t.is_some();
                    prop_assert_eq!(t.is_some(), expected[iy * w + ix], "{:?} at {:?}", solver, (ix, iy));
                    let Some(t) = t else { continue };
                    prop_assert!(t.is_finite() && t >= 0.0, "{t}");
                    // Never earlier than the straight line from the source allows.
                    let dx = ix as f32 - source.0 as f32;
                    let dy = iy as f32 - source.1 as f32;
                    let straight_m = (dx * dx + dy * dy).sqrt() * CELL_M;
                    prop_assert!(t >= straight_m * (1.0 - 1e-4) - 1e-6,
                        "{:?} {:?}: {} m, straight line {} m", solver, (ix, iy), t, straight_m);
                    // One cell step to an orthogonal neighbour costs at most one cell.
                    for (nx, ny) in [(ix + 1, iy), (ix, iy + 1)] {
                        if let Some(tn) = field.distance_m(nx, ny) {
                            prop_assert!((tn - t).abs() <= CELL_M * (1.0 + 1e-4),
                                "{:?}: {:?}={} next to {:?}={}", solver, (ix, iy), t, (nx, ny), tn);
                        }
                    }
                }
            }
            reached_by.push(reached);
        }
        prop_assert_eq!(&reached_by[0], &reached_by[1]);
    }

    #[test]
    fn distance_cap_leaves_farther_cells_unreached(
        (w, h, open, source) in mask_and_source(),
        cap_cells in 0.0f32..10.0,
    ) {
        let mask = BoolMask::new(w, h, CELL_M, [0.0, 0.0], &open).unwrap();
        let full = DistanceField::compute(&mask, source, None).unwrap();
        let cap_m = cap_cells * CELL_M;
        let capped = DistanceField::compute(&mask, source, Some(cap_m)).unwrap();
        prop_assert_eq!(capped.distance_m(source.0, source.1), Some(0.0));
        for iy in 0..h {
            for ix in 0..w {
                if let Some(t) = capped.distance_m(ix, iy) {
                    // Within the cap (up to the last accepted step), and only where the
                    // uncapped field reaches too.
                    prop_assert!(t <= cap_m + CELL_M * 1.5, "{t} beyond cap {cap_m}");
                    prop_assert!(full.distance_m(ix, iy).is_some());
                }
            }
        }
    }

    #[test]
    fn extracted_paths_descend_to_the_source(
        (w, h, open, source) in mask_and_source(),
        target in (0usize..20, 0usize..20),
    ) {
        let mask = BoolMask::new(w, h, CELL_M, [0.0, 0.0], &open).unwrap();
        let field = DistanceField::compute(&mask, source, None).unwrap();
        let target = (target.0 % w, target.1 % h);
        let Some(path) = extract_path(&field, target) else {
            return Ok(());
        };
        prop_assert!(field.distance_m(target.0, target.1).is_some(), "path to an unreached cell");
        prop_assert_eq!(path.first(), Some(&field.cell_center_m(source.0, source.1)));
        prop_assert_eq!(path.last(), Some(&field.cell_center_m(target.0, target.1)));
        let mut last_t = -1.0f32;
        for p in &path {
            let ix = (p[0] / CELL_M).floor() as usize;
            let iy = (p[1] / CELL_M).floor() as usize;
            let t = field.distance_m(ix, iy);
            prop_assert!(t.is_some(), "path leaves the reached cells at {:?}", (ix, iy));
            let t = t.unwrap_or_default();
            prop_assert!(t >= last_t, "arrival time drops along the path: {last_t} then {t}");
            last_t = t;
        }
        for pair in path.windows(2) {
            let step_m = ((pair[1][0] - pair[0][0]).powi(2) + (pair[1][1] - pair[0][1]).powi(2)).sqrt();
            prop_assert!(step_m <= CELL_M * std::f32::consts::SQRT_2 * (1.0 + 1e-4),
                "path jumps {step_m} m");
        }
    }
}
