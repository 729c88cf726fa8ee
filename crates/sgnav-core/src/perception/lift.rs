//! Lifting a 2D detection into world-frame 3D points.
//!
//! Masks and boxes always bleed onto whatever lies behind the object, so the depth samples are
//! filtered around their median before back-projection. The rule: keep samples whose depth is
//! within `max(3 * MAD, 5 cm + 2 % of the median)` of the median depth, where MAD is the median
//! absolute deviation. As long as the object covers more than half of the sampled pixels, the
//! median and MAD describe the object and the background falls outside the band; the floor on the
//! band keeps a flat, fronto-parallel face (MAD near 0) from being trimmed to nothing by sensor
//! noise, and grows with range because depth noise does.

use nalgebra::Point3;

use crate::geom::{Intrinsics, Pose};

use super::depth::DepthImage;
use super::detection::Detection;
use super::rle::Mask;

/// Inlier band in multiples of the median absolute deviation.
const MAD_BAND: f32 = 3.0;
/// Smallest inlier band half-width, metres, plus a fraction of the median depth.
const MIN_BAND_M: f32 = 0.05;
const MIN_BAND_FRACTION: f32 = 0.02;

/// Knobs for [`lift_detection`]; deserialisable from config, missing keys keep defaults.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LiftParams {
    /// Readings nearer than this are sensor artefacts (lens, robot body).
    pub min_depth_m: f32,
    /// Readings beyond this are too noisy to place an object.
    pub max_depth_m: f32,
    /// Sample every n-th pixel in u and v; 0 is treated as 1.
    pub pixel_stride: u32,
    /// Evenly thinned down to this many points after outlier removal; 0 is treated as 1.
    pub max_points: usize,
}

impl Default for LiftParams {
    fn default() -> Self {
        Self {
            min_depth_m: 0.1,
            max_depth_m: 10.0,
            pixel_stride: 2,
            max_points: 2000,
        }
    }
}

/// World-frame points of one detection and their summary.
#[derive(Debug, Clone, PartialEq)]
pub struct LiftedDetection {
    /// World frame, metres; empty when no support pixel had usable depth.
    pub points: Vec<Point3<f32>>,
    /// Mean of `points`; the origin when empty.
    pub centroid: Point3<f32>,
    pub aabb_min: Point3<f32>,
    pub aabb_max: Point3<f32>,
    /// Median depth of the sampled in-range pixels, before outlier removal; 0.0 when empty.
    pub median_depth_m: f32,
    /// Pixels in the detection's 2D support at full resolution (mask pixels, or the central
    /// box region), whether or not they had depth: a size in the image, not a point count.
    pub pixel_count: usize,
}

