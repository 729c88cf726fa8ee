//! Import of the 120 artist-made iTHOR rooms from ProcTHOR's object metadata.
//!
//! Source: `procthor/databases/ai2thor-object-metadata.json` in the PyPI wheel
//! `procthor==0.0.1.dev2` (~43 MB). Its shape:
//!
//! ```text
//! { "kitchens": [room; 30], "living_rooms": [room; 30], "bedrooms": [room; 30],
//!   "bathrooms": [room; 30], "robothor": [room; 75] }
//! room   = [object, ...]            (25-90 objects, AI2-THOR's per-object metadata)
//! object = { "objectType": "Sofa", "objectId": "Sofa|-02.52|+00.01|+00.27",
//!            "position": {x,y,z}, "rotation": {x,y,z} (degrees),
//!            "axisAlignedBoundingBox": { "cornerPoints": [[x,y,z]; 8], "center", "size" },
//!            "objectOrientedBoundingBox": null | { "cornerPoints": [[x,y,z]; 8] },
//!            ... ~40 state flags (isOpen, pickupable, ...) }
//! ```
//!
//! The file names no scenes; the lists are presumably FloorPlan1-30, 201-230, 301-330 and
//! 401-430 in order, so rooms are named by list position ("kitchens[3]"). RoboTHOR apartments
//! are ignored: they are multi-room already and have no room types. Coordinates are Unity's:
//! x right, y up, z forward, left-handed. We map `(x, y, z)_ours = (x, z, y)_unity`; swapping two
//! axes is a reflection, which is exactly what turns the left-handed frame right-handed, so no
//! sign flip is needed. Heights are then taken from the top of the room's `Floor` (a few floors
//! sit at y = 0.1-0.2).
//!
//! Every room has exactly one `Floor` object, whose bounding box is a rectangle; the metadata
//! holds no walls, so whether a room is really rectangular cannot be checked from it (a few
//! iTHOR rooms are L-shaped). What can be checked: the floor box often reaches well past the
//! walls (up to 3 m in living rooms), while objects stand against the walls and wall fixtures
//! (windows, light switches, paintings) sit in them. The room rectangle is therefore the bounding
//! box of all objects whose centre is on the floor, grown by [`ROOM_MARGIN_M`] and clipped to the
//! floor box. 22 objects in all lie off their floor (windows in walls beyond the floor's edge, one
//! faucet left at the origin) and are dropped.
//!
//! Objects become boxes. Pickupable and moveable objects carry an oriented box, which gives a yaw;
//! the rest (cabinets, fridges, counters, which are placed axis-aligned) use the axis-aligned box
//! with yaw 0. The four-to-six `StoveBurner`s of a hob become one "stove" box reaching down to the
//! floor, since the oven below them has no object of its own. Skipped: see [`SKIPPED_TYPES`] and
//! objects smaller than [`MIN_OBJECT_SIZE_M`] in every dimension (pens, cards, eggs, mugs).

