//! The binary encodings of the sgnav contract that a robot writes: COCO run-length masks and
//! depth images. The service's perception layer decodes them; clients (the simulator, the
//! benchmarks, tests) encode them here, so both sides use one definition.

pub mod depth;
pub mod rle;

pub use depth::{EncodeError, encode_f32_m, encode_png16_mm, encode_u16_mm, m_to_mm};
pub use rle::{Rle, encode_rle, encode_rle_with};