impl LiftedDetection {
    fn empty(pixel_count: usize) -> Self {
        Self {
            points: Vec::new(),
            centroid: Point3::origin(),
            aabb_min: Point3::origin(),
            aabb_max: Point3::origin(),
            median_depth_m: 0.0,
            pixel_count,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// A pixel with a usable depth reading.
#[derive(Debug, Clone, Copy)]
struct Sample {
    u: u32,
    v: u32,
    depth_m: f32,
}

/// Back-projects the detection's mask, or without one the central half (in each axis) of its
/// box, which is far less likely than the box edges to be background.
pub fn lift_detection(
    det: &Detection,
    depth: &DepthImage,
    camera: &Intrinsics,
    pose: &Pose,
    params: &LiftParams,
) -> LiftedDetection {
    let stride = params.pixel_stride.max(1);
    let in_range = |d: f32| d >= params.min_depth_m && d <= params.max_depth_m;
    let mut samples = Vec::new();
    let mut push = |u: u32, v: u32| {
        if let Some(d) = depth.get(u, v).filter(|&d| in_range(d)) {
            samples.push(Sample { u, v, depth_m: d });
        }
    };
    let pixel_count = match &det.mask {
        Some(mask) => {
            sample_mask(mask, stride, &mut push);
            mask.pixel_count()
        }
        None => {
            let [u0, v0, u1, v1] = central_region(det.bbox, depth.width, depth.height);
            for v in (v0..v1).step_by(stride as usize) {
                for u in (u0..u1).step_by(stride as usize) {
                    push(u, v);
                }
            }
            (u1.saturating_sub(u0) as usize).saturating_mul(v1.saturating_sub(v0) as usize)
        }
    };
    if samples.is_empty() {
        return LiftedDetection::empty(pixel_count);
    }
    let mut depths: Vec<f32> = samples.iter().map(|s| s.depth_m).collect();
    let median_depth_m = median(&mut depths);
    for d in &mut depths {
        *d = (*d - median_depth_m).abs();
    }
    let mad_m = median(&mut depths);
    let band_m = (MAD_BAND * mad_m).max(MIN_BAND_M + MIN_BAND_FRACTION * median_depth_m);
    samples.retain(|s| (s.depth_m - median_depth_m).abs() <= band_m);

    let points: Vec<Point3<f32>> = thin(&samples, params.max_points.max(1))
        .map(|s| pose.to_world(&camera.back_project(s.u as f32, s.v as f32, s.depth_m)))
        .collect();
    summarize(points, median_depth_m, pixel_count)
}

fn sample_mask(mask: &Mask, stride: u32, push: &mut impl FnMut(u32, u32)) {
    let Some([_, y0, _, y1]) = mask.bounds() else {
        return;
    };
    // Start on the image-wide stride grid so neighbouring detections sample consistently.
    let Some(first_row) = y0.div_ceil(stride).checked_mul(stride) else {
        return;
    };
    for v in (first_row..y1).step_by(stride as usize) {
        for (u, _) in mask.iter_row(v).filter(|(u, _)| u % stride == 0) {
            push(u, v);
        }
    }
}

/// Pixel index ranges `[u0, v0, u1, v1)` whose centres lie in the central half of the box.
/// A box too small to contain a pixel centre there falls back to its centre pixel.
fn central_region(bbox: [f32; 4], width: u32, height: u32) -> [u32; 4] {
    let [x0, y0, x1, y1] = bbox;
    let (u0, u1) = central_span(x0, x1, width);
    let (v0, v1) = central_span(y0, y1, height);
    [u0, v0, u1, v1]
}

fn central_span(lo: f32, hi: f32, size: u32) -> (u32, u32) {
    if size == 0 || !lo.is_finite() || !hi.is_finite() {
        return (0, 0);
    }
    let mid = 0.5 * (lo + hi);
    let quarter = 0.25 * (hi - lo);
    let limit = size as f32;
    // Pixel i covers [i, i + 1); its centre is i + 0.5.
    let start = (mid - quarter - 0.5).ceil().clamp(0.0, limit) as u32;
    let end = (mid + quarter - 0.5).ceil().clamp(0.0, limit) as u32;
    if start < end {
        (start, end)
    } else {
        let centre = (mid.floor().max(0.0) as u32).min(size - 1);
        (centre, centre + 1)
    }
}

/// Median by selection (the upper middle for even counts); `values` is reordered.
fn median(values: &mut [f32]) -> f32 {
    let mid = values.len() / 2;
    if values.is_empty() {
        return 0.0;
    }
    let (_, m, _) = values.select_nth_unstable_by(mid, f32::total_cmp);
    *m
}

/// At most `max` samples, evenly spread so a cap never drops one side of the object.
fn thin(samples: &[Sample], max: usize) -> impl Iterator<Item = &Sample> {
    let n = samples.len();
    let take = n.min(max);
    (0..take).filter_map(move |i| samples.get(i * n / take))
}

fn summarize(points: Vec<Point3<f32>>, median_depth_m: f32, pixel_count: usize) -> LiftedDetection {
    let Some(first) = points.first().copied() else {
        return LiftedDetection::empty(pixel_count);
    };
    let mut sum = [0f64; 3];
    let (mut lo, mut hi) = (first, first);
    for p in &points {
        sum[0] += f64::from(p.x);
        sum[1] += f64::from(p.y);
        sum[2] += f64::from(p.z);
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let n = points.len() as f64;
    let [sx, sy, sz] = sum;
    let centroid = Point3::new((sx / n) as f32, (sy / n) as f32, (sz / n) as f32);
    LiftedDetection {
        points,
        centroid,
        aabb_min: lo,
        aabb_max: hi,
        median_depth_m,
        pixel_count,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Camera 0.88 m above the floor at the origin, looking along +x.
    pub(crate) fn camera() -> Intrinsics {
        Intrinsics::from_hfov(640, 480, 79f32.to_radians())
    }

    pub(crate) fn pose() -> Pose {
        Pose::horizontal([0.0, 0.0, 0.88], 0.0)
    }

    /// Fronto-parallel box face at x = 3 m spanning y in [-0.3, 0.3], z in [0.5, 1.2].
    pub(crate) const FACE_X_M: f32 = 3.0;
    pub(crate) const FACE_Y_M: [f32; 2] = [-0.3, 0.3];
    pub(crate) const FACE_Z_M: [f32; 2] = [0.5, 1.2];
    pub(crate) const BACKGROUND_M: f32 = 8.0;

    /// Whether the ray through pixel (u, v) hits the face. For this pose a camera-frame ray
    /// (rx, ry, 1) at depth d lands at world (d, -rx d, 0.88 - ry d).
    pub(crate) fn hits_face(k: &Intrinsics, u: u32, v: u32) -> bool {
        let r = k.ray(u as f32, v as f32);
        let y = -r.x * FACE_X_M;
        let z = 0.88 - r.y * FACE_X_M;
        (FACE_Y_M[0]..=FACE_Y_M[1]).contains(&y) && (FACE_Z_M[0]..=FACE_Z_M[1]).contains(&z)
    }

    pub(crate) fn scene_depth(k: &Intrinsics) -> DepthImage {
        let depth_m = (0..k.height)
            .flat_map(|v| (0..k.width).map(move |u| (u, v)))
            .map(|(u, v)| {
                if hits_face(k, u, v) {
                    FACE_X_M
                } else {
                    BACKGROUND_M
                }
            })
            .collect();
        DepthImage {
            width: k.width,
            height: k.height,
            depth_m,
        }
    }

    /// The face's pixels, grown by `grow` pixels so the mask bleeds onto the background.
    pub(crate) fn face_mask(k: &Intrinsics, grow: u32) -> Mask {
        let face = Mask::from_rowmajor(
            &(0..k.width * k.height)
                .map(|i| hits_face(k, i % k.width, i / k.width))
                .collect::<Vec<_>>(),
            k.width,
            k.height,
        )
        .unwrap();
        let [x0, y0, x1, y1] = face.bounds().unwrap();
        let bits: Vec<bool> = (0..k.width * k.height)
            .map(|i| {
                let (u, v) = (i % k.width, i / k.width);
                u + grow >= x0 && u < x1 + grow && v + grow >= y0 && v < y1 + grow
            })
            .collect();
        Mask::from_rowmajor(&bits, k.width, k.height).unwrap()
    }

    fn detection(bbox: [f32; 4], mask: Option<Mask>) -> Detection {
        Detection {
            label: "box".into(),
            score: 0.9,
            bbox,
            mask,
        }
    }

    fn assert_on_face(lifted: &LiftedDetection) {
        assert!(!lifted.is_empty());
        for p in &lifted.points {
            assert!((p.x - FACE_X_M).abs() < 0.01, "point {p:?} is off the face");
        }
        assert!((lifted.median_depth_m - FACE_X_M).abs() < 1e-4);
    }

    #[test]
    fn mask_over_face_lifts_to_face_and_drops_background() {
        let k = camera();
        let depth = scene_depth(&k);
        let mask = face_mask(&k, 4);
        let background = mask.iter().filter(|&(u, v)| !hits_face(&k, u, v)).count();
        assert!(
            background > mask.pixel_count() / 10,
            "test needs real bleed"
        );
        let det = detection([0.0, 0.0, 1.0, 1.0], Some(mask.clone()));
        let lifted = lift_detection(&det, &depth, &k, &pose(), &LiftParams::default());
        assert_on_face(&lifted);
        assert_eq!(lifted.pixel_count, mask.pixel_count());
        // Extents match the face to about one sample spacing (2 px at 3 m is ~1.5 cm).
        let tol = 0.025;
        assert!(
            (lifted.aabb_min.y - FACE_Y_M[0]).abs() < tol,
            "{:?}",
            lifted.aabb_min
        );
        assert!(
            (lifted.aabb_max.y - FACE_Y_M[1]).abs() < tol,
            "{:?}",
            lifted.aabb_max
        );
        assert!(
            (lifted.aabb_min.z - FACE_Z_M[0]).abs() < tol,
            "{:?}",
            lifted.aabb_min
        );
        assert!(
            (lifted.aabb_max.z - FACE_Z_M[1]).abs() < tol,
            "{:?}",
            lifted.aabb_max
        );
        assert!((lifted.centroid.y - 0.0).abs() < tol);
        assert!((lifted.centroid.z - 0.85).abs() < tol);
    }

    #[test]
    fn bbox_uses_central_half_and_drops_background() {
        let k = camera();
        let depth = scene_depth(&k);
        let [x0, y0, x1, y1] = face_mask(&k, 0).bounds().unwrap().map(|c| c as f32);
        // Stretch the box to the right so its central half also covers background.
        let w = x1 - x0;
        let bbox = [x0, y0, x1 + 0.6 * w, y1];
        let [u0, v0, u1, v1] = central_region(bbox, k.width, k.height);
        let background = (v0..v1)
            .flat_map(|v| (u0..u1).map(move |u| (u, v)))
            .filter(|&(u, v)| !hits_face(&k, u, v))
            .count();
        assert!(
            background > 0,
            "test needs background in the central region"
        );
        let lifted = lift_detection(
            &detection(bbox, None),
            &depth,
            &k,
            &pose(),
            &LiftParams::default(),
        );
        assert_on_face(&lifted);
        assert_eq!(lifted.pixel_count, ((u1 - u0) * (v1 - v0)) as usize);
        // The central half of the face's height spans about half of [0.5, 1.2].
        let height_m = lifted.aabb_max.z - lifted.aabb_min.z;
        assert!((height_m - 0.35).abs() < 0.03, "height {height_m}");
        assert!(lifted.aabb_min.z > FACE_Z_M[0] && lifted.aabb_max.z < FACE_Z_M[1]);
    }

    #[test]
    fn no_valid_depth_gives_empty_result() {
        let k = camera();
        let mut depth = scene_depth(&k);
        depth.depth_m.iter_mut().for_each(|d| *d = 0.0);
        let det = detection([100.0, 100.0, 200.0, 200.0], None);
        let lifted = lift_detection(&det, &depth, &k, &pose(), &LiftParams::default());
        assert!(lifted.is_empty());
        assert_eq!(lifted.pixel_count, 50 * 50);
        // Everything beyond max_depth is "no valid depth" too.
        let depth = scene_depth(&k);
        let params = LiftParams {
            max_depth_m: 2.0,
            ..LiftParams::default()
        };
        let det = detection([0.0, 0.0, 640.0, 480.0], None);
        assert!(lift_detection(&det, &depth, &k, &pose(), &params).is_empty());
    }

    #[test]
    fn max_points_and_stride_are_respected() {
        let k = camera();
        let depth = scene_depth(&k);
        let mask = face_mask(&k, 0);
        let params = LiftParams {
            pixel_stride: 1,
            max_points: 100,
            ..LiftParams::default()
        };
        let det = detection([0.0, 0.0, 1.0, 1.0], Some(mask.clone()));
        let lifted = lift_detection(&det, &depth, &k, &pose(), &params);
        assert_eq!(lifted.points.len(), 100);
        assert_on_face(&lifted);
        let params = LiftParams {
            pixel_stride: 0,
            max_points: usize::MAX,
            ..LiftParams::default()
        };
        let lifted = lift_detection(&det, &depth, &k, &pose(), &params);
        assert_eq!(lifted.points.len(), mask.pixel_count());
    }

    #[test]
    fn tiny_box_falls_back_to_its_centre_pixel() {
        assert_eq!(central_span(10.2, 10.4, 640), (10, 11));
        assert_eq!(central_span(0.0, 8.0, 640), (2, 6));
        assert_eq!(central_span(630.0, 640.0, 640), (632, 637));
    }
}
