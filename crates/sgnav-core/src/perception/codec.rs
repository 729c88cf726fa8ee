//! Untrusted payload bytes: base64 and the PNG container, shared by depth and colour.
//!
//! Both decoders size everything from the camera, never from the payload, so a hostile header
//! cannot make us allocate more than a correct frame would.

use std::borrow::Cow;

use base64::Engine;
use base64::alphabet;
use base64::engine::{DecodePaddingMode, GeneralPurpose, GeneralPurposeConfig};

use super::error::{FieldPath, PerceptionError};
use super::frame::ImageData;

/// Senders disagree on padding; accepting both costs nothing and avoids a class of 400s.
const BASE64: GeneralPurpose = GeneralPurpose::new(
    &alphabet::STANDARD,
    GeneralPurposeConfig::new().with_decode_padding_mode(DecodePaddingMode::Indifferent),
);

impl ImageData {
    /// The payload as bytes, base64 decoded with the same rules validation uses (so a
    /// frame that passed validation converts without error), with no size limit: for
    /// callers that keep an already validated frame, such as the session store.
    pub fn to_bytes(&self) -> Result<Vec<u8>, base64::DecodeError> {
        match self {
            ImageData::Bytes(bytes) => Ok(bytes.clone()),
            ImageData::Base64(text) => BASE64.decode(text.trim()),
        }
    }
}

const PNG_SIGNATURE: [u8; 8] = [137, 80, 78, 71, 13, 10, 26, 10];

/// Where in the frame an image's pieces live, so errors point at the right field.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ImageFields {
    pub image: &'static str,
    pub data: &'static str,
    pub encoding: &'static str,
}

/// Image size and channel count of the configured camera, checked against the limits once so
/// every decoder can trust the products.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Expected {
    pub width: u32,
    pub height: u32,
    pub pixels: usize,
}

impl Expected {
    /// Bytes of a raw image with `bytes_per_pixel`, refusing sizes that overflow `usize`.
    pub fn bytes(
        &self,
        bytes_per_pixel: usize,
        field: FieldPath,
    ) -> Result<usize, PerceptionError> {
        self.pixels
            .checked_mul(bytes_per_pixel)
            .ok_or(PerceptionError::ImageTooLarge {
                field,
                pixels: self.pixels as u64,
                max: (usize::MAX / bytes_per_pixel.max(1)) as u64,
            })
    }
}

/// Compressed images may legitimately exceed their raw size a little (incompressible noise plus
/// container overhead), but not by much; anything bigger is refused before it is decoded.
pub(crate) fn compressed_cap(raw_bytes: usize) -> usize {
    raw_bytes.saturating_mul(2).saturating_add(64 * 1024)
}

/// The payload as bytes, borrowed when it already is bytes.
///
/// The size check runs on the base64 length, so an oversized string is refused without
/// allocating its decoded form.
pub(crate) fn payload_bytes(
    data: &ImageData,
    field: FieldPath,
    max_bytes: usize,
) -> Result<Cow<'_, [u8]>, PerceptionError> {
    match data {
        ImageData::Bytes(bytes) => {
            if bytes.len() > max_bytes {
                return Err(PerceptionError::PayloadTooLarge {
                    field,
                    bytes: bytes.len(),
                    max: max_bytes,
                });
            }
            Ok(Cow::Borrowed(bytes.as_slice()))
        }
        ImageData::Base64(text) => {
            let text = text.trim();
            // The estimate rounds up to whole 3-byte groups, hence the slack.
            let estimate = base64::decoded_len_estimate(text.len());
            if estimate > max_bytes.saturating_add(2) {
                return Err(PerceptionError::PayloadTooLarge {
                    field,
                    bytes: estimate,
                    max: max_bytes,
                });
            }
            BASE64
                .decode(text)
                .map(Cow::Owned)
                .map_err(|source| PerceptionError::Base64 { field, source })
        }
    }
}

/// The fields of a PNG's IHDR chunk that decide whether we will decode it at all.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct PngHeader {
    pub width: u32,
    pub height: u32,
    pub bit_depth: u8,
    pub color_type: u8,
}

impl PngHeader {
    /// Human name of the pixel format for error messages.
    pub fn describe(&self) -> String {
        let color = match self.color_type {
            0 => "grayscale",
            2 => "RGB",
            3 => "palette",
            4 => "grayscale+alpha",
            6 => "RGBA",
            _ => "unknown colour type",
        };
        format!("{}-bit {}", self.bit_depth, color)
    }
}

