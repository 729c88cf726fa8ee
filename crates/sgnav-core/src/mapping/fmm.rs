//! Geodesic distance from the robot by the Fast Marching Method (first-order upwind Eikonal
//! solver, unit speed on traversable cells).
//!
//! FMM rather than 8-connected Dijkstra because Dijkstra's metric is octagonal: it overestimates
//! off-axis distances by up to 8 %, which biases frontier choice and makes steepest-descent
//! paths hug the grid axes.
//!
//! Plain first-order FMM is itself up to 20 % off along diagonals near the source, so each
//! update takes the better of the axis-aligned and the 45-degree-rotated stencil, and cells in
//! direct view within a few cells of the source start from their exact distance. Together
//! they keep the error within about 2 % beyond ten cells.
//!
//! Two marches solve the same discrete equations:
//! - [`FmmWorkspace::compute_bucketed`] (the planner's default): cells are accepted from a ring of buckets of
//!   width [`BUCKET_WIDTH_CELLS`] cells, first in first out within a bucket, instead of from a
//!   heap (`bucketed.rs`). A cell accepted before a smaller orthogonal neighbour of its own
//!   bucket is re-solved when that neighbour is accepted and re-propagated if its value drops.
//! - [`FmmWorkspace::compute_exact`]: the reference, accepting cells in exact order from a
//!   4-ary heap with decrease-key (`exact.rs`).
//!
//! They reach the same cells, and their arrival times differ by at most 0.2 % on grids of box
//! obstacles and walls (1 % on single-cell noise), half a cell anywhere: a cell's last solve
//! sees whichever diagonal neighbours were accepted by then, which depends on the order
//! (`accuracy_tests.rs` states and checks the bounds). [`FmmSolver`] picks one.
//!
//! Work is restricted to the mask's active region (for the occupancy grid, the explored bounding
//! box): cells outside it are blocked anyway, and the region is usually a small part of the
//! grid. Buffers live in [`FmmWorkspace`] so repeated planning does not reallocate.

use super::MappingError;
use super::bucket_queue::BucketQueue;
use super::grid::{CellRect, GridGeometry, OccupancyGrid};
use super::narrow_band::NarrowBand;
use super::ray2d::walk_cells;

mod bucketed;
mod exact;
mod stencil;

/// What a planner needs to know about where the robot may go.
pub trait TraversableMask {
    fn geometry(&self) -> GridGeometry;
    /// `false` outside the grid.
    fn is_traversable(&self, ix: usize, iy: usize) -> bool;
    /// Traversability of cells `x0..x1` of row `iy`; masks that store rows contiguously
    /// override this, because the solver reads the whole region once per call.
    fn traversable_row(&self, iy: usize, x0: usize, x1: usize) -> impl Iterator<Item = bool> {
        (x0..x1).map(move |ix| self.is_traversable(ix, iy))
    }
    /// Cells outside this rectangle are treated as blocked, so planners can skip them.
    fn active_region(&self) -> CellRect {
        self.geometry().full_rect()
    }
}

impl TraversableMask for OccupancyGrid {
    fn geometry(&self) -> GridGeometry {
        OccupancyGrid::geometry(self)
    }

    fn is_traversable(&self, ix: usize, iy: usize) -> bool {
        self.traversable(ix, iy)
    }

    fn traversable_row(&self, iy: usize, x0: usize, x1: usize) -> impl Iterator<Item = bool> {
        self.traversable_run(iy, x0, x1)
    }

    /// Unknown cells are never traversable, so nothing outside the explored box can be reached.
    fn active_region(&self) -> CellRect {
        let g = OccupancyGrid::geometry(self);
        match self.explored_bbox() {
            Some(b) => b.expanded(1, g.width_cells, g.height_cells),
            None => CellRect {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            },
        }
    }
}

/// A plain row-major boolean mask, for tests and for callers with their own notion of
/// traversability.
#[derive(Debug, Clone, Copy)]
pub struct BoolMask<'a> {
    geometry: GridGeometry,
    data: &'a [bool],
}

