//! Houses and camera poses built in code, for `sgnav bench` and the renderer's tests, so that
//! neither needs a scene file or the downloaded room layouts.
//!
//! [`grid_house`] lays out square rooms in a grid, joins neighbours through a door in the wall
//! between them, and furnishes each room with seeded boxes: a third axis-aligned, a third turned
//! by a multiple of 90°, a third at any yaw, some standing on others, and in every room one pair
//! whose front faces coincide, so that exact ties between boxes are exercised too.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera::Pose;
use crate::render::CAMERA_HEIGHT_M;
use crate::scene::{DoorGap, House, Room, SceneObject, Wall};

/// Side of each square room.
pub const ROOM_SIDE_M: f64 = 4.0;
const WALL_HEIGHT_M: f64 = 2.5;
const WALL_THICKNESS_M: f64 = 0.1;
const DOOR_WIDTH_M: f64 = 0.9;

/// `rooms_x` by `rooms_y` rooms of [`ROOM_SIDE_M`] with `objects_per_room` boxes each (at
/// least two: the coplanar pair), all drawn from `seed`.
pub fn grid_house(seed: u64, rooms_x: usize, rooms_y: usize, objects_per_room: usize) -> House {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let side = ROOM_SIDE_M;
    let wall = |from_m: [f64; 2], to_m: [f64; 2], door: bool| Wall {
        from_m,
        to_m,
        height_m: WALL_HEIGHT_M,
        thickness_m: WALL_THICKNESS_M,
        doors: if door {
            vec![DoorGap {
                offset_m: 0.5 * (side - DOOR_WIDTH_M),
                width_m: DOOR_WIDTH_M,
            }]
        } else {
            vec![]
        },
    };
    let mut rooms = Vec::new();
    let mut walls = Vec::new();
    let mut objects = Vec::new();
    let (nx, ny) = (rooms_x.max(1), rooms_y.max(1));
    for j in 0..ny {
        for i in 0..nx {
            let (x0, y0) = (i as f64 * side, j as f64 * side);
            rooms.push(Room {
                id: format!("room_{i}_{j}"),
                room_type: ["living_room", "kitchen", "bedroom", "bathroom"][(i + j) % 4].into(),
                floor_polygon_m: vec![
                    [x0, y0],
                    [x0 + side, y0],
                    [x0 + side, y0 + side],
                    [x0, y0 + side],
                ],
            });
            // Each room owns its south and west walls; the house's north and east edges close it.
            walls.push(wall([x0, y0], [x0 + side, y0], j > 0));
            walls.push(wall([x0, y0], [x0, y0 + side], i > 0));
            if j + 1 == ny {
                walls.push(wall([x0, y0 + side], [x0 + side, y0 + side], false));
            }
            if i + 1 == nx {
                walls.push(wall([x0 + side, y0], [x0 + side, y0 + side], false));
            }
            furnish(&mut rng, &mut objects, [x0, y0], objects_per_room.max(2));
        }
    }
    House {
        id: format!("grid_{nx}x{ny}_seed{seed}"),
        rooms,
        walls,
        objects,
    }
}

fn furnish(rng: &mut ChaCha8Rng, objects: &mut Vec<SceneObject>, origin: [f64; 2], n: usize) {
    let side = ROOM_SIDE_M;
    let push = |objects: &mut Vec<SceneObject>, center_m, half_extents_m, yaw_rad| {
        let id = objects.len() as u32 + 1;
        objects.push(SceneObject {
            id,
            category: format!("thing_{}", id % 7),
            center_m,
            half_extents_m,
            yaw_rad,
        });
    };
    // Two boxes sharing the plane x = x_face of their -x faces, overlapping in y and z.
    let x_face = origin[0] + rng.gen_range(1.0..3.0);
    let y = origin[1] + rng.gen_range(1.0..3.0);
    push(objects, [x_face + 0.3, y, 0.4], [0.3, 0.4, 0.4], 0.0);
    push(objects, [x_face + 0.2, y + 0.3, 0.5], [0.2, 0.3, 0.5], 0.0);
    for k in 2..n {
        let half: [f64; 3] = [
            rng.gen_range(0.1..0.7),
            rng.gen_range(0.1..0.5),
            rng.gen_range(0.1..0.6),
        ];
        let yaw_rad = match k % 3 {
            0 => 0.0,
            1 => std::f64::consts::FRAC_PI_2 * f64::from(rng.gen_range(1..4)),
            _ => rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
        };
        let margin = 0.2 + half[0].max(half[1]);
        let x = origin[0] + rng.gen_range(margin..side - margin);
        let y = origin[1] + rng.gen_range(margin..side - margin);
        // Every fourth box stands on the one before it when that one is on the floor.
        let z = match objects.last() {
            Some(below) if k % 4 == 0 && below.center_m[2] == below.half_extents_m[2] => {
                below.center_m[2] + below.half_extents_m[2] + half[2]
            }
            _ => half[2],
        };
        push(objects, [x, y, z], half, yaw_rad);
    }
}

/// `count` camera poses at camera height inside the house's rooms, looking every way.
pub fn grid_poses(house: &House, seed: u64, count: usize) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9);
    (0..count)
        .filter_map(|k| {
            let room = house.rooms.get(k % house.rooms.len().max(1))?;
            let [x0, y0] = *room.floor_polygon_m.first()?;
            let x = x0 + rng.gen_range(0.4..ROOM_SIDE_M - 0.4);
            let y = y0 + rng.gen_range(0.4..ROOM_SIDE_M - 0.4);
            let yaw = rng.gen_range(-std::f32::consts::PI..std::f32::consts::PI);
            Some(Pose::horizontal([x as f32, y as f32, CAMERA_HEIGHT_M], yaw))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_house_is_valid_and_sized_as_asked() {
        let house = grid_house(3, 3, 2, 10);
        house.validate().unwrap();
        assert_eq!(house.rooms.len(), 6);
        assert_eq!(house.objects.len(), 60);
        assert_eq!(grid_poses(&house, 1, 9).len(), 9);
        assert_eq!(grid_house(3, 3, 2, 10), house, "seeded");
    }
}
