//! Should a goal candidate have been seen in this frame? Re-perception counts a frame that
//! *should* show a candidate and does not detect it as evidence against it, so "should" must
//! be strict: a miss is only charged where a working detector would very likely have fired.
//!
//! A candidate should be visible when all of these hold:
//! - its centroid projects inside the image, away from the border by [`BORDER_FRAC`] of each
//!   side (objects cut by the image edge are often missed);
//! - it is between [`MIN_RANGE_M`] and [`VISIBLE_RANGE_M`] from the camera (beyond that,
//!   real detectors miss small objects often enough that a miss says little);
//! - the projection of its box covers at least [`MIN_AREA_FRAC`] of the image;
//! - depth at the centroid's pixel is a valid reading no nearer than the centroid minus
//!   [`OCCLUSION_MARGIN_M`] (nothing stands in front of it).
//!
//! These are generic assumptions about detectors and depth sensors, chosen as round
//! numbers, not fitted to the simulator or its houses.

use crate::geom::{Intrinsics, Pose};
use crate::perception::DepthImage;
use nalgebra::Point3;

/// Farthest camera-to-centroid distance at which a miss counts.
pub const VISIBLE_RANGE_M: f32 = 3.0;
/// Nearest: closer than this the object fills or overflows the view.
pub const MIN_RANGE_M: f32 = 0.3;
/// Fraction of each image side kept as a border where misses do not count.
pub const BORDER_FRAC: f32 = 0.1;
/// Smallest projected box, as a fraction of the image, for a miss to count.
pub const MIN_AREA_FRAC: f32 = 0.005;
/// Depth nearer than the centroid by more than this means something occludes it.
pub const OCCLUSION_MARGIN_M: f32 = 0.3;

/// Whether an object with box `min_m`..`max_m` and centroid `centroid_m` (world frame)
/// should have been visible in a frame taken from `pose` with `camera`, given its depth.
pub fn should_be_visible(
    camera: &Intrinsics,
    pose: &Pose,
    depth: &DepthImage,
    centroid_m: [f32; 3],
    min_m: [f32; 3],
    max_m: [f32; 3],
) -> bool {
    let c = pose.to_camera(&Point3::from(centroid_m));
    if !(MIN_RANGE_M..=VISIBLE_RANGE_M).contains(&c.coords.norm()) {
        return false;
    }
    let Some([u, v]) = camera.project(&c) else {
        return false;
    };
    let (w, h) = (camera.width as f32, camera.height as f32);
    let inside = |x: f32, side: f32| x >= side * BORDER_FRAC && x <= side * (1.0 - BORDER_FRAC);
    if !inside(u, w) || !inside(v, h) {
        return false;
    }
    if projected_area_frac(camera, pose, min_m, max_m) < MIN_AREA_FRAC {
        return false;
    }
    // In the image by the checks above, so the casts cannot wrap.
    match depth.get(u.round() as u32, v.round() as u32) {
        Some(z) if z > 0.0 => z >= c.z - OCCLUSION_MARGIN_M,
        _ => false,
    }
}

/// Area of the image-space bounding box of the box's projected corners (clipped to the
/// image), as a fraction of the image; 0 when a corner is behind the camera.
fn projected_area_frac(camera: &Intrinsics, pose: &Pose, min_m: [f32; 3], max_m: [f32; 3]) -> f32 {
    let (w, h) = (camera.width as f32, camera.height as f32);
    let mut lo = [f32::INFINITY; 2];
    let mut hi = [f32::NEG_INFINITY; 2];
    for corner in 0..8u8 {
        let pick = |axis: usize| {
            if corner & (1 << axis) == 0 {
                min_m.get(axis).copied().unwrap_or(0.0)
            } else {
                max_m.get(axis).copied().unwrap_or(0.0)
            }
        };
        let p = pose.to_camera(&Point3::new(pick(0), pick(1), pick(2)));
        let Some([u, v]) = camera.project(&p) else {
            return 0.0;
        };
        lo = [lo[0].min(u), lo[1].min(v)];
        hi = [hi[0].max(u), hi[1].max(v)];
    }
    let du = (hi[0].min(w) - lo[0].max(0.0)).max(0.0);
    let dv = (hi[1].min(h) - lo[1].max(0.0)).max(0.0);
    du * dv / (w * h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Intrinsics {
        Intrinsics::from_hfov(160, 120, 79f32.to_radians())
    }

    fn depth(z_m: f32) -> DepthImage {
        DepthImage {
            width: 160,
            height: 120,
            depth_m: vec![z_m; 160 * 120],
        }
    }

    /// A 0.6 m cube centred 2 m ahead of a camera at the origin looking along +x, at the
    /// camera's height.
    fn cube_ahead(x_m: f32, y_m: f32) -> ([f32; 3], [f32; 3], [f32; 3]) {
        (
            [x_m, y_m, 0.9],
            [x_m - 0.3, y_m - 0.3, 0.6],
            [x_m + 0.3, y_m + 0.3, 1.2],
        )
    }

    #[test]
    fn in_view_unoccluded_and_near_is_visible() {
        let pose = Pose::horizontal([0.0, 0.0, 0.9], 0.0);
        let (c, lo, hi) = cube_ahead(2.0, 0.0);
        assert!(should_be_visible(&camera(), &pose, &depth(1.7), c, lo, hi));
        // Behind a wall at 1.0 m: occluded.
        assert!(!should_be_visible(&camera(), &pose, &depth(1.0), c, lo, hi));
        // No depth reading: unknown, so not charged.
        assert!(!should_be_visible(&camera(), &pose, &depth(0.0), c, lo, hi));
    }

    #[test]
    fn outside_the_view_too_far_or_too_small_is_not() {
        let pose = Pose::horizontal([0.0, 0.0, 0.9], 0.0);
        // Behind the camera.
        let (c, lo, hi) = cube_ahead(-2.0, 0.0);
        assert!(!should_be_visible(&camera(), &pose, &depth(5.0), c, lo, hi));
        // Off to the side, beyond the half field of view.
        let (c, lo, hi) = cube_ahead(1.0, 2.0);
        assert!(!should_be_visible(&camera(), &pose, &depth(5.0), c, lo, hi));
        // Beyond the range where a miss counts.
        let (c, lo, hi) = cube_ahead(4.0, 0.0);
        assert!(!should_be_visible(&camera(), &pose, &depth(5.0), c, lo, hi));
        // A 2 cm object 2.5 m away projects to a few pixels.
        let c = [2.5, 0.0, 0.9];
        assert!(!should_be_visible(
            &camera(),
            &pose,
            &depth(5.0),
            c,
            [2.49, -0.01, 0.89],
            [2.51, 0.01, 0.91]
        ));
    }
}
