//! The top-down occupancy grid and its inflated traversability layer.
//!
//! Two byte-sized layers keep an 800x800 grid under 2 MiB: the cell state (`u8`) and, per cell,
//! the number of obstacle cells within the agent radius (`u16`). Keeping the count instead of a
//! flag lets obstacles be removed again (the robot's own footprint) without re-stamping the
//! neighbourhood.

use super::MappingError;

/// Largest side accepted, so that cell indices always fit in `u32` and memory stays bounded.
const MAX_SIZE_CELLS: usize = 8192;
/// Keeps the stamped disk small enough that a `u16` neighbour count can never overflow.
const MAX_INFLATION_RADIUS_CELLS: f32 = 100.0;
/// Agent radius of the usual ObjectNav embodiment; callers with another robot pass their own.
pub const DEFAULT_INFLATION_RADIUS_M: f32 = 0.18;

/// Size and resolution of a square grid.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GridSpec {
    pub size_cells: usize,
    pub cell_m: f32,
}

impl Default for GridSpec {
    fn default() -> Self {
        Self {
            size_cells: 800,
            cell_m: 0.05,
        }
    }
}

/// State of one cell. Stored as its `u8` discriminant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Cell {
    Unknown = 0,
    Free = 1,
    Obstacle = 2,
}

impl Cell {
    #[inline]
    fn from_u8(v: u8) -> Self {
        match v {
            1 => Cell::Free,
            2 => Cell::Obstacle,
            _ => Cell::Unknown,
        }
    }

    /// A cell is explored once any sensor reading has said something about it.
    #[inline]
    pub fn is_explored(self) -> bool {
        self != Cell::Unknown
    }
}

/// Half-open rectangle of cells `[x0, x1) x [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CellRect {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl CellRect {
    pub fn width(&self) -> usize {
        self.x1.saturating_sub(self.x0)
    }

    pub fn height(&self) -> usize {
        self.y1.saturating_sub(self.y0)
    }

    pub fn is_empty(&self) -> bool {
        self.width() == 0 || self.height() == 0
    }

    pub fn contains(&self, ix: usize, iy: usize) -> bool {
        ix >= self.x0 && ix < self.x1 && iy >= self.y0 && iy < self.y1
    }

    /// Grows by `margin` cells on every side, clipped to a `width` x `height` grid.
    pub fn expanded(&self, margin: usize, width: usize, height: usize) -> Self {
        Self {
            x0: self.x0.saturating_sub(margin),
            y0: self.y0.saturating_sub(margin),
            x1: self.x1.saturating_add(margin).min(width),
            y1: self.y1.saturating_add(margin).min(height),
        }
    }

    /// Smallest rectangle holding both this one and cell `(ix, iy)`.
    pub fn including(&self, ix: usize, iy: usize) -> Self {
        Self {
            x0: self.x0.min(ix),
            y0: self.y0.min(iy),
            x1: self.x1.max(ix.saturating_add(1)),
            y1: self.y1.max(iy.saturating_add(1)),
        }
    }
}

/// Where a grid of cells sits in the world; shared by the occupancy grid and plain masks so that
/// planners can answer in metres whatever they planned on.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GridGeometry {
    pub width_cells: usize,
    pub height_cells: usize,
    pub cell_m: f32,
    /// World xy of the outer corner of cell (0, 0).
    pub origin_xy_m: [f32; 2],
}

impl GridGeometry {
    /// Continuous cell coordinates, where cell `(i, j)` spans `[i, i + 1) x [j, j + 1)`.
    #[inline]
    pub fn world_to_cell_f(&self, xy_m: [f32; 2]) -> [f32; 2] {
        [
            (xy_m[0] - self.origin_xy_m[0]) / self.cell_m,
            (xy_m[1] - self.origin_xy_m[1]) / self.cell_m,
        ]
    }

    /// The cell holding a world point, `None` outside the grid (or for non-finite input).
    #[inline]
    pub fn world_to_cell(&self, xy_m: [f32; 2]) -> Option<(usize, usize)> {
        let [fx, fy] = self.world_to_cell_f(xy_m);
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (ix, iy) = (fx as usize, fy as usize);
        (ix < self.width_cells && iy < self.height_cells).then_some((ix, iy))
    }

    #[inline]
    pub fn cell_center_m(&self, ix: usize, iy: usize) -> [f32; 2] {
        [
            self.origin_xy_m[0] + (ix as f32 + 0.5) * self.cell_m,
            self.origin_xy_m[1] + (iy as f32 + 0.5) * self.cell_m,
        ]
    }

    #[inline]
    pub fn contains(&self, ix: usize, iy: usize) -> bool {
        ix < self.width_cells && iy < self.height_cells
    }

