//! Multi-room houses composed from single iTHOR rooms, seeded and deterministic.
//!
//! Composition rule. A house has one living room, one kitchen, one bathroom and one or two
//! bedrooms (even odds), each drawn uniformly from the rooms of its type. The living room is the
//! hub at the origin; each other room is attached flush to a different side of it (sides in a
//! seeded random order) and aligned with that side's start, middle or end (seeded). Rooms keep
//! their size and furniture and are never rotated, so a draw can fail: two attached rooms may
//! overlap past the hub's corner, a shared segment may be too short for a door, a door may open
//! onto furniture, or furniture may cut a room off. Such draws are rejected and redrawn from the
//! same random stream, up to [`ComposeConfig::max_attempts`], so one seed still means one house.
//!
//! Walls: every room edge becomes wall (2.5 m high, 0.1 m thick, centred on the edge), collinear
//! edges of neighbouring rooms are merged into one wall so shared walls are not doubled, and each
//! wall is lengthened by half its thickness at both ends to close the corners. Each attached room
//! gets one door (0.9 m) in the segment it shares with the hub, at least 0.3 m from the segment's
//! ends, at a seeded position among those where the agent can walk straight through it without
//! touching furniture for [`ComposeConfig::door_clearance_m`] on both sides, with furniture at least
//! [`ComposeConfig::door_side_margin_m`] farther than the agent radius from that path. Finally the house is
//! accepted only if, on the free-space grid, most of every room's free cells lie in the single
//! largest connected component, i.e. every room is reachable from every other.

use super::grid::{GroundTruthGrid, blocks_agent};
use super::procthor::RoomLayout;
use super::scene::{
    DoorGap, House, OrientedBox, Room, SCENE_FORMAT_VERSION, SceneError, SceneFile, SceneObject,
    Wall,
};
use rand::Rng;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComposeConfig {
    pub wall_height_m: f64,
    pub wall_thickness_m: f64,
    pub door_width_m: f64,
    /// Minimum distance from a door to the ends of the segment the two rooms share.
    pub door_end_margin_m: f64,
    /// How far into each room the straight path through a door must be free of furniture.
    pub door_clearance_m: f64,
    /// Furniture keeps this much more than the agent radius from that path, so the free
    /// corridor through a door is wide enough for a robot that turns in 30° steps.
    pub door_side_margin_m: f64,
    /// Agent radius and cell size of the reachability check; use the navigator's values.
    pub agent_radius_m: f64,
    pub check_cell_m: f64,
    /// Share of a room's free cells that must be in the house's main component.
    pub min_reachable_share: f64,
    pub max_attempts: u32,
}

impl Default for ComposeConfig {
    fn default() -> Self {
        Self {
            wall_height_m: 2.5,
            wall_thickness_m: 0.1,
            door_width_m: 0.9,
            door_end_margin_m: 0.3,
            door_clearance_m: 0.5,
            door_side_margin_m: 0.12,
            agent_radius_m: 0.18,
            check_cell_m: 0.05,
            min_reachable_share: 0.5,
            max_attempts: 200,
        }
    }
}

/// Step between candidate door positions along a shared segment.
pub(super) const DOOR_STEP_M: f64 = 0.05;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Rect {
    pub(super) lo: [f64; 2],
    pub(super) hi: [f64; 2],
}

impl Rect {
    pub(super) fn overlaps(&self, o: &Rect) -> bool {
        let eps = 1e-6;
        (0..2).all(|k| self.lo[k] < o.hi[k] - eps && o.lo[k] < self.hi[k] - eps)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    East,
    North,
    West,
    South,
}

/// A wall line: axis 0 = horizontal (y constant), 1 = vertical (x constant), and the constant
/// coordinate in 0.1 mm, so that edges computed by different sums still meet.
pub(super) type LineKey = (u8, i64);

pub(super) fn line_key(axis: u8, coord_m: f64) -> LineKey {
    (axis, (coord_m * 1e4).round() as i64)
}

/// Where a satellite room touches the hub: the line and the shared interval along it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Contact {
    pub(super) key: LineKey,
    pub(super) coord_m: f64,
    pub(super) from_m: f64,
    pub(super) to_m: f64,
}

pub fn compose_house(rooms: &[RoomLayout], seed: u64, id: &str) -> Result<House, SceneError> {
    compose_house_with(rooms, seed, id, &ComposeConfig::default())
}