use super::scene::SceneError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Room rectangles extend this far past the outermost objects, so wall boxes (centred on the
/// rectangle's edge) do not cut into furniture standing against them.
pub const ROOM_MARGIN_M: f64 = 0.15;
/// Objects whose largest dimension is below this (pens, cards, eggs, mugs) are dropped: a detector
/// would not see them at navigation distances and they only cost ray tests.
pub const MIN_OBJECT_SIZE_M: f64 = 0.15;
/// Burners farther apart than this belong to different hobs.
const BURNER_GAP_M: f64 = 0.4;
/// Bumped whenever the conversion changes, so that stale caches are rebuilt.
const CONVERTER_VERSION: u32 = 1;
const CACHE_FILE_NAME: &str = "procthor_rooms_cache.json";

/// Structural parts and sub-parts of other objects: the walls they belong to are built by the
/// house composer, and parts (drawers, basins, knobs, faucets, towel rails) would double the
/// furniture they are attached to. Glass shower doors and panels are skipped because the ray
/// caster has no transparency and would render them as solid walls.
pub const SKIPPED_TYPES: &[&str] = &[
    "Floor",
    "Window",
    "Blinds",
    "LightSwitch",
    "StoveKnob",
    "Drawer",
    "Faucet",
    "SinkBasin",
    "BathtubBasin",
    "HandTowelHolder",
    "TowelHolder",
    "ToiletPaperHanger",
    "ShowerHead",
    "ShowerGlass",
    "ShowerDoor",
];

/// Open-vocabulary names that differ from the plain word split of the CamelCase type.
const RENAMED_TYPES: &[(&str, &str)] = &[
    ("Television", "tv"),
    ("ArmChair", "armchair"),
    ("HousePlant", "plant"),
    ("Fridge", "refrigerator"),
    ("StoveBurner", "stove"),
    ("ShelvingUnit", "shelf"),
    ("GarbageCan", "trash can"),
    ("CounterTop", "counter"),
    ("Curtains", "curtain"),
    ("Desktop", "desktop computer"),
    ("TableTopDecor", "decor"),
    ("RoomDecor", "decor"),
    ("BasketBall", "basketball"),
    ("CD", "cd"),
];

/// One room, in its own frame: floor rectangle `[0, size_m[0]] x [0, size_m[1]]`, z up from the
/// floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoomLayout {
    /// Where it came from, e.g. "kitchens[3]".
    pub source: String,
    /// "kitchen" | "living_room" | "bedroom" | "bathroom".
    pub room_type: String,
    pub size_m: [f64; 2],
    pub objects: Vec<LayoutObject>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LayoutObject {
    pub category: String,
    pub center_m: [f64; 3],
    pub half_extents_m: [f64; 3],
    pub yaw_rad: f64,
}

/// What happened with the cache, so a caller can report it.
#[derive(Debug, Clone, PartialEq)]
pub enum CacheStatus {
    Disabled,
    Hit,
    Written(PathBuf),
    /// Loading still succeeded; only writing the cache did not.
    WriteFailed(String),
}

#[derive(Debug, Clone, PartialEq)]
pub struct LoadedRooms {
    pub rooms: Vec<RoomLayout>,
    pub cache: CacheStatus,
}

#[derive(Deserialize)]
struct RawMetadata {
    kitchens: Vec<Vec<RawObject>>,
    living_rooms: Vec<Vec<RawObject>>,
    bedrooms: Vec<Vec<RawObject>>,
    bathrooms: Vec<Vec<RawObject>>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct RawObject {
    object_type: String,
    axis_aligned_bounding_box: Option<RawBox>,
    object_oriented_bounding_box: Option<RawBox>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct RawBox {
    corner_points: Option<Vec<[f64; 3]>>,
}

#[derive(Serialize, Deserialize)]
struct CacheFile {
    converter_version: u32,
    source_len: u64,
    source_mtime_unix_ns: u128,
    rooms: Vec<RoomLayout>,
}

/// Loads the rooms, from the cache in `cache_dir` when it was made from this very source file
/// (same size and modification time) by this converter version, else by parsing the metadata
/// and rewriting the cache. Parsing takes ~0.1-0.2 s (unknown fields are skipped, not built),
/// reading the ~400 KB cache ~2 ms: worth it for runs that start many simulators.
pub fn load_rooms(
    metadata_path: &Path,
    cache_dir: Option<&Path>,
) -> Result<LoadedRooms, SceneError> {
    let meta = std::fs::metadata(metadata_path).map_err(|source| SceneError::Io {
        path: metadata_path.to_path_buf(),
        source,
    })?;
    let source_len = meta.len();
    let source_mtime_unix_ns = meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let Some(dir) = cache_dir else {
        let rooms = parse_metadata_file(metadata_path)?;
        return Ok(LoadedRooms {
            rooms,
            cache: CacheStatus::Disabled,
        });
    };
    let cache_path = dir.join(CACHE_FILE_NAME);
    if let Some(cached) = read_cache(&cache_path)
        && cached.converter_version == CONVERTER_VERSION
        && cached.source_len == source_len
        && cached.source_mtime_unix_ns == source_mtime_unix_ns
    {
        return Ok(LoadedRooms {
            rooms: cached.rooms,
            cache: CacheStatus::Hit,
        });
    }
    let rooms = parse_metadata_file(metadata_path)?;
    let cache = CacheFile {
        converter_version: CONVERTER_VERSION,
        source_len,
        source_mtime_unix_ns,
        rooms,
    };
    let status = match write_cache(dir, &cache_path, &cache) {
        Ok(()) => CacheStatus::Written(cache_path),
        Err(e) => CacheStatus::WriteFailed(e),
    };
    Ok(LoadedRooms {
        rooms: cache.rooms,
        cache: status,
    })
}

/// A missing or unreadable cache is not an error: it is simply rebuilt.
fn read_cache(path: &Path) -> Option<CacheFile> {
    let bytes = std::fs::read(path).ok()?;
    serde_json::from_slice(&bytes).ok()
}

/// Writes to a temporary file and renames it, so a concurrent reader never sees half a cache.
fn write_cache(dir: &Path, path: &Path, cache: &CacheFile) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let text = serde_json::to_vec(cache).map_err(|e| e.to_string())?;
    let tmp = dir.join(format!("{CACHE_FILE_NAME}.tmp{}", std::process::id()));
    std::fs::write(&tmp, text).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

pub fn parse_metadata_file(path: &Path) -> Result<Vec<RoomLayout>, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_metadata(&bytes, path)
}

/// `path` only names the source in error messages.
pub fn parse_metadata(bytes: &[u8], path: &Path) -> Result<Vec<RoomLayout>, SceneError> {
    let raw: RawMetadata = serde_json::from_slice(bytes).map_err(|source| SceneError::Json {
        what: format!("ProcTHOR metadata {}", path.display()),
        source,
    })?;
    let groups = [
        ("kitchens", "kitchen", &raw.kitchens),
        ("living_rooms", "living_room", &raw.living_rooms),
        ("bedrooms", "bedroom", &raw.bedrooms),
        ("bathrooms", "bathroom", &raw.bathrooms),
    ];
    let mut rooms = Vec::new();
    for (key, room_type, list) in groups {
        for (i, objects) in list.iter().enumerate() {
            let source = format!("{key}[{i}]");
            let room =
                convert_room(&source, room_type, objects).map_err(|what| SceneError::Metadata {
                    path: path.to_path_buf(),
                    what: format!("{source}: {what}"),
                })?;
            rooms.push(room);
        }
    }
    Ok(rooms)
}

/// Axis-aligned bounds in our frame (before moving the room to the origin).
#[derive(Debug, Clone, Copy)]
struct Bounds {
    lo: [f64; 3],
    hi: [f64; 3],
}

impl Bounds {
    fn of(points: &[[f64; 3]]) -> Option<Self> {
        let first = points.first()?;
        let mut b = Bounds {
            lo: *first,
            hi: *first,
        };
        for p in points {
            for (k, v) in p.iter().enumerate() {
                b.lo[k] = b.lo[k].min(*v);
                b.hi[k] = b.hi[k].max(*v);
            }
        }
        Some(b)
    }

    fn union(&self, o: &Bounds) -> Bounds {
        Bounds {
            lo: std::array::from_fn(|k| self.lo[k].min(o.lo[k])),
            hi: std::array::from_fn(|k| self.hi[k].max(o.hi[k])),
        }
    }

    fn center(&self) -> [f64; 3] {
        std::array::from_fn(|k| 0.5 * (self.lo[k] + self.hi[k]))
    }
}

/// Unity `(x, y, z)` to ours `(x, z, y)`; see the module doc.
fn to_ours(p: &[f64; 3]) -> [f64; 3] {
    [p[0], p[2], p[1]]
}

fn corners_ours(raw: &Option<RawBox>) -> Option<Vec<[f64; 3]>> {
    let points = raw.as_ref()?.corner_points.as_ref()?;
    if points.len() != 8 || points.iter().flatten().any(|v| !v.is_finite()) {
        return None;
    }
    Some(points.iter().map(to_ours).collect())
}

/// A box before the room is moved to the origin.
#[derive(Debug, Clone)]
struct Candidate {
    category: String,
    center_m: [f64; 3],
    half_extents_m: [f64; 3],
    yaw_rad: f64,
}

fn convert_room(
    source: &str,
    room_type: &str,
    objects: &[RawObject],
) -> Result<RoomLayout, String> {
    let mut floor: Option<Bounds> = None;
    for o in objects.iter().filter(|o| o.object_type == "Floor") {
        let b = corners_ours(&o.axis_aligned_bounding_box)
            .and_then(|c| Bounds::of(&c))
            .ok_or("the Floor object has no usable bounding box")?;
        floor = Some(floor.map_or(b, |f| f.union(&b)));
    }
    let floor = floor.ok_or("no Floor object")?;
    let floor_z = floor.hi[2];
    let on_floor = |b: &Bounds| {
        let c = b.center();
        (floor.lo[0]..=floor.hi[0]).contains(&c[0]) && (floor.lo[1]..=floor.hi[1]).contains(&c[1])
    };

    let mut extent: Option<Bounds> = None;
    let mut kept = Vec::new();
    let mut burners = Vec::new();
    for o in objects.iter().filter(|o| o.object_type != "Floor") {
        let Some(aabb) = corners_ours(&o.axis_aligned_bounding_box).and_then(|c| Bounds::of(&c))
        else {
            continue;
        };
        if !on_floor(&aabb) {
            continue;
        }
        extent = Some(extent.map_or(aabb, |e| e.union(&aabb)));
        if o.object_type == "StoveBurner" {
            burners.push(aabb);
            continue;
        }
        let Some(category) = category_for(&o.object_type) else {
            continue;
        };
        let (center_m, half_extents_m, yaw_rad) = corners_ours(&o.object_oriented_bounding_box)
            .and_then(|c| oriented_from_corners(&c, &aabb))
            .unwrap_or_else(|| (aabb.center(), half_sizes(&aabb), 0.0));
        if half_extents_m.iter().all(|h| 2.0 * h < MIN_OBJECT_SIZE_M) {
            continue;
        }
        kept.push(Candidate {
            category,
            center_m,
            half_extents_m,
            yaw_rad,
        });
    }
    kept.extend(merge_burners(&burners, floor_z));
    let extent = extent.ok_or("no objects on the floor")?;
    let lo = [
        (extent.lo[0] - ROOM_MARGIN_M).max(floor.lo[0]),
        (extent.lo[1] - ROOM_MARGIN_M).max(floor.lo[1]),
    ];
    let hi = [
        (extent.hi[0] + ROOM_MARGIN_M).min(floor.hi[0]),
        (extent.hi[1] + ROOM_MARGIN_M).min(floor.hi[1]),
    ];
    let size_m = [round_m(hi[0] - lo[0]), round_m(hi[1] - lo[1])];
    if !(size_m[0] > 0.5 && size_m[1] > 0.5) {
        return Err(format!("room rectangle {size_m:?} m is degenerate"));
    }
    let objects = kept
        .into_iter()
        .map(|c| {
            let [hx, hy, hz] = c.half_extents_m;
            LayoutObject {
                category: c.category,
                center_m: [
                    round_m(c.center_m[0] - lo[0]),
                    round_m(c.center_m[1] - lo[1]),
                    round_m(c.center_m[2] - floor_z),
                ],
                half_extents_m: [
                    round_m(hx).max(1e-3),
                    round_m(hy).max(1e-3),
                    round_m(hz).max(1e-3),
                ],
                yaw_rad: (c.yaw_rad * 1e5).round() / 1e5,
            }
        })
        .collect();
    Ok(RoomLayout {
        source: source.to_string(),
        room_type: room_type.to_string(),
        size_m,
        objects,
    })
}

/// Rounds to 0.1 mm so that the cache stays small and fresh and cached rooms are identical.
fn round_m(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

fn half_sizes(b: &Bounds) -> [f64; 3] {
    std::array::from_fn(|k| 0.5 * (b.hi[k] - b.lo[k]))
}

/// The yaw whose rotated bounding rectangle of the footprint has least area: the minimum-area
/// rectangle has a side along a hull edge, and the edges from one corner to the others include
/// both box edges (the diagonals give larger rectangles), so corner order does not matter.
/// Rejected (None) when it disagrees with the axis-aligned box, which is the more reliable one.
fn oriented_from_corners(c: &[[f64; 3]], aabb: &Bounds) -> Option<([f64; 3], [f64; 3], f64)> {
    let lo_z = c.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
    let hi_z = c.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max);
    let mut best: Option<(f64, f64, [f64; 2], [f64; 2])> = None;
    for p in &c[1..] {
        let (dx, dy) = (p[0] - c[0][0], p[1] - c[0][1]);
        if dx.hypot(dy) < 1e-3 {
            continue;
        }
        let yaw = dy.atan2(dx);
        let (s, co) = yaw.sin_cos();
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for q in c {
            let u = co * q[0] + s * q[1];
            let v = -s * q[0] + co * q[1];
            lo = [lo[0].min(u), lo[1].min(v)];
            hi = [hi[0].max(u), hi[1].max(v)];
        }
        let area = (hi[0] - lo[0]) * (hi[1] - lo[1]);
        if best.is_none_or(|b| area < b.0 - 1e-9) {
            best = Some((area, yaw, lo, hi));
        }
    }
    let (_, mut yaw, lo, hi) = best?;
    let (s, co) = yaw.sin_cos();
    let (mu, mv) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]));
    let center = [co * mu - s * mv, s * mu + co * mv, 0.5 * (lo_z + hi_z)];
    let mut half = [
        0.5 * (hi[0] - lo[0]),
        0.5 * (hi[1] - lo[1]),
        0.5 * (hi_z - lo_z),
    ];
    // Same box, yaw folded into [-pi/4, pi/4] so that nearly axis-aligned furniture reads as such.
    let quarter = std::f64::consts::FRAC_PI_2;
    while yaw > quarter / 2.0 {
        yaw -= quarter;
        half.swap(0, 1);
    }
    while yaw < -quarter / 2.0 {
        yaw += quarter;
        half.swap(0, 1);
    }
    let tolerance = 0.05;
    let inside =
        (0..3).all(|k| center[k] >= aabb.lo[k] - tolerance && center[k] <= aabb.hi[k] + tolerance);
    inside.then_some((center, half, yaw))
}

