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
mod tests {
    use super::*;
    use crate::mapping::grid::{Cell, GridSpec};
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    fn heap_key(t: f32, index: usize) -> u64 {
        (u64::from(t.to_bits()) << 32) | index as u64
    }

    fn open_mask(n: usize) -> Vec<bool> {
        vec![true; n * n]
    }

    fn euclid(a: (usize, usize), b: (usize, usize)) -> f32 {
        let dx = a.0 as f32 - b.0 as f32;
        let dy = a.1 as f32 - b.1 as f32;
        (dx * dx + dy * dy).sqrt()
    }

    /// 8-connected Dijkstra on the same mask, diagonal moves only between traversable
    /// orthogonal neighbours (no corner cutting), in cells.
    fn dijkstra8(data: &[bool], n: usize, src: (usize, usize)) -> Vec<f32> {
        let mut dist = vec![f32::INFINITY; n * n];
        let mut heap = BinaryHeap::new();
        dist[src.1 * n + src.0] = 0.0;
        heap.push(Reverse(heap_key(0.0, src.1 * n + src.0)));
        let free = |x: i64, y: i64| {
            x >= 0
                && y >= 0
                && (x as usize) < n
                && (y as usize) < n
                && data[y as usize * n + x as usize]
        };
        while let Some(Reverse(k)) = heap.pop() {
            let i = (k & 0xFFFF_FFFF) as usize;
            let d = f32::from_bits((k >> 32) as u32);
            if d > dist[i] {
                continue;
            }
            let (x, y) = ((i % n) as i64, (i / n) as i64);
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    if (dx, dy) == (0, 0) || !free(x + dx, y + dy) {
                        continue;
                    }
                    if dx != 0 && dy != 0 && !(free(x + dx, y) && free(x, y + dy)) {
                        continue;
                    }
                    let step = if dx != 0 && dy != 0 {
                        std::f32::consts::SQRT_2
                    } else {
                        1.0
                    };
                    let j = (y + dy) as usize * n + (x + dx) as usize;
                    if d + step < dist[j] {
                        dist[j] = d + step;
                        heap.push(Reverse(heap_key(d + step, j)));
                    }
                }
            }
        }
        dist
    }

    #[test]
    fn open_space_matches_euclidean() {
        let n = 101;
        let data = open_mask(n);
        let mask = BoolMask::new(n, n, 1.0, [0.0, 0.0], &data).unwrap();
        let src = (50, 50);
        let field = DistanceField::compute(&mask, src, None).unwrap();
        let mut worst = 0.0f32;
        for iy in 0..n {
            for ix in 0..n {
                let e = euclid(src, (ix, iy));
                let t = field.distance_m(ix, iy).unwrap();
                if e > 10.0 {
                    worst = worst.max((t - e).abs() / e);
                }
            }
        }
        assert!(worst < 0.03, "worst relative error {worst}");
    }

    #[test]
    fn bounded_by_dijkstra_and_euclidean() {
        let n = 80;
        let mut data = open_mask(n);
        // A few blocks and an L-shaped wall.
        for (x0, y0, x1, y1) in [
            (20, 10, 25, 40),
            (40, 30, 70, 33),
            (10, 55, 50, 58),
            (55, 5, 58, 25),
        ] {
            for y in y0..y1 {
                for x in x0..x1 {
                    data[y * n + x] = false;
                }
            }
        }
        let mask = BoolMask::new(n, n, 0.1, [0.0, 0.0], &data).unwrap();
        let src = (5, 5);
        let field = DistanceField::compute(&mask, src, None).unwrap();
        let dij = dijkstra8(&data, n, src);
        for iy in 0..n {
            for ix in 0..n {
                let d = dij[iy * n + ix];
                match field.distance_m(ix, iy) {
                    Some(t) => {
                        let t_cells = t / 0.1;
                        assert!(
                            t_cells <= d + 1e-3,
                            "({ix},{iy}) fmm {t_cells} > dijkstra {d}"
                        );
                        assert!(
                            t_cells >= euclid(src, (ix, iy)) - 1e-3,
                            "({ix},{iy}) below euclidean"
                        );
                    }
                    None => assert!(!d.is_finite() || !data[iy * n + ix]),
                }
            }
        }
    }

    #[test]
    fn wall_with_gap_is_geodesic() {
        let n = 120;
        let mut data = open_mask(n);
        // Vertical wall at x = 60 with a gap at y in [88, 92).
        for y in 0..n {
            if !(88..92).contains(&y) {
                data[y * n + 60] = false;
                data[y * n + 61] = false;
            }
        }
        let mask = BoolMask::new(n, n, 0.05, [0.0, 0.0], &data).unwrap();
        let src = (30, 40);
        let field = DistanceField::compute(&mask, src, None).unwrap();
        let gap = [60.5f32, 89.5];
        for t in [(90usize, 40usize), (100, 20), (75, 60)] {
            let leg =
                |a: [f32; 2], b: [f32; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            let analytic =
                leg([src.0 as f32, src.1 as f32], gap) + leg(gap, [t.0 as f32, t.1 as f32]);
            let got = field.distance_m(t.0, t.1).unwrap() / 0.05;
            assert!(
                ((got - analytic) / analytic).abs() < 0.05,
                "{t:?}: {got} vs {analytic}"
            );
        }
    }

    #[test]
    fn unreachable_and_capped_cells_are_none() {
        let n = 40;
        let mut data = open_mask(n);
        // A closed box around (30, 30).
        for i in 25..36 {
            data[25 * n + i] = false;
            data[35 * n + i] = false;
            data[i * n + 25] = false;
            data[i * n + 35] = false;
        }
        let mask = BoolMask::new(n, n, 1.0, [0.0, 0.0], &data).unwrap();
        let field = DistanceField::compute(&mask, (5, 5), None).unwrap();
        assert_eq!(field.distance_m(30, 30), None);
        assert_eq!(field.distance_m(25, 30), None);
        assert_eq!(field.distance_m(40, 0), None);
        assert_eq!(field.distance_m(5, 5), Some(0.0));
        let capped = DistanceField::compute(&mask, (5, 5), Some(10.0)).unwrap();
        assert!(capped.distance_m(10, 5).is_some());
        assert_eq!(capped.distance_m(20, 5), None);
        assert!(DistanceField::compute(&mask, (40, 0), None).is_err());
    }

    #[test]
    fn grid_mask_restricts_to_explored_box_and_reuses_workspace() {
        let mut grid = OccupancyGrid::new(GridSpec::default(), [0.0, 0.0]).unwrap();
        for iy in 390..420 {
            for ix in 380..430 {
                grid.set(ix, iy, Cell::Free);
            }
        }
        let mut ws = FmmWorkspace::new();
        let field = ws.compute(&grid, (400, 400), None).unwrap();
        let r = field.region();
        assert_eq!((r.x0, r.y0, r.x1, r.y1), (379, 389, 431, 421));
        // 10 cells along x at 5 cm.
        let d = field.distance_m(410, 400).unwrap();
        assert!((d - 0.5).abs() < 1e-4, "{d}");
        // Free cells at the edge of the patch are reached; the unknown beyond is not.
        assert!(field.distance_m(380, 400).is_some());
        assert_eq!(field.distance_m(379, 400), None);
        // Second call with a source outside the explored box still works.
        let field = ws.compute(&grid, (10, 10), None).unwrap();
        assert_eq!(field.distance_m(10, 10), Some(0.0));
        assert_eq!(field.distance_m(400, 400), None);
    }
}