impl<'a> BoolMask<'a> {
    pub fn new(
        width_cells: usize,
        height_cells: usize,
        cell_m: f32,
        origin_xy_m: [f32; 2],
        data: &'a [bool],
    ) -> Result<Self, MappingError> {
        let expected = width_cells.saturating_mul(height_cells);
        if data.len() != expected {
            return Err(MappingError::MaskSizeMismatch {
                expected,
                got: data.len(),
            });
        }
        if expected > u32::MAX as usize {
            return Err(MappingError::InvalidParam("mask too large"));
        }
        if !(cell_m.is_finite() && cell_m > 0.0) {
            return Err(MappingError::InvalidParam(
                "cell_m must be finite and positive",
            ));
        }
        Ok(Self {
            geometry: GridGeometry {
                width_cells,
                height_cells,
                cell_m,
                origin_xy_m,
            },
            data,
        })
    }
}

impl TraversableMask for BoolMask<'_> {
    fn geometry(&self) -> GridGeometry {
        self.geometry
    }

    fn is_traversable(&self, ix: usize, iy: usize) -> bool {
        self.geometry.contains(ix, iy)
            && self
                .data
                .get(iy * self.geometry.width_cells + ix)
                .copied()
                .unwrap_or(false)
    }

    fn traversable_row(&self, iy: usize, x0: usize, x1: usize) -> impl Iterator<Item = bool> {
        let w = self.geometry.width_cells;
        let run = (iy < self.geometry.height_cells && x0 <= x1 && x1 <= w)
            .then(|| iy * w + x0..iy * w + x1);
        run.and_then(|r| self.data.get(r))
            .unwrap_or(&[])
            .iter()
            .copied()
    }
}

/// Radius of exact initialisation around the source.
const SEED_RADIUS_CELLS: usize = 5;

/// Bucket width of [`FmmWorkspace::compute_bucketed`], in cells. Narrower buckets put fewer cells out
/// of order (fewer re-solves) but cost more bucket switches; a quarter cell measured best.
pub const BUCKET_WIDTH_CELLS: f32 = 0.25;

/// Value of a blocked cell (and of the one-cell border around the region): the stencils read
/// it as "no neighbour", and the diagonal stencil tests for it to stop leaks through corners.
const BLOCKED_T: f32 = f32::INFINITY;
/// Value of a traversable cell that is not accepted (yet): as unusable as [`BLOCKED_T`] in
/// the stencils (any finite input beats it, and with one finite input the update is the
/// one-sided one), but distinguishable from it.
const UNSET_T: f32 = f32::MAX;

/// Which march [`FmmWorkspace::compute`] runs. Both solve the same discrete equations; they
/// differ in the order cells are accepted, and so in float rounding and in the rare cell whose
/// value depends on that order (see the module documentation and `accuracy_tests.rs` for the
/// bound the tests hold them to).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
pub enum FmmSolver {
    /// Bucket queue with repairs ([`FmmWorkspace::compute_bucketed`]): the planner's default.
    #[default]
    Bucketed,
    /// Binary-heap order ([`FmmWorkspace::compute_exact`]): the reference.
    Exact,
}

impl FmmSolver {
    /// Every solver, for configuration errors and benchmarks.
    pub const ALL: [FmmSolver; 2] = [FmmSolver::Bucketed, FmmSolver::Exact];

    /// The name configuration files use.
    pub fn as_str(self) -> &'static str {
        match self {
            FmmSolver::Bucketed => "bucketed",
            FmmSolver::Exact => "exact",
        }
    }

    /// Inverse of [`FmmSolver::as_str`].
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.as_str() == name)
    }
}

