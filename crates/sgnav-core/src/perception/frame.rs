//! The boundary between transport and perception: raw frames in, validated frames out.
//!
//! The API layer converts JSON or protobuf into [`RawFrame`]; nothing past [`decode_frame`] has
//! to re-check what a robot sent.

use crate::geom::{Intrinsics, Pose};

use super::codec::Expected;
use super::depth::{DepthImage, decode_depth};
use super::detection::{Detection, check_detection_count, decode_detections};
use super::error::{FieldPath, PerceptionError};
use super::pose::{decode_pose, decode_timestamp};
use super::rgb::{RgbImage, decode_rgb};

/// One posed RGB-D frame as it arrived, unchecked.
#[derive(Debug, Clone, PartialEq)]
pub struct RawFrame {
    pub seq: u64,
    pub timestamp_s: f64,
    /// Camera position in the world frame, metres.
    pub position: [f64; 3],
    /// Camera-to-world rotation, ROS order.
    pub orientation_xyzw: [f64; 4],
    pub depth: RawImage,
    pub rgb: Option<RawImage>,
    pub detections: Vec<RawDetection>,
}

/// An encoded image and the name of its encoding (`png16_mm`, `jpeg`, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct RawImage {
    pub encoding: String,
    pub data: ImageData,
}

/// JSON carries images as base64 text, gRPC as bytes; both decode the same way.
#[derive(Debug, Clone, PartialEq)]
pub enum ImageData {
    Base64(String),
    Bytes(Vec<u8>),
}

/// One 2D detection as the robot's detector reported it.
#[derive(Debug, Clone, PartialEq)]
pub struct RawDetection {
    pub label: String,
    pub score: f64,
    /// `[x0, y0, x1, y1]` in pixels, corners of the box edges.
    pub bbox: Option<[f64; 4]>,
    pub mask: Option<RawMask>,
}

/// COCO uncompressed RLE, exactly as pycocotools writes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawMask {
    /// `[height, width]`, COCO's order.
    pub size: [u32; 2],
    /// Alternating run lengths in column-major order, starting with a run of zeros.
    pub counts: Vec<u32>,
}

/// Bounds on what one frame may ask of the server.
///
/// Deserialisable so deployments can tune it from a config file; missing keys keep defaults.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    pub max_detections: usize,
    /// In characters, after trimming, both as sent and as stored (lowercased).
    pub max_label_len: usize,
    /// Detections scoring below this are dropped, not rejected: a noisy detector should not
    /// lose the whole frame.
    pub min_detection_score: f64,
    /// Applies to the camera, and so to every image that must match it.
    pub max_image_pixels: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_detections: 256,
            max_label_len: 64,
            min_detection_score: 0.0,
            max_image_pixels: 4096 * 4096,
        }
    }
}

/// A frame whose every value has been checked and converted to working units.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub seq: u64,
    pub timestamp_s: f64,
    pub pose: Pose,
    pub depth: DepthImage,
    pub rgb: Option<RgbImage>,
    pub detections: Vec<Detection>,
}

/// Validates and decodes a frame against the configured camera.
///
/// Cheap checks run first so that a bad pose or an absurd detection count is reported without
/// paying for image decoding.
pub fn decode_frame(
    raw: &RawFrame,
    camera: &Intrinsics,
    limits: &Limits,
) -> Result<Frame, PerceptionError> {
    let timestamp_s = decode_timestamp(raw.timestamp_s)?;
    let pose = decode_pose(raw.position, raw.orientation_xyzw)?;
    check_detection_count(raw.detections.len(), limits)?;
    let expected = check_camera(camera, limits)?;
    let depth = decode_depth(&raw.depth, &expected)?;
    let rgb = raw
        .rgb
        .as_ref()
        .map(|image| decode_rgb(image, &expected))
        .transpose()?;
    let detections = decode_detections(&raw.detections, camera, limits)?;
    Ok(Frame {
        seq: raw.seq,
        timestamp_s,
        pose,
        depth,
        rgb,
        detections,
    })
}

