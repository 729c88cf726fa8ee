//! The simulator's own scene format, loaded with `--scenes PATH`.
//!
//! A scene file is JSON:
//!
//! ```json
//! { "version": 1,
//!   "houses": [ {
//!     "id": "house_0",
//!     "rooms":   [ { "id": "kitchen_0", "room_type": "kitchen",
//!                    "floor_polygon_m": [[0,0],[4,0],[4,3],[0,3]] } ],
//!     "walls":   [ { "from_m": [0,0], "to_m": [4,0], "height_m": 2.5, "thickness_m": 0.1,
//!                    "doors": [ { "offset_m": 1.0, "width_m": 0.9 } ] } ],
//!     "objects": [ { "id": 1, "category": "tv", "center_m": [1,1,1.2],
//!                    "half_extents_m": [0.5,0.05,0.3], "yaw_rad": 0.0 } ] } ] }
//! ```
//!
//! World frame: right-handed, z up, metres, floor at z = 0. Walls are vertical boxes standing on
//! the floor, centred on the segment `from_m`→`to_m`; a door is a full-width gap whose start is
//! `offset_m` along the wall from `from_m`, capped by a lintel at [`DOOR_HEIGHT_M`] when the wall
//! is taller. Objects are boxes rotated by `yaw_rad` about +z; id 0 is reserved because the
//! renderer's instance buffer uses it for "no object". Unknown fields are rejected so that a typo
//! in a hand-written file is reported instead of silently ignored.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The only scene-file version this code reads.
pub const SCENE_FORMAT_VERSION: u32 = 1;

/// Door openings are capped at this height so that rooms look like rooms, not open-plan.
pub const DOOR_HEIGHT_M: f64 = 2.0;