/// Arrival distances from one source cell over the active region of a mask.
#[derive(Debug, Clone)]
pub struct DistanceField {
    geometry: GridGeometry,
    region: CellRect,
    source: (usize, usize),
    /// Row length of the local buffer: the region plus a one-cell blocked border, which lets
    /// the solver visit neighbours without edge cases.
    stride: usize,
    /// Accepted distances; [`UNSET_T`] on traversable cells not accepted, [`BLOCKED_T`] on
    /// blocked ones. One array for everything the stencils read (trial values live in the
    /// queue's buffers).
    t_m: Vec<f32>,
}

impl DistanceField {
    fn empty() -> Self {
        Self {
            geometry: GridGeometry {
                width_cells: 0,
                height_cells: 0,
                cell_m: 1.0,
                origin_xy_m: [0.0, 0.0],
            },
            region: CellRect {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            },
            source: (0, 0),
            stride: 0,
            t_m: Vec::new(),
        }
    }

    /// One-shot solve with the default solver ([`FmmSolver::Bucketed`]). The source is always
    /// seeded, even if the mask blocks it: the robot is standing there, and an inflated mask
    /// often covers its own cell next to a wall. Cells beyond `max_distance_m` are left
    /// unreached, which bounds the work.
    pub fn compute<M: TraversableMask>(
        mask: &M,
        source_cell: (usize, usize),
        max_distance_m: Option<f32>,
    ) -> Result<Self, MappingError> {
        Self::compute_with(FmmSolver::default(), mask, source_cell, max_distance_m)
    }

    /// One-shot solve with the reference [`FmmWorkspace::compute_exact`].
    pub fn compute_exact<M: TraversableMask>(
        mask: &M,
        source_cell: (usize, usize),
        max_distance_m: Option<f32>,
    ) -> Result<Self, MappingError> {
        Self::compute_with(FmmSolver::Exact, mask, source_cell, max_distance_m)
    }

    /// One-shot solve with the given solver.
    pub fn compute_with<M: TraversableMask>(
        solver: FmmSolver,
        mask: &M,
        source_cell: (usize, usize),
        max_distance_m: Option<f32>,
    ) -> Result<Self, MappingError> {
        let mut ws = FmmWorkspace::with_solver(solver);
        ws.compute(mask, source_cell, max_distance_m)?;
        Ok(ws.field)
    }

    /// Geodesic distance from the source; `None` where unreachable, blocked, beyond the
    /// distance cap, or outside the solved region.
    #[inline]
    pub fn distance_m(&self, ix: usize, iy: usize) -> Option<f32> {
        let i = self.local_index(ix, iy)?;
        self.t_m.get(i).copied().filter(|&t| t < UNSET_T)
    }

    pub fn source_cell(&self) -> (usize, usize) {
        self.source
    }

    pub fn geometry(&self) -> GridGeometry {
        self.geometry
    }

    /// The rectangle that was solved; everything outside is unreachable.
    pub fn region(&self) -> CellRect {
        self.region
    }

    pub fn cell_center_m(&self, ix: usize, iy: usize) -> [f32; 2] {
        self.geometry.cell_center_m(ix, iy)
    }

    #[inline]
    fn local_index(&self, ix: usize, iy: usize) -> Option<usize> {
        self.region
            .contains(ix, iy)
            .then(|| (iy - self.region.y0 + 1) * self.stride + (ix - self.region.x0 + 1))
    }

    #[inline]
    fn is_blocked(&self, i: usize) -> bool {
        self.t_m.get(i).is_none_or(|&t| t == BLOCKED_T)
    }
}

/// Reusable FMM buffers; hold one per planner and call [`FmmWorkspace::compute`] every step.
#[derive(Debug, Clone)]
pub struct FmmWorkspace {
    /// What [`FmmWorkspace::compute`] runs.
    solver: FmmSolver,
    field: DistanceField,
    /// Trial values of the bucketed march, indexed like the field; infinity when a cell has
    /// no pending entry.
    trial_m: Vec<f32>,
    queue: BucketQueue,
    /// The reference march's heap.
    band: NarrowBand,
    /// Entries the bucketed march skipped or re-solved, for tests and profiling.
    stats: MarchStats,
}

