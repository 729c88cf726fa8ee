//! Rooms from the occupancy map: distance transform of free space, seeds where free space
//! is wider than a door, seeds grown back over all free space, then clean-up.
//!
//! A doorway is where free space narrows to at most a door's width, i.e. where the
//! distance to the nearest non-free cell is at most half a door. Cutting the distance
//! transform there leaves one seed per room; growing the seeds breadth-first over free
//! space makes the fronts meet in the doorways, which become the room boundaries. Furniture
//! can cut a room's seed in two as well, so regions that touch along more than any door is
//! wide are merged again, and regions too small to be rooms join their best-connected
//! neighbour. Only the explored part of the grid is processed.

use std::collections::VecDeque;

use super::config::RoomConfig;
use crate::mapping::{Cell, CellRect, GridGeometry, OccupancyGrid};
use merge::merge_regions;

mod merge;

/// An obstacle line that goes on this far beyond a piece of furniture is a wall, and stays an
/// obstacle where the furniture's footprint covers it; furniture is never this much wider than
/// its footprint on the map.
const WALL_RUN_BEYOND_FURNITURE_M: f32 = 0.5;
/// Below this many cells of a room near a wall, its wall direction is not trusted and the
/// map axes are used instead.
const MIN_WALL_SAMPLES: usize = 20;
/// Below this mean alignment of wall normals (1 = all walls on one rectilinear frame), the
/// map axes are used instead.
const MIN_WALL_COHERENCE: f32 = 0.3;

/// A segmented room, as the graph needs it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RoomRegion {
    pub id: u32,
    pub cells: usize,
    pub area_m2: f32,
    pub centroid_xy_m: [f32; 2],
    pub min_xy_m: [f32; 2],
    pub max_xy_m: [f32; 2],
    /// Dominant wall direction in (-pi/4, pi/4], radians from the map x axis; walls are
    /// assumed rectilinear, so this axis and its perpendicular are both wall directions.
    pub wall_axis_rad: f32,
}

/// The segmentation of the explored window, plus what long-edge checks read from the map at
/// that time (which cells were obstacles), so edges can be verified between map updates.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub(crate) struct RoomMap {
    geometry: GridGeometry,
    rect: CellRect,
    /// Per cell of `rect`, row-major: 0 = no room, else index + 1 into `rooms`.
    labels: Vec<u16>,
    /// Per cell of `rect`: obstacle at segmentation time.
    obstacles: Vec<bool>,
    rooms: Vec<RoomRegion>,
}

impl RoomMap {
    pub fn rooms(&self) -> &[RoomRegion] {
        &self.rooms
    }

    pub fn room(&self, id: u32) -> Option<&RoomRegion> {
        self.rooms.iter().find(|r| r.id == id)
    }

    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    fn local(&self, ix: usize, iy: usize) -> Option<usize> {
        if !self.rect.contains(ix, iy) {
            return None;
        }
        Some((iy - self.rect.y0) * self.rect.width() + (ix - self.rect.x0))
    }

    pub fn room_at_cell(&self, ix: usize, iy: usize) -> Option<u32> {
        let label = *self.labels.get(self.local(ix, iy)?)?;
        let index = usize::from(label).checked_sub(1)?;
        self.rooms.get(index).map(|r| r.id)
    }

    pub fn room_at(&self, xy_m: [f32; 2]) -> Option<u32> {
        let (ix, iy) = self.geometry.world_to_cell(xy_m)?;
        self.room_at_cell(ix, iy)
    }

    /// Obstacle at segmentation time; cells outside the window were unexplored then.
    pub fn obstacle_at_cell(&self, ix: i64, iy: i64) -> bool {
        let (Ok(x), Ok(y)) = (usize::try_from(ix), usize::try_from(iy)) else {
            return false;
        };
        self.local(x, y)
            .and_then(|i| self.obstacles.get(i))
            .copied()
            .unwrap_or(false)
    }

    /// An empty map, for before the first segmentation.
    pub fn empty(geometry: GridGeometry) -> Self {
        Self {
            geometry,
            rect: CellRect {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            },
            labels: Vec::new(),
            obstacles: Vec::new(),
            rooms: Vec::new(),
        }
    }
}

