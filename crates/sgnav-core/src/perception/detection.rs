//! 2D detections: labels normalised, boxes clipped, masks decoded.
//!
//! Labels are lowercased and trimmed here so that "Chair " and "chair" are the same object
//! class for every later stage.

use crate::geom::Intrinsics;

use super::error::{FieldPath, PerceptionError};
use super::frame::{Limits, RawDetection};
use super::rle::{Mask, decode_rle};

/// A validated detection in image coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Trimmed and lowercased.
    pub label: String,
    /// In [0, 1].
    pub score: f32,
    /// `[x0, y0, x1, y1]` box edges in pixels, clipped to the image, x0 < x1 and y0 < y1.
    pub bbox: [f32; 4],
    pub mask: Option<Mask>,
}

/// Run before any image is decoded so an absurd count costs nothing.
pub(crate) fn check_detection_count(count: usize, limits: &Limits) -> Result<(), PerceptionError> {
    if count > limits.max_detections {
        return Err(PerceptionError::TooManyDetections {
            count,
            max: limits.max_detections,
        });
    }
    Ok(())
}

/// Validates every detection, dropping those below `limits.min_detection_score`.
///
/// Dropped detections are not decoded further, so a malformed mask on one of them goes
/// unreported; that is the price of not spending time on detections we discard.
pub(crate) fn decode_detections(
    raw: &[RawDetection],
    camera: &Intrinsics,
    limits: &Limits,
) -> Result<Vec<Detection>, PerceptionError> {
    check_detection_count(raw.len(), limits)?;
    let mut out = Vec::with_capacity(raw.len());
    for (index, det) in raw.iter().enumerate() {
        if let Some(det) = decode_detection(det, index, camera, limits)? {
            out.push(det);
        }
    }
    Ok(out)
}

fn decode_detection(
    raw: &RawDetection,
    index: usize,
    camera: &Intrinsics,
    limits: &Limits,
) -> Result<Option<Detection>, PerceptionError> {
    let label = decode_label(&raw.label, index, limits)?;
    let score = decode_score(raw.score, index)?;
    if raw.score < limits.min_detection_score {
        return Ok(None);
    }
    let bbox = raw
        .bbox
        .map(|b| decode_bbox(b, index, camera))
        .transpose()?;
    let mask = raw
        .mask
        .as_ref()
        .map(|m| {
            let [height, width] = m.size;
            if height != camera.height || width != camera.width {
                return Err(PerceptionError::MaskSize {
                    field: FieldPath::detection(index, "mask.size"),
                    height,
                    width,
                    camera_height: camera.height,
                    camera_width: camera.width,
                });
            }
            let mask = decode_rle(m, FieldPath::detection(index, "mask.counts"))?;
            if mask.is_empty() {
                return Err(PerceptionError::EmptyMask {
                    field: FieldPath::detection(index, "mask"),
                });
            }
            Ok(mask)
        })
        .transpose()?;
    let bbox = match (bbox, mask.as_ref().and_then(Mask::bounds)) {
        (Some(bbox), _) => bbox,
        (None, Some([x0, y0, x1, y1])) => [x0 as f32, y0 as f32, x1 as f32, y1 as f32],
        (None, None) => {
            return Err(PerceptionError::MissingGeometry {
                field: FieldPath::Detection { index, part: None },
            });
        }
    };
    Ok(Some(Detection {
        label,
        score,
        bbox,
        mask,
    }))
}

fn decode_label(raw: &str, index: usize, limits: &Limits) -> Result<String, PerceptionError> {
    let field = FieldPath::detection(index, "label");
    let bad = |detail: String| PerceptionError::BadLabel { field, detail };
    let label = raw.trim();
    if label.is_empty() {
        return Err(bad("label is empty".into()));
    }
    let chars = label.chars().count();
    if chars > limits.max_label_len {
        return Err(bad(format!(
            "label has {chars} characters, the limit is {}",
            limits.max_label_len
        )));
    }
    // Labels end up in logs and map files; control characters there only cause trouble.
    if label.chars().any(char::is_control) {
        return Err(bad("label contains control characters".into()));
    }
    // Lowercasing can lengthen a label ('İ' becomes two characters), and the limit is on
    // the label as stored.
    let label = label.to_lowercase();
    let lowered = label.chars().count();
    if lowered > limits.max_label_len {
        return Err(bad(format!(
            "label has {lowered} characters once lowercased, the limit is {}",
            limits.max_label_len
        )));
    }
    Ok(label)
}

