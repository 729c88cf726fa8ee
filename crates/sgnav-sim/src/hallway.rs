//! Large houses for `--suite large`: eight iTHOR rooms along a hallway, seeded and
//! deterministic.
//!
//! Composition rule. A house has one or two living rooms (even odds), one kitchen, two
//! bathrooms and bedrooms to make eight rooms (four with one living room, three with two),
//! each drawn uniformly from the rooms of its type. A hallway of seeded width (1.4–1.8 m)
//! runs along +x; the rooms, in a seeded order, are packed flush along its north and south
//! sides, each placed on the side whose row is shorter so far, and the hallway is as long as
//! the longer row. Rooms keep their size and furniture and are never rotated.
//!
//! Doors (0.9 m, placed by the same rule as in [`super::house`]): every room opens onto the
//! hallway; neighbours on the same side that a household connects (living room and kitchen,
//! bedroom and bathroom) share a second door with even odds, which gives the house loops.
//! A draw is rejected and redrawn from the same random stream when a door has no clear
//! position, a room is cut off, or the house is larger than [`MAX_EXTENT_M`] on a side (the
//! service's default map is 40 m square around the first pose).

use super::grid::blocks_agent;
use super::house::{
    ComposeConfig, Contact, Rect, accept_house, add_door, build_walls, choose_door, line_key,
    place_rooms,
};
use super::procthor::RoomLayout;
use super::scene::{House, OrientedBox, SCENE_FORMAT_VERSION, SceneError, SceneFile, SceneObject};
use rand::Rng;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

/// Rooms in a large house, hallway not counted.
pub const ROOMS_PER_HOUSE: usize = 8;
/// Longest side of a large house.
pub const MAX_EXTENT_M: f64 = 24.0;
const HALLWAY_WIDTH_M: [f64; 2] = [1.4, 1.8];

