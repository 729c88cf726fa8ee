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
//! Work is restricted to the mask's active region (for the occupancy grid, the explored bounding
//! box): cells outside it are blocked anyway, and the region is usually a small part of the
//! grid. Buffers live in [`FmmWorkspace`] so repeated planning does not reallocate.

use super::MappingError;
use super::grid::{CellRect, GridGeometry, OccupancyGrid};
use super::narrow_band::NarrowBand;
use super::ray2d::walk_cells;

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
}

/// Radius of exact initialisation around the source.
const SEED_RADIUS_CELLS: usize = 5;

/// Traversable, not yet accepted (it may be in the narrow band).
const FAR: u8 = 0;
const KNOWN: u8 = 2;
const BLOCKED: u8 = 3;

/// Arrival distances from one source cell over the active region of a mask.
#[derive(Debug, Clone)]
pub struct DistanceField {
    geometry: GridGeometry,
    region: CellRect,
    source: (usize, usize),
    /// Row length of the local buffers: the region plus a one-cell blocked border, which lets
    /// the solver visit neighbours without edge cases.
    stride: usize,
    /// Accepted distances; infinity everywhere else, so the stencils read one array only
    /// (trial values live in the narrow band).
    t_m: Vec<f32>,
    state: Vec<u8>,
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
            state: Vec::new(),
        }
    }

    /// One-shot solve. The source is always seeded, even if the mask blocks it: the robot is
    /// standing there, and an inflated mask often covers its own cell next to a wall. Cells
    /// beyond `max_distance_m` are left unreached, which bounds the work.
    pub fn compute<M: TraversableMask>(
        mask: &M,
        source_cell: (usize, usize),
        max_distance_m: Option<f32>,
    ) -> Result<Self, MappingError> {
        let mut ws = FmmWorkspace::new();
        ws.compute(mask, source_cell, max_distance_m)?;
        Ok(ws.field)
    }

    /// Geodesic distance from the source; `None` where unreachable, blocked, beyond the
    /// distance cap, or outside the solved region.
    #[inline]
    pub fn distance_m(&self, ix: usize, iy: usize) -> Option<f32> {
        let i = self.local_index(ix, iy)?;
        match (self.state.get(i), self.t_m.get(i)) {
            (Some(&KNOWN), Some(&t)) => Some(t),
            _ => None,
        }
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
    fn known_t(&self, i: usize) -> f32 {
        self.t_m.get(i).copied().unwrap_or(f32::INFINITY)
    }

    #[inline]
    fn is_blocked(&self, i: usize) -> bool {
        self.state.get(i).is_none_or(|&s| s == BLOCKED)
    }

    /// Known value of diagonal neighbour `d` of a cell, unless the two cells between them
    /// (`o1`, `o2`) are both blocked: the front must not leak through a diagonal wall.
    #[inline]
    fn diagonal_t(&self, d: usize, o1: usize, o2: usize) -> f32 {
        let t = self.known_t(d);
        // The blocked test is only worth its two loads when the neighbour is known.
        if t.is_finite() && self.is_blocked(o1) && self.is_blocked(o2) {
            f32::INFINITY
        } else {
            t
        }
    }

    /// Arrival time at local cell `j` from its known neighbours: the better of the axis-aligned
    /// stencil and the 45-degree-rotated one. The rotated stencil makes diagonal directions as
    /// exact as axis-aligned ones, which first-order FMM alone gets up to 20 % wrong.
    /// Returns infinity without solving when no stencil can beat `current` (the cell's value
    /// in the band): each stencil's result is at least its smaller input plus
    /// spacing / sqrt 2, and the square roots are the solver's most expensive part.
    #[inline]
    fn solve_at(&self, j: usize, h: f32, current: f32) -> f32 {
        let s = self.stride;
        let (w, e, n, so) = (j.wrapping_sub(1), j + 1, j + s, j.wrapping_sub(s));
        let (ne, sw) = (j + s + 1, j.wrapping_sub(s + 1));
        let (se, nw) = (j.wrapping_sub(s).wrapping_add(1), (j + s).wrapping_sub(1));
        let a = min_f32(self.known_t(w), self.known_t(e));
        let b = min_f32(self.known_t(n), self.known_t(so));
        let d1 = min_f32(self.diagonal_t(ne, e, n), self.diagonal_t(sw, w, so));
        let d2 = min_f32(self.diagonal_t(se, e, so), self.diagonal_t(nw, w, n));
        let bound = min_f32(
            min_f32(a, b) + h * std::f32::consts::FRAC_1_SQRT_2,
            min_f32(d1, d2) + h,
        );
        if bound >= current {
            return f32::INFINITY;
        }
        let axis = upwind(a, b, h);
        let diag = upwind(d1, d2, h * std::f32::consts::SQRT_2);
        min_f32(axis, diag)
    }
}

/// Reusable FMM buffers; hold one per planner and call [`FmmWorkspace::compute`] every step.
#[derive(Debug, Clone)]
pub struct FmmWorkspace {
    field: DistanceField,
    band: NarrowBand,
}

impl Default for FmmWorkspace {
    fn default() -> Self {
        Self::new()
    }
}

impl FmmWorkspace {
    pub fn new() -> Self {
        Self {
            field: DistanceField::empty(),
            band: NarrowBand::default(),
        }
    }

    /// The result of the last [`FmmWorkspace::compute`].
    pub fn field(&self) -> &DistanceField {
        &self.field
    }