    pub fn full_rect(&self) -> CellRect {
        CellRect {
            x0: 0,
            y0: 0,
            x1: self.width_cells,
            y1: self.height_cells,
        }
    }
}

/// Square occupancy grid with sticky obstacles and an incrementally maintained inflation layer.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct OccupancyGrid {
    spec: GridSpec,
    geometry: GridGeometry,
    inflation_radius_m: f32,
    cells: Vec<u8>,
    /// Obstacle cells within the inflation radius of each cell (itself included).
    obstacle_near: Vec<u16>,
    /// Offsets of the inflation disk, precomputed because every new obstacle stamps it.
    disk: Vec<(i32, i32)>,
    explored: usize,
    obstacles: usize,
    /// Conservative bounding box of explored cells; never shrinks.
    explored_box: Option<CellRect>,
}

impl OccupancyGrid {
    /// A grid of `spec` centred on `center_xy_m`, inflated by [`DEFAULT_INFLATION_RADIUS_M`].
    pub fn new(spec: GridSpec, center_xy_m: [f32; 2]) -> Result<Self, MappingError> {
        Self::with_inflation(spec, center_xy_m, DEFAULT_INFLATION_RADIUS_M)
    }

    /// Like [`OccupancyGrid::new`], with the agent radius used for traversability.
    pub fn with_inflation(
        spec: GridSpec,
        center_xy_m: [f32; 2],
        inflation_radius_m: f32,
    ) -> Result<Self, MappingError> {
        if spec.size_cells == 0 || spec.size_cells > MAX_SIZE_CELLS {
            return Err(MappingError::InvalidGridSpec(
                "size_cells must be in 1..=8192",
            ));
        }
        if !(spec.cell_m.is_finite() && spec.cell_m > 0.0) {
            return Err(MappingError::InvalidGridSpec(
                "cell_m must be finite and positive",
            ));
        }
        if !(center_xy_m[0].is_finite() && center_xy_m[1].is_finite()) {
            return Err(MappingError::InvalidGridSpec("center must be finite"));
        }
        let radius_cells = inflation_radius_m / spec.cell_m;
        if !(radius_cells.is_finite() && radius_cells >= 0.0)
            || radius_cells > MAX_INFLATION_RADIUS_CELLS
        {
            return Err(MappingError::InvalidParam(
                "inflation_radius_m must be >= 0 and at most 100 cells",
            ));
        }
        let half_m = spec.size_cells as f32 * spec.cell_m / 2.0;
        let geometry = GridGeometry {
            width_cells: spec.size_cells,
            height_cells: spec.size_cells,
            cell_m: spec.cell_m,
            origin_xy_m: [center_xy_m[0] - half_m, center_xy_m[1] - half_m],
        };
        let n = spec.size_cells * spec.size_cells;
        Ok(Self {
            spec,
            geometry,
            inflation_radius_m,
            cells: vec![Cell::Unknown as u8; n],
            obstacle_near: vec![0; n],
            disk: disk_offsets(radius_cells),
            explored: 0,
            obstacles: 0,
            explored_box: None,
        })
    }

    pub fn spec(&self) -> GridSpec {
        self.spec
    }

    pub fn geometry(&self) -> GridGeometry {
        self.geometry
    }

    pub fn size_cells(&self) -> usize {
        self.spec.size_cells
    }

    pub fn cell_m(&self) -> f32 {
        self.spec.cell_m
    }

    pub fn inflation_radius_m(&self) -> f32 {
        self.inflation_radius_m
    }

    #[inline]
    pub fn world_to_cell(&self, xy_m: [f32; 2]) -> Option<(usize, usize)> {
        self.geometry.world_to_cell(xy_m)
    }

    #[inline]
    pub fn cell_center_m(&self, ix: usize, iy: usize) -> [f32; 2] {
        self.geometry.cell_center_m(ix, iy)
    }

    #[inline]
    fn index(&self, ix: usize, iy: usize) -> Option<usize> {
        let n = self.spec.size_cells;
        (ix < n && iy < n).then(|| iy * n + ix)
    }

    /// `None` outside the grid.
    #[inline]
    pub fn get(&self, ix: usize, iy: usize) -> Option<Cell> {
        let i = self.index(ix, iy)?;
        self.cells.get(i).map(|&v| Cell::from_u8(v))
    }

    /// Outside the grid counts as unexplored, so callers can probe neighbours without care.
    #[inline]
    pub fn is_explored(&self, ix: usize, iy: usize) -> bool {
        self.get(ix, iy).is_some_and(Cell::is_explored)
    }

    /// Free, and no obstacle within the inflation radius: where the agent's centre may go.
    #[inline]
    pub fn traversable(&self, ix: usize, iy: usize) -> bool {
        let Some(i) = self.index(ix, iy) else {
            return false;
        };
        self.cells.get(i) == Some(&(Cell::Free as u8)) && self.obstacle_near.get(i) == Some(&0)
    }

