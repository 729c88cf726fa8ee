//! Top-down PNG of a session's map for operators and the dashboard: one pixel per cell,
//! north (+y) up.

use super::navigator::MapImage;
use crate::mapping::{Cell, GridSpec, OccupancyGrid};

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

pub fn render(grid: Option<&OccupancyGrid>, spec: GridSpec, overlay: &Overlay<'_>) -> MapImage {
    let n = spec.size_cells;
    let (origin, cell_m) = match grid {
        Some(g) => (g.geometry().origin_xy_m, g.cell_m()),
        None => ([0.0, 0.0], spec.cell_m),
    };
    let mut canvas = Canvas {
        n,
        rgb: UNKNOWN.repeat(n * n),
        origin,
        cell_m,
    };
    if let Some(g) = grid
        && let Some(b) = g.explored_bbox()
    {
        for iy in b.y0..b.y1 {
            for ix in b.x0..b.x1 {
                match g.get(ix, iy) {
                    Some(Cell::Free) => canvas.put(ix, iy, FREE),
                    Some(Cell::Obstacle) => canvas.put(ix, iy, OBSTACLE),
                    _ => {}
                }
            }
        }
    }
    for p in overlay.frontiers {
        canvas.dot(*p, 2, FRONTIER);
    }
    for p in overlay.trajectory {
        canvas.dot(*p, 0, TRAJECTORY);
    }
    for p in overlay.rejected {
        canvas.dot(*p, 3, REJECTED);
    }
    for p in overlay.goals {
        canvas.dot(*p, 3, GOAL);
    }
    if let Some(t) = overlay.target {
        canvas.dot(t, 3, TARGET);
    }
    if let Some(p) = overlay.trajectory.last() {
        canvas.dot(*p, 3, AGENT);
    }
    MapImage {
        png: encode_png(n, &canvas.rgb),
        origin_x_m: f64::from(origin[0]),
        origin_y_m: f64::from(origin[1]),
        cell_m: f64::from(cell_m),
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
