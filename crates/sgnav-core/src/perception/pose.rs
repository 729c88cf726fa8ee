//! Camera pose and timestamp checks.
//!
//! A slightly denormalised quaternion is normal after float round trips through JSON, but one
//! that is far from unit usually means the sender mixed up component order or units, so it is
//! rejected rather than silently normalised into a wrong rotation.

use crate::geom::Pose;

use super::error::{FieldPath, PerceptionError};

/// How far from 1 a quaternion's norm may be before we assume a sender bug.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Positions beyond this are not a robot on Earth and would lose all precision as `f32`.
pub const MAX_POSITION_M: f64 = 1.0e6;

pub(crate) fn decode_timestamp(timestamp_s: f64) -> Result<f64, PerceptionError> {
    let field = FieldPath::Frame("timestamp_s");
    if !timestamp_s.is_finite() {
        return Err(PerceptionError::NotFinite {
            field,
            value: timestamp_s,
        });
    }
    if timestamp_s < 0.0 {
        return Err(PerceptionError::OutOfRange {
            field,
            detail: format!("{timestamp_s} is negative"),
        });
    }
    Ok(timestamp_s)
}

/// Converts a wire pose to the camera-to-world [`Pose`], renormalising the rotation.
pub fn decode_pose(
    position: [f64; 3],
    orientation_xyzw: [f64; 4],
) -> Result<Pose, PerceptionError> {
    let position_field = FieldPath::Frame("pose.position");
    let orientation_field = FieldPath::Frame("pose.orientation");
    for value in position {
        if !value.is_finite() {
            return Err(PerceptionError::NotFinite {
                field: position_field,
                value,
            });
        }
        if value.abs() > MAX_POSITION_M {
            return Err(PerceptionError::OutOfRange {
                field: position_field,
                detail: format!("{value} m is beyond {MAX_POSITION_M} m from the origin"),
            });
        }
    }
    for value in orientation_xyzw {
        if !value.is_finite() {
            return Err(PerceptionError::NotFinite {
                field: orientation_field,
                value,
            });
        }
    }
    let norm = orientation_xyzw.iter().map(|c| c * c).sum::<f64>().sqrt();
    if norm == 0.0 {
        return Err(PerceptionError::ZeroQuaternion);
    }
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(PerceptionError::QuaternionNorm {
            // Rounded so the message reads "0.82", not "0.8200000000000001".
            norm: (norm * 1e6).round() / 1e6,
            tolerance: QUATERNION_NORM_TOLERANCE,
        });
    }
    let q = orientation_xyzw.map(|c| (c / norm) as f32);
    let p = position.map(|c| c as f32);
    Ok(Pose::from_parts(p, q))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::error::InputErrorKind;

    fn field_of(e: &PerceptionError) -> String {
        e.field().to_string()
    }

    #[test]
    fn identity_pose_is_accepted_and_renormalised() {
        let pose = decode_pose([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0005]).unwrap();
        let q = pose.orientation_xyzw();
        assert!((q[3] - 1.0).abs() < 1e-6);
        assert!((pose.position().x - 1.0).abs() < 1e-6);
    }

    #[test]
    fn non_unit_quaternion_is_invalid() {
        let e = decode_pose([0.0; 3], [0.0, 0.0, 0.0, 0.82]).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(field_of(&e), "pose.orientation");
        assert_eq!(
            e.to_string(),
            "pose.orientation: quaternion norm 0.82 is not 1 within 1e-3"
        );
    }

    #[test]
    fn zero_quaternion_is_invalid() {
        let e = decode_pose([0.0; 3], [0.0; 4]).unwrap_err();
        assert!(matches!(e, PerceptionError::ZeroQuaternion));
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(field_of(&e), "pose.orientation");
    }

    #[test]
    fn nan_quaternion_is_invalid() {
        let e = decode_pose([0.0; 3], [f64::NAN, 0.0, 0.0, 1.0]).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(field_of(&e), "pose.orientation");
    }

    #[test]
    fn non_finite_or_huge_position_is_invalid() {
        for bad in [f64::NAN, f64::INFINITY, 1e300] {
            let e = decode_pose([0.0, bad, 0.0], [0.0, 0.0, 0.0, 1.0]).unwrap_err();
            assert_eq!(e.kind(), InputErrorKind::Invalid);
            assert_eq!(field_of(&e), "pose.position");
        }
    }

    #[test]
    fn timestamp_must_be_finite_and_non_negative() {
        assert_eq!(decode_timestamp(12.5).unwrap(), 12.5);
        for bad in [-0.5, f64::NAN, f64::INFINITY] {
            let e = decode_timestamp(bad).unwrap_err();
            assert_eq!(e.kind(), InputErrorKind::Invalid);
            assert_eq!(field_of(&e), "timestamp_s");
        }
    }
}
