//! Depth images: the three wire encodings robots use, and their encoders for the simulator.
//!
//! Every encoding is converted to metres in `f32` with 0.0 meaning "no reading", so later stages
//! never care how a frame was sent.

use super::codec::{
    Expected, ImageFields, check_raw_len, check_size, compressed_cap, decode_png, payload_bytes,
    png_header,
};
use super::error::{FieldPath, PerceptionError};
use super::frame::RawImage;

const FIELDS: ImageFields = ImageFields {
    image: "depth",
    data: "depth.data",
    encoding: "depth.encoding",
};

/// Depth in metres per pixel, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    pub width: u32,
    pub height: u32,
    /// 0.0 means the sensor had no reading there.
    pub depth_m: Vec<f32>,
}

impl DepthImage {
    /// Depth at pixel (u, v); `None` outside the image so callers need no bounds arithmetic.
    #[inline]
    pub fn get(&self, u: u32, v: u32) -> Option<f32> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let index = (v as usize)
            .checked_mul(self.width as usize)?
            .checked_add(u as usize)?;
        self.depth_m.get(index).copied()
    }
}

/// The depth encodings accepted on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DepthEncoding {
    /// 16-bit grayscale PNG in millimetres, as most RGB-D drivers publish.
    Png16Mm,
    /// Raw little-endian `u16` millimetres, row-major.
    U16Mm,
    /// Raw little-endian `f32` metres, row-major; non-finite or negative means no reading.
    F32M,
}

impl DepthEncoding {
    pub const NAMES: &'static str = "png16_mm, u16_mm, f32_m";

    /// Case and surrounding whitespace are forgiven; anything else is an unknown encoding.
    pub fn parse(name: &str) -> Option<Self> {
        let name = name.trim();
        [Self::Png16Mm, Self::U16Mm, Self::F32M]
            .into_iter()
            .find(|e| e.as_str().eq_ignore_ascii_case(name))
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Png16Mm => "png16_mm",
            Self::U16Mm => "u16_mm",
            Self::F32M => "f32_m",
        }
    }
}

pub(crate) fn decode_depth(
    raw: &RawImage,
    expected: &Expected,
) -> Result<DepthImage, PerceptionError> {
    let data_field = FieldPath::Frame(FIELDS.data);
    let encoding =
        DepthEncoding::parse(&raw.encoding).ok_or_else(|| PerceptionError::UnknownEncoding {
            field: FieldPath::Frame(FIELDS.encoding),
            encoding: raw.encoding.clone(),
            expected: DepthEncoding::NAMES,
        })?;
    let depth_m = match encoding {
        DepthEncoding::U16Mm => {
            let want = expected.bytes(2, data_field)?;
            let bytes = payload_bytes(&raw.data, data_field, want)?;
            check_raw_len(bytes.len(), want, data_field, encoding.as_str())?;
            let (samples, _) = bytes.as_chunks::<2>();
            samples
                .iter()
                .map(|&c| mm_to_m(u16::from_le_bytes(c)))
                .collect()
        }
        DepthEncoding::F32M => {
            let want = expected.bytes(4, data_field)?;
            let bytes = payload_bytes(&raw.data, data_field, want)?;
            check_raw_len(bytes.len(), want, data_field, encoding.as_str())?;
            let (samples, _) = bytes.as_chunks::<4>();
            samples
                .iter()
                .map(|&c| sanitize_m(f32::from_le_bytes(c)))
                .collect()
        }
        DepthEncoding::Png16Mm => {
            let want = expected.bytes(2, data_field)?;
            let bytes = payload_bytes(&raw.data, data_field, compressed_cap(want))?;
            let header = png_header(&bytes, data_field)?;
            check_size(
                u64::from(header.width),
                u64::from(header.height),
                expected,
                FieldPath::Frame(FIELDS.image),
            )?;
            if header.bit_depth != 16 || header.color_type != 0 {
                return Err(PerceptionError::PixelFormat {
                    field: FieldPath::Frame(FIELDS.image),
                    detail: format!(
                        "png16_mm needs a 16-bit grayscale PNG, got {}",
                        header.describe()
                    ),
                });
            }
            let samples = decode_png(&bytes, data_field, want)?;
            let (samples, _) = samples.as_chunks::<2>();
            samples
                .iter()
                .map(|&c| mm_to_m(u16::from_be_bytes(c)))
                .collect()
        }
    };
    Ok(DepthImage {
        width: expected.width,
        height: expected.height,
        depth_m,
    })
}

