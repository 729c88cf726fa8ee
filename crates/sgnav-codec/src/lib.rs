//! Stable encodings shared by the sgnav service and its clients: the binary payloads a
//! robot writes (COCO run-length masks, depth images), which the service's perception layer
//! decodes and clients (the simulator, benchmarks, tests) encode here, and the FNV-1a content
//! hash, which must give the same value everywhere it is used.

// Input flows through here: index only with checks.
#![deny(clippy::indexing_slicing)]

pub mod depth;
pub mod hash;
pub mod property;
pub mod rle;

pub use depth::{EncodeError, encode_f32_m, encode_png16_mm, encode_u16_mm, m_to_mm};
pub use hash::{Fnv1a, fnv1a64};
pub use rle::{Rle, encode_rle, encode_rle_with};