/// Everything that can go wrong with scene data, which is user input.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("cannot access {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{what} is not valid JSON of the expected shape: {source}")]
    Json {
        what: String,
        #[source]
        source: serde_json::Error,
    },
    #[error("scene file version {found} is not supported (this build reads version {expected})")]
    Version { found: u32, expected: u32 },
    #[error("house '{house}': {what}")]
    Invalid { house: String, what: String },
    #[error("ProcTHOR metadata {}: {what}", path.display())]
    Metadata { path: PathBuf, what: String },
    #[error("cannot compose house '{house}': {what}")]
    Compose { house: String, what: String },
    #[error("invalid configuration: {what}")]
    Config { what: String },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub version: u32,
    pub houses: Vec<House>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct House {
    pub id: String,
    pub rooms: Vec<Room>,
    pub walls: Vec<Wall>,
    pub objects: Vec<SceneObject>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Room {
    pub id: String,
    /// "kitchen", "living_room", "bedroom", "bathroom", or any other label.
    pub room_type: String,
    /// Simple polygon, either winding; the free-space grid uses the even-odd rule.
    pub floor_polygon_m: Vec<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wall {
    pub from_m: [f64; 2],
    pub to_m: [f64; 2],
    pub height_m: f64,
    pub thickness_m: f64,
    #[serde(default)]
    pub doors: Vec<DoorGap>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DoorGap {
    /// Distance along the wall from `from_m` to the start of the gap.
    pub offset_m: f64,
    pub width_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Non-zero and unique within the house: it is the renderer's instance id.
    pub id: u32,
    /// Lowercase open-vocabulary name, e.g. "tv", "dining table".
    pub category: String,
    pub center_m: [f64; 3],
    pub half_extents_m: [f64; 3],
    #[serde(default)]
    pub yaw_rad: f64,
}

/// A box rotated about +z: the one solid shape shared by walls, objects, the renderer and the
/// free-space grid, so that what the agent sees and where it can drive agree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    pub center_m: [f64; 3],
    pub half_extents_m: [f64; 3],
    pub yaw_rad: f64,
}

impl OrientedBox {
    pub fn bottom_m(&self) -> f64 {
        self.center_m[2] - self.half_extents_m[2]
    }

    pub fn top_m(&self) -> f64 {
        self.center_m[2] + self.half_extents_m[2]
    }

    /// Planar distance from `p` to the footprint rectangle, 0 inside; used to inflate obstacles
    /// by the agent radius with the rectangle's true shape rather than its bounding box.
    pub fn footprint_distance_m(&self, p: [f64; 2]) -> f64 {
        let (s, c) = self.yaw_rad.sin_cos();
        let dx = p[0] - self.center_m[0];
        let dy = p[1] - self.center_m[1];
        let lx = (c * dx + s * dy).abs() - self.half_extents_m[0];
        let ly = (-s * dx + c * dy).abs() - self.half_extents_m[1];
        lx.max(0.0).hypot(ly.max(0.0))
    }

    /// The point of the footprint rectangle nearest to `p` (`p` itself when inside).
    pub fn footprint_nearest_m(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw_rad.sin_cos();
        let dx = p[0] - self.center_m[0];
        let dy = p[1] - self.center_m[1];
        let lx = (c * dx + s * dy).clamp(-self.half_extents_m[0], self.half_extents_m[0]);
        let ly = (-s * dx + c * dy).clamp(-self.half_extents_m[1], self.half_extents_m[1]);
        [
            self.center_m[0] + c * lx - s * ly,
            self.center_m[1] + s * lx + c * ly,
        ]
    }

    /// Whether the planar segment `a`–`b` passes through the footprint's interior
    /// (Liang–Barsky clipping in the box frame; touching an edge does not count).
    pub fn footprint_crossed_by(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let (s, c) = self.yaw_rad.sin_cos();
        let local = |p: [f64; 2]| {
            let (dx, dy) = (p[0] - self.center_m[0], p[1] - self.center_m[1]);
            [c * dx + s * dy, -s * dx + c * dy]
        };
        let (p0, p1) = (local(a), local(b));
        let d = [p1[0] - p0[0], p1[1] - p0[1]];
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for k in 0..2 {
            let h = self.half_extents_m[k] - 1e-9;
            for (p, q) in [(-d[k], p0[k] + h), (d[k], h - p0[k])] {
                if p.abs() < 1e-15 {
                    if q <= 0.0 {
                        return false;
                    }
                } else {
                    let r = q / p;
                    if p < 0.0 {
                        t0 = t0.max(r);
                    } else {
                        t1 = t1.min(r);
                    }
                }
            }
        }
        t0 < t1
    }

    /// Axis-aligned bounds of the footprint, `(min, max)`.
    pub fn footprint_bounds_m(&self) -> ([f64; 2], [f64; 2]) {
        let (s, c) = self.yaw_rad.sin_cos();
        let [hx, hy, _] = self.half_extents_m;
        let ex = (c * hx).abs() + (s * hy).abs();
        let ey = (s * hx).abs() + (c * hy).abs();
        let [cx, cy, _] = self.center_m;
        ([cx - ex, cy - ey], [cx + ex, cy + ey])
    }
}

impl SceneObject {
    pub fn as_box(&self) -> OrientedBox {
        OrientedBox {
            center_m: self.center_m,
            half_extents_m: self.half_extents_m,
            yaw_rad: self.yaw_rad,
        }
    }
}

impl Wall {
    pub fn length_m(&self) -> f64 {
        (self.to_m[0] - self.from_m[0]).hypot(self.to_m[1] - self.from_m[1])
    }

    /// Solid parts of the wall as boxes: full-height pieces between door gaps and a lintel above
    /// each gap. Degenerate pieces (shorter than 0.1 mm) are dropped.
    pub fn solid_boxes(&self) -> Vec<OrientedBox> {
        let length = self.length_m();
        if length <= 1e-9 {
            return Vec::new();
        }
        let dir = [
            (self.to_m[0] - self.from_m[0]) / length,
            (self.to_m[1] - self.from_m[1]) / length,
        ];
        let yaw = dir[1].atan2(dir[0]);
        let piece = |s0: f64, s1: f64, z0: f64, z1: f64| {
            let mid = 0.5 * (s0 + s1);
            OrientedBox {
                center_m: [
                    self.from_m[0] + dir[0] * mid,
                    self.from_m[1] + dir[1] * mid,
                    0.5 * (z0 + z1),
                ],
                half_extents_m: [0.5 * (s1 - s0), 0.5 * self.thickness_m, 0.5 * (z1 - z0)],
                yaw_rad: yaw,
            }
        };
        let mut doors = self.doors.clone();
        doors.sort_by(|a, b| a.offset_m.total_cmp(&b.offset_m));
        let mut boxes = Vec::new();
        let mut cursor = 0.0;
        for door in &doors {
            let start = door.offset_m.clamp(0.0, length);
            let end = (door.offset_m + door.width_m).clamp(0.0, length);
            if start - cursor > 1e-4 {
                boxes.push(piece(cursor, start, 0.0, self.height_m));
            }
            if self.height_m - DOOR_HEIGHT_M > 1e-4 && end - start > 1e-4 {
                boxes.push(piece(start, end, DOOR_HEIGHT_M, self.height_m));
            }
            cursor = cursor.max(end);
        }
        if length - cursor > 1e-4 {
            boxes.push(piece(cursor, length, 0.0, self.height_m));
        }
        boxes
    }
}

impl SceneFile {
    pub fn from_json_str(text: &str, what: &str) -> Result<Self, SceneError> {
        let file: SceneFile = serde_json::from_str(text).map_err(|source| SceneError::Json {
            what: what.to_string(),
            source,
        })?;
        file.validate()?;
        Ok(file)
    }

    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json_str(&text, &path.display().to_string())
    }

    pub fn to_json_string(&self) -> Result<String, SceneError> {
        serde_json::to_string_pretty(self).map_err(|source| SceneError::Json {
            what: "scene file".to_string(),
            source,
        })
    }

    pub fn save(&self, path: &Path) -> Result<(), SceneError> {
        let text = self.to_json_string()?;
        std::fs::write(path, text).map_err(|source| SceneError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    pub fn validate(&self) -> Result<(), SceneError> {
        if self.version != SCENE_FORMAT_VERSION {
            return Err(SceneError::Version {
                found: self.version,
                expected: SCENE_FORMAT_VERSION,
            });
        }
        let mut ids = std::collections::BTreeSet::new();
        for house in &self.houses {
            if !ids.insert(house.id.as_str()) {
                return Err(invalid(
                    &house.id,
                    "house id is used twice in the file".into(),
                ));
            }
            house.validate()?;
        }
        Ok(())
    }
}

fn invalid(house: &str, what: String) -> SceneError {
    SceneError::Invalid {
        house: house.to_string(),
        what,
    }
}

fn check_finite(house: &str, context: &str, values: &[f64]) -> Result<(), SceneError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(invalid(
            house,
            format!("{context}: value #{i} is {} (must be finite)", values[i]),
        )),
        None => Ok(()),
    }
}

fn check_positive(house: &str, context: &str, values: &[f64]) -> Result<(), SceneError> {
    check_finite(house, context, values)?;
    match values.iter().position(|v| *v <= 0.0) {
        Some(i) => Err(invalid(
            house,
            format!("{context}: value #{i} is {} (must be > 0)", values[i]),
        )),
        None => Ok(()),
    }
}

/// Twice the signed area; near zero means the polygon encloses no floor.
fn polygon_area2(points: &[[f64; 2]]) -> f64 {
    let n = points.len();
    (0..n)
        .map(|i| {
            let a = points[i];
            let b = points[(i + 1) % n];
            a[0] * b[1] - b[0] * a[1]
        })
        .sum()
}

impl House {
    pub fn validate(&self) -> Result<(), SceneError> {
        let h = self.id.as_str();
        if h.trim().is_empty() {
            return Err(invalid(h, "house id is empty".into()));
        }
        if self.rooms.is_empty() {
            return Err(invalid(h, "house has no rooms".into()));
        }
        let mut room_ids = std::collections::BTreeSet::new();
        for room in &self.rooms {
            let ctx = format!("room '{}'", room.id);
            if room.id.trim().is_empty() || room.room_type.trim().is_empty() {
                return Err(invalid(
                    h,
                    format!("{ctx}: id and room_type must be non-empty"),
                ));
            }
            if !room_ids.insert(room.id.as_str()) {
                return Err(invalid(h, format!("{ctx}: room id is used twice")));
            }
            if room.floor_polygon_m.len() < 3 {
                return Err(invalid(
                    h,
                    format!(
                        "{ctx}: floor_polygon_m has {} points (needs at least 3)",
                        room.floor_polygon_m.len()
                    ),
                ));
            }
            let flat: Vec<f64> = room.floor_polygon_m.iter().flatten().copied().collect();
            check_finite(h, &format!("{ctx} floor_polygon_m"), &flat)?;
            if polygon_area2(&room.floor_polygon_m).abs() < 1e-6 {
                return Err(invalid(h, format!("{ctx}: floor polygon has zero area")));
            }
        }
        for (i, wall) in self.walls.iter().enumerate() {
            let ctx = format!("wall #{i}");
            let ends = [wall.from_m[0], wall.from_m[1], wall.to_m[0], wall.to_m[1]];
            check_finite(h, &format!("{ctx} from_m/to_m"), &ends)?;
            check_positive(
                h,
                &format!("{ctx} height_m/thickness_m"),
                &[wall.height_m, wall.thickness_m],
            )?;
            let length = wall.length_m();
            if length < 1e-6 {
                return Err(invalid(h, format!("{ctx}: from_m and to_m coincide")));
            }
            // Ends far enough apart overflow the length, and every box of the wall with it.
            if !length.is_finite() {
                return Err(invalid(h, format!("{ctx}: wall is too long to measure")));
            }
            let mut doors = wall.doors.clone();
            for (j, door) in doors.iter().enumerate() {
                let dctx = format!("{ctx} door #{j}");
                check_finite(h, &format!("{dctx} offset_m"), &[door.offset_m])?;
                check_positive(h, &format!("{dctx} width_m"), &[door.width_m])?;
                if door.offset_m < 0.0 || door.offset_m + door.width_m > length + 1e-9 {
                    return Err(invalid(
                        h,
                        format!(
                            "{dctx}: gap [{:.3}, {:.3}] m is not inside the wall of length {length:.3} m",
                            door.offset_m,
                            door.offset_m + door.width_m
                        ),
                    ));
                }
            }
            doors.sort_by(|a, b| a.offset_m.total_cmp(&b.offset_m));
            if doors
                .windows(2)
                .any(|w| w[0].offset_m + w[0].width_m > w[1].offset_m + 1e-9)
            {
                return Err(invalid(h, format!("{ctx}: door gaps overlap")));
            }
        }
        let mut object_ids = std::collections::BTreeSet::new();
        for object in &self.objects {
            let ctx = format!("object {} ('{}')", object.id, object.category);
            if object.id == 0 {
                return Err(invalid(
                    h,
                    format!("{ctx}: id 0 is reserved for 'no object'"),
                ));
            }
            if !object_ids.insert(object.id) {
                return Err(invalid(h, format!("{ctx}: object id is used twice")));
            }
            if object.category.trim().is_empty() {
                return Err(invalid(h, format!("{ctx}: category is empty")));
            }
            check_finite(h, &format!("{ctx} center_m"), &object.center_m)?;
            check_positive(h, &format!("{ctx} half_extents_m"), &object.half_extents_m)?;
            check_finite(h, &format!("{ctx} yaw_rad"), &[object.yaw_rad])?;
        }
        Ok(())
    }

    /// The first room whose floor polygon contains `p` (even-odd rule).
    pub fn room_index_at(&self, p: [f64; 2]) -> Option<usize> {
        self.rooms
            .iter()
            .position(|room| point_in_polygon(p, &room.floor_polygon_m))
    }

    /// Bounds of all floor polygons, `(min, max)`; `None` for a house without floor points.
    pub fn floor_bounds_m(&self) -> Option<([f64; 2], [f64; 2])> {
        let mut points = self.rooms.iter().flat_map(|r| r.floor_polygon_m.iter());
        let first = *points.next()?;
        let (mut lo, mut hi) = (first, first);
        for p in points {
            lo = [lo[0].min(p[0]), lo[1].min(p[1])];
            hi = [hi[0].max(p[0]), hi[1].max(p[1])];
        }
        Some((lo, hi))
    }
}

/// Even-odd test, so that either winding order works.
pub fn point_in_polygon(p: [f64; 2], polygon: &[[f64; 2]]) -> bool {
    let n = polygon.len();
    let mut inside = false;
    for i in 0..n {
        let a = polygon[i];
        let b = polygon[(i + 1) % n];
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_json() -> String {
        r#"{ "version": 1, "houses": [ {
            "id": "h",
            "rooms": [ { "id": "r", "room_type": "kitchen",
                         "floor_polygon_m": [[0,0],[4,0],[4,3],[0,3]] } ],
            "walls": [ { "from_m": [0,0], "to_m": [4,0], "height_m": 2.5, "thickness_m": 0.1,
                         "doors": [ { "offset_m": 1.0, "width_m": 0.9 } ] } ],
            "objects": [ { "id": 1, "category": "tv", "center_m": [1,1,1.2],
                           "half_extents_m": [0.5,0.05,0.3] } ] } ] }"#
            .to_string()
    }

    #[test]
    fn parses_documented_example() {
        let file = SceneFile::from_json_str(&sample_json(), "test").unwrap();
        assert_eq!(file.houses[0].objects[0].yaw_rad, 0.0);
        let again = SceneFile::from_json_str(&file.to_json_string().unwrap(), "again").unwrap();
        assert_eq!(file, again);
    }

    fn err_of(text: &str) -> String {
        SceneFile::from_json_str(text, "test")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn rejects_bad_input_with_clear_messages() {
        let base = sample_json();
        assert!(err_of(&base.replace("\"version\": 1", "\"version\": 2")).contains("version 2"));
        assert!(err_of(&base.replace("[0.5,0.05,0.3]", "[0.5,-0.05,0.3]")).contains("> 0"));
        assert!(err_of(&base.replace("\"offset_m\": 1.0", "\"offset_m\": 3.5")).contains("door"));
        assert!(err_of(&base.replace("\"id\": 1,", "\"id\": 0,")).contains("reserved"));
        assert!(err_of(&base.replace("[[0,0],[4,0],[4,3],[0,3]]", "[[0,0],[4,0]]")).contains("3"));
        assert!(err_of(&base.replace("\"category\"", "\"categry\"")).contains("JSON"));
        let two = base.replace(
            "\"half_extents_m\": [0.5,0.05,0.3] }",
            "\"half_extents_m\": [0.5,0.05,0.3] }, { \"id\": 1, \"category\": \"x\", \"center_m\": [0,0,0], \"half_extents_m\": [1,1,1] }",
        );
        assert!(err_of(&two).contains("twice"));
        // Found while writing the scene fuzz target's properties: ends 2e308 m apart overflow
        // the wall's length, which used to pass and give boxes with NaN centres.
        let huge = base.replace(
            "\"from_m\": [0,0], \"to_m\": [4,0]",
            "\"from_m\": [-1e308,0], \"to_m\": [1e308,0]",
        );
        assert!(err_of(&huge).contains("too long"));
    }

    #[test]
    fn wall_boxes_leave_the_door_open_below_the_lintel() {
        let file = SceneFile::from_json_str(&sample_json(), "test").unwrap();
        let boxes = file.houses[0].walls[0].solid_boxes();
        assert_eq!(boxes.len(), 3);
        // A point in the middle of the gap at knee height is in none of the boxes.
        let p = [1.45, 0.0];
        let blocked = boxes
            .iter()
            .any(|b| b.footprint_distance_m(p) == 0.0 && b.bottom_m() < 0.5);
        assert!(!blocked);
    }

    #[test]
    fn footprint_distance_respects_yaw() {
        let b = OrientedBox {
            center_m: [0.0, 0.0, 0.5],
            half_extents_m: [1.0, 0.1, 0.5],
            yaw_rad: std::f64::consts::FRAC_PI_2,
        };
        assert!(b.footprint_distance_m([0.0, 0.9]) == 0.0);
        assert!((b.footprint_distance_m([0.5, 0.0]) - 0.4).abs() < 1e-12);
    }

    #[test]
    fn nearest_point_and_segment_crossing_respect_yaw() {
        // 2 m long along y (yawed 90°), 0.2 m thick along x.
        let b = OrientedBox {
            center_m: [0.0, 0.0, 0.5],
            half_extents_m: [1.0, 0.1, 0.5],
            yaw_rad: std::f64::consts::FRAC_PI_2,
        };
        let n = b.footprint_nearest_m([0.5, 0.3]);
        assert!(
            (n[0] - 0.1).abs() < 1e-12 && (n[1] - 0.3).abs() < 1e-12,
            "{n:?}"
        );
        assert_eq!(b.footprint_nearest_m([0.05, 0.5]), [0.05, 0.5]);
        assert!(b.footprint_crossed_by([-1.0, 0.0], [1.0, 0.0]));
        assert!(b.footprint_crossed_by([-1.0, 0.9], [0.0, 0.9]));
        assert!(
            !b.footprint_crossed_by([-1.0, 1.2], [1.0, 1.2]),
            "passes beyond its end"
        );
        assert!(
            !b.footprint_crossed_by([0.5, -2.0], [0.5, 2.0]),
            "parallel, outside"
        );
        assert!(
            !b.footprint_crossed_by([-1.0, 0.0], [-0.1, 0.0]),
            "ends on its edge"
        );
    }
}
