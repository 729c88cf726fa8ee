//! The one error type for rejected frames.
//!
//! Every variant names the offending field so a robot developer can fix the sender without
//! reading server logs, and maps to a stable [`InputErrorKind`] so the API layer can choose an
//! HTTP/gRPC status without matching on messages.

use std::fmt;

/// How the API layer should answer a rejected frame; serialised as `malformed` / `invalid` in
/// error bodies so clients can branch on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputErrorKind {
    /// The bytes cannot be parsed at all (bad base64, corrupt PNG/JPEG): HTTP 400.
    Malformed,
    /// Parsed fine but the values are unacceptable (NaN, sizes, unknown names, limits): HTTP 422.
    Invalid,
}

/// Path of the offending field, e.g. `pose.orientation` or `detections[3].mask`.
///
/// Kept as data rather than a formatted string so errors stay cheap to build and easy to
/// compare in tests; `Display` renders the dotted path clients see.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FieldPath {
    /// A field of the frame itself, already dotted (`depth.data`, `pose.orientation`).
    Frame(&'static str),
    /// A field of one detection; `part` is `None` for the detection as a whole.
    Detection {
        index: usize,
        part: Option<&'static str>,
    },
}

impl FieldPath {
    pub(crate) fn detection(index: usize, part: &'static str) -> Self {
        Self::Detection {
            index,
            part: Some(part),
        }
    }
}

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Frame(path) => f.write_str(path),
            Self::Detection { index, part: None } => write!(f, "detections[{index}]"),
            Self::Detection {
                index,
                part: Some(part),
            } => write!(f, "detections[{index}].{part}"),
        }
    }
}

/// Why a frame was rejected. Messages start with the field path and say what was expected.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    #[error("{field}: invalid base64: {source}")]
    Base64 {
        field: FieldPath,
        #[source]
        source: base64::DecodeError,
    },

    #[error("{field}: corrupt {format} data: {detail}")]
    CorruptImage {
        field: FieldPath,
        format: &'static str,
        detail: String,
    },

    #[error("{field}: {value} is not a finite number")]
    NotFinite { field: FieldPath, value: f64 },

    #[error("{field}: {detail}")]
    OutOfRange { field: FieldPath, detail: String },

    #[error("pose.orientation: quaternion norm {norm} is not 1 within {tolerance:e}")]
    QuaternionNorm { norm: f64, tolerance: f64 },

    #[error("pose.orientation: quaternion is zero and has no rotation")]
    ZeroQuaternion,

    #[error("{field}: unknown encoding {encoding:?}, expected one of {expected}")]
    UnknownEncoding {
        field: FieldPath,
        encoding: String,
        expected: &'static str,
    },

    #[error("{field}: {width}x{height} does not match camera {camera_width}x{camera_height}")]
    SizeMismatch {
        field: FieldPath,
        width: u64,
        height: u64,
        camera_width: u32,
        camera_height: u32,
    },

    #[error("{field}: {got} bytes, expected {expected} for {encoding}")]
    ByteLength {
        field: FieldPath,
        got: usize,
        expected: usize,
        encoding: &'static str,
    },

    #[error("{field}: {detail}")]
    PixelFormat { field: FieldPath, detail: String },

    #[error("{field}: payload of about {bytes} bytes exceeds the {max} byte limit")]
    PayloadTooLarge {
        field: FieldPath,
        bytes: usize,
        max: usize,
    },

    #[error("{field}: {pixels} pixels exceeds the {max} pixel limit")]
    ImageTooLarge {
        field: FieldPath,
        pixels: u64,
        max: u64,
    },

    #[error("camera: {detail}")]
    BadCamera { detail: String },

    #[error("detections: {count} detections exceeds the limit of {max}")]
    TooManyDetections { count: usize, max: usize },

    #[error("{field}: {detail}")]
    BadLabel { field: FieldPath, detail: String },

    #[error("{field}: a detection needs a bbox or a mask")]
    MissingGeometry { field: FieldPath },

    #[error("{field}: {detail}")]
    BadBox { field: FieldPath, detail: String },

    #[error(
        "{field}: mask size [{height}, {width}] does not match camera [{camera_height}, {camera_width}]"
    )]
    MaskSize {
        field: FieldPath,
        height: u32,
        width: u32,
        camera_height: u32,
        camera_width: u32,
    },

    #[error("{field}: run lengths sum to {sum}, expected h*w = {expected}")]
    RleSum {
        field: FieldPath,
        /// Saturates at the first run that overshoots, so huge counts never overflow.
        sum: u64,
        expected: u64,
    },

    #[error("{field}: mask has no set pixels")]
    EmptyMask { field: FieldPath },
}

impl PerceptionError {
    /// Stable classification for choosing a status code.
    pub fn kind(&self) -> InputErrorKind {
        match self {
            Self::Base64 { .. } | Self::CorruptImage { .. } => InputErrorKind::Malformed,
            _ => InputErrorKind::Invalid,
        }
    }

    /// Which input field was at fault.
    pub fn field(&self) -> FieldPath {
        match self {
            Self::Base64 { field, .. }
            | Self::CorruptImage { field, .. }
            | Self::NotFinite { field, .. }
            | Self::OutOfRange { field, .. }
            | Self::UnknownEncoding { field, .. }
            | Self::SizeMismatch { field, .. }
            | Self::ByteLength { field, .. }
            | Self::PixelFormat { field, .. }
            | Self::PayloadTooLarge { field, .. }
            | Self::ImageTooLarge { field, .. }
            | Self::BadLabel { field, .. }
            | Self::MissingGeometry { field }
            | Self::BadBox { field, .. }
            | Self::MaskSize { field, .. }
            | Self::RleSum { field, .. }
            | Self::EmptyMask { field } => *field,
            Self::QuaternionNorm { .. } | Self::ZeroQuaternion => {
                FieldPath::Frame("pose.orientation")
            }
            Self::BadCamera { .. } => FieldPath::Frame("camera"),
            Self::TooManyDetections { .. } => FieldPath::Frame("detections"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_paths_render_dotted() {
        assert_eq!(FieldPath::Frame("depth.data").to_string(), "depth.data");
        assert_eq!(
            FieldPath::detection(3, "mask").to_string(),
            "detections[3].mask"
        );
        let whole = FieldPath::Detection {
            index: 2,
            part: None,
        };
        assert_eq!(whole.to_string(), "detections[2]");
    }

    #[test]
    fn kind_serialises_snake_case() {
        let json = serde_json::to_string(&InputErrorKind::Malformed).unwrap();
        assert_eq!(json, "\"malformed\"");
    }

    #[test]
    fn messages_lead_with_the_field() {
        let e = PerceptionError::SizeMismatch {
            field: FieldPath::Frame("depth"),
            width: 320,
            height: 240,
            camera_width: 640,
            camera_height: 480,
        };
        assert_eq!(
            e.to_string(),
            "depth: 320x240 does not match camera 640x480"
        );
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        let q = PerceptionError::QuaternionNorm {
            norm: 0.82,
            tolerance: 1e-3,
        };
        assert_eq!(
            q.to_string(),
            "pose.orientation: quaternion norm 0.82 is not 1 within 1e-3"
        );
    }
}