/// Reads the IHDR by hand so size and format are checked before the PNG decoder sets up any
/// buffers (the decompression-bomb defence).
pub(crate) fn png_header(bytes: &[u8], field: FieldPath) -> Result<PngHeader, PerceptionError> {
    let corrupt = |detail: &str| PerceptionError::CorruptImage {
        field,
        format: "png",
        detail: detail.to_owned(),
    };
    let (Some(signature), Some(chunk_type), Some(ihdr)) =
        (bytes.get(0..8), bytes.get(12..16), bytes.get(16..29))
    else {
        return Err(corrupt("too short for a PNG header"));
    };
    if signature != PNG_SIGNATURE {
        return Err(corrupt("missing PNG signature"));
    }
    if chunk_type != b"IHDR" {
        return Err(corrupt("first chunk is not IHDR"));
    }
    let be_u32 = |s: &[u8]| -> Option<u32> { Some(u32::from_be_bytes(s.try_into().ok()?)) };
    let (Some(width), Some(height), Some(&bit_depth), Some(&color_type)) = (
        ihdr.get(0..4).and_then(be_u32),
        ihdr.get(4..8).and_then(be_u32),
        ihdr.get(8),
        ihdr.get(9),
    ) else {
        return Err(corrupt("truncated IHDR"));
    };
    Ok(PngHeader {
        width,
        height,
        bit_depth,
        color_type,
    })
}

/// Decodes a PNG whose header has already been checked, into exactly `expected_len` bytes in
/// the file's own sample layout (16-bit samples stay big-endian).
pub(crate) fn decode_png(
    bytes: &[u8],
    field: FieldPath,
    expected_len: usize,
) -> Result<Vec<u8>, PerceptionError> {
    let corrupt = |detail: String| PerceptionError::CorruptImage {
        field,
        format: "png",
        detail,
    };
    // Room for the image plus row buffers and ancillary chunks; never more than a correct
    // frame needs.
    let limits = png::Limits {
        bytes: expected_len.saturating_mul(2).saturating_add(1024 * 1024),
    };
    let mut decoder = png::Decoder::new_with_limits(bytes, limits);
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info().map_err(|e| corrupt(e.to_string()))?;
    let buffer_len = reader.output_buffer_size();
    if buffer_len != expected_len {
        return Err(PerceptionError::ByteLength {
            field,
            got: buffer_len,
            expected: expected_len,
            encoding: "png",
        });
    }
    let mut out = vec![0u8; expected_len];
    reader
        .next_frame(&mut out)
        .map_err(|e| corrupt(e.to_string()))?;
    Ok(out)
}

/// Refuses an image whose own dimensions disagree with the camera.
pub(crate) fn check_size(
    width: u64,
    height: u64,
    expected: &Expected,
    field: FieldPath,
) -> Result<(), PerceptionError> {
    if width != u64::from(expected.width) || height != u64::from(expected.height) {
        return Err(PerceptionError::SizeMismatch {
            field,
            width,
            height,
            camera_width: expected.width,
            camera_height: expected.height,
        });
    }
    Ok(())
}

/// Raw encodings carry no header, so their size can only be checked as a byte count; the
/// message still names the pixel size a correct sender would have used.
pub(crate) fn check_raw_len(
    got: usize,
    expected: usize,
    field: FieldPath,
    encoding: &'static str,
) -> Result<(), PerceptionError> {
    if got != expected {
        return Err(PerceptionError::ByteLength {
            field,
            got,
            expected,
            encoding,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::error::InputErrorKind;

    const F: FieldPath = FieldPath::Frame("depth.data");

    #[test]
    fn base64_with_and_without_padding() {
        let padded = ImageData::Base64("AQID".into());
        assert_eq!(&*payload_bytes(&padded, F, 16).unwrap(), &[1, 2, 3]);
        let unpadded = ImageData::Base64("AQ".into());
        assert_eq!(&*payload_bytes(&unpadded, F, 16).unwrap(), &[1]);
    }

    #[test]
    fn bad_base64_is_malformed() {
        let e = payload_bytes(&ImageData::Base64("@@@@".into()), F, 16).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Malformed);
        assert_eq!(e.field().to_string(), "depth.data");
    }

    #[test]
    fn oversized_payload_is_refused_before_decoding() {
        let e = payload_bytes(&ImageData::Base64("A".repeat(4000)), F, 100).unwrap_err();
        assert!(matches!(e, PerceptionError::PayloadTooLarge { .. }));
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        let e = payload_bytes(&ImageData::Bytes(vec![0; 101]), F, 100).unwrap_err();
        assert!(matches!(e, PerceptionError::PayloadTooLarge { .. }));
    }

    #[test]
    fn non_png_is_malformed() {
        let e = png_header(b"GIF89a not a png at all, really not", F).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Malformed);
        let e = png_header(&PNG_SIGNATURE, F).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Malformed);
    }
}
