//! `sgnav bench --compare-skfmm`: the planner's fast marching against scikit-fmm, the solver
//! the authors' planner calls, on the same grids in the same run (issue 15 asks for at least
//! 20 times faster at equal accuracy).
//!
//! scikit-fmm runs in a Python child (`bench_skfmm.py`, embedded here; the interpreter is
//! `--skfmm-python`, which `scripts/bench_skfmm.sh` provides with pinned packages). Each
//! side times only its solver call: the Python side around `skfmm.distance`, so process
//! start-up and file transfer are not charged to it. Our solver is timed in blocks before
//! and after the Python run, so a change of machine load in between shows in both.
//!
//! Three grids:
//! - the bench grid (800x800, 20x20 m explored, boxes), whole, as a masked array the way
//!   planners built on scikit-fmm pass their map;
//! - the same grid cropped to the explored box, the region our solver works on, so the
//!   ratio is not only the cost of the unexplored cells;
//! - an open 20x20 m square, where the exact answer is the straight-line distance, for the
//!   accuracy of each solver on its own.
//!
//! scikit-fmm measures the distance to the zero contour of phi (-1 on the source cell, +1
//! elsewhere), which lies half a cell from the source centre along the axes; its values are
//! compared after adding half a cell.

use crate::bench::{Summary, summarize};
use sgnav_core::mapping::{BoolMask, CellRect, DistanceField, FmmWorkspace, bench_support};
use std::io::Write;
use std::process::{Command, Stdio};
use std::time::Instant;

/// The Python half, run with `python -c`.
const SKFMM_SCRIPT: &str = include_str!("bench_skfmm.py");
/// The target ratio, scikit-fmm time over ours.
const TARGET_RATIO: f64 = 20.0;
/// Relative errors are taken beyond this many cells from the source (the front is most
/// curved near it, where every first-order solver is worst and the relative error of a
/// small distance is large).
const NEAR_SOURCE_CELLS: f32 = 10.0;
/// scikit-fmm's orders: 2 is its default, the one planners call; 1 is the cheaper one.
const ORDERS: [u32; 2] = [2, 1];

#[derive(Debug, Clone, clap::Args)]
pub struct SkfmmArgs {
    /// Run only the scikit-fmm comparison (planner's FMM against `skfmm.distance` on the
    /// same grids); needs a Python with numpy and scikit-fmm (`scripts/bench_skfmm.sh`).
    #[arg(long)]
    pub compare_skfmm: bool,
    /// Python interpreter with numpy and scikit-fmm, for --compare-skfmm.
    #[arg(long, default_value = "python3")]
    pub skfmm_python: String,
    /// Timed solves per grid and side for --compare-skfmm.
    #[arg(long, default_value_t = 20)]
    pub skfmm_iterations: usize,
}

/// One grid both solvers run on.
struct Case {
    name: &'static str,
    width: usize,
    height: usize,
    cell_m: f32,
    /// Row-major traversability.
    open: Vec<bool>,
    source: (usize, usize),
    /// Compare against the straight-line distance instead of against each other.
    exact_is_euclidean: bool,
}

/// What scikit-fmm returned for one order.
struct SkfmmRun {
    order: u32,
    ms: Summary,
    /// Row-major distances with the half-cell offset added; NaN where unreached.
    field_m: Vec<f32>,
}