/// Counters of the last bucketed march.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MarchStats {
    /// Cells accepted (each once).
    pub accepted: usize,
    /// Accepted cells whose value later dropped because a smaller neighbour of the same
    /// bucket was accepted after them, and which were propagated again.
    pub reopened: usize,
}

impl Default for FmmWorkspace {
    fn default() -> Self {
        Self::new()
    }
}

/// Where a solve starts, after the checks common to both marches.
struct Start {
    src: usize,
    max_m: f32,
}

impl FmmWorkspace {
    /// A workspace for the default solver ([`FmmSolver::Bucketed`]).
    pub fn new() -> Self {
        Self::with_solver(FmmSolver::default())
    }

    /// A workspace whose [`FmmWorkspace::compute`] runs `solver`.
    pub fn with_solver(solver: FmmSolver) -> Self {
        Self {
            solver,
            field: DistanceField::empty(),
            trial_m: Vec::new(),
            queue: BucketQueue::default(),
            band: NarrowBand::default(),
            stats: MarchStats::default(),
        }
    }

    /// The result of the last solve.
    pub fn field(&self) -> &DistanceField {
        &self.field
    }

    /// What [`FmmWorkspace::compute`] runs.
    pub fn solver(&self) -> FmmSolver {
        self.solver
    }

    /// Counters of the last [`FmmWorkspace::compute_bucketed`].
    pub fn stats(&self) -> MarchStats {
        self.stats
    }

    /// See [`DistanceField::compute`]; runs this workspace's solver and reuses its buffers.
    pub fn compute<M: TraversableMask>(
        &mut self,
        mask: &M,
        source_cell: (usize, usize),
        max_distance_m: Option<f32>,
    ) -> Result<&DistanceField, MappingError> {
        match self.solver {
            FmmSolver::Bucketed => self.compute_bucketed(mask, source_cell, max_distance_m),
            FmmSolver::Exact => self.compute_exact(mask, source_cell, max_distance_m),
        }
    }

    /// Accepts cells from a bucket queue (see the module documentation); the planner's
    /// solver.
    pub fn compute_bucketed<M: TraversableMask>(
        &mut self,
        mask: &M,
        source_cell: (usize, usize),
        max_distance_m: Option<f32>,
    ) -> Result<&DistanceField, MappingError> {
        let start = self.prepare(mask, source_cell, max_distance_m)?;
        let n = self.field.t_m.len();
        self.trial_m.clear();
        self.trial_m.resize(n, f32::INFINITY);
        let h = self.field.geometry.cell_m;
        // The largest value ever queued ahead of the current bucket: a seed at the seed
        // radius, or one diagonal step (the largest single update) past an accepted cell.
        let span_m = h * (SEED_RADIUS_CELLS as f32 + std::f32::consts::SQRT_2);
        self.queue.reset(h * BUCKET_WIDTH_CELLS, span_m);
        self.seed_bucketed(start.src, source_cell);
        self.stats = self.march_bucketed(start.max_m);
        Ok(&self.field)
    }

    /// The reference solver: like [`FmmWorkspace::compute_bucketed`], but cells are accepted
    /// in exact order of distance from a heap.
    pub fn compute_exact<M: TraversableMask>(
        &mut self,
        mask: &M,
        source_cell: (usize, usize),
        max_distance_m: Option<f32>,
    ) -> Result<&DistanceField, MappingError> {
        let start = self.prepare(mask, source_cell, max_distance_m)?;
        self.band.reset(self.field.t_m.len());
        self.band.push_or_decrease(start.src, 0.0);
        for (j, t) in self.field.near_source_seeds(source_cell) {
            self.band.push_or_decrease(j, t);
        }
        self.march_exact(start.max_m);
        Ok(&self.field)
    }

