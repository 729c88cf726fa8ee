//! Tests of `house`.

use super::*;
use crate::procthor::LayoutObject;

fn layout(
    source: &str,
    room_type: &str,
    size_m: [f64; 2],
    objects: Vec<LayoutObject>,
) -> RoomLayout {
    RoomLayout {
        source: source.into(),
        room_type: room_type.into(),
        size_m,
        objects,
    }
}

fn furniture(category: &str, x: f64, y: f64, hx: f64, hy: f64) -> LayoutObject {
    LayoutObject {
        category: category.into(),
        center_m: [x, y, 0.4],
        half_extents_m: [hx, hy, 0.4],
        yaw_rad: 0.2,
    }
}

/// Rooms of varied sizes with furniture against walls and in the middle.
fn library() -> Vec<RoomLayout> {
    let mut rooms = Vec::new();
    for (i, (w, h)) in [(6.0, 5.0), (7.5, 6.0), (5.0, 4.5)].into_iter().enumerate() {
        rooms.push(layout(
            &format!("living_rooms[{i}]"),
            "living_room",
            [w, h],
            vec![
                furniture("sofa", w / 2.0, 0.6, 1.0, 0.4),
                furniture("coffee table", w / 2.0, h / 2.0, 0.5, 0.3),
                furniture("tv stand", w - 0.4, h / 2.0, 0.25, 0.8),
            ],
        ));
    }
    for (i, (w, h)) in [(4.0, 4.0), (5.0, 3.2)].into_iter().enumerate() {
        rooms.push(layout(
            &format!("kitchens[{i}]"),
            "kitchen",
            [w, h],
            vec![furniture("counter", w / 2.0, 0.4, w / 2.0 - 0.3, 0.3)],
        ));
    }
    for (i, (w, h)) in [(2.6, 3.8), (3.5, 3.0)].into_iter().enumerate() {
        rooms.push(layout(
            &format!("bathrooms[{i}]"),
            "bathroom",
            [w, h],
            vec![furniture("toilet", 0.4, h - 0.5, 0.25, 0.35)],
        ));
    }
    for (i, (w, h)) in [(4.0, 3.6), (4.8, 5.0), (3.6, 4.4)].into_iter().enumerate() {
        rooms.push(layout(
            &format!("bedrooms[{i}]"),
            "bedroom",
            [w, h],
            vec![furniture("bed", w / 2.0, h - 1.1, 0.8, 1.0)],
        ));
    }
    rooms
}

#[test]
fn every_room_reachable_and_no_overlap() {
    let rooms = library();
    for seed in 0..6 {
        let house = compose_house(&rooms, seed, "h").unwrap();
        house.validate().unwrap();
        assert!(house.rooms.len() == 4 || house.rooms.len() == 5);
        let grid = house.free_space_grid(0.05, 0.18).unwrap();
        // Flood fill from a free cell of the first room reaches a free cell of every room.
        let (labels, _) = grid.connected_components();
        let mut room_labels = vec![std::collections::BTreeSet::new(); house.rooms.len()];
        for iy in 0..grid.height {
            for ix in 0..grid.width {
                let l = labels[iy * grid.width + ix];
                if let (true, Some(r)) = (l != 0, house.room_index_at(grid.cell_center(ix, iy))) {
                    room_labels[r].insert(l);
                }
            }
        }
        for (i, set) in room_labels.iter().enumerate() {
            assert!(
                set.intersection(&room_labels[0]).next().is_some(),
                "seed {seed}: room {i} not reachable from the hub"
            );
        }
        let rects: Vec<Rect> = house
            .rooms
            .iter()
            .map(|r| Rect {
                lo: r.floor_polygon_m[0],
                hi: r.floor_polygon_m[2],
            })
            .collect();
        for i in 0..rects.len() {
            for j in i + 1..rects.len() {
                assert!(
                    !rects[i].overlaps(&rects[j]),
                    "seed {seed}: rooms {i} and {j} overlap"
                );
            }
        }
        let doors: usize = house.walls.iter().map(|w| w.doors.len()).sum();
        assert_eq!(doors, house.rooms.len() - 1);
    }
}

#[test]
fn same_seed_same_house() {
    let rooms = library();
    let a = serde_json::to_string(&compose_house(&rooms, 42, "h").unwrap()).unwrap();
    let b = serde_json::to_string(&compose_house(&rooms, 42, "h").unwrap()).unwrap();
    let c = serde_json::to_string(&compose_house(&rooms, 43, "h").unwrap()).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn shared_walls_are_not_doubled() {
    let house = compose_house(&library(), 7, "h").unwrap();
    for (i, a) in house.walls.iter().enumerate() {
        for b in &house.walls[i + 1..] {
            let collinear = (0..2).any(|k| {
                (a.from_m[k] - a.to_m[k]).abs() < 1e-9
                    && (b.from_m[k] - b.to_m[k]).abs() < 1e-9
                    && (a.from_m[k] - b.from_m[k]).abs() < 1e-9
            });
            if collinear {
                let k = if (a.from_m[0] - a.to_m[0]).abs() < 1e-9 {
                    1
                } else {
                    0
                };
                let overlap = a.from_m[k].max(b.from_m[k]) < a.to_m[k].min(b.to_m[k]) - 0.2;
                assert!(!overlap, "walls {a:?} and {b:?} overlap");
            }
        }
    }
}

#[test]
fn missing_room_type_is_an_error() {
    let rooms: Vec<RoomLayout> = library()
        .into_iter()
        .filter(|r| r.room_type != "bathroom")
        .collect();
    let err = compose_house(&rooms, 1, "h").unwrap_err().to_string();
    assert!(err.contains("bathroom"), "{err}");
}