    /// [`OccupancyGrid::traversable`] for cells `x0..x1` of row `iy`, read as two slices;
    /// empty when the run leaves the grid.
    pub fn traversable_run(&self, iy: usize, x0: usize, x1: usize) -> impl Iterator<Item = bool> {
        let n = self.spec.size_cells;
        let run = (iy < n && x0 <= x1 && x1 <= n).then(|| iy * n + x0..iy * n + x1);
        let cells = run.clone().and_then(|r| self.cells.get(r)).unwrap_or(&[]);
        let near = run.and_then(|r| self.obstacle_near.get(r)).unwrap_or(&[]);
        cells
            .iter()
            .zip(near)
            .map(|(&c, &k)| c == Cell::Free as u8 && k == 0)
    }

    /// Raw setter, obstacles included; returns whether the cell changed. Mapping code should
    /// prefer [`OccupancyGrid::mark_free_if_unknown`] and [`OccupancyGrid::mark_obstacle`],
    /// which keep obstacles sticky.
    pub fn set(&mut self, ix: usize, iy: usize, cell: Cell) -> bool {
        let Some(i) = self.index(ix, iy) else {
            return false;
        };
        let Some(&old_raw) = self.cells.get(i) else {
            return false;
        };
        let old = Cell::from_u8(old_raw);
        if old == cell {
            return false;
        }
        if let Some(slot) = self.cells.get_mut(i) {
            *slot = cell as u8;
        }
        match (old.is_explored(), cell.is_explored()) {
            (false, true) => {
                self.explored += 1;
                self.grow_box(ix, iy);
            }
            (true, false) => self.explored = self.explored.saturating_sub(1),
            _ => {}
        }
        if old == Cell::Obstacle {
            self.obstacles = self.obstacles.saturating_sub(1);
            self.stamp(ix, iy, false);
        }
        if cell == Cell::Obstacle {
            self.obstacles += 1;
            self.stamp(ix, iy, true);
        }
        true
    }

    /// Unknown becomes Free; anything else stays. Returns whether the cell was newly explored.
    #[inline]
    pub fn mark_free_if_unknown(&mut self, ix: usize, iy: usize) -> bool {
        match self.get(ix, iy) {
            Some(Cell::Unknown) => self.set(ix, iy, Cell::Free),
            _ => false,
        }
    }

    /// Returns whether the cell became an obstacle just now.
    #[inline]
    pub fn mark_obstacle(&mut self, ix: usize, iy: usize) -> bool {
        self.set(ix, iy, Cell::Obstacle)
    }

    /// Marks a world point as an obstacle (e.g. a detected collision); `false` outside the grid.
    pub fn mark_obstacle_at(&mut self, xy_m: [f32; 2]) -> bool {
        match self.world_to_cell(xy_m) {
            Some((ix, iy)) => self.mark_obstacle(ix, iy),
            None => false,
        }
    }

    /// The robot occupies its footprint, so nothing there can be an obstacle: this is the one
    /// place where obstacles are cleared. Returns how many cells changed.
    pub fn force_free_disk(&mut self, center_xy_m: [f32; 2], radius_m: f32) -> usize {
        if !(radius_m.is_finite() && radius_m >= 0.0) {
            return 0;
        }
        let [cx, cy] = self.geometry.world_to_cell_f(center_xy_m);
        if !(cx.is_finite() && cy.is_finite()) {
            return 0;
        }
        let r = radius_m / self.spec.cell_m;
        let n = self.spec.size_cells as f32;
        // Clamp to the grid before converting, so far-away centres cost nothing.
        let x0 = (cx - r).floor().clamp(0.0, n) as usize;
        let x1 = (cx + r).ceil().clamp(0.0, n) as usize;
        let y0 = (cy - r).floor().clamp(0.0, n) as usize;
        let y1 = (cy + r).ceil().clamp(0.0, n) as usize;
        let mut changed = 0;
        for iy in y0..y1 {
            for ix in x0..x1 {
                let dx = ix as f32 + 0.5 - cx;
                let dy = iy as f32 + 0.5 - cy;
                if dx * dx + dy * dy <= r * r && self.set(ix, iy, Cell::Free) {
                    changed += 1;
                }
            }
        }
        // A footprint smaller than a cell still frees the cell the robot stands in.
        if let Some((ix, iy)) = self.world_to_cell(center_xy_m)
            && self.set(ix, iy, Cell::Free)
        {
            changed += 1;
        }
        changed
    }

    pub fn explored_cells(&self) -> usize {
        self.explored
    }

    pub fn obstacle_cells(&self) -> usize {
        self.obstacles
    }