/// Row-major raster over the window with a one-cell border that is never free, never an
/// obstacle and never labelled: every interior cell then has all four neighbours at fixed
/// index offsets, so the passes below are flat loops. Reads outside the array (impossible
/// from the interior) return the border value rather than panic.
struct Pad<T> {
    w: usize,
    h: usize,
    pw: usize,
    border: T,
    data: Vec<T>,
}

impl<T: Copy + PartialEq> Pad<T> {
    fn new(w: usize, h: usize, border: T) -> Self {
        let pw = w + 2;
        Self {
            w,
            h,
            pw,
            border,
            data: vec![border; pw * (h + 2)],
        }
    }

    /// Index of interior cell `(x, y)`.
    #[inline]
    fn at(&self, x: usize, y: usize) -> usize {
        (y + 1) * self.pw + x + 1
    }

    #[inline]
    fn get(&self, i: usize) -> T {
        self.data.get(i).copied().unwrap_or(self.border)
    }

    #[inline]
    fn set(&mut self, i: usize, v: T) {
        if let Some(slot) = self.data.get_mut(i) {
            *slot = v;
        }
    }

    #[inline]
    fn four(&self, i: usize) -> [usize; 4] {
        [
            i.wrapping_add(1),
            i.wrapping_sub(1),
            i.wrapping_add(self.pw),
            i.wrapping_sub(self.pw),
        ]
    }

    /// Interior cells as `(x, y, index)`, row-major.
    fn interior(&self) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        (0..self.h).flat_map(move |y| (0..self.w).map(move |x| (x, y, self.at(x, y))))
    }
}

/// Segments the explored part of `grid`. `furniture_xy` are footprints (`min`, `max`, world
/// metres) of known objects standing on the floor: they count as floor for segmentation, so
/// that a table in mid-room cannot pass for a wall with two doors in it, except for wall cells
/// they reach into (see [`walls_through_footprints`]). Rooms that overlap
/// most with a room of `previous` keep its id; others take ids from `next_id`.
pub(crate) fn segment_rooms(
    grid: &OccupancyGrid,
    cfg: &RoomConfig,
    furniture_xy: &[([f32; 2], [f32; 2])],
    previous: Option<&RoomMap>,
    next_id: &mut u32,
) -> RoomMap {
    let geometry = grid.geometry();
    let Some(rect) = grid.explored_bbox() else {
        return RoomMap::empty(geometry);
    };
    let rect = rect.expanded(1, geometry.width_cells, geometry.height_cells);
    let (w, h) = (rect.width(), rect.height());
    let cell_m = geometry.cell_m;
    let cell_area = cell_m * cell_m;

    let mut free = Pad::new(w, h, false);
    let mut obstacle = Pad::new(w, h, false);
    for y in 0..h {
        for x in 0..w {
            let state = grid.get(rect.x0 + x, rect.y0 + y);
            let i = free.at(x, y);
            free.set(i, state == Some(Cell::Free));
            obstacle.set(i, state == Some(Cell::Obstacle));
        }
    }
    let mut footprint = Pad::new(w, h, false);
    for (lo, hi) in furniture_xy {
        let (Some(a), Some(b)) = (geometry.world_to_cell(*lo), geometry.world_to_cell(*hi)) else {
            continue;
        };
        for iy in a.1.max(rect.y0)..=b.1.min(rect.y1.saturating_sub(1)) {
            for ix in a.0.max(rect.x0)..=b.0.min(rect.x1.saturating_sub(1)) {
                footprint.set(free.at(ix - rect.x0, iy - rect.y0), true);
            }
        }
    }
    let wall =
        walls_through_footprints(&obstacle, &footprint, WALL_RUN_BEYOND_FURNITURE_M / cell_m);
    for (_, _, i) in footprint.interior() {
        if footprint.get(i) && !wall.get(i) {
            free.set(i, true);
        }
    }
    let dist = distance_transform(&free);

    // Seeds: free space wider than a door, as 4-connected components.
    let seed_cells = cfg.door_half_width_m / cell_m;
    let mut label = Pad::new(w, h, 0u32);
    let mut regions = 0u32;
    let min_seed_cells = (cfg.min_seed_area_m2 / cell_area).ceil() as usize;
    let mut queue = VecDeque::new();
    let mut component = Vec::new();
    let is_seed = |i: usize| dist.get(i) > seed_cells;
    for (_, _, start) in dist.interior() {
        if !is_seed(start) || label.get(start) != 0 {
            continue;
        }
        regions += 1;
        component.clear();
        label.set(start, regions);
        queue.push_back(start);
        while let Some(c) = queue.pop_front() {
            component.push(c);
            for n in label.four(c) {
                if is_seed(n) && label.get(n) == 0 {
                    label.set(n, regions);
                    queue.push_back(n);
                }
            }
        }
        if component.len() < min_seed_cells {
            // Marked u32::MAX so the scan does not revisit it; cleared below.
            for &c in &component {
                label.set(c, u32::MAX);
            }
            regions -= 1;
        }
    }
    for v in &mut label.data {
        if *v == u32::MAX {
            *v = 0;
        }
    }

    // Grow every seed over free space at once: fronts meet in the doorways.
    queue.extend(
        label
            .interior()
            .filter(|&(_, _, i)| label.get(i) > 0)
            .map(|(_, _, i)| i),
    );
    while let Some(c) = queue.pop_front() {
        let l = label.get(c);
        for n in label.four(c) {
            if free.get(n) && label.get(n) == 0 {
                label.set(n, l);
                queue.push_back(n);
            }
        }
    }

    let roots = merge_regions(&label, regions, cfg, cell_m);
    for v in &mut label.data {
        if let Some(&r) = roots.get(*v as usize) {
            *v = r;
        }
    }

    // Spread labels into obstacle cells next to the room (furniture, the objects themselves).
    let fill_steps = (cfg.obstacle_fill_m / cell_m).round() as u32;
    let mut depth = Pad::new(w, h, 0u32);
    queue.extend(
        label
            .interior()
            .filter(|&(_, _, i)| label.get(i) > 0)
            .map(|(_, _, i)| i),
    );
    while let Some(c) = queue.pop_front() {
        let (l, d) = (label.get(c), depth.get(c));
        if d >= fill_steps {
            continue;
        }
        for n in label.four(c) {
            if obstacle.get(n) && label.get(n) == 0 {
                label.set(n, l);
                depth.set(n, d + 1);
                queue.push_back(n);
            }
        }
    }

    build_map(
        geometry, rect, &label, &free, &dist, &obstacle, previous, next_id,
    )
}

