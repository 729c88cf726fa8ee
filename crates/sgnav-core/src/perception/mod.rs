//! Turning posed RGB-D frames from untrusted robots into validated, metric data.
//!
//! Everything a robot sends passes through [`decode_frame`], which either returns a [`Frame`]
//! whose every size and value has been checked, or a [`PerceptionError`] that names the field
//! at fault. Nothing here panics on input. [`lift_detection`] then places a detection in the
//! world. The encoders exist so the simulator and tests build frames exactly as robots do.

// Input flows through here: index only with checks.
#![deny(clippy::indexing_slicing)]

mod codec;
mod depth;
mod detection;
mod error;
mod frame;
pub mod fuzzing;
mod lift;
mod pose;
mod rgb;
mod rle;

pub use depth::{DepthEncoding, DepthImage};
pub use detection::Detection;
pub use error::{FieldPath, InputErrorKind, PerceptionError};
pub use frame::{
    Frame, ImageData, Limits, RawDetection, RawFrame, RawImage, RawMask, decode_frame,
};
pub use lift::{LiftParams, LiftedDetection, lift_detection};
pub use pose::{MAX_POSITION_M, QUATERNION_NORM_TOLERANCE, decode_pose};
pub use rgb::{RgbEncoding, RgbImage};
pub use rle::{Mask, MaskPixels, encode_rle};