/// The camera is configuration, not input, but every size check trusts it, so a broken one
/// must fail loudly instead of letting mismatched images through.
fn check_camera(camera: &Intrinsics, limits: &Limits) -> Result<Expected, PerceptionError> {
    let bad = |detail: String| PerceptionError::BadCamera { detail };
    if camera.width == 0 || camera.height == 0 {
        return Err(bad(format!(
            "{}x{} has no pixels",
            camera.width, camera.height
        )));
    }
    let focal_ok = |f: f32| f.is_finite() && f > 0.0;
    if !focal_ok(camera.fx) || !focal_ok(camera.fy) {
        return Err(bad(format!(
            "focal lengths fx={} fy={} must be finite and positive",
            camera.fx, camera.fy
        )));
    }
    if !camera.cx.is_finite() || !camera.cy.is_finite() {
        return Err(bad(format!(
            "principal point ({}, {}) must be finite",
            camera.cx, camera.cy
        )));
    }
    let pixels = u64::from(camera.width) * u64::from(camera.height);
    if pixels > limits.max_image_pixels {
        return Err(PerceptionError::ImageTooLarge {
            field: FieldPath::Frame("camera"),
            pixels,
            max: limits.max_image_pixels,
        });
    }
    let pixels = usize::try_from(pixels).map_err(|_| PerceptionError::ImageTooLarge {
        field: FieldPath::Frame("camera"),
        pixels,
        max: usize::MAX as u64,
    })?;
    Ok(Expected {
        width: camera.width,
        height: camera.height,
        pixels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::error::InputErrorKind;
    use crate::perception::lift::tests::{FACE_X_M, camera, face_mask, pose, scene_depth};
    use crate::perception::lift::{LiftParams, lift_detection};
    use crate::perception::rle::encode_rle;
    use base64::Engine;
    use sgnav_codec::encode_png16_mm;

    fn b64(bytes: &[u8]) -> ImageData {
        ImageData::Base64(base64::engine::general_purpose::STANDARD.encode(bytes))
    }

    /// The lift tests' scene, sent the way a robot would send it.
    fn scene_frame(k: &Intrinsics, detections: usize) -> RawFrame {
        let depth = scene_depth(k);
        let png = encode_png16_mm(&depth.depth_m, k.width, k.height).unwrap();
        let mask = face_mask(k, 3).to_rowmajor();
        let rle = encode_rle(&mask, k.height, k.width);
        let q = pose().orientation_xyzw().map(f64::from);
        RawFrame {
            seq: 7,
            timestamp_s: 12.5,
            position: [0.0, 0.0, 0.88],
            orientation_xyzw: q,
            depth: RawImage {
                encoding: "png16_mm".into(),
                data: b64(&png),
            },
            rgb: None,
            detections: (0..detections)
                .map(|i| RawDetection {
                    label: format!("Box {i}"),
                    score: 0.8,
                    bbox: None,
                    mask: Some(rle.clone()),
                })
                .collect(),
        }
    }

    #[test]
    fn limits_load_from_partial_config() {
        let limits: Limits = serde_json::from_str(r#"{"max_detections": 8}"#).unwrap();
        assert_eq!(limits.max_detections, 8);
        assert_eq!(limits.max_label_len, 64);
        assert!(serde_json::from_str::<Limits>(r#"{"max_detection": 8}"#).is_err());
    }

    #[test]
    fn scene_decodes_and_lifts_onto_the_face() {
        let k = camera();
        let frame = decode_frame(&scene_frame(&k, 1), &k, &Limits::default()).unwrap();
        assert_eq!((frame.seq, frame.timestamp_s), (7, 12.5));
        assert_eq!(frame.detections[0].label, "box 0");
        let lifted = lift_detection(
            &frame.detections[0],
            &frame.depth,
            &k,
            &frame.pose,
            &LiftParams::default(),
        );
        assert!(!lifted.is_empty());
        assert!(lifted.points.iter().all(|p| (p.x - FACE_X_M).abs() < 0.01));
    }

    #[test]
    fn optional_rgb_is_decoded_and_checked() {
        let k = camera();
        let mut raw = scene_frame(&k, 0);
        raw.rgb = Some(RawImage {
            encoding: "rgb8".into(),
            data: ImageData::Bytes(vec![9; 640 * 480 * 3]),
        });
        let frame = decode_frame(&raw, &k, &Limits::default()).unwrap();
        assert_eq!(frame.rgb.map(|i| (i.width, i.height)), Some((640, 480)));
        raw.rgb = Some(RawImage {
            encoding: "rgb8".into(),
            data: ImageData::Bytes(vec![9; 10]),
        });
        let e = decode_frame(&raw, &k, &Limits::default()).unwrap_err();
        assert_eq!(e.field().to_string(), "rgb.data");
    }

    #[test]
    fn pose_and_timestamp_errors_surface_with_their_fields() {
        let k = camera();
        let mut raw = scene_frame(&k, 0);
        raw.orientation_xyzw = [0.0, 0.0, 0.0, 0.5];
        let e = decode_frame(&raw, &k, &Limits::default()).unwrap_err();
        assert_eq!(e.field().to_string(), "pose.orientation");
        raw.timestamp_s = f64::NAN;
        let e = decode_frame(&raw, &k, &Limits::default()).unwrap_err();
        assert_eq!(e.field().to_string(), "timestamp_s");
    }

    #[test]
    fn detection_count_is_checked_before_images_are_decoded() {
        let k = camera();
        let mut raw = scene_frame(&k, 3);
        raw.depth.data = ImageData::Base64("garbage!".into());
        let limits = Limits {
            max_detections: 2,
            ..Limits::default()
        };
        let e = decode_frame(&raw, &k, &limits).unwrap_err();
        assert!(matches!(
            e,
            PerceptionError::TooManyDetections { count: 3, max: 2 }
        ));
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(e.field().to_string(), "detections");
    }

    #[test]
    fn depth_size_mismatch_reads_clearly() {
        let k = camera();
        let mut raw = scene_frame(&k, 0);
        let small = encode_png16_mm(&vec![1.0; 320 * 240], 320, 240).unwrap();
        raw.depth.data = ImageData::Bytes(small);
        let e = decode_frame(&raw, &k, &Limits::default()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "depth: 320x240 does not match camera 640x480"
        );
        assert_eq!(e.kind(), InputErrorKind::Invalid);
    }

    #[test]
    fn huge_camera_is_refused_before_allocating() {
        let k = Intrinsics::from_hfov(100_000, 100_000, 1.0);
        let mut raw = scene_frame(&camera(), 0);
        raw.depth.data =
            ImageData::Bytes(crate::perception::depth::tests::bomb_png(100_000, 100_000));
        let e = decode_frame(&raw, &k, &Limits::default()).unwrap_err();
        assert!(matches!(e, PerceptionError::ImageTooLarge { .. }), "{e}");
        assert_eq!(e.field().to_string(), "camera");
    }

    #[test]
    fn broken_camera_is_an_error_not_a_panic() {
        let raw = scene_frame(&camera(), 0);
        for k in [
            Intrinsics::from_hfov(0, 480, 1.0),
            Intrinsics {
                fx: f32::NAN,
                ..camera()
            },
            Intrinsics {
                cy: f32::INFINITY,
                ..camera()
            },
        ] {
            let e = decode_frame(&raw, &k, &Limits::default()).unwrap_err();
            assert_eq!(e.field().to_string(), "camera");
        }
    }
}