/// Obstacle cells inside furniture footprints that belong to a wall: the straight run of
/// obstacle cells from them to one side (left, right, down or up) holds at least
/// `min_run_cells` cells outside every footprint.
/// A footprint from noisy depth can reach into the wall the furniture stands against; painted
/// as floor, that stretch of wall would widen the doorway beside it into an opening wider than
/// any door, and the rooms on both sides would merge. The furniture's own cells have runs that
/// end at its edge, or cross a wall (at most its thickness outside), so they are still painted.
fn walls_through_footprints(
    obstacle: &Pad<bool>,
    footprint: &Pad<bool>,
    min_run_cells: f32,
) -> Pad<bool> {
    let mut wall = Pad::new(obstacle.w, obstacle.h, false);
    // One sweep per side: `run` counts the cells outside footprints in the obstacle run from
    // this cell back against the sweep's direction, this cell included; the border, never an
    // obstacle, ends every run.
    let mut run = Pad::new(obstacle.w, obstacle.h, 0.0f32);
    let outside = |i: usize| if footprint.get(i) { 0.0 } else { 1.0 };
    let (pw, h, w) = (obstacle.pw, obstacle.h, obstacle.w);
    let mut sweep = |order: &mut dyn Iterator<Item = usize>, back: usize, fwd: bool| {
        for i in order {
            if !obstacle.get(i) {
                run.set(i, 0.0);
                continue;
            }
            let prev = if fwd {
                i.wrapping_sub(back)
            } else {
                i.wrapping_add(back)
            };
            let r = run.get(prev) + outside(i);
            run.set(i, r);
            if footprint.get(i) && r >= min_run_cells {
                wall.set(i, true);
            }
        }
    };
    let at = |x: usize, y: usize| (y + 1) * pw + x + 1;
    // Runs reaching left, right, down (smaller y) and up.
    sweep(
        &mut (0..h).flat_map(|y| (0..w).map(move |x| at(x, y))),
        1,
        true,
    );
    sweep(
        &mut (0..h).flat_map(|y| (0..w).rev().map(move |x| at(x, y))),
        1,
        false,
    );
    sweep(
        &mut (0..w).flat_map(|x| (0..h).map(move |y| at(x, y))),
        pw,
        true,
    );
    sweep(
        &mut (0..w).flat_map(|x| (0..h).rev().map(move |y| at(x, y))),
        pw,
        false,
    );
    wall
}

