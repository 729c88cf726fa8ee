//! `sgnav bench`, section "plan on the full grid": the planner's bucketed fast marching
//! against its anchor, the exact heap-ordered march it is tested against, on the same
//! 800x800 grid in the same run, so the speed-up and what it costs in accuracy are read off
//! one table on any machine (issue 15 sets the target: ≤ 2.5 ms median for the whole plan).
//!
//! The solvers are interleaved iteration by iteration, alternating which goes first, so a
//! neighbour's load hits both alike. Accuracy is reported on the timed grid (arrival times,
//! chosen frontier, path) and over many sources with the navigator's own mask, which is what
//! decides whether switching solvers changes the robot's paths.

use crate::bench::{Summary, summarize};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sgnav_core::mapping::{
    self, DistanceField, FmmSolver, FmmWorkspace, Frontier, OccupancyGrid, TraversableMask,
    bench_support,
};
use sgnav_core::navigation::planning::PlanningMask;
use std::time::Instant;

/// The target for the whole plan (frontiers, fast marching, path) on the full grid.
const PLAN_TARGET_MS: f64 = 2.5;
/// Smallest frontier cluster, as the navigator's default.
const MIN_FRONTIER_CELLS: usize = 8;
/// Agent radius of the default embodiment, for the navigator's mask.
const AGENT_RADIUS_M: f32 = 0.18;
/// Sources for the path comparison.
const PATH_SOURCES: usize = 24;

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The frontier cell nearest by path, as the fbe policy picks it.
fn nearest_frontier(
    frontiers: &[Frontier],
    field: &DistanceField,
) -> Option<(f32, (usize, usize))> {
    frontiers
        .iter()
        .flat_map(|f| f.cells.iter())
        .filter_map(|&(x, y)| field.distance_m(x, y).map(|d| (d, (x, y))))
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

/// One plan as the navigator's explore step does it; returns the path.
fn plan<M: TraversableMask>(
    ws: &mut FmmWorkspace,
    grid: &OccupancyGrid,
    mask: &M,
    source: (usize, usize),
) -> anyhow::Result<Option<Vec<[f32; 2]>>> {
    let frontiers = mapping::find_frontiers(grid, MIN_FRONTIER_CELLS);
    let field = ws
        .compute(mask, source, None)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(nearest_frontier(&frontiers, field)
        .and_then(|(_, cell)| mapping::plan_path(field, cell, mapping::DEFAULT_WAYPOINT_SPACING_M)))
}

fn path_length_m(path: &[[f32; 2]]) -> f32 {
    path.windows(2)
        .map(|w| match w {
            [a, b] => ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt(),
            _ => 0.0,
        })
        .sum()
}

/// Largest distance from a waypoint of either path to the nearest waypoint of the other
/// (discrete Hausdorff distance).
fn path_deviation_m(a: &[[f32; 2]], b: &[[f32; 2]]) -> f32 {
    let one_way = |p: &[[f32; 2]], q: &[[f32; 2]]| {
        p.iter()
            .map(|x| {
                q.iter()
                    .map(|y| ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2)).sqrt())
                    .fold(f32::INFINITY, f32::min)
            })
            .fold(0.0f32, f32::max)
    };
    one_way(a, b).max(one_way(b, a))
}

/// Largest relative difference of arrival times over the cells both reach, and the number of
/// cells only one reaches.
fn field_difference(fast: &DistanceField, exact: &DistanceField) -> (f32, usize) {
    let r = exact.region();
    let h = exact.geometry().cell_m;
    let mut worst = 0.0f32;
    let mut mismatched = 0;
    for iy in r.y0..r.y1 {
        for ix in r.x0..r.x1 {
            match (fast.distance_m(ix, iy), exact.distance_m(ix, iy)) {
                (Some(f), Some(e)) => worst = worst.max((f - e).abs() / e.max(h)),
                (None, None) => {}
                _ => mismatched += 1,
            }
        }
    }
    (worst, mismatched)
}

fn print_pair(name: &str, exact: Summary, fast: Summary, target: Option<f64>) {
    println!(
        "  {name:<30} exact median {:>7.3} ms  p95 {:>7.3} ms | bucketed median {:>7.3} ms  p95 {:>7.3} ms | exact/bucketed x{:.2} median, x{:.2} p95",
        exact.median,
        exact.p95,
        fast.median,
        fast.p95,
        exact.median / fast.median,
        exact.p95 / fast.p95
    );
    if let Some(t) = target {
        let verdict = |m: f64| if m <= t { "met" } else { "missed" };
        println!(
            "  {:<30} target <= {t} ms median: bucketed {}, exact {}",
            "",
            verdict(fast.median),
            verdict(exact.median)
        );
    }
}