/// `count` houses with ids "house_0".., house i from seed `base_seed + i`.
pub fn compose_scene_file(
    rooms: &[RoomLayout],
    base_seed: u64,
    count: usize,
    cfg: &ComposeConfig,
) -> Result<SceneFile, SceneError> {
    let houses = (0..count)
        .map(|i| {
            compose_house_with(
                rooms,
                base_seed.wrapping_add(i as u64),
                &format!("house_{i}"),
                cfg,
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(SceneFile {
        version: SCENE_FORMAT_VERSION,
        houses,
    })
}

pub fn compose_house_with<'a>(
    rooms: &'a [RoomLayout],
    seed: u64,
    id: &str,
    cfg: &ComposeConfig,
) -> Result<House, SceneError> {
    let fail = |what: String| SceneError::Compose {
        house: id.to_string(),
        what,
    };
    let mut by_type: BTreeMap<&str, Vec<&'a RoomLayout>> = BTreeMap::new();
    for r in rooms {
        by_type.entry(r.room_type.as_str()).or_default().push(r);
    }
    let of_type = |t: &str| -> Result<&Vec<&RoomLayout>, SceneError> {
        by_type
            .get(t)
            .filter(|v| !v.is_empty())
            .ok_or_else(|| fail(format!("no room of type '{t}' to choose from")))
    };
    let living = of_type("living_room")?;
    let kitchens = of_type("kitchen")?;
    let bathrooms = of_type("bathroom")?;
    let bedrooms = of_type("bedroom")?;
    let pick = |rng: &mut ChaCha8Rng, v: &[&'a RoomLayout]| v[rng.gen_range(0..v.len())];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut last_reason = String::new();
    for _ in 0..cfg.max_attempts {
        let hub = pick(&mut rng, living);
        let mut satellites = vec![pick(&mut rng, kitchens), pick(&mut rng, bathrooms)];
        let first = rng.gen_range(0..bedrooms.len());
        satellites.push(bedrooms[first]);
        if rng.gen_bool(0.5) && bedrooms.len() > 1 {
            let second = (first + rng.gen_range(1..bedrooms.len())) % bedrooms.len();
            satellites.push(bedrooms[second]);
        }
        let mut sides = [Side::East, Side::North, Side::West, Side::South];
        sides.shuffle(&mut rng);
        let alignments: Vec<u8> = satellites.iter().map(|_| rng.gen_range(0..3)).collect();
        match try_layout(hub, &satellites, &sides, &alignments, id, cfg, &mut rng) {
            Ok(house) => return Ok(house),
            Err(reason) => last_reason = reason,
        }
    }
    Err(fail(format!(
        "no valid layout in {} attempts (last: {last_reason})",
        cfg.max_attempts
    )))
}

fn try_layout(
    hub: &RoomLayout,
    satellites: &[&RoomLayout],
    sides: &[Side],
    alignments: &[u8],
    id: &str,
    cfg: &ComposeConfig,
    rng: &mut ChaCha8Rng,
) -> Result<House, String> {
    let hub_rect = Rect {
        lo: [0.0, 0.0],
        hi: hub.size_m,
    };
    let mut rects = vec![hub_rect];
    let mut contacts = Vec::new();
    for ((room, side), align) in satellites.iter().zip(sides).zip(alignments) {
        let (rect, contact) = attach(&hub_rect, room.size_m, *side, *align);
        let needed = cfg.door_width_m + 2.0 * cfg.door_end_margin_m;
        if contact.to_m - contact.from_m < needed {
            return Err(format!(
                "shared wall of {} shorter than {needed} m",
                room.source
            ));
        }
        if rects.iter().any(|r| r.overlaps(&rect)) {
            return Err(format!("{} would overlap another room", room.source));
        }
        rects.push(rect);
        contacts.push(contact);
    }
    let layouts: Vec<&RoomLayout> = std::iter::once(hub)
        .chain(satellites.iter().copied())
        .collect();
    let (rooms, objects) = place_rooms(&layouts, &rects);
    let mut walls = build_walls(&rects, cfg);
    let blockers: Vec<OrientedBox> = objects
        .iter()
        .map(SceneObject::as_box)
        .filter(blocks_agent)
        .collect();
    for contact in &contacts {
        let start = choose_door(contact, &blockers, cfg, rng)
            .ok_or_else(|| "every door position opens onto furniture".to_string())?;
        add_door(&mut walls, contact, start, cfg)?;
    }
    accept_house(
        House {
            id: id.to_string(),
            rooms,
            walls,
            objects,
        },
        cfg,
    )
}

/// The house if it is valid and every room is reachable from the main free area.
pub(super) fn accept_house(house: House, cfg: &ComposeConfig) -> Result<House, String> {
    house.validate().map_err(|e| e.to_string())?;
    let grid = house
        .free_space_grid(cfg.check_cell_m, cfg.agent_radius_m)
        .map_err(|e| e.to_string())?;
    for reach in room_reachability(&house, &grid) {
        let share = reach.in_main_component as f64 / reach.traversable_cells.max(1) as f64;
        if reach.traversable_cells == 0 || share < cfg.min_reachable_share {
            return Err(format!(
                "room {} is cut off ({:.0}% of its free cells reachable)",
                reach.room_id,
                100.0 * share
            ));
        }
    }
    Ok(house)
}

/// Rectangle of a satellite of `size` flush against `side` of the hub, and the contact.
fn attach(hub: &Rect, size: [f64; 2], side: Side, align: u8) -> (Rect, Contact) {
    let along = |hub_len: f64, len: f64| match align {
        0 => 0.0,
        1 => 0.5 * (hub_len - len),
        _ => hub_len - len,
    };
    let [w, h] = size;
    let [hw, hh] = hub.hi;
    let lo = match side {
        Side::East => [hw, along(hh, h)],
        Side::West => [-w, along(hh, h)],
        Side::North => [along(hw, w), hh],
        Side::South => [along(hw, w), -h],
    };
    let rect = Rect {
        lo,
        hi: [lo[0] + w, lo[1] + h],
    };
    let contact = match side {
        Side::East | Side::West => {
            let x = if side == Side::East { hw } else { 0.0 };
            Contact {
                key: line_key(1, x),
                coord_m: x,
                from_m: rect.lo[1].max(0.0),
                to_m: rect.hi[1].min(hh),
            }
        }
        Side::North | Side::South => {
            let y = if side == Side::North { hh } else { 0.0 };
            Contact {
                key: line_key(0, y),
                coord_m: y,
                from_m: rect.lo[0].max(0.0),
                to_m: rect.hi[0].min(hw),
            }
        }
    };
    (rect, contact)
}

pub(super) fn place_rooms(
    layouts: &[&RoomLayout],
    rects: &[Rect],
) -> (Vec<Room>, Vec<SceneObject>) {
    let mut rooms = Vec::new();
    let mut objects = Vec::new();
    let mut per_type: BTreeMap<&str, usize> = BTreeMap::new();
    for (layout, rect) in layouts.iter().zip(rects) {
        let n = per_type.entry(layout.room_type.as_str()).or_default();
        rooms.push(Room {
            id: format!("{}_{}", layout.room_type, n),
            room_type: layout.room_type.clone(),
            floor_polygon_m: vec![
                rect.lo,
                [rect.hi[0], rect.lo[1]],
                rect.hi,
                [rect.lo[0], rect.hi[1]],
            ],
        });
        *n += 1;
        for o in &layout.objects {
            objects.push(SceneObject {
                id: objects.len() as u32 + 1,
                category: o.category.clone(),
                center_m: [
                    o.center_m[0] + rect.lo[0],
                    o.center_m[1] + rect.lo[1],
                    o.center_m[2],
                ],
                half_extents_m: o.half_extents_m,
                yaw_rad: o.yaw_rad,
            });
        }
    }
    (rooms, objects)
}

/// Room edges grouped by line, overlapping or touching intervals merged into one wall each.
pub(super) fn build_walls(rects: &[Rect], cfg: &ComposeConfig) -> Vec<Wall> {
    let mut lines: BTreeMap<LineKey, (f64, Vec<(f64, f64)>)> = BTreeMap::new();
    for r in rects {
        for y in [r.lo[1], r.hi[1]] {
            lines
                .entry(line_key(0, y))
                .or_insert((y, Vec::new()))
                .1
                .push((r.lo[0], r.hi[0]));
        }
        for x in [r.lo[0], r.hi[0]] {
            lines
                .entry(line_key(1, x))
                .or_insert((x, Vec::new()))
                .1
                .push((r.lo[1], r.hi[1]));
        }
    }
    let half_t = 0.5 * cfg.wall_thickness_m;
    let mut walls = Vec::new();
    for ((axis, _), (coord, mut intervals)) in lines {
        intervals.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let mut merged: Vec<(f64, f64)> = Vec::new();
        for (a, b) in intervals {
            match merged.last_mut() {
                Some(last) if a <= last.1 + 1e-6 => last.1 = last.1.max(b),
                _ => merged.push((a, b)),
            }
        }
        for (a, b) in merged {
            let (from_m, to_m) = if axis == 0 {
                ([a - half_t, coord], [b + half_t, coord])
            } else {
                ([coord, a - half_t], [coord, b + half_t])
            };
            walls.push(Wall {
                from_m,
                to_m,
                height_m: cfg.wall_height_m,
                thickness_m: cfg.wall_thickness_m,
                doors: Vec::new(),
            });
        }
    }
    walls
}

/// A seeded door start among the positions whose centre line is clear of furniture.
pub(super) fn choose_door(
    contact: &Contact,
    blockers: &[OrientedBox],
    cfg: &ComposeConfig,
    rng: &mut ChaCha8Rng,
) -> Option<f64> {
    let first = contact.from_m + cfg.door_end_margin_m;
    let last = contact.to_m - cfg.door_end_margin_m - cfg.door_width_m;
    if last < first {
        return None;
    }
    let steps = ((last - first) / DOOR_STEP_M).floor() as usize;
    let across_steps = (cfg.door_clearance_m / DOOR_STEP_M).ceil() as i64;
    let clear: Vec<f64> = (0..=steps)
        .map(|i| first + i as f64 * DOOR_STEP_M)
        .filter(|start| {
            let mid = start + 0.5 * cfg.door_width_m;
            (-across_steps..=across_steps).all(|j| {
                let off = j as f64 * DOOR_STEP_M;
                let p = if contact.key.0 == 0 {
                    [mid, contact.coord_m + off]
                } else {
                    [contact.coord_m + off, mid]
                };
                blockers.iter().all(|b| {
                    b.footprint_distance_m(p) > cfg.agent_radius_m + cfg.door_side_margin_m
                })
            })
        })
        .collect();
    if clear.is_empty() {
        return None;
    }
    Some(clear[rng.gen_range(0..clear.len())])
}

pub(super) fn add_door(
    walls: &mut [Wall],
    contact: &Contact,
    start: f64,
    cfg: &ComposeConfig,
) -> Result<(), String> {
    let axis = contact.key.0 as usize;
    let along = if axis == 0 { 0 } else { 1 };
    let across = 1 - along;
    let wall = walls
        .iter_mut()
        .find(|w| {
            (w.from_m[across] - contact.coord_m).abs() < 1e-6
                && (w.to_m[across] - contact.coord_m).abs() < 1e-6
                && w.from_m[along] <= start + 1e-9
                && w.to_m[along] >= start + cfg.door_width_m - 1e-9
        })
        .ok_or_else(|| "no wall holds the shared segment".to_string())?;
    wall.doors.push(DoorGap {
        offset_m: start - wall.from_m[along],
        width_m: cfg.door_width_m,
    });
    Ok(())
}

/// How much of a room's free space the agent can reach from the house's main free area.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoomReach {
    pub room_id: String,
    pub traversable_cells: usize,
    /// Cells of this room in the largest connected component of the whole house.
    pub in_main_component: usize,
}

pub fn room_reachability(house: &House, grid: &GroundTruthGrid) -> Vec<RoomReach> {
    let (labels, count) = grid.connected_components();
    let mut sizes = vec![0usize; count as usize + 1];
    for &l in &labels {
        sizes[l as usize] += 1;
    }
    let main = (1..sizes.len())
        .max_by_key(|&l| (sizes[l], std::cmp::Reverse(l)))
        .unwrap_or(0) as u32;
    let mut reach: Vec<RoomReach> = house
        .rooms
        .iter()
        .map(|r| RoomReach {
            room_id: r.id.clone(),
            traversable_cells: 0,
            in_main_component: 0,
        })
        .collect();
    for iy in 0..grid.height {
        for ix in 0..grid.width {
            let label = labels[iy * grid.width + ix];
            if label == 0 {
                continue;
            }
            if let Some(room) = house.room_index_at(grid.cell_center(ix, iy)) {
                reach[room].traversable_cells += 1;
                if label == main {
                    reach[room].in_main_component += 1;
                }
            }
        }
    }
    reach
}

#[cfg(test)]
mod tests;