/// Runs the comparison and prints one table.
pub fn run(args: &SkfmmArgs, explored_side_m: f32) -> anyhow::Result<()> {
    let cases = cases(explored_side_m)?;
    println!(
        "FMM vs scikit-fmm (python `{}`, {} timed solves per grid and side; ours: bucketed, timed before and after the python run)",
        args.skfmm_python, args.skfmm_iterations
    );
    let dir = std::env::temp_dir().join(format!("sgnav-skfmm-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let result = run_cases(args, &cases, &dir);
    // Best effort: a left-over temp folder is not worth failing the bench for.
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn run_cases(args: &SkfmmArgs, cases: &[Case], dir: &std::path::Path) -> anyhow::Result<()> {
    let mut ws = FmmWorkspace::new();
    let mut versions = String::new();
    for case in cases {
        let mask = BoolMask::new(case.width, case.height, case.cell_m, [0.0, 0.0], &case.open)?;
        let iterations = args.skfmm_iterations.max(1);
        let mut ours_ms = time_ours(&mut ws, &mask, case.source, iterations)?;
        let (sk, v) = run_skfmm(args, case, dir)?;
        versions = v;
        ours_ms.extend(time_ours(&mut ws, &mask, case.source, iterations)?);
        let ours = summarize(ours_ms);
        let field = ws
            .compute(&mask, case.source, None)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        println!(
            "  {}: {}x{} cells, {} traversable",
            case.name,
            case.width,
            case.height,
            case.open.iter().filter(|&&o| o).count()
        );
        println!(
            "    {:<26} median {:>8.3} ms  p95 {:>8.3} ms{}",
            "ours (bucketed FMM)",
            ours.median,
            ours.p95,
            accuracy_vs_truth(case, |ix, iy| field.distance_m(ix, iy))
        );
        for s in &sk {
            let ratio = s.ms.median / ours.median;
            let verdict = if ratio >= TARGET_RATIO {
                "met"
            } else {
                "missed"
            };
            let get = |ix: usize, iy: usize| {
                s.field_m
                    .get(iy * case.width + ix)
                    .copied()
                    .filter(|d| d.is_finite())
            };
            let agreement = if case.exact_is_euclidean {
                accuracy_vs_truth(case, get)
            } else {
                agreement(case, field, get)
            };
            println!(
                "    {:<26} median {:>8.3} ms  p95 {:>8.3} ms{agreement}",
                format!("scikit-fmm order {}", s.order),
                s.ms.median,
                s.ms.p95,
            );
            println!(
                "    {:<26} scikit-fmm / ours x{ratio:.1} median (target >= x{TARGET_RATIO:.0}: {verdict})",
                ""
            );
        }
    }
    println!("  versions: {versions}");
    Ok(())
}

/// The bench grid whole and cropped, and the open square.
fn cases(explored_side_m: f32) -> anyhow::Result<Vec<Case>> {
    let grid =
        bench_support::explored_grid(explored_side_m, 7).map_err(|e| anyhow::anyhow!("{e}"))?;
    let g = grid.geometry();
    let source = grid
        .world_to_cell([0.0, 0.0])
        .ok_or_else(|| anyhow::anyhow!("origin outside the grid"))?;
    let full = CellRect {
        x0: 0,
        y0: 0,
        x1: g.width_cells,
        y1: g.height_cells,
    };
    let bbox = grid
        .explored_bbox()
        .ok_or_else(|| anyhow::anyhow!("nothing explored"))?
        .expanded(1, g.width_cells, g.height_cells);
    let crop = |r: CellRect| -> Vec<bool> {
        (r.y0..r.y1)
            .flat_map(|iy| (r.x0..r.x1).map(move |ix| (ix, iy)))
            .map(|(ix, iy)| grid.traversable(ix, iy))
            .collect()
    };
    let side = (explored_side_m / g.cell_m).round() as usize;
    Ok(vec![
        Case {
            name: "bench grid, whole 800x800 (as planners on scikit-fmm pass it)",
            width: full.width(),
            height: full.height(),
            cell_m: g.cell_m,
            open: crop(full),
            source,
            exact_is_euclidean: false,
        },
        Case {
            name: "bench grid, cropped to the explored box",
            width: bbox.width(),
            height: bbox.height(),
            cell_m: g.cell_m,
            open: crop(bbox),
            source: (source.0 - bbox.x0, source.1 - bbox.y0),
            exact_is_euclidean: false,
        },
        Case {
            name: "open square (exact answer: straight-line distance)",
            width: side,
            height: side,
            cell_m: g.cell_m,
            open: vec![true; side * side],
            source: (side / 2, side / 2),
            exact_is_euclidean: true,
        },
    ])
}

fn time_ours(
    ws: &mut FmmWorkspace,
    mask: &BoolMask<'_>,
    source: (usize, usize),
    iterations: usize,
) -> anyhow::Result<Vec<f64>> {
    // Warm-up sizes the buffers.
    ws.compute(mask, source, None)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut out = Vec::with_capacity(iterations);
    for _ in 0..iterations {
        let t = Instant::now();
        ws.compute(mask, source, None)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        out.push(t.elapsed().as_secs_f64() * 1e3);
    }
    Ok(out)
}

/// Writes the mask, runs the Python half and reads its fields back.
fn run_skfmm(
    args: &SkfmmArgs,
    case: &Case,
    dir: &std::path::Path,
) -> anyhow::Result<(Vec<SkfmmRun>, String)> {
    let mask_path = dir.join("mask.u8");
    let out_prefix = dir.join("field");
    let bytes: Vec<u8> = case.open.iter().map(|&o| u8::from(o)).collect();
    std::fs::write(&mask_path, bytes)?;
    let request = serde_json::json!({
        "mask": mask_path,
        "width": case.width,
        "height": case.height,
        "source": [case.source.0, case.source.1],
        "dx": case.cell_m,
        "iterations": args.skfmm_iterations.max(1),
        "orders": ORDERS,
        "out": out_prefix,
    });
    let mut child = Command::new(&args.skfmm_python)
        .arg("-c")
        .arg(SKFMM_SCRIPT)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| {
            anyhow::anyhow!(
                "cannot start `{}` for --compare-skfmm ({e}); scripts/bench_skfmm.sh installs one",
                args.skfmm_python
            )
        })?;
    if let Some(mut stdin) = child.stdin.take() {
        stdin.write_all(request.to_string().as_bytes())?;
    }
    let out = child.wait_with_output()?;
    if !out.status.success() {
        anyhow::bail!(
            "the scikit-fmm side failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let reply: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let half_cell_m = case.cell_m / 2.0;
    let mut runs = Vec::new();
    for order in ORDERS {
        let times: Vec<f64> = reply
            .pointer(&format!("/orders/{order}"))
            .and_then(|v| v.as_array())
            .map(|a| a.iter().filter_map(|t| t.as_f64()).collect())
            .unwrap_or_default();
        let raw = std::fs::read(format!("{}.{order}", out_prefix.display()))?;
        let field_m = raw
            .chunks_exact(4)
            .filter_map(|c| <[u8; 4]>::try_from(c).ok())
            .map(|b| f32::from_le_bytes(b) + half_cell_m)
            .collect::<Vec<_>>();
        if field_m.len() != case.width * case.height {
            anyhow::bail!(
                "scikit-fmm returned {} cells for {}",
                field_m.len(),
                case.width * case.height
            );
        }
        runs.push(SkfmmRun {
            order,
            ms: summarize(times),
            field_m,
        });
    }
    let version = |k: &str| {
        reply
            .get(k)
            .and_then(|v| v.as_str())
            .unwrap_or("?")
            .to_string()
    };
    Ok((
        runs,
        format!(
            "scikit-fmm {}, numpy {}",
            version("skfmm_version"),
            version("numpy_version")
        ),
    ))
}

/// On the open square: the largest absolute and relative (beyond ten cells) error against
/// the straight-line distance. Empty for the other grids.
fn accuracy_vs_truth(case: &Case, get: impl Fn(usize, usize) -> Option<f32>) -> String {
    if !case.exact_is_euclidean {
        return String::new();
    }
    let (mut worst_abs, mut worst_rel, mut unreached) = (0.0f32, 0.0f32, 0usize);
    for iy in 0..case.height {
        for ix in 0..case.width {
            let dx = ix as f32 - case.source.0 as f32;
            let dy = iy as f32 - case.source.1 as f32;
            let r_cells = (dx * dx + dy * dy).sqrt();
            if r_cells == 0.0 {
                continue;
            }
            let truth = r_cells * case.cell_m;
            let Some(d) = get(ix, iy) else {
                unreached += 1;
                continue;
            };
            worst_abs = worst_abs.max((d - truth).abs());
            if r_cells > NEAR_SOURCE_CELLS {
                worst_rel = worst_rel.max((d - truth).abs() / truth);
            }
        }
    }
    format!(
        "  | vs straight line: worst {:.4} m, worst relative beyond {NEAR_SOURCE_CELLS:.0} cells {:.2} %, {unreached} unreached",
        worst_abs,
        100.0 * worst_rel
    )
}

/// On the bench grids: how far scikit-fmm's field is from ours.
fn agreement(
    case: &Case,
    ours: &DistanceField,
    theirs: impl Fn(usize, usize) -> Option<f32>,
) -> String {
    let (mut worst_abs, mut worst_rel, mut one_only) = (0.0f32, 0.0f32, 0usize);
    for iy in 0..case.height {
        for ix in 0..case.width {
            if (ix, iy) == case.source {
                continue;
            }
            match (ours.distance_m(ix, iy), theirs(ix, iy)) {
                (Some(a), Some(b)) => {
                    worst_abs = worst_abs.max((a - b).abs());
                    if a > NEAR_SOURCE_CELLS * case.cell_m {
                        worst_rel = worst_rel.max((a - b).abs() / a);
                    }
                }
                (None, None) => {}
                _ => one_only += 1,
            }
        }
    }
    format!(
        "  | vs ours: worst {worst_abs:.4} m, worst relative beyond {NEAR_SOURCE_CELLS:.0} cells {:.2} %, {one_only} cells reached by one only",
        100.0 * worst_rel
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open_case(side: usize) -> Case {
        Case {
            name: "open",
            width: side,
            height: side,
            cell_m: 0.05,
            open: vec![true; side * side],
            source: (side / 2, side / 2),
            exact_is_euclidean: true,
        }
    }

    #[test]
    fn the_straight_line_check_scores_the_exact_answer_as_exact() {
        let case = open_case(41);
        let exact = |ix: usize, iy: usize| {
            let dx = ix as f32 - 20.0;
            let dy = iy as f32 - 20.0;
            Some((dx * dx + dy * dy).sqrt() * 0.05)
        };
        let line = accuracy_vs_truth(&case, exact);
        assert!(line.contains("worst 0.0000 m"), "{line}");
        assert!(line.contains("0.00 %"), "{line}");
        assert!(line.contains("0 unreached"), "{line}");
        // One cell too far everywhere is caught, and so is a hole.
        let off = |ix: usize, iy: usize| {
            (ix != 0 || iy != 0).then(|| exact(ix, iy).unwrap_or(0.0) + 0.05)
        };
        let line = accuracy_vs_truth(&case, off);
        assert!(line.contains("worst 0.0500 m"), "{line}");
        assert!(line.contains("1 unreached"), "{line}");
    }

    #[test]
    fn our_solver_is_within_its_stated_bound_of_the_straight_line() {
        let case = open_case(101);
        let mask = BoolMask::new(101, 101, 0.05, [0.0, 0.0], &case.open).unwrap();
        let field = DistanceField::compute(&mask, case.source, None).unwrap();
        let (mut worst, mut n) = (0.0f32, 0);
        for iy in 0..101 {
            for ix in 0..101 {
                let dx = ix as f32 - 50.0;
                let dy = iy as f32 - 50.0;
                let r = (dx * dx + dy * dy).sqrt();
                if r > NEAR_SOURCE_CELLS {
                    let d = field.distance_m(ix, iy).unwrap();
                    worst = worst.max((d - r * 0.05).abs() / (r * 0.05));
                    n += 1;
                }
            }
        }
        assert!(n > 7000);
        // The module documentation of the solver states about 2 % beyond ten cells.
        assert!(worst < 0.02, "{worst}");
    }

    #[test]
    fn agreement_counts_cells_only_one_side_reaches() {
        let case = Case {
            exact_is_euclidean: false,
            ..open_case(21)
        };
        let mask = BoolMask::new(21, 21, 0.05, [0.0, 0.0], &case.open).unwrap();
        let field = DistanceField::compute(&mask, case.source, None).unwrap();
        let same = |ix: usize, iy: usize| field.distance_m(ix, iy);
        let line = agreement(&case, &field, same);
        assert!(line.contains("worst 0.0000 m"), "{line}");
        assert!(line.contains("0 cells reached by one only"), "{line}");
        let holes = |ix: usize, iy: usize| (ix > 0).then(|| field.distance_m(ix, iy)).flatten();
        let line = agreement(&case, &field, holes);
        assert!(line.contains("21 cells reached by one only"), "{line}");
    }

    #[test]
    fn a_missing_interpreter_is_a_clear_error() {
        let args = SkfmmArgs {
            compare_skfmm: true,
            skfmm_python: "/nonexistent/python-for-sgnav-test".into(),
            skfmm_iterations: 1,
        };
        let case = open_case(9);
        let dir = std::env::temp_dir().join(format!("sgnav-skfmm-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let err = run_skfmm(&args, &case, &dir).err().unwrap().to_string();
        let _ = std::fs::remove_dir_all(&dir);
        assert!(err.contains("scripts/bench_skfmm.sh"), "{err}");
    }
}