/// Chamfer distance (1, sqrt 2) in cells from each free cell to the nearest non-free cell;
/// the window border counts as non-free, since beyond it nothing was explored.
fn distance_transform(free: &Pad<bool>) -> Pad<f32> {
    let mut d = Pad::new(free.w, free.h, 0.0f32);
    for (slot, &f) in d.data.iter_mut().zip(&free.data) {
        if f {
            *slot = f32::INFINITY;
        }
    }
    let diag = std::f32::consts::SQRT_2;
    let pw = d.pw;
    for y in 0..d.h {
        for x in 0..d.w {
            let i = d.at(x, y);
            let here = d.get(i);
            if here == 0.0 {
                continue;
            }
            let up = i.wrapping_sub(pw);
            let best = here
                .min(d.get(i.wrapping_sub(1)) + 1.0)
                .min(d.get(up) + 1.0)
                .min(d.get(up.wrapping_sub(1)) + diag)
                .min(d.get(up.wrapping_add(1)) + diag);
            d.set(i, best);
        }
    }
    for y in (0..d.h).rev() {
        for x in (0..d.w).rev() {
            let i = d.at(x, y);
            let here = d.get(i);
            if here == 0.0 {
                continue;
            }
            let down = i.wrapping_add(pw);
            let best = here
                .min(d.get(i.wrapping_add(1)) + 1.0)
                .min(d.get(down) + 1.0)
                .min(d.get(down.wrapping_add(1)) + diag)
                .min(d.get(down.wrapping_sub(1)) + diag);
            d.set(i, best);
        }
    }
    d
}