fn decode_score(score: f64, index: usize) -> Result<f32, PerceptionError> {
    let field = FieldPath::detection(index, "score");
    if !score.is_finite() {
        return Err(PerceptionError::NotFinite {
            field,
            value: score,
        });
    }
    if !(0.0..=1.0).contains(&score) {
        return Err(PerceptionError::OutOfRange {
            field,
            detail: format!("{score} is outside [0, 1]"),
        });
    }
    Ok(score as f32)
}

/// Clips to the image; boxes partly outside are normal for objects at the frame edge, but one
/// wholly outside cannot describe anything we saw.
fn decode_bbox(
    bbox: [f64; 4],
    index: usize,
    camera: &Intrinsics,
) -> Result<[f32; 4], PerceptionError> {
    let field = FieldPath::detection(index, "bbox");
    if let Some(&value) = bbox.iter().find(|v| !v.is_finite()) {
        return Err(PerceptionError::NotFinite { field, value });
    }
    let [x0, y0, x1, y1] = bbox;
    if x0 >= x1 || y0 >= y1 {
        return Err(PerceptionError::BadBox {
            field,
            detail: format!("[{x0}, {y0}, {x1}, {y1}] needs x0 < x1 and y0 < y1"),
        });
    }
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    let clipped = [
        x0.clamp(0.0, w),
        y0.clamp(0.0, h),
        x1.clamp(0.0, w),
        y1.clamp(0.0, h),
    ];
    let [cx0, cy0, cx1, cy1] = clipped;
    if cx0 >= cx1 || cy0 >= cy1 {
        return Err(PerceptionError::BadBox {
            field,
            detail: format!(
                "[{x0}, {y0}, {x1}, {y1}] lies entirely outside the {}x{} image",
                camera.width, camera.height
            ),
        });
    }
    // Edges closer than f32 can tell apart (y1 = 1e-300 next to y0 = 0) collapse once
    // stored; the box must still have x0 < x1 and y0 < y1 then.
    let stored = clipped.map(|c| c as f32);
    let [sx0, sy0, sx1, sy1] = stored;
    if sx0 >= sx1 || sy0 >= sy1 {
        return Err(PerceptionError::BadBox {
            field,
            detail: format!("[{x0}, {y0}, {x1}, {y1}] is thinner than a pixel coordinate can hold"),
        });
    }
    Ok(stored)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::error::InputErrorKind;
    use crate::perception::frame::RawMask;
    use crate::perception::rle::encode_rle;

    const W: u32 = 8;
    const H: u32 = 6;

    fn camera() -> Intrinsics {
        Intrinsics::from_hfov(W, H, 1.2)
    }

    fn det(bbox: Option<[f64; 4]>, mask: Option<RawMask>) -> RawDetection {
        RawDetection {
            label: " Chair ".into(),
            score: 0.9,
            bbox,
            mask,
        }
    }

    fn square_mask() -> RawMask {
        let bits: Vec<bool> = (0..W * H)
            .map(|i| (2..5).contains(&(i % W)) && (1..3).contains(&(i / W)))
            .collect();
        encode_rle(&bits, H, W)
    }

    fn decode_one(d: RawDetection) -> Result<Vec<Detection>, PerceptionError> {
        decode_detections(&[d], &camera(), &Limits::default())
    }

    fn err_of(d: RawDetection) -> PerceptionError {
        match decode_one(d) {
            Err(e) => e,
            Ok(v) => panic!("expected an error, got {v:?}"),
        }
    }

    fn assert_invalid(e: &PerceptionError, field: &str) {
        assert_eq!(e.kind(), InputErrorKind::Invalid, "{e}");
        assert_eq!(e.field().to_string(), field, "{e}");
    }

    #[test]
    fn label_is_trimmed_and_lowercased_and_bbox_clipped() {
        let out = decode_one(det(Some([-3.0, 1.0, 20.0, 4.5]), None)).unwrap();
        assert_eq!(out[0].label, "chair");
        assert_eq!(out[0].bbox, [0.0, 1.0, 8.0, 4.5]);
        assert!((out[0].score - 0.9).abs() < 1e-6);
    }

    #[test]
    fn mask_only_derives_bbox() {
        let out = decode_one(det(None, Some(square_mask()))).unwrap();
        assert_eq!(out[0].bbox, [2.0, 1.0, 5.0, 3.0]);
        assert_eq!(out[0].mask.as_ref().map(Mask::pixel_count), Some(6));
    }

    #[test]
    fn empty_or_long_or_control_label_is_invalid() {
        let mut d = det(Some([0.0, 0.0, 1.0, 1.0]), None);
        d.label = "   ".into();
        assert_invalid(&err_of(d.clone()), "detections[0].label");
        d.label = "x".repeat(65);
        assert_invalid(&err_of(d.clone()), "detections[0].label");
        d.label = "é".repeat(64);
        assert!(
            decode_one(d.clone()).is_ok(),
            "limit counts characters, not bytes"
        );
        d.label = "cup\nboard".into();
        assert_invalid(&err_of(d.clone()), "detections[0].label");
        // Found while writing the frame fuzz target's properties: 'İ' lowercases to two
        // characters, so 40 of them used to be stored as an 80-character label.
        d.label = "İ".repeat(40);
        assert_invalid(&err_of(d), "detections[0].label");
    }

    /// Found by the grpc_frame fuzz target: a box of height 1e-300 passed the checks in f64
    /// and was stored in f32 as [0.5, 0.0, 3.5, 0.0], breaking y0 < y1.
    #[test]
    fn box_thinner_than_f32_is_invalid() {
        let d = det(Some([0.5, 0.0, 3.5, 1e-300]), None);
        assert_invalid(&err_of(d), "detections[0].bbox");
        let d = det(Some([1.0, 0.0, 1.0 + 1e-12, 2.0]), None);
        assert_invalid(&err_of(d), "detections[0].bbox");
    }

    #[test]
    fn score_must_be_finite_in_unit_interval() {
        for bad in [f64::NAN, -0.1, 1.5, f64::INFINITY] {
            let mut d = det(Some([0.0, 0.0, 1.0, 1.0]), None);
            d.score = bad;
            assert_invalid(&err_of(d), "detections[0].score");
        }
    }

    #[test]
    fn low_scores_are_dropped_not_rejected() {
        let mut d = det(Some([0.0, 0.0, 1.0, 1.0]), None);
        d.score = 0.2;
        let limits = Limits {
            min_detection_score: 0.5,
            ..Limits::default()
        };
        assert!(
            decode_detections(&[d], &camera(), &limits)
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn needs_bbox_or_mask() {
        let e = err_of(det(None, None));
        assert!(matches!(e, PerceptionError::MissingGeometry { .. }));
        assert_invalid(&e, "detections[0]");
    }

    #[test]
    fn bbox_must_be_finite_ordered_and_inside() {
        let e = err_of(det(Some([0.0, f64::NAN, 1.0, 1.0]), None));
        assert_invalid(&e, "detections[0].bbox");
        let e = err_of(det(Some([3.0, 0.0, 1.0, 1.0]), None));
        assert_invalid(&e, "detections[0].bbox");
        let e = err_of(det(Some([0.0, 2.0, 1.0, 2.0]), None));
        assert_invalid(&e, "detections[0].bbox");
        let e = err_of(det(Some([9.0, 0.0, 12.0, 3.0]), None));
        assert!(e.to_string().contains("entirely outside"), "{e}");
        assert_invalid(&e, "detections[0].bbox");
    }

    #[test]
    fn mask_size_must_match_camera() {
        let mut m = square_mask();
        m.size = [W, H];
        let e = err_of(det(None, Some(m)));
        assert!(matches!(e, PerceptionError::MaskSize { .. }));
        assert_invalid(&e, "detections[0].mask.size");
    }

    #[test]
    fn mask_counts_must_sum_to_pixels() {
        let mut m = square_mask();
        m.counts.push(1);
        let e = err_of(det(None, Some(m)));
        assert!(matches!(e, PerceptionError::RleSum { .. }));
        assert_invalid(&e, "detections[0].mask.counts");
    }

    #[test]
    fn empty_mask_is_invalid() {
        let m = RawMask {
            size: [H, W],
            counts: vec![W * H],
        };
        let e = err_of(det(None, Some(m)));
        assert!(matches!(e, PerceptionError::EmptyMask { .. }));
        assert_invalid(&e, "detections[0].mask");
    }

    #[test]
    fn errors_name_the_right_index() {
        let good = det(Some([0.0, 0.0, 1.0, 1.0]), None);
        let mut bad = good.clone();
        bad.score = 2.0;
        let list = [good.clone(), good.clone(), good, bad];
        let e = decode_detections(&list, &camera(), &Limits::default()).unwrap_err();
        assert_invalid(&e, "detections[3].score");
    }

    #[test]
    fn too_many_detections_is_invalid() {
        let d = det(Some([0.0, 0.0, 1.0, 1.0]), None);
        let limits = Limits {
            max_detections: 2,
            ..Limits::default()
        };
        let e = decode_detections(&vec![d; 3], &camera(), &limits).unwrap_err();
        assert!(matches!(e, PerceptionError::TooManyDetections { .. }));
        assert_invalid(&e, "detections");
    }
}