#[inline]
fn mm_to_m(mm: u16) -> f32 {
    f32::from(mm) * 0.001
}

/// Sensors use NaN, inf and negative values for "no return"; they all become 0.0.
#[inline]
fn sanitize_m(depth_m: f32) -> f32 {
    if depth_m.is_finite() && depth_m > 0.0 {
        depth_m
    } else {
        0.0
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::perception::error::InputErrorKind;
    use crate::perception::frame::ImageData;
    use sgnav_codec::{encode_f32_m, encode_png16_mm, encode_u16_mm};

    const W: u32 = 4;
    const H: u32 = 3;

    fn expected() -> Expected {
        Expected {
            width: W,
            height: H,
            pixels: (W * H) as usize,
        }
    }

    fn sample_depth() -> Vec<f32> {
        (0..W * H).map(|i| 0.5 + 0.25 * i as f32).collect()
    }

    fn raw(encoding: &str, bytes: Vec<u8>) -> RawImage {
        RawImage {
            encoding: encoding.into(),
            data: ImageData::Bytes(bytes),
        }
    }

    fn png_with(color: png::ColorType, depth: png::BitDepth, w: u32, h: u32) -> Vec<u8> {
        let channels = match color {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            _ => 1,
        };
        let bytes_per_sample = if depth == png::BitDepth::Sixteen {
            2
        } else {
            1
        };
        let data = vec![7u8; (w * h) as usize * channels * bytes_per_sample];
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(color);
        enc.set_depth(depth);
        let mut writer = enc.write_header().unwrap();
        writer.write_image_data(&data).unwrap();
        writer.finish().unwrap();
        out
    }

    fn assert_close(a: &[f32], b: &[f32], tol: f32) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() <= tol, "{x} vs {y}");
        }
    }

    #[test]
    fn png16_round_trip() {
        let d = sample_depth();
        let png = encode_png16_mm(&d, W, H).unwrap();
        let img = decode_depth(&raw("png16_mm", png), &expected()).unwrap();
        assert_eq!((img.width, img.height), (W, H));
        assert_close(&img.depth_m, &d, 5e-4);
    }

    #[test]
    fn u16_round_trip_via_base64() {
        use base64::Engine;
        let d = sample_depth();
        let text = base64::engine::general_purpose::STANDARD.encode(encode_u16_mm(&d));
        let image = RawImage {
            encoding: "u16_mm".into(),
            data: ImageData::Base64(text),
        };
        let img = decode_depth(&image, &expected()).unwrap();
        assert_close(&img.depth_m, &d, 5e-4);
    }

    #[test]
    fn f32_round_trip_and_bad_values_become_no_reading() {
        let mut d = sample_depth();
        let img = decode_depth(&raw("f32_m", encode_f32_m(&d)), &expected()).unwrap();
        assert_eq!(img.depth_m, d);
        d[0] = f32::NAN;
        d[1] = f32::INFINITY;
        d[2] = -1.0;
        let img = decode_depth(&raw("f32_m", encode_f32_m(&d)), &expected()).unwrap();
        assert_eq!(&img.depth_m[..3], &[0.0, 0.0, 0.0]);
        assert_eq!(img.depth_m[3], d[3]);
    }

    #[test]
    fn out_of_range_depth_encodes_as_no_reading() {
        let bytes = encode_u16_mm(&[-1.0, f32::NAN, 70.0, 1.0]);
        let back: Vec<u16> = bytes
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect();
        assert_eq!(back, [0, 0, 0, 1000]);
    }

    #[test]
    fn unknown_encoding_is_invalid() {
        let e = decode_depth(&raw("jpeg", vec![]), &expected()).unwrap_err();
        assert!(matches!(e, PerceptionError::UnknownEncoding { .. }));
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(e.field().to_string(), "depth.encoding");
    }

    #[test]
    fn encoding_names_forgive_case() {
        assert_eq!(
            DepthEncoding::parse(" PNG16_MM "),
            Some(DepthEncoding::Png16Mm)
        );
        assert_eq!(DepthEncoding::parse("png16"), None);
    }

    #[test]
    fn bad_base64_is_malformed() {
        let image = RawImage {
            encoding: "u16_mm".into(),
            data: ImageData::Base64("not base64!".into()),
        };
        let e = decode_depth(&image, &expected()).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Malformed);
        assert_eq!(e.field().to_string(), "depth.data");
    }

    #[test]
    fn raw_length_mismatch_is_invalid() {
        let e = decode_depth(&raw("u16_mm", vec![0; 10]), &expected()).unwrap_err();
        assert!(matches!(e, PerceptionError::ByteLength { .. }));
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(e.field().to_string(), "depth.data");
        let e = decode_depth(&raw("f32_m", vec![0; 47]), &expected()).unwrap_err();
        assert_eq!(e.field().to_string(), "depth.data");
    }

    #[test]
    fn png_size_mismatch_is_invalid() {
        let png = encode_png16_mm(&[1.0; 2 * 2], 2, 2).unwrap();
        let e = decode_depth(&raw("png16_mm", png), &expected()).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(e.field().to_string(), "depth");
        assert_eq!(e.to_string(), "depth: 2x2 does not match camera 4x3");
    }

    #[test]
    fn png_with_wrong_bit_depth_or_colour_is_invalid() {
        for (color, depth) in [
            (png::ColorType::Grayscale, png::BitDepth::Eight),
            (png::ColorType::Rgb, png::BitDepth::Sixteen),
        ] {
            let png = png_with(color, depth, W, H);
            let e = decode_depth(&raw("png16_mm", png), &expected()).unwrap_err();
            assert!(matches!(e, PerceptionError::PixelFormat { .. }), "{e}");
            assert_eq!(e.kind(), InputErrorKind::Invalid);
            assert_eq!(e.field().to_string(), "depth");
        }
    }

    #[test]
    fn corrupt_png_is_malformed() {
        let mut png = encode_png16_mm(&sample_depth(), W, H).unwrap();
        let n = png.len();
        // Damage the compressed image data but keep the header intact.
        for b in &mut png[40..n - 12] {
            *b ^= 0x5a;
        }
        let e = decode_depth(&raw("png16_mm", png), &expected()).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Malformed);
        assert_eq!(e.field().to_string(), "depth.data");
        let e = decode_depth(&raw("png16_mm", b"junk".to_vec()), &expected()).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Malformed);
    }

    #[test]
    fn decompression_bomb_header_is_rejected_before_decoding() {
        let png = bomb_png(100_000, 100_000);
        let e = decode_depth(&raw("png16_mm", png), &expected()).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(
            e.to_string(),
            "depth: 100000x100000 does not match camera 4x3"
        );
    }

    /// A PNG whose header claims a huge 16-bit image, with a small compressed body.
    pub(crate) fn bomb_png(w: u32, h: u32) -> Vec<u8> {
        let mut out = vec![137, 80, 78, 71, 13, 10, 26, 10];
        let mut ihdr = Vec::new();
        ihdr.extend_from_slice(&w.to_be_bytes());
        ihdr.extend_from_slice(&h.to_be_bytes());
        ihdr.extend_from_slice(&[16, 0, 0, 0, 0]);
        push_chunk(&mut out, b"IHDR", &ihdr);
        // A zlib stream of a few zeros is enough to make the rest parse-able.
        push_chunk(
            &mut out,
            b"IDAT",
            &[0x78, 0x9c, 0x63, 0x00, 0x00, 0x00, 0x01, 0x00, 0x01],
        );
        push_chunk(&mut out, b"IEND", &[]);
        out
    }

    fn push_chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let start = out.len();
        out.extend_from_slice(kind);
        out.extend_from_slice(data);
        let crc = crc32(&out[start..]);
        out.extend_from_slice(&crc.to_be_bytes());
    }

    fn crc32(bytes: &[u8]) -> u32 {
        let mut crc = 0xffff_ffffu32;
        for &b in bytes {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0xedb8_8320
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }

    #[test]
    fn get_is_bounds_checked() {
        let img = DepthImage {
            width: 2,
            height: 1,
            depth_m: vec![1.0, 2.0],
        };
        assert_eq!(img.get(1, 0), Some(2.0));
        assert_eq!(img.get(2, 0), None);
        assert_eq!(img.get(0, 1), None);
    }
}
