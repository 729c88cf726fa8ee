//! Top-down PNG of a session's map for operators and the dashboard: one pixel per cell,
//! north (+y) up.

use super::navigator::MapImage;
use crate::mapping::{Cell, CellRect, GridSpec, OccupancyGrid};

pub struct Overlay<'a> {
    pub trajectory: &'a [[f32; 2]],
    pub frontiers: &'a [[f32; 2]],
    pub target: Option<[f32; 2]>,
    pub goals: &'a [[f32; 2]],
    pub rejected: &'a [[f32; 2]],
}

const UNKNOWN: [u8; 3] = [128, 128, 128];
const FREE: [u8; 3] = [255, 255, 255];
const OBSTACLE: [u8; 3] = [20, 20, 20];
const TRAJECTORY: [u8; 3] = [40, 90, 230];
const FRONTIER: [u8; 3] = [30, 180, 60];
const TARGET: [u8; 3] = [160, 30, 200];
const AGENT: [u8; 3] = [230, 30, 30];
const GOAL: [u8; 3] = [255, 150, 0];
const REJECTED: [u8; 3] = [120, 60, 0];

struct Canvas {
    n: usize,
    rgb: Vec<u8>,
    origin: [f32; 2],
    cell_m: f32,
}

impl Canvas {
    /// Image row 0 is the grid's top row (largest y).
    fn put(&mut self, ix: usize, iy: usize, c: [u8; 3]) {
        if ix >= self.n || iy >= self.n {
            return;
        }
        let row = self.n - 1 - iy;
        let i = (row * self.n + ix) * 3;
        if let Some(px) = self.rgb.get_mut(i..i + 3) {
            px.copy_from_slice(&c);
        }
    }

    fn dot(&mut self, xy: [f32; 2], radius: i64, c: [u8; 3]) {
        let fx = (xy[0] - self.origin[0]) / self.cell_m;
        let fy = (xy[1] - self.origin[1]) / self.cell_m;
        if !(fx.is_finite() && fy.is_finite()) {
            return;
        }
        let (cx, cy) = (fx.floor() as i64, fy.floor() as i64);
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                if dx * dx + dy * dy <= radius * radius {
                    let (x, y) = (cx + dx, cy + dy);
                    if x >= 0 && y >= 0 {
                        self.put(x as usize, y as usize, c);
                    }
                }
            }
        }
    }
}

/// Everything a map image is drawn from, copied out of the navigator: the explored part
/// of the grid and the overlay. Taking one is a copy of the explored rows and the overlay
/// points; [`MapSketch::render`] does the painting and the PNG encode, so whoever holds
/// a sketch can render it away from the navigator (the session actor publishes one per
/// frame and readers render it).
#[derive(Debug, Clone, PartialEq)]
pub struct MapSketch {
    side: usize,
    origin: [f32; 2],
    cell_m: f32,
    /// The explored rectangle `cells` covers (empty before anything is explored).
    explored: CellRect,
    /// `Cell as u8` of every cell in `explored`, row by row from its bottom row.
    cells: Vec<u8>,
    trajectory: Vec<[f32; 2]>,
    frontiers: Vec<[f32; 2]>,
    target: Option<[f32; 2]>,
    goals: Vec<[f32; 2]>,
    rejected: Vec<[f32; 2]>,
}

/// Copies what [`MapSketch::render`] needs out of the grid and the overlay.
pub fn sketch(grid: Option<&OccupancyGrid>, spec: GridSpec, overlay: &Overlay<'_>) -> MapSketch {
    let (origin, cell_m) = match grid {
        Some(g) => (g.geometry().origin_xy_m, g.cell_m()),
        None => ([0.0, 0.0], spec.cell_m),
    };
    let none = CellRect {
        x0: 0,
        y0: 0,
        x1: 0,
        y1: 0,
    };
    let (explored, cells) = match grid.and_then(|g| g.explored_bbox().map(|b| (g, b))) {
        Some((g, b)) => g.cell_codes(b),
        None => (none, Vec::new()),
    };
    MapSketch {
        side: spec.size_cells,
        origin,
        cell_m,
        explored,
        cells,
        trajectory: overlay.trajectory.to_vec(),
        frontiers: overlay.frontiers.to_vec(),
        target: overlay.target,
        goals: overlay.goals.to_vec(),
        rejected: overlay.rejected.to_vec(),
    }
}

impl MapSketch {
    /// Paints the map (one pixel per cell, north up, overlay on top) and encodes it as PNG.
    pub fn render(&self) -> MapImage {
        let n = self.side;
        let mut canvas = Canvas {
            n,
            rgb: UNKNOWN.repeat(n * n),
            origin: self.origin,
            cell_m: self.cell_m,
        };
        let b = self.explored;
        let w = b.width();
        if w > 0 {
            for (row, iy) in self.cells.chunks_exact(w).zip(b.y0..b.y1) {
                for (&code, ix) in row.iter().zip(b.x0..b.x1) {
                    if code == Cell::Free as u8 {
                        canvas.put(ix, iy, FREE);
                    } else if code == Cell::Obstacle as u8 {
                        canvas.put(ix, iy, OBSTACLE);
                    }
                }
            }
        }
        for p in &self.frontiers {
            canvas.dot(*p, 2, FRONTIER);
        }
        for p in &self.trajectory {
            canvas.dot(*p, 0, TRAJECTORY);
        }
        for p in &self.rejected {
            canvas.dot(*p, 3, REJECTED);
        }
        for p in &self.goals {
            canvas.dot(*p, 3, GOAL);
        }
        if let Some(t) = self.target {
            canvas.dot(t, 3, TARGET);
        }
        if let Some(p) = self.trajectory.last() {
            canvas.dot(*p, 3, AGENT);
        }
        MapImage {
            png: encode_png(n, &canvas.rgb),
            origin_x_m: f64::from(self.origin[0]),
            origin_y_m: f64::from(self.origin[1]),
            cell_m: f64::from(self.cell_m),
        }
    }
}

fn encode_png(n: usize, rgb: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let side = u32::try_from(n).unwrap_or(0);
    let mut enc = png::Encoder::new(&mut out, side, side);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Fast);
    let written = enc.write_header().and_then(|mut w| w.write_image_data(rgb));
    if written.is_err() {
        out.clear();
    }
    out
}
