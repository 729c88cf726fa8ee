//! Fuzz body for the simulator's scene input: a scene file (`SceneFile::from_json_str`, which
//! validates) and ProcTHOR metadata (`procthor::parse_metadata`), both user-supplied files.
//! The `scene` target in `fuzz/` runs it on every generated input; `tests/fuzz_corpus.rs` at
//! the repository root runs it on every committed corpus file, on stable Rust.

use std::path::Path;

use sgnav_client::codec::property::{PropertyResult, ensure};

use crate::procthor::parse_metadata;
use crate::scene::{House, SceneFile};

fn finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

/// Values equal up to what a decimal round trip through JSON may change (one or two ulps).
fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

fn close_all<'a>(
    a: impl IntoIterator<Item = &'a f64>,
    b: impl IntoIterator<Item = &'a f64>,
) -> bool {
    let (a, b): (Vec<f64>, Vec<f64>) = (
        a.into_iter().copied().collect(),
        b.into_iter().copied().collect(),
    );
    a.len() == b.len() && a.iter().zip(&b).all(|(x, y)| close(*x, *y))
}

/// Every number of a house, in a fixed order, for comparing two houses up to rounding.
fn house_numbers(house: &House) -> Vec<f64> {
    let mut out = Vec::new();
    for room in &house.rooms {
        out.extend(room.floor_polygon_m.iter().flatten());
    }
    for wall in &house.walls {
        out.extend(wall.from_m.iter().chain(&wall.to_m));
        out.extend([wall.height_m, wall.thickness_m]);
        out.extend(wall.doors.iter().flat_map(|d| [d.offset_m, d.width_m]));
    }
    for object in &house.objects {
        out.extend(object.center_m.iter().chain(&object.half_extents_m));
        out.push(object.yaw_rad);
        out.push(f64::from(object.id));
    }
    out
}

/// What a validated house promises the renderer and the free-space grid.
fn check_house(house: &House) -> PropertyResult {
    ensure(
        house.floor_bounds_m().is_some_and(|(lo, hi)| {
            finite(&[lo[0], lo[1], hi[0], hi[1]]) && lo[0] <= hi[0] && lo[1] <= hi[1]
        }),
        || format!("house '{}' has no finite floor bounds", house.id),
    )?;
    for (i, wall) in house.walls.iter().enumerate() {
        let length_m = wall.length_m();
        // Rounding of the box arithmetic, relative to the wall's own size.
        let slack_m = 1e-9 * (1.0 + length_m.max(wall.height_m));
        for b in wall.solid_boxes() {
            let ok = finite(&b.center_m)
                && finite(&b.half_extents_m)
                && b.yaw_rad.is_finite()
                && b.half_extents_m.iter().all(|h| *h >= 0.0)
                && 2.0 * b.half_extents_m[0] <= length_m + slack_m
                && b.bottom_m() >= -slack_m
                && b.top_m() <= wall.height_m + slack_m;
            ensure(ok, || {
                format!("wall #{i} of '{}' has a broken solid box {b:?}", house.id)
            })?;
        }
    }
    Ok(())
}

/// Scene target: the bytes as a scene file, and as ProcTHOR metadata.
///
/// - an accepted scene's houses have finite floor bounds, and every wall's solid boxes are
///   finite, no longer than the wall and between the floor and the wall's top;
/// - an accepted scene survives `to_json_string` → `from_json_str` with the same houses, up
///   to the last bits of a decimal round trip;
/// - accepted metadata gives rooms larger than 0.5 m each way whose objects are finite with
///   positive sizes.
pub fn scene_input(data: &[u8]) -> PropertyResult {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(file) = SceneFile::from_json_str(text, "fuzz input")
    {
        for house in &file.houses {
            check_house(house)?;
        }
        let written = file
            .to_json_string()
            .map_err(|e| format!("a valid scene does not serialise: {e}"))?;
        let back = SceneFile::from_json_str(&written, "fuzz round trip")
            .map_err(|e| format!("a written scene does not load again: {e}"))?;
        let same = back.houses.len() == file.houses.len()
            && back.houses.iter().zip(&file.houses).all(|(a, b)| {
                a.id == b.id
                    && a.rooms.len() == b.rooms.len()
                    && a.walls.len() == b.walls.len()
                    && a.objects.len() == b.objects.len()
                    && close_all(&house_numbers(a), &house_numbers(b))
            });
        ensure(same, || "scene changed through save and load".into())?;
    }
    if let Ok(rooms) = parse_metadata(data, Path::new("fuzz-input.json")) {
        for room in &rooms {
            ensure(
                finite(&room.size_m) && room.size_m.iter().all(|s| *s > 0.5),
                || format!("room {} has size {:?}", room.source, room.size_m),
            )?;
            for o in &room.objects {
                ensure(
                    finite(&o.center_m)
                        && o.half_extents_m.iter().all(|h| h.is_finite() && *h > 0.0)
                        && o.yaw_rad.is_finite(),
                    || format!("room {} has a broken object {o:?}", room.source),
                )?;
            }
        }
    }
    Ok(())
}