#[allow(clippy::too_many_arguments)]
fn build_map(
    geometry: GridGeometry,
    rect: CellRect,
    label: &Pad<u32>,
    free: &Pad<bool>,
    dist: &Pad<f32>,
    obstacle: &Pad<bool>,
    previous: Option<&RoomMap>,
    next_id: &mut u32,
) -> RoomMap {
    // Compact labels in order of first appearance (row-major), so output order is stable.
    // Region labels are below the number of seeds, so a dense table maps them.
    let max_label = label.data.iter().copied().max().unwrap_or(0) as usize;
    let mut compact: Vec<u16> = vec![0; max_label + 1];
    let mut order: Vec<u32> = Vec::new();
    for &l in &label.data {
        if let Some(slot) = compact.get_mut(l as usize)
            && l > 0
            && *slot == 0
            && order.len() < usize::from(u16::MAX - 1)
        {
            order.push(l);
            *slot = order.len() as u16;
        }
    }
    // The map keeps unpadded rasters over `rect`.
    let labels: Vec<u16> = label
        .interior()
        .map(|(_, _, i)| compact.get(label.get(i) as usize).copied().unwrap_or(0))
        .collect();
    let obstacles: Vec<bool> = obstacle
        .interior()
        .map(|(_, _, i)| obstacle.get(i))
        .collect();
    let k = order.len();
    let mut cells = vec![0usize; k];
    let mut sum = vec![[0f64; 2]; k];
    let mut lo = vec![[f32::INFINITY; 2]; k];
    let mut hi = vec![[f32::NEG_INFINITY; 2]; k];
    let mut wall = vec![[0f32; 2]; k];
    let mut wall_n = vec![0usize; k];
    let w = rect.width();
    for ((x, y, i), &l) in label.interior().zip(&labels) {
        let Some(r) = usize::from(l).checked_sub(1) else {
            continue;
        };
        // Size and place are the room's floor; the labels spread into walls and furniture
        // only so that look-ups there find the room.
        if !free.get(i) {
            continue;
        }
        let c = geometry.cell_center_m(rect.x0 + x, rect.y0 + y);
        if let (Some(n), Some(s), Some(a), Some(b)) = (
            cells.get_mut(r),
            sum.get_mut(r),
            lo.get_mut(r),
            hi.get_mut(r),
        ) {
            *n += 1;
            s[0] += f64::from(c[0]);
            s[1] += f64::from(c[1]);
            *a = [a[0].min(c[0]), a[1].min(c[1])];
            *b = [b[0].max(c[0]), b[1].max(c[1])];
        }
        // Near a wall, the distance gradient is the wall normal; 4x its angle is the same
        // for all four directions of a rectilinear frame.
        if dist.get(i) <= 2.0 {
            let [right, left, down, up] = dist.four(i).map(|j| dist.get(j));
            let (gx, gy) = (right - left, down - up);
            if gx != 0.0 || gy != 0.0 {
                let a4 = 4.0 * gy.atan2(gx);
                if let (Some(acc), Some(n)) = (wall.get_mut(r), wall_n.get_mut(r)) {
                    acc[0] += a4.cos();
                    acc[1] += a4.sin();
                    *n += 1;
                }
            }
        }
    }
    // Ids: greatest overlap with a previous room first, each previous id used once.
    // Dense (new room, previous room) overlap counts: a map entry per cell would cost more
    // than the segmentation itself.
    let prev_rooms = previous.map_or(0, |p| p.rooms.len());
    let mut overlap_counts = vec![0usize; k * prev_rooms];
    if let Some(prev) = previous {
        for (i, &l) in labels.iter().enumerate() {
            let Some(r) = usize::from(l).checked_sub(1) else {
                continue;
            };
            let (ix, iy) = (rect.x0 + i % w, rect.y0 + i / w);
            let Some(p) = prev
                .local(ix, iy)
                .and_then(|j| prev.labels.get(j))
                .and_then(|&pl| usize::from(pl).checked_sub(1))
            else {
                continue;
            };
            if let Some(c) = overlap_counts.get_mut(r * prev_rooms + p) {
                *c += 1;
            }
        }
    }
    let mut overlaps: Vec<((usize, u32), usize)> = Vec::new();
    if let Some(prev) = previous {
        for (j, &count) in overlap_counts.iter().enumerate() {
            if count > 0
                && let Some(p) = prev.rooms.get(j % prev_rooms)
            {
                overlaps.push(((j / prev_rooms, p.id), count));
            }
        }
    }
    let mut ranked = overlaps;
    ranked.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut ids: Vec<Option<u32>> = vec![None; k];
    let mut used: Vec<u32> = Vec::new();
    for ((r, p), _) in ranked {
        if ids.get(r).is_some_and(Option::is_none) && !used.contains(&p) {
            if let Some(slot) = ids.get_mut(r) {
                *slot = Some(p);
            }
            used.push(p);
        }
    }
    let cell_area = geometry.cell_m * geometry.cell_m;
    let mut rooms = Vec::with_capacity(k);
    for r in 0..k {
        let id = match ids.get(r).copied().flatten() {
            Some(id) => id,
            None => {
                let id = *next_id;
                *next_id = next_id.saturating_add(1);
                id
            }
        };
        let n = cells.get(r).copied().unwrap_or(0);
        let s = sum.get(r).copied().unwrap_or([0.0; 2]);
        let nf = (n.max(1)) as f64;
        let (acc, wn) = (
            wall.get(r).copied().unwrap_or([0.0; 2]),
            wall_n.get(r).copied().unwrap_or(0),
        );
        let coherence = (acc[0] * acc[0] + acc[1] * acc[1]).sqrt() / wn.max(1) as f32;
        let wall_axis_rad = if wn >= MIN_WALL_SAMPLES && coherence >= MIN_WALL_COHERENCE {
            acc[1].atan2(acc[0]) / 4.0
        } else {
            0.0
        };
        let half = geometry.cell_m / 2.0;
        let (a, b) = (
            lo.get(r).copied().unwrap_or([0.0; 2]),
            hi.get(r).copied().unwrap_or([0.0; 2]),
        );
        rooms.push(RoomRegion {
            id,
            cells: n,
            area_m2: n as f32 * cell_area,
            centroid_xy_m: [(s[0] / nf) as f32, (s[1] / nf) as f32],
            min_xy_m: [a[0] - half, a[1] - half],
            max_xy_m: [b[0] + half, b[1] + half],
            wall_axis_rad,
        });
    }
    RoomMap {
        geometry,
        rect,
        labels,
        obstacles,
        rooms,
    }
}

#[cfg(test)]
pub(crate) mod tests;
