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

/// Where to drive when approaching an object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachSpot {
    pub cell: (usize, usize),
    /// Whether the object's footprint is in [sight](clear_line_to) from it.
    pub in_sight: bool,
}

/// The spot to drive to when approaching `obj`: the reachable cell within `reach_m` of its
/// footprint, in [sight](clear_line_to) of it, that is nearest by path; failing that, the
/// reachable cell nearest the footprint, in sight of it where one is. `None` when nothing
/// known near it is reachable yet.
pub fn approach_cell(
    grid: &OccupancyGrid,
    field: &DistanceField,
    obj: &GoalObject,
    reach_m: f32,
) -> Option<ApproachSpot> {
    let geometry = grid.geometry();
    let margin = (reach_m / geometry.cell_m).ceil() as usize + 1;
    let lo = geometry.world_to_cell_f([obj.min_m[0], obj.min_m[1]]);
    let hi = geometry.world_to_cell_f([obj.max_m[0], obj.max_m[1]]);
    let rect = clamp_rect(lo, hi, margin, &geometry);
    let mut best_in: Option<((usize, usize), f32)> = None;
    // (cell, in sight, footprint distance, path distance), best first by sight, then
    // footprint distance, then path.
    let mut best_near: Option<((usize, usize), bool, f32, f32)> = None;
    for iy in rect.y0..rect.y1 {
        for ix in rect.x0..rect.x1 {
            let Some(g) = field.distance_m(ix, iy) else {
                continue;
            };
            let c = geometry.cell_center_m(ix, iy);
            let d = obj.footprint_distance_m(c);
            if d <= reach_m {
                // The sight test is the dear part: only for cells that would win.
                if best_in.is_none_or(|(_, bg)| g < bg) && clear_line_to(grid, c, obj) {
                    best_in = Some(((ix, iy), g));
                }
                continue;
            }
            let wins = |seen: bool| {
                best_near.is_none_or(|(_, bs, bd, bg)| {
                    (seen && !bs)
                        || (seen == bs && (d < bd - 1e-3 || ((d - bd).abs() <= 1e-3 && g < bg)))
                })
            };
            // Winning as a cell in sight is the weakest test; the sight test only then.
            if wins(true) {
                let seen = clear_line_to(grid, c, obj);
                if wins(seen) {
                    best_near = Some(((ix, iy), seen, d, g));
                }
            }
        }
    }
    best_in
        .map(|(cell, _)| ApproachSpot {
            cell,
            in_sight: true,
        })
        .or(best_near.map(|(cell, in_sight, _, _)| ApproachSpot { cell, in_sight }))
}

/// Obstacle cells whose centre is within this many cells of a footprint's box are taken to
/// be the object itself: a cell holding one of the box's points has its centre within
/// √2/2 of a cell of the box. Kept that tight because a wall the object stands against
/// lies just beyond it.
const FOOTPRINT_SLACK_CELLS: f32 = 0.75;

/// Whether the straight segment from `from_m` to the nearest point of `obj`'s footprint
/// crosses no obstacle cell of the map, other than cells of the object itself (see
/// [`FOOTPRINT_SLACK_CELLS`]). Unexplored cells do not block: the map says nothing there. The straight-line distance to a footprint says nothing of a wall in between; a stop
/// beside an object on the far side of a wall, or of a cabinet, is no stop at it.
pub fn clear_line_to(grid: &OccupancyGrid, from_m: [f32; 2], obj: &GoalObject) -> bool {
    let to_m = [
        from_m[0].clamp(obj.min_m[0], obj.max_m[0]),
        from_m[1].clamp(obj.min_m[1], obj.max_m[1]),
    ];
    let length_m = distance_m(from_m, to_m);
    let step_m = grid.cell_m() * 0.5;
    let samples = (length_m / step_m).ceil() as usize;
    let start = grid.world_to_cell(from_m);
    let slack_m = grid.cell_m() * FOOTPRINT_SLACK_CELLS;
    (1..=samples).all(|k| {
        let t = k as f32 / samples as f32;
        let p = [
            from_m[0] + t * (to_m[0] - from_m[0]),
            from_m[1] + t * (to_m[1] - from_m[1]),
        ];
        let Some(cell) = grid.world_to_cell(p) else {
            return true;
        };
        if Some(cell) == start || grid.get(cell.0, cell.1) != Some(Cell::Obstacle) {
            return true;
        }
        obj.footprint_distance_m(grid.cell_center_m(cell.0, cell.1)) <= slack_m
    })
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

#[cfg(test)]
mod tests;
