//! Request bodies: `POST /v1/sessions` and `POST /v1/sessions/{id}/frames`. Numbers that
//! must be finite are `Option<f64>` so that `null` and NaN reach the service's validation
//! and come back as a 422 naming the field, instead of a parse error; an optional field
//! that is present is never read as absent, and integers may carry a zero fraction (see
//! [`de`]).

use super::de;
use serde::{Deserialize, Serialize};

/// Camera as a client describes it: full intrinsics or a horizontal field of view.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraRequest {
    #[serde(deserialize_with = "de::integer")]
    pub width: u32,
    #[serde(deserialize_with = "de::integer")]
    pub height: u32,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_number"
    )]
    pub fx: Option<f64>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_number"
    )]
    pub fy: Option<f64>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_number"
    )]
    pub cx: Option<f64>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_number"
    )]
    pub cy: Option<f64>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_number"
    )]
    pub hfov_deg: Option<f64>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentRequest {
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_number"
    )]
    pub height_m: Option<f64>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_number"
    )]
    pub radius_m: Option<f64>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_number"
    )]
    pub forward_step_m: Option<f64>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_number"
    )]
    pub turn_deg: Option<f64>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_number"
    )]
    pub camera_height_m: Option<f64>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptionsRequest {
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present"
    )]
    pub policy: Option<String>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present"
    )]
    pub reasoner: Option<String>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_integer"
    )]
    pub seed: Option<u64>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_integer"
    )]
    pub max_steps: Option<u32>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present_number"
    )]
    pub success_distance_m: Option<f64>,
    /// With `reasoner: llm`: each frame waits for all its LLM answers (up to
    /// `llm.sync_timeout_ms`) instead of deciding at `llm.decision_deadline_ms` with what is
    /// known. For reproducible evaluation, not for robots.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present"
    )]
    pub sync_llm: Option<bool>,
}

/// `POST /v1/sessions` body.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateSessionRequest {
    pub goal: String,
    pub camera: CameraRequest,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present"
    )]
    pub agent: Option<AgentRequest>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present"
    )]
    pub options: Option<OptionsRequest>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseJson {
    /// `[x, y, z]` metres, world frame (z up).
    pub position: Vec<Option<f64>>,
    /// `[qx, qy, qz, qw]`, camera-to-world, camera frame OpenCV optical.
    pub orientation: Vec<Option<f64>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageJson {
    pub encoding: String,
    /// Base64 (standard alphabet, padding optional).
    pub data: String,
}

/// COCO uncompressed run-length encoding, as pycocotools writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaskJson {
    /// `[height, width]`.
    #[serde(deserialize_with = "de::integer_pair")]
    pub size: [u32; 2],
    /// Column-major runs, starting with zeros.
    #[serde(deserialize_with = "de::integers")]
    pub counts: Vec<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectionJson {
    pub label: String,
    pub score: Option<f64>,
    /// `[x0, y0, x1, y1]` pixels.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present"
    )]
    pub bbox: Option<Vec<Option<f64>>>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present"
    )]
    pub mask: Option<MaskJson>,
}

/// `POST /v1/sessions/{id}/frames` body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameJson {
    #[serde(deserialize_with = "de::integer")]
    pub seq: u64,
    pub timestamp_s: Option<f64>,
    pub pose: PoseJson,
    pub depth: ImageJson,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "de::present"
    )]
    pub rgb: Option<ImageJson>,
    #[serde(default)]
    pub detections: Vec<DetectionJson>,
}
