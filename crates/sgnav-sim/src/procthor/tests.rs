//! Tests of `procthor`.

use super::*;

#[test]
fn camel_case_names() {
    assert_eq!(camel_to_words("DiningTable"), "dining table");
    assert_eq!(camel_to_words("TVStand"), "tv stand");
    assert_eq!(camel_to_words("ArmChair"), "arm chair");
    assert_eq!(category_for("Television").as_deref(), Some("tv"));
    assert_eq!(category_for("ArmChair").as_deref(), Some("armchair"));
    assert_eq!(category_for("Drawer"), None);
    assert_eq!(category_for("SideTable").as_deref(), Some("side table"));
}

/// Corner points of an axis-aligned Unity box.
fn corners(lo: [f64; 3], hi: [f64; 3]) -> String {
    let mut pts = Vec::new();
    for x in [hi[0], lo[0]] {
        for y in [hi[1], lo[1]] {
            for z in [hi[2], lo[2]] {
                pts.push(format!("[{x},{y},{z}]"));
            }
        }
    }
    format!("{{\"cornerPoints\":[{}]}}", pts.join(","))
}

fn object(t: &str, lo: [f64; 3], hi: [f64; 3], oobb: Option<String>) -> String {
    format!(
        "{{\"objectType\":\"{t}\",\"isOpen\":false,\"axisAlignedBoundingBox\":{},\"objectOrientedBoundingBox\":{}}}",
        corners(lo, hi),
        oobb.unwrap_or_else(|| "null".into())
    )
}

fn tiny_metadata() -> String {
    // A 45°-rotated 1 x 0.5 m footprint centred at Unity (x, z) = (1, 2), 0.4 m tall.
    let (c, s) = (
        std::f64::consts::FRAC_1_SQRT_2,
        std::f64::consts::FRAC_1_SQRT_2,
    );
    let mut pts = Vec::new();
    for y in [0.0, 0.4] {
        for (u, v) in [(0.5, 0.25), (-0.5, 0.25), (-0.5, -0.25), (0.5, -0.25)] {
            pts.push(format!(
                "[{},{y},{}]",
                1.0 + c * u - s * v,
                2.0 + s * u + c * v
            ));
        }
    }
    let rotated = format!("{{\"cornerPoints\":[{}]}}", pts.join(","));
    let kitchen = [
        object("Floor", [-1.0, -0.1, -1.0], [4.0, 0.0, 5.0], None),
        object("Fridge", [0.0, 0.0, 0.0], [0.8, 1.8, 0.7], None),
        object("Sofa", [0.47, 0.0, 1.47], [1.53, 0.4, 2.53], Some(rotated)),
        object("Drawer", [2.0, 0.0, 2.0], [2.5, 0.5, 2.5], None),
        object("Pen", [2.0, 0.0, 3.0], [2.01, 0.01, 3.05], None),
        object("StoveBurner", [2.0, 0.9, 0.0], [2.2, 0.92, 0.2], None),
        object("StoveBurner", [2.4, 0.9, 0.0], [2.6, 0.92, 0.2], None),
        object("Window", [9.0, 1.0, 0.0], [9.1, 2.0, 1.0], None),
    ]
    .join(",");
    format!(
        "{{\"kitchens\":[[{kitchen}]],\"living_rooms\":[],\"bedrooms\":[],\"bathrooms\":[],\"robothor\":[[{{\"x\":1}}]]}}"
    )
}

#[test]
fn converts_frame_extent_and_boxes() {
    let rooms = parse_metadata(tiny_metadata().as_bytes(), Path::new("tiny")).unwrap();
    assert_eq!(rooms.len(), 1);
    let room = &rooms[0];
    assert_eq!(room.source, "kitchens[0]");
    // Objects span Unity x [0, 2.6], z [0, 3.05] (window off the floor is ignored).
    assert!((room.size_m[0] - (2.6 + 2.0 * ROOM_MARGIN_M)).abs() < 1e-9);
    assert!((room.size_m[1] - (3.05 + 2.0 * ROOM_MARGIN_M)).abs() < 1e-9);
    let names: Vec<&str> = room.objects.iter().map(|o| o.category.as_str()).collect();
    assert_eq!(names, ["refrigerator", "sofa", "stove"]);
    let fridge = &room.objects[0];
    // Unity y (up) became our z; Unity z became our y.
    assert!((fridge.center_m[2] - 0.9).abs() < 1e-9);
    assert!((fridge.center_m[1] - (0.35 + ROOM_MARGIN_M)).abs() < 1e-9);
    assert!((fridge.half_extents_m[1] - 0.35).abs() < 1e-9);
    let sofa = &room.objects[1];
    assert!((sofa.yaw_rad.abs() - std::f64::consts::FRAC_PI_4).abs() < 1e-4);
    let mut half = [sofa.half_extents_m[0], sofa.half_extents_m[1]];
    half.sort_by(f64::total_cmp);
    assert!((half[0] - 0.25).abs() < 1e-3 && (half[1] - 0.5).abs() < 1e-3);
    let stove = &room.objects[2];
    assert!(
        (stove.center_m[2] - 0.46).abs() < 1e-9,
        "stove reaches the floor"
    );
    assert!(
        (stove.half_extents_m[0] - 0.3).abs() < 1e-9,
        "burners merged"
    );
}

#[test]
fn missing_floor_is_a_clear_error() {
    let text = tiny_metadata().replace("\"Floor\"", "\"Rug\"");
    let err = parse_metadata(text.as_bytes(), Path::new("tiny")).unwrap_err();
    assert!(
        err.to_string().contains("kitchens[0]: no Floor object"),
        "{err}"
    );
    let err = parse_metadata(b"{\"kitchens\": 3}", Path::new("bad")).unwrap_err();
    assert!(err.to_string().contains("bad"), "{err}");
}

#[test]
fn cache_round_trip_and_invalidation() {
    let dir = std::env::temp_dir().join(format!("sim_cache_test_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("meta.json");
    std::fs::write(&src, tiny_metadata()).unwrap();
    let first = load_rooms(&src, Some(&dir)).unwrap();
    assert!(matches!(first.cache, CacheStatus::Written(_)));
    let second = load_rooms(&src, Some(&dir)).unwrap();
    assert_eq!(second.cache, CacheStatus::Hit);
    assert_eq!(first.rooms, second.rooms);
    // A changed source (different size) is re-parsed.
    std::fs::write(&src, format!("{} ", tiny_metadata())).unwrap();
    let third = load_rooms(&src, Some(&dir)).unwrap();
    assert!(matches!(third.cache, CacheStatus::Written(_)));
    // A corrupt cache is rebuilt, not an error.
    std::fs::write(dir.join(CACHE_FILE_NAME), "{").unwrap();
    assert!(matches!(
        load_rooms(&src, Some(&dir)).unwrap().cache,
        CacheStatus::Written(_)
    ));
    let _ = std::fs::remove_dir_all(&dir);
}