    pub fn explored_area_m2(&self) -> f32 {
        self.explored as f32 * self.spec.cell_m * self.spec.cell_m
    }

    /// Bounding box of every cell that was ever explored; lets frontier search and planning
    /// skip the (usually vast) unexplored part of the grid.
    pub fn explored_bbox(&self) -> Option<CellRect> {
        self.explored_box
    }

    /// The cell states (`Cell as u8`) of `rect` clipped to the grid, row by row from its
    /// bottom row (`y0`), `width` bytes a row: one copy per row, so taking a map sketch
    /// every frame stays cheap.
    pub fn cell_codes(&self, rect: CellRect) -> (CellRect, Vec<u8>) {
        let n = self.spec.size_cells;
        let r = CellRect {
            x0: rect.x0.min(n),
            y0: rect.y0.min(n),
            x1: rect.x1.min(n),
            y1: rect.y1.min(n),
        };
        let mut out = Vec::with_capacity(r.width() * r.height());
        if !r.is_empty() {
            for iy in r.y0..r.y1 {
                if let Some(row) = self.cells.get(iy * n + r.x0..iy * n + r.x1) {
                    out.extend_from_slice(row);
                }
            }
        }
        (r, out)
    }

    /// Heap bytes held by the grid's layers.
    pub fn bytes_used(&self) -> usize {
        self.cells.capacity()
            + self.obstacle_near.capacity() * std::mem::size_of::<u16>()
            + self.disk.capacity() * std::mem::size_of::<(i32, i32)>()
            + std::mem::size_of::<Self>()
    }

    /// Whether a grid rebuilt from saved bytes (navigator snapshots) has the shape
    /// [`OccupancyGrid::with_inflation`] gives a grid of its spec and radius: a valid spec,
    /// square geometry of that size and cell, both layers `size_cells²` long, the inflation
    /// disk of its radius, counters and the explored box within the grid. The cell contents
    /// are not checked.
    pub(crate) fn check_shape(&self) -> Result<(), &'static str> {
        let spec = self.spec;
        if spec.size_cells == 0 || spec.size_cells > MAX_SIZE_CELLS {
            return Err("grid size out of range");
        }
        if !(spec.cell_m.is_finite() && spec.cell_m > 0.0) {
            return Err("grid cell size not finite and positive");
        }
        let g = self.geometry;
        if g.width_cells != spec.size_cells
            || g.height_cells != spec.size_cells
            || g.cell_m.to_bits() != spec.cell_m.to_bits()
            || !g.origin_xy_m.iter().all(|v| v.is_finite())
        {
            return Err("grid geometry does not match its spec");
        }
        let n = spec.size_cells * spec.size_cells;
        if self.cells.len() != n || self.obstacle_near.len() != n {
            return Err("grid layers are not size_cells² long");
        }
        let radius_cells = self.inflation_radius_m / spec.cell_m;
        if !(radius_cells.is_finite() && radius_cells >= 0.0)
            || radius_cells > MAX_INFLATION_RADIUS_CELLS
            || self.disk != disk_offsets(radius_cells)
        {
            return Err("grid inflation disk does not match its radius");
        }
        if self.explored > n || self.obstacles > n {
            return Err("grid counters exceed its cells");
        }
        if self.explored_box.is_some_and(|b| {
            b.x0 > b.x1 || b.y0 > b.y1 || b.x1 > spec.size_cells || b.y1 > spec.size_cells
        }) {
            return Err("grid explored box outside the grid");
        }
        Ok(())
    }

    fn grow_box(&mut self, ix: usize, iy: usize) {
        self.explored_box = Some(match self.explored_box {
            Some(b) => b.including(ix, iy),
            None => CellRect {
                x0: ix,
                y0: iy,
                x1: ix + 1,
                y1: iy + 1,
            },
        });
    }

    fn stamp(&mut self, ix: usize, iy: usize, add: bool) {
        let n = self.spec.size_cells as i64;
        for &(dx, dy) in &self.disk {
            let x = ix as i64 + i64::from(dx);
            let y = iy as i64 + i64::from(dy);
            if x < 0 || y < 0 || x >= n || y >= n {
                continue;
            }
            if let Some(c) = self.obstacle_near.get_mut((y * n + x) as usize) {
                *c = if add {
                    c.saturating_add(1)
                } else {
                    c.saturating_sub(1)
                };
            }
        }
    }
}

/// Cell offsets whose centres lie within `radius_cells` of the origin cell's centre.
fn disk_offsets(radius_cells: f32) -> Vec<(i32, i32)> {
    let r = radius_cells.floor() as i32;
    let r2 = radius_cells * radius_cells;
    let mut out = Vec::new();
    for dy in -r..=r {
        for dx in -r..=r {
            if (dx * dx + dy * dy) as f32 <= r2 {
                out.push((dx, dy));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests;
