//! Path-planning helpers the navigator shares between exploring and approaching: the mask
//! the fast-marching planner runs on, the reachable cell of every frontier, and the cell to
//! drive to when approaching an object.

use super::goal::GoalObject;
use crate::geom::distance_m;
use crate::mapping::{
    Cell, CellRect, DistanceField, Frontier, GridGeometry, OccupancyGrid, TraversableMask,
};

/// A blacklisted target suppresses frontier cells this close to it.
pub const BLACKLIST_RADIUS_M: f32 = 0.5;

/// The grid's traversability, except that the agent may always leave the disk it stands
/// in: after a bump it can be closer to a wall than its inflation radius, and must still
/// be able to plan out.
pub struct PlanningMask<'a> {
    grid: &'a OccupancyGrid,
    source: (usize, usize),
    escape_cells: usize,
}

impl<'a> PlanningMask<'a> {
    pub fn new(grid: &'a OccupancyGrid, source: (usize, usize), radius_m: f32) -> Self {
        Self {
            grid,
            source,
            escape_cells: (radius_m / grid.cell_m()).ceil() as usize,
        }
    }
}

impl TraversableMask for PlanningMask<'_> {
    fn geometry(&self) -> GridGeometry {
        self.grid.geometry()
    }

    fn is_traversable(&self, ix: usize, iy: usize) -> bool {
        if self.grid.traversable(ix, iy) {
            return true;
        }
        let near = ix.abs_diff(self.source.0) <= self.escape_cells
            && iy.abs_diff(self.source.1) <= self.escape_cells;
        near && matches!(self.grid.get(ix, iy), Some(Cell::Free))
    }

    fn active_region(&self) -> CellRect {
        let g = self.grid.geometry();
        self.grid
            .explored_bbox()
            .map(|b| {
                b.expanded(1, g.width_cells, g.height_cells)
                    .including(self.source.0, self.source.1)
            })
            .unwrap_or(CellRect {
                x0: self.source.0,
                y0: self.source.1,
                x1: self.source.0 + 1,
                y1: self.source.1 + 1,
            })
    }
}

/// A frontier the agent can reach: its member cell nearest by path.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub id: u32,
    pub cell: (usize, usize),
    pub cell_m: [f32; 2],
    pub centroid_m: [f32; 2],
    /// Geodesic distance from the agent to `cell`.
    pub distance_m: f32,
    /// The room the frontier lies in or borders, as the room term of the scene-graph
    /// utility reads it; filled in by the navigator for those policies only.
    pub room: Option<FrontierRoom>,
}

/// What the frontier utility's room term knows of a frontier's room.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierRoom {
    /// The room's type, or `None` where the frontier is in no segmented room.
    pub label: Option<String>,
    /// R: the goal's prior there, `confidence · prior(type) + (1 − confidence) · prior(untyped)`.
    pub goal_prior: f32,
}

/// For every frontier, its member cell nearest by path; unreachable frontiers, and cells
/// near a blacklisted target, are dropped.
pub fn reachable_frontiers(
    frontiers: &[Frontier],
    field: &DistanceField,
    blacklist: &[[f32; 2]],
    geometry: &GridGeometry,
) -> Vec<Candidate> {
    let mut out = Vec::new();
    for f in frontiers {
        let mut best: Option<((usize, usize), f32)> = None;
        for &(ix, iy) in &f.cells {
            let Some(d) = field.distance_m(ix, iy) else {
                continue;
            };
            let c = geometry.cell_center_m(ix, iy);
            if blacklist
                .iter()
                .any(|b| distance_m(*b, c) <= BLACKLIST_RADIUS_M)
            {
                continue;
            }
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some(((ix, iy), d));
            }
        }
        if let Some((cell, d)) = best {
            out.push(Candidate {
                id: f.id,
                cell,
                cell_m: geometry.cell_center_m(cell.0, cell.1),
                centroid_m: f.centroid_m,
                distance_m: d,
                room: None,
            });
        }
    }
    out
}

/// The cell to drive to when approaching `obj`: the reachable cell within `reach_m` of its
/// footprint that is nearest by path; failing that, the reachable cell nearest the
/// footprint. `None` when nothing known near it is reachable yet.
pub fn approach_cell(
    field: &DistanceField,
    obj: &GoalObject,
    reach_m: f32,
    geometry: &GridGeometry,
) -> Option<(usize, usize)> {
    let margin = (reach_m / geometry.cell_m).ceil() as usize + 1;
    let lo = geometry.world_to_cell_f([obj.min_m[0], obj.min_m[1]]);
    let hi = geometry.world_to_cell_f([obj.max_m[0], obj.max_m[1]]);
    let rect = clamp_rect(lo, hi, margin, geometry);
    let mut best_in: Option<((usize, usize), f32)> = None;
    let mut best_near: Option<((usize, usize), f32, f32)> = None;
    for iy in rect.y0..rect.y1 {
        for ix in rect.x0..rect.x1 {
            let Some(g) = field.distance_m(ix, iy) else {
                continue;
            };
            let c = geometry.cell_center_m(ix, iy);
            let d = obj.footprint_distance_m(c);
            if d <= reach_m {
                if best_in.is_none_or(|(_, bg)| g < bg) {
                    best_in = Some(((ix, iy), g));
                }
            } else if best_near
                .is_none_or(|(_, bd, bg)| d < bd - 1e-3 || ((d - bd).abs() <= 1e-3 && g < bg))
            {
                best_near = Some(((ix, iy), d, g));
            }
        }
    }
    best_in.map(|(c, _)| c).or(best_near.map(|(c, _, _)| c))
}

fn clamp_rect(lo: [f32; 2], hi: [f32; 2], margin: usize, g: &GridGeometry) -> CellRect {
    let w = g.width_cells as f32;
    let h = g.height_cells as f32;
    let m = margin as f32;
    CellRect {
        x0: (lo[0] - m).floor().clamp(0.0, w) as usize,
        y0: (lo[1] - m).floor().clamp(0.0, h) as usize,
        x1: (hi[0] + m).ceil().clamp(0.0, w) as usize,
        y1: (hi[1] + m).ceil().clamp(0.0, h) as usize,
    }
}