    /// Validates the request, sizes the field for the solve region and copies traversability
    /// in, so the marches never call back into the mask.
    fn prepare<M: TraversableMask>(
        &mut self,
        mask: &M,
        source_cell: (usize, usize),
        max_distance_m: Option<f32>,
    ) -> Result<Start, MappingError> {
        let geometry = mask.geometry();
        let (sx, sy) = source_cell;
        if !geometry.contains(sx, sy) {
            return Err(MappingError::CellOutOfRange { ix: sx, iy: sy });
        }
        let max_m = max_distance_m.unwrap_or(f32::INFINITY);
        if max_m.is_nan() || max_m < 0.0 {
            return Err(MappingError::InvalidParam(
                "max_distance_m must be non-negative",
            ));
        }
        let region = solve_region(mask.active_region(), geometry, source_cell);
        if (region.width() + 2).saturating_mul(region.height() + 2) > u32::MAX as usize {
            return Err(MappingError::InvalidParam("region too large"));
        }
        let f = &mut self.field;
        f.geometry = geometry;
        f.region = region;
        f.source = source_cell;
        let w = region.width();
        f.stride = w + 2;
        let n = f.stride * (region.height() + 2);
        f.t_m.clear();
        f.t_m.resize(n, BLOCKED_T);
        for (y, iy) in (region.y0..region.y1).enumerate() {
            let start = (y + 1) * f.stride + 1;
            let Some(row) = f.t_m.get_mut(start..start + w) else {
                continue;
            };
            for (t, open) in row
                .iter_mut()
                .zip(mask.traversable_row(iy, region.x0, region.x1))
            {
                if open {
                    *t = UNSET_T;
                }
            }
        }
        let Some(src) = f.local_index(sx, sy) else {
            return Err(MappingError::CellOutOfRange { ix: sx, iy: sy });
        };
        Ok(Start { src, max_m })
    }
}

impl DistanceField {
    /// Cells in direct view of the source, within a few cells, with their exact distance. The
    /// point source is where first-order marching makes most of its error (the front is most
    /// curved there), and everything downstream inherits it. Both marches queue these before
    /// marching.
    fn near_source_seeds(
        &self,
        (sx, sy): (usize, usize),
    ) -> impl Iterator<Item = (usize, f32)> + '_ {
        let h = self.geometry.cell_m;
        let r = SEED_RADIUS_CELLS as i64;
        (-r..=r)
            .flat_map(move |dy| (-r..=r).map(move |dx| (dx, dy)))
            .filter_map(move |(dx, dy)| {
                let d2 = dx * dx + dy * dy;
                if d2 == 0 || d2 > r * r {
                    return None;
                }
                let ix = sx.checked_add_signed(dx as isize)?;
                let iy = sy.checked_add_signed(dy as isize)?;
                let j = self.local_index(ix, iy)?;
                let start = [sx as f32 + 0.5, sy as f32 + 0.5];
                let end = [ix as f32 + 0.5, iy as f32 + 0.5];
                let visible = walk_cells(start, end, |x, y| {
                    (x, y) == (sx as i64, sy as i64)
                        || match (usize::try_from(x), usize::try_from(y)) {
                            (Ok(cx), Ok(cy)) => self
                                .local_index(cx, cy)
                                .is_some_and(|k| !self.is_blocked(k)),
                            _ => false,
                        }
                });
                visible.then(|| (j, (d2 as f32).sqrt() * h))
            })
    }
}

/// The mask's active region clipped to the grid and grown to include the source.
fn solve_region(active: CellRect, geometry: GridGeometry, (sx, sy): (usize, usize)) -> CellRect {
    let full = geometry.full_rect();
    let clipped = CellRect {
        x0: active.x0.min(full.x1),
        y0: active.y0.min(full.y1),
        x1: active.x1.min(full.x1),
        y1: active.y1.min(full.y1),
    };
    if clipped.is_empty() {
        CellRect {
            x0: sx,
            y0: sy,
            x1: sx + 1,
            y1: sy + 1,
        }
    } else {
        clipped.including(sx, sy)
    }
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod accuracy_tests;