    /// See [`DistanceField::compute`]; reuses this workspace's buffers.
    pub fn compute<M: TraversableMask>(
        &mut self,
        mask: &M,
        source_cell: (usize, usize),
        max_distance_m: Option<f32>,
    ) -> Result<&DistanceField, MappingError> {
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
        self.prepare(mask, geometry, region, source_cell);
        let Some(src) = self.field.local_index(sx, sy) else {
            return Err(MappingError::CellOutOfRange { ix: sx, iy: sy });
        };
        self.band.push_or_decrease(src, 0.0);
        self.seed_near_source(source_cell);
        self.march(max_m);
        Ok(&self.field)
    }

    /// Sizes the buffers for `region` and copies traversability in, so the march itself never
    /// calls back into the mask.
    fn prepare<M: TraversableMask>(
        &mut self,
        mask: &M,
        geometry: GridGeometry,
        region: CellRect,
        source: (usize, usize),
    ) {
        let f = &mut self.field;
        f.geometry = geometry;
        f.region = region;
        f.source = source;
        let w = region.width();
        f.stride = w + 2;
        let n = f.stride * (region.height() + 2);
        f.t_m.clear();
        f.t_m.resize(n, f32::INFINITY);
        f.state.clear();
        f.state.resize(n, BLOCKED);
        for (y, iy) in (region.y0..region.y1).enumerate() {
            let start = (y + 1) * f.stride + 1;
            let Some(row) = f.state.get_mut(start..start + w) else {
                continue;
            };
            for (s, open) in row
                .iter_mut()
                .zip(mask.traversable_row(iy, region.x0, region.x1))
            {
                if open {
                    *s = FAR;
                }
            }
        }
        self.band.reset(n);
    }

    /// Seeds cells in direct view of the source, within a few cells, with their exact
    /// distance. The point source is where first-order marching makes most of its error (the
    /// front is most curved there), and everything downstream inherits it.
    fn seed_near_source(&mut self, (sx, sy): (usize, usize)) {
        let f = &mut self.field;
        let h = f.geometry.cell_m;
        let r = SEED_RADIUS_CELLS as i64;
        for dy in -r..=r {
            for dx in -r..=r {
                let d2 = dx * dx + dy * dy;
                if d2 == 0 || d2 > r * r {
                    continue;
                }
                let (Some(ix), Some(iy)) = (
                    sx.checked_add_signed(dx as isize),
                    sy.checked_add_signed(dy as isize),
                ) else {
                    continue;
                };
                let Some(j) = f.local_index(ix, iy) else {
                    continue;
                };
                let start = [sx as f32 + 0.5, sy as f32 + 0.5];
                let end = [ix as f32 + 0.5, iy as f32 + 0.5];
                let field: &DistanceField = f;
                let visible = walk_cells(start, end, |x, y| {
                    (x, y) == (sx as i64, sy as i64)
                        || match (usize::try_from(x), usize::try_from(y)) {
                            (Ok(cx), Ok(cy)) => field
                                .local_index(cx, cy)
                                .is_some_and(|k| !field.is_blocked(k)),
                            _ => false,
                        }
                });
                if !visible {
                    continue;
                }
                self.band.push_or_decrease(j, (d2 as f32).sqrt() * h);
            }
        }
    }

    /// Accepts cells in order of distance. An accepted cell re-solves only its four
    /// orthogonal neighbours, although the solve reads all eight: a diagonal neighbour is
    /// re-solved anyway when either orthogonal cell between them is accepted later, and when
    /// both were accepted earlier their axis stencil already gives it at most the later cell's
    /// value plus one cell, which the diagonal stencil through that cell can rarely beat. This
    /// halves the solves; the accuracy tests below are unchanged by it.
    fn march(&mut self, max_m: f32) {
        let f = &mut self.field;
        let h = f.geometry.cell_m;
        let s = f.stride as isize;
        let offsets = [-1, 1, -s, s];
        while let Some((i, t_i)) = self.band.pop() {
            if t_i > max_m {
                break;
            }
            if let (Some(st), Some(t)) = (f.state.get_mut(i), f.t_m.get_mut(i)) {
                *st = KNOWN;
                *t = t_i;
            }
            for off in offsets {
                // Popped cells are interior, so neighbours stay inside the padded buffer.
                let j = i.wrapping_add_signed(off);
                if f.state.get(j) != Some(&FAR) {
                    continue;
                }
                let current = self.band.value(j).unwrap_or(f32::INFINITY);
                let t_new = f.solve_at(j, h, current);
                if t_new.is_finite() {
                    self.band.push_or_decrease(j, t_new);
                }
            }
        }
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

/// First-order upwind solution of `|grad T| = 1` from the best known neighbour per axis,
/// `h` being the neighbour spacing. Written without branches: whether the two-sided update
/// applies is data-dependent and mispredicted often enough to dominate the solver.
#[inline]
fn upwind(a: f32, b: f32, h: f32) -> f32 {
    let lo = min_f32(a, b);
    let hi = if a < b { b } else { a };
    let d = hi - lo;
    // With hi infinite, d is infinite (or NaN when both are), the comparison below fails and
    // the one-sided value is chosen; the clamp only keeps the unused branch finite.
    let two_sided = 0.5 * (lo + hi + (2.0 * h * h - d * d).max(0.0).sqrt());
    let one_sided = lo + h;
    if d < h { two_sided } else { one_sided }
}

/// `f32::min` without its NaN handling: distances here are never NaN.
#[inline]
fn min_f32(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

#[cfg(test)]
mod tests;