/// One floor-standing "stove" box per cluster of burners (single linkage, [`BURNER_GAP_M`]).
fn merge_burners(burners: &[Bounds], floor_z: f64) -> Vec<Candidate> {
    let mut clusters: Vec<Bounds> = Vec::new();
    for b in burners {
        let near = |c: &Bounds| {
            (0..2).all(|k| b.lo[k] <= c.hi[k] + BURNER_GAP_M && c.lo[k] <= b.hi[k] + BURNER_GAP_M)
        };
        match clusters.iter_mut().find(|c| near(c)) {
            Some(c) => *c = c.union(b),
            None => clusters.push(*b),
        }
    }
    clusters
        .into_iter()
        .map(|mut c| {
            c.lo[2] = floor_z;
            Candidate {
                category: "stove".into(),
                center_m: c.center(),
                half_extents_m: half_sizes(&c),
                yaw_rad: 0.0,
            }
        })
        .collect()
}

/// Lowercase open-vocabulary name, or None for skipped types.
pub fn category_for(object_type: &str) -> Option<String> {
    if SKIPPED_TYPES.contains(&object_type) {
        return None;
    }
    if let Some((_, name)) = RENAMED_TYPES.iter().find(|(t, _)| *t == object_type) {
        return Some((*name).to_string());
    }
    Some(camel_to_words(object_type))
}

/// "DiningTable" → "dining table", "TVStand" → "tv stand" (an acronym ends where a capital is
/// followed by a lowercase letter).
pub fn camel_to_words(s: &str) -> String {
    let chars: Vec<char> = s.chars().collect();
    let mut out = String::new();
    for (i, &ch) in chars.iter().enumerate() {
        if i > 0 && ch.is_uppercase() {
            let prev = chars[i - 1];
            let next_lower = chars.get(i + 1).is_some_and(|c| c.is_lowercase());
            if prev.is_lowercase() || prev.is_ascii_digit() || (prev.is_uppercase() && next_lower) {
                out.push(' ');
            }
        }
        out.extend(ch.to_lowercase());
    }
    out
}

#[cfg(test)]
mod tests;
