//! sgnav-client: the public contract v1 of the sgnav service, and a client for it.
//!
//! - [`wire`]: every HTTP JSON body as a Rust type, checked field by field against
//!   `openapi.yaml` (`tests/contract.rs`);
//! - [`pb`]: the gRPC messages and service stubs generated from `proto/`;
//! - [`convert`]: messages to and from the wire types, one path for both transports;
//! - [`Client`]: HTTP or gRPC behind one interface;
//! - [`codec`]: the binary payloads a robot writes (COCO RLE masks, depth images).
//!
//! The service serialises these types and the simulator deserialises them, so a change to
//! the contract breaks whoever did not follow it at compile time or in the contract tests.

pub mod client;
pub mod convert;
pub mod wire;

pub use client::{
    Client, ClientError, EncodedImage, FrameChannel, OutgoingDetection, OutgoingFrame, Transport,
};
pub use sgnav_codec as codec;

/// Generated from `proto/sgnav/v1/navigator.proto` (package `sgnav.v1`).
#[allow(clippy::all, clippy::pedantic, missing_docs)]
pub mod pb {
    tonic::include_proto!("sgnav.v1");
    /// The encoded descriptor set, for gRPC reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("sgnav_descriptor");
}