/// `count` hallway houses with ids "house_0".., house i from seed `base_seed + i`.
pub fn compose_hallway_scene_file(
    rooms: &[RoomLayout],
    base_seed: u64,
    count: usize,
    cfg: &ComposeConfig,
) -> Result<SceneFile, SceneError> {
    let houses = (0..count)
        .map(|i| {
            compose_hallway_house(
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

pub fn compose_hallway_house(
    rooms: &[RoomLayout],
    seed: u64,
    id: &str,
    cfg: &ComposeConfig,
) -> Result<House, SceneError> {
    let fail = |what: String| SceneError::Compose {
        house: id.to_string(),
        what,
    };
    let mut by_type: BTreeMap<&str, Vec<&RoomLayout>> = BTreeMap::new();
    for r in rooms {
        by_type.entry(r.room_type.as_str()).or_default().push(r);
    }
    let of_type = |t: &str| -> Result<&Vec<&RoomLayout>, SceneError> {
        by_type
            .get(t)
            .filter(|v| !v.is_empty())
            .ok_or_else(|| fail(format!("no room of type '{t}' to choose from")))
    };
    let (living, kitchens, bathrooms, bedrooms) = (
        of_type("living_room")?,
        of_type("kitchen")?,
        of_type("bathroom")?,
        of_type("bedroom")?,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut last_reason = String::new();
    fn pick<'a>(rng: &mut ChaCha8Rng, v: &[&'a RoomLayout]) -> &'a RoomLayout {
        v[rng.gen_range(0..v.len())]
    }
    for _ in 0..cfg.max_attempts {
        let two_living = rng.gen_bool(0.5);
        let mut chosen: Vec<&RoomLayout> = vec![pick(&mut rng, living), pick(&mut rng, kitchens)];
        if two_living {
            chosen.push(pick(&mut rng, living));
        }
        chosen.push(pick(&mut rng, bathrooms));
        chosen.push(pick(&mut rng, bathrooms));
        while chosen.len() < ROOMS_PER_HOUSE {
            chosen.push(pick(&mut rng, bedrooms));
        }
        chosen.shuffle(&mut rng);
        let hall_w = rng.gen_range(HALLWAY_WIDTH_M[0]..=HALLWAY_WIDTH_M[1]);
        let hall_w = (hall_w / 0.05).round() * 0.05;
        match try_hallway_layout(&chosen, hall_w, id, cfg, &mut rng) {
            Ok(house) => return Ok(house),
            Err(reason) => last_reason = reason,
        }
    }
    Err(fail(format!(
        "no valid hallway layout in {} attempts (last: {last_reason})",
        cfg.max_attempts
    )))
}

/// Whether two neighbours would have a door between them in a real home.
fn connected_types(a: &str, b: &str) -> bool {
    matches!(
        (a, b),
        ("living_room", "kitchen")
            | ("kitchen", "living_room")
            | ("bedroom", "bathroom")
            | ("bathroom", "bedroom")
    )
}

fn try_hallway_layout(
    chosen: &[&RoomLayout],
    hall_w: f64,
    id: &str,
    cfg: &ComposeConfig,
    rng: &mut ChaCha8Rng,
) -> Result<House, String> {
    // Rows along the hallway: north rooms stand on y = hall_w, south rooms hang from y = 0.
    let mut rows: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
    let mut length = [0.0f64; 2];
    for (i, r) in chosen.iter().enumerate() {
        let side = usize::from(length[1] < length[0]);
        rows[side].push(i);
        length[side] += r.size_m[0];
    }
    let hall_len = length[0].max(length[1]);
    let depth = |side: usize| {
        rows[side]
            .iter()
            .map(|&i| chosen[i].size_m[1])
            .fold(0.0, f64::max)
    };
    let extent_y = hall_w + depth(0) + depth(1);
    if hall_len > MAX_EXTENT_M || extent_y > MAX_EXTENT_M {
        return Err(format!(
            "house of {hall_len:.1} x {extent_y:.1} m exceeds {MAX_EXTENT_M} m"
        ));
    }
    let mut rects = vec![
        Rect {
            lo: [0.0; 2],
            hi: [0.0; 2],
        };
        chosen.len()
    ];
    for (side, row) in rows.iter().enumerate() {
        let mut x = 0.0;
        for &i in row {
            let [w, h] = chosen[i].size_m;
            let y0 = if side == 0 { hall_w } else { -h };
            rects[i] = Rect {
                lo: [x, y0],
                hi: [x + w, y0 + h],
            };
            x += w;
        }
    }
    let hallway = RoomLayout {
        source: "hallway".to_string(),
        room_type: "hallway".to_string(),
        size_m: [hall_len, hall_w],
        objects: Vec::new(),
    };
    let hall_rect = Rect {
        lo: [0.0, 0.0],
        hi: [hall_len, hall_w],
    };
    let mut contacts: Vec<Contact> = Vec::new();
    for (i, r) in rects.iter().enumerate() {
        let y = if r.lo[1] >= hall_w - 1e-9 {
            hall_w
        } else {
            0.0
        };
        contacts.push(Contact {
            key: line_key(0, y),
            coord_m: y,
            from_m: r.lo[0],
            to_m: r.hi[0],
        });
        let needed = cfg.door_width_m + 2.0 * cfg.door_end_margin_m;
        if r.hi[0] - r.lo[0] < needed {
            return Err(format!("{} too narrow for a door", chosen[i].source));
        }
    }
    for row in &rows {
        for pair in row.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            if !connected_types(&chosen[a].room_type, &chosen[b].room_type) || !rng.gen_bool(0.5) {
                continue;
            }
            let (ra, rb) = (rects[a], rects[b]);
            let (from_m, to_m) = (ra.lo[1].max(rb.lo[1]), ra.hi[1].min(rb.hi[1]));
            if to_m - from_m >= cfg.door_width_m + 2.0 * cfg.door_end_margin_m {
                contacts.push(Contact {
                    key: line_key(1, ra.hi[0]),
                    coord_m: ra.hi[0],
                    from_m,
                    to_m,
                });
            }
        }
    }
    let layouts: Vec<&RoomLayout> = std::iter::once(&hallway)
        .chain(chosen.iter().copied())
        .collect();
    let all_rects: Vec<Rect> = std::iter::once(hall_rect).chain(rects).collect();
    let (rooms, objects) = place_rooms(&layouts, &all_rects);
    let mut walls = build_walls(&all_rects, cfg);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::procthor::LayoutObject;

    fn layout(source: &str, room_type: &str, size_m: [f64; 2]) -> RoomLayout {
        RoomLayout {
            source: source.into(),
            room_type: room_type.into(),
            size_m,
            objects: vec![LayoutObject {
                category: "box".into(),
                center_m: [size_m[0] / 2.0, size_m[1] / 2.0, 0.3],
                half_extents_m: [0.3, 0.3, 0.3],
                yaw_rad: 0.0,
            }],
        }
    }

    fn library() -> Vec<RoomLayout> {
        let mut v = Vec::new();
        for (i, t, w, h) in [
            (0, "living_room", 5.5, 5.0),
            (1, "living_room", 4.5, 6.0),
            (0, "kitchen", 4.0, 4.0),
            (0, "bathroom", 2.6, 3.2),
            (1, "bathroom", 3.0, 3.0),
            (0, "bedroom", 3.6, 4.0),
            (1, "bedroom", 4.2, 3.8),
        ] {
            v.push(layout(&format!("{t}s[{i}]"), t, [w, h]));
        }
        v
    }

    #[test]
    fn eight_rooms_and_a_hallway_all_reachable() {
        let rooms = library();
        for seed in 0..5 {
            let house =
                compose_hallway_house(&rooms, seed, "h", &ComposeConfig::default()).unwrap();
            assert_eq!(house.rooms.len(), ROOMS_PER_HOUSE + 1);
            assert_eq!(house.rooms[0].room_type, "hallway");
            let doors: usize = house.walls.iter().map(|w| w.doors.len()).sum();
            assert!(doors >= ROOMS_PER_HOUSE, "seed {seed}: {doors} doors");
            let (lo, hi) = house.floor_bounds_m().unwrap();
            assert!(hi[0] - lo[0] <= MAX_EXTENT_M && hi[1] - lo[1] <= MAX_EXTENT_M);
            let types: Vec<&str> = house.rooms.iter().map(|r| r.room_type.as_str()).collect();
            assert_eq!(types.iter().filter(|t| **t == "bathroom").count(), 2);
            assert_eq!(types.iter().filter(|t| **t == "kitchen").count(), 1);
        }
    }

    #[test]
    fn same_seed_same_house() {
        let rooms = library();
        let cfg = ComposeConfig::default();
        let a =
            serde_json::to_string(&compose_hallway_house(&rooms, 9, "h", &cfg).unwrap()).unwrap();
        let b =
            serde_json::to_string(&compose_hallway_house(&rooms, 9, "h", &cfg).unwrap()).unwrap();
        let c =
            serde_json::to_string(&compose_hallway_house(&rooms, 10, "h", &cfg).unwrap()).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