/// Times both solvers on the bench grid and prints them side by side, then how far their
/// answers differ.
pub fn run(iterations: usize, explored_side_m: f32) -> anyhow::Result<()> {
    let grid =
        bench_support::explored_grid(explored_side_m, 7).map_err(|e| anyhow::anyhow!("{e}"))?;
    let source = grid
        .world_to_cell([0.0, 0.0])
        .ok_or_else(|| anyhow::anyhow!("origin outside the grid"))?;
    let g = grid.geometry();
    println!(
        "plan on {}x{}, {explored_side_m:.0}x{explored_side_m:.0} m explored: bucketed FMM vs exact heap FMM (interleaved, {iterations} iterations)",
        g.width_cells, g.height_cells
    );
    let nav_mask = PlanningMask::new(&grid, source, AGENT_RADIUS_M);
    let mut ws = [
        FmmWorkspace::with_solver(FmmSolver::Exact),
        FmmWorkspace::with_solver(FmmSolver::Bucketed),
    ];
    // [solver][plan, fmm on grid, fmm on navigator mask]
    let mut ms: [[Vec<f64>; 3]; 2] = Default::default();
    // Warm-up: sizes the buffers, so the timed loop allocates only what planning allocates.
    for w in &mut ws {
        plan(w, &grid, &grid, source)?;
    }
    for i in 0..iterations.max(1) {
        let order: [usize; 2] = if i % 2 == 0 { [0, 1] } else { [1, 0] };
        for k in order {
            let (Some(w), Some(out)) = (ws.get_mut(k), ms.get_mut(k)) else {
                continue;
            };
            let [plan_ms, fmm_ms, nav_ms] = out;
            let t = Instant::now();
            plan(w, &grid, &grid, source)?;
            plan_ms.push(ms_since(t));
            let t = Instant::now();
            w.compute(&grid, source, None)
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            fmm_ms.push(ms_since(t));
            let t = Instant::now();
            w.compute(&nav_mask, source, None)
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            nav_ms.push(ms_since(t));
        }
    }
    let [exact_ms, fast_ms] = ms;
    let [ep, ef, en] = exact_ms.map(summarize);
    let [fp, ff, fnav] = fast_ms.map(summarize);
    print_pair(
        "plan (frontiers + FMM + path)",
        ep,
        fp,
        Some(PLAN_TARGET_MS),
    );
    print_pair("FMM alone, grid mask", ef, ff, None);
    print_pair("FMM alone, navigator mask", en, fnav, None);

    let [exact_ws, fast_ws] = &mut ws;
    let frontiers = mapping::find_frontiers(&grid, MIN_FRONTIER_CELLS);
    let exact = exact_ws
        .compute(&grid, source, None)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let fast = fast_ws
        .compute(&grid, source, None)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let (worst, mismatched) = field_difference(fast, exact);
    let stats = fast_ws.stats();
    println!(
        "  agreement on this grid: max relative arrival-time difference {worst:.2e} (tests bound it at 2e-3 on box and wall grids), {mismatched} cells reached by one only; bucketed accepted {} cells, re-propagated {} ({:.2} %)",
        stats.accepted,
        stats.reopened,
        100.0 * stats.reopened as f64 / stats.accepted.max(1) as f64
    );
    compare_paths(&grid, &frontiers, exact_ws, fast_ws)?;
    Ok(())
}

/// Plans from many free cells on the navigator's mask with both solvers and says how the
/// chosen frontier and the path differ.
fn compare_paths(
    grid: &OccupancyGrid,
    frontiers: &[Frontier],
    exact_ws: &mut FmmWorkspace,
    fast_ws: &mut FmmWorkspace,
) -> anyhow::Result<()> {
    let r = grid
        .explored_bbox()
        .ok_or_else(|| anyhow::anyhow!("nothing explored"))?;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut sources, mut same_target, mut identical) = (0, 0, 0);
    let (mut worst_len, mut worst_dev, mut worst_t) = (0.0f32, 0.0f32, 0.0f32);
    for _ in 0..PATH_SOURCES * 20 {
        if sources == PATH_SOURCES {
            break;
        }
        let s = (rng.gen_range(r.x0..r.x1), rng.gen_range(r.y0..r.y1));
        if !grid.traversable(s.0, s.1) {
            continue;
        }
        let mask = PlanningMask::new(grid, s, AGENT_RADIUS_M);
        let e = exact_ws
            .compute(&mask, s, None)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let f = fast_ws
            .compute(&mask, s, None)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let (Some((_, et)), Some((_, ft))) = (
            nearest_frontier(frontiers, e),
            nearest_frontier(frontiers, f),
        ) else {
            continue;
        };
        sources += 1;
        worst_t = worst_t.max(field_difference(f, e).0);
        if et == ft {
            same_target += 1;
        }
        let spacing = mapping::DEFAULT_WAYPOINT_SPACING_M;
        let (Some(ep), Some(fp)) = (
            mapping::plan_path(e, et, spacing),
            mapping::plan_path(f, ft, spacing),
        ) else {
            continue;
        };
        if ep == fp {
            identical += 1;
        }
        let (el, fl) = (path_length_m(&ep), path_length_m(&fp));
        worst_len = worst_len.max((fl - el).abs() / el.max(grid.cell_m()));
        worst_dev = worst_dev.max(path_deviation_m(&ep, &fp));
    }
    println!(
        "  navigator mask, {sources} random sources: same nearest frontier {same_target}/{sources}, identical waypoints {identical}/{sources}; worst path length difference {:.3} %, worst waypoint deviation {worst_dev:.3} m, worst relative arrival-time difference {worst_t:.2e}",
        100.0 * worst_len
    );
    Ok(())
}
