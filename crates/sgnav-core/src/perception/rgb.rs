//! Colour images, optional in a frame; always stored as packed 8-bit RGB.

use super::codec::{
    Expected, ImageFields, check_raw_len, check_size, compressed_cap, decode_png, payload_bytes,
    png_header,
};
use super::error::{FieldPath, PerceptionError};
use super::frame::RawImage;

const FIELDS: ImageFields = ImageFields {
    image: "rgb",
    data: "rgb.data",
    encoding: "rgb.encoding",
};

/// Packed row-major RGB, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl RgbImage {
    /// Colour at pixel (u, v); `None` outside the image.
    #[inline]
    pub fn get(&self, u: u32, v: u32) -> Option<[u8; 3]> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let index = (v as usize)
            .checked_mul(self.width as usize)?
            .checked_add(u as usize)?
            .checked_mul(3)?;
        let px = self.rgb.get(index..index.checked_add(3)?)?;
        px.try_into().ok()
    }
}

/// The colour encodings accepted on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RgbEncoding {
    Jpeg,
    /// 8-bit RGB or RGBA; alpha is dropped.
    Png,
    /// Raw packed RGB, row-major.
    Rgb8,
}

impl RgbEncoding {
    pub const NAMES: &'static str = "jpeg, png, rgb8";

    pub fn parse(name: &str) -> Option<Self> {
        let name = name.trim();
        [Self::Jpeg, Self::Png, Self::Rgb8]
            .into_iter()
            .find(|e| e.as_str().eq_ignore_ascii_case(name))
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Jpeg => "jpeg",
            Self::Png => "png",
            Self::Rgb8 => "rgb8",
        }
    }
}

pub(crate) fn decode_rgb(raw: &RawImage, expected: &Expected) -> Result<RgbImage, PerceptionError> {
    let data_field = FieldPath::Frame(FIELDS.data);
    let image_field = FieldPath::Frame(FIELDS.image);
    let encoding =
        RgbEncoding::parse(&raw.encoding).ok_or_else(|| PerceptionError::UnknownEncoding {
            field: FieldPath::Frame(FIELDS.encoding),
            encoding: raw.encoding.clone(),
            expected: RgbEncoding::NAMES,
        })?;
    let want = expected.bytes(3, data_field)?;
    let rgb = match encoding {
        RgbEncoding::Rgb8 => {
            let bytes = payload_bytes(&raw.data, data_field, want)?;
            check_raw_len(bytes.len(), want, data_field, encoding.as_str())?;
            bytes.into_owned()
        }
        RgbEncoding::Png => {
            let bytes = payload_bytes(&raw.data, data_field, compressed_cap(want))?;
            let header = png_header(&bytes, data_field)?;
            check_size(
                u64::from(header.width),
                u64::from(header.height),
                expected,
                image_field,
            )?;
            match (header.bit_depth, header.color_type) {
                (8, 2) => decode_png(&bytes, data_field, want)?,
                (8, 6) => {
                    let rgba = decode_png(&bytes, data_field, expected.bytes(4, data_field)?)?;
                    let (pixels, _) = rgba.as_chunks::<4>();
                    pixels.iter().flat_map(|&[r, g, b, _]| [r, g, b]).collect()
                }
                _ => {
                    return Err(PerceptionError::PixelFormat {
                        field: image_field,
                        detail: format!(
                            "png colour needs 8-bit RGB or RGBA, got {}",
                            header.describe()
                        ),
                    });
                }
            }
        }
        RgbEncoding::Jpeg => {
            let bytes = payload_bytes(&raw.data, data_field, compressed_cap(want))?;
            decode_jpeg(&bytes, expected, want)?
        }
    };
    Ok(RgbImage {
        width: expected.width,
        height: expected.height,
        rgb,
    })
}

/// Reads the JPEG header first so a size mismatch is reported before any pixel buffers exist.
fn decode_jpeg(bytes: &[u8], expected: &Expected, want: usize) -> Result<Vec<u8>, PerceptionError> {
    let data_field = FieldPath::Frame(FIELDS.data);
    let image_field = FieldPath::Frame(FIELDS.image);
    let corrupt = |e: jpeg_decoder::Error| PerceptionError::CorruptImage {
        field: data_field,
        format: "jpeg",
        detail: e.to_string(),
    };
    let mut decoder = jpeg_decoder::Decoder::new(bytes);
    decoder.set_max_decoding_buffer_size(want);
    decoder.read_info().map_err(corrupt)?;
    let Some(info) = decoder.info() else {
        return Err(PerceptionError::CorruptImage {
            field: data_field,
            format: "jpeg",
            detail: "no frame header".into(),
        });
    };
    check_size(
        u64::from(info.width),
        u64::from(info.height),
        expected,
        image_field,
    )?;
    match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 => {
            let pixels = decoder.decode().map_err(corrupt)?;
            check_raw_len(pixels.len(), want, data_field, "jpeg")?;
            Ok(pixels)
        }
        // Grey cameras exist; replicating the channel keeps one colour layout downstream.
        jpeg_decoder::PixelFormat::L8 => {
            let pixels = decoder.decode().map_err(corrupt)?;
            check_raw_len(pixels.len(), expected.pixels, data_field, "jpeg")?;
            Ok(pixels.iter().flat_map(|&l| [l, l, l]).collect())
        }
        other => Err(PerceptionError::PixelFormat {
            field: image_field,
            detail: format!("jpeg colour needs RGB or grayscale, got {other:?}"),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::error::InputErrorKind;
    use crate::perception::frame::ImageData;

    const W: u32 = 5;
    const H: u32 = 4;

    fn expected() -> Expected {
        Expected {
            width: W,
            height: H,
            pixels: (W * H) as usize,
        }
    }

    fn raw(encoding: &str, bytes: Vec<u8>) -> RawImage {
        RawImage {
            encoding: encoding.into(),
            data: ImageData::Bytes(bytes),
        }
    }

    fn png(color: png::ColorType, w: u32, h: u32, data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(color);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().unwrap();
        writer.write_image_data(data).unwrap();
        writer.finish().unwrap();
        out
    }

    fn pattern(channels: usize) -> Vec<u8> {
        (0..(W * H) as usize * channels)
            .map(|i| (i * 7) as u8)
            .collect()
    }

    #[test]
    fn rgb8_passes_through() {
        let data = pattern(3);
        let img = decode_rgb(&raw("rgb8", data.clone()), &expected()).unwrap();
        assert_eq!(img.rgb, data);
        assert_eq!(img.get(0, 0), Some([0, 7, 14]));
        assert_eq!(img.get(W, 0), None);
    }

    #[test]
    fn png_rgb_and_rgba_decode_to_rgb() {
        let rgb = pattern(3);
        let img = decode_rgb(
            &raw("png", png(png::ColorType::Rgb, W, H, &rgb)),
            &expected(),
        );
        assert_eq!(img.unwrap().rgb, rgb);
        let rgba = pattern(4);
        let img = decode_rgb(
            &raw("png", png(png::ColorType::Rgba, W, H, &rgba)),
            &expected(),
        )
        .unwrap();
        assert_eq!(img.get(0, 0), Some([rgba[0], rgba[1], rgba[2]]));
        assert_eq!(img.get(1, 0), Some([rgba[4], rgba[5], rgba[6]]));
    }

    #[test]
    fn png_gray_is_invalid() {
        let gray = vec![0u8; (W * H) as usize];
        let e = decode_rgb(
            &raw("png", png(png::ColorType::Grayscale, W, H, &gray)),
            &expected(),
        )
        .unwrap_err();
        assert!(matches!(e, PerceptionError::PixelFormat { .. }));
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(e.field().to_string(), "rgb");
    }

    #[test]
    fn png_size_mismatch_is_invalid() {
        let e = decode_rgb(
            &raw("png", png(png::ColorType::Rgb, 2, 2, &[0; 12])),
            &expected(),
        )
        .unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(e.to_string(), "rgb: 2x2 does not match camera 5x4");
    }

    #[test]
    fn rgb8_length_mismatch_is_invalid() {
        let e = decode_rgb(&raw("rgb8", vec![0; 7]), &expected()).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(e.field().to_string(), "rgb.data");
    }

    #[test]
    fn unknown_encoding_is_invalid() {
        let e = decode_rgb(&raw("bmp", vec![]), &expected()).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(e.field().to_string(), "rgb.encoding");
    }

    #[test]
    fn corrupt_jpeg_is_malformed() {
        let e =
            decode_rgb(&raw("jpeg", b"\xff\xd8\xff garbage".to_vec()), &expected()).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Malformed);
        assert_eq!(e.field().to_string(), "rgb.data");
    }

    #[test]
    fn bad_base64_is_malformed() {
        let image = RawImage {
            encoding: "jpeg".into(),
            data: ImageData::Base64("%%%".into()),
        };
        let e = decode_rgb(&image, &expected()).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Malformed);
        assert_eq!(e.field().to_string(), "rgb.data");
    }

    /// A minimal baseline JPEG header (SOI, DQT, SOF0) claiming `w`x`h`, enough for
    /// `read_info` to report the size.
    fn jpeg_header(w: u16, h: u16) -> Vec<u8> {
        let mut out = vec![0xff, 0xd8];
        out.extend_from_slice(&[0xff, 0xdb, 0x00, 0x43, 0x00]);
        out.extend_from_slice(&[1u8; 64]);
        out.extend_from_slice(&[0xff, 0xc0, 0x00, 0x11, 0x08]);
        out.extend_from_slice(&h.to_be_bytes());
        out.extend_from_slice(&w.to_be_bytes());
        out.extend_from_slice(&[3, 1, 0x11, 0, 2, 0x11, 0, 3, 0x11, 0]);
        out.extend_from_slice(&[0xff, 0xd9]);
        out
    }

    #[test]
    fn jpeg_size_mismatch_is_invalid_before_decoding() {
        let e = decode_rgb(&raw("jpeg", jpeg_header(65535, 65535)), &expected()).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Invalid, "{e}");
        assert_eq!(e.to_string(), "rgb: 65535x65535 does not match camera 5x4");
    }

    /// 5x4 JPEGs made with Pillow (quality 95): columns 0-2 red (200, 40, 40), 3-4 blue
    /// (40, 40, 200); and a flat grey 128 one.
    const RED_BLUE_JPEG: &[&str] = &[
        "/9j/4AAQSkZJRgABAQAAAQABAAD/2wBDAAIBAQEBAQIBAQECAgICAgQDAgICAgUEBAMEBgUGBgYFBgYGBwkIBgcJBw",
        "YGCAsICQoKCgoKBggLDAsKDAkKCgr/2wBDAQICAgICAgUDAwUKBwYHCgoKCgoKCgoKCgoKCgoKCgoKCgoKCgoKCgoK",
        "CgoKCgoKCgoKCgoKCgoKCgoKCgoKCgr/wAARCAAEAAUDAREAAhEBAxEB/8QAHwAAAQUBAQEBAQEAAAAAAAAAAAECAw",
        "QFBgcICQoL/8QAtRAAAgEDAwIEAwUFBAQAAAF9AQIDAAQRBRIhMUEGE1FhByJxFDKBkaEII0KxwRVS0fAkM2JyggkK",
        "FhcYGRolJicoKSo0NTY3ODk6Q0RFRkdISUpTVFVWV1hZWmNkZWZnaGlqc3R1dnd4eXqDhIWGh4iJipKTlJWWl5iZmq",
        "KjpKWmp6ipqrKztLW2t7i5usLDxMXGx8jJytLT1NXW19jZ2uHi4+Tl5ufo6erx8vP09fb3+Pn6/8QAHwEAAwEBAQEB",
        "AQEBAQAAAAAAAAECAwQFBgcICQoL/8QAtREAAgECBAQDBAcFBAQAAQJ3AAECAxEEBSExBhJBUQdhcRMiMoEIFEKRob",
        "HBCSMzUvAVYnLRChYkNOEl8RcYGRomJygpKjU2Nzg5OkNERUZHSElKU1RVVldYWVpjZGVmZ2hpanN0dXZ3eHl6goOE",
        "hYaHiImKkpOUlZaXmJmaoqOkpaanqKmqsrO0tba3uLm6wsPExcbHyMnK0tPU1dbX2Nna4uPk5ebn6Onq8vP09fb3+P",
        "n6/9oADAMBAAIRAxEAPwD4U+Mv/Izwf9eC/wDob1/UH0TP+Tc4r/sLn/6ZoH6x9Jz/AJL3Df8AYND/ANO1j//Z",
    ];

    const GRAY_JPEG: &[&str] = &[
        "/9j/4AAQSkZJRgABAQAAAQABAAD/2wBDAAIBAQEBAQIBAQECAgICAgQDAgICAgUEBAMEBgUGBgYFBgYGBwkIBgcJBw",
        "YGCAsICQoKCgoKBggLDAsKDAkKCgr/wAALCAAEAAUBAREA/8QAHwAAAQUBAQEBAQEAAAAAAAAAAAECAwQFBgcICQoL",
        "/8QAtRAAAgEDAwIEAwUFBAQAAAF9AQIDAAQRBRIhMUEGE1FhByJxFDKBkaEII0KxwRVS0fAkM2JyggkKFhcYGRolJi",
        "coKSo0NTY3ODk6Q0RFRkdISUpTVFVWV1hZWmNkZWZnaGlqc3R1dnd4eXqDhIWGh4iJipKTlJWWl5iZmqKjpKWmp6ip",
        "qrKztLW2t7i5usLDxMXGx8jJytLT1NXW19jZ2uHi4+Tl5ufo6erx8vP09fb3+Pn6/9oACAEBAAA/ACv/2Q==",
    ];

    fn jpeg(parts: &[&str]) -> RawImage {
        RawImage {
            encoding: "jpeg".into(),
            data: ImageData::Base64(parts.concat()),
        }
    }

    fn near(a: [u8; 3], b: [u8; 3], tol: u8) -> bool {
        a.iter().zip(b).all(|(x, y)| x.abs_diff(y) <= tol)
    }

    #[test]
    fn jpeg_rgb_decodes() {
        let img = decode_rgb(&jpeg(RED_BLUE_JPEG), &expected()).unwrap();
        assert_eq!(img.rgb.len(), (W * H * 3) as usize);
        let left = img.get(0, 0).unwrap();
        let right = img.get(4, 3).unwrap();
        assert!(near(left, [200, 40, 40], 30), "{left:?}");
        assert!(near(right, [40, 40, 200], 30), "{right:?}");
    }

    #[test]
    fn jpeg_gray_expands_to_rgb() {
        let img = decode_rgb(&jpeg(GRAY_JPEG), &expected()).unwrap();
        assert!(img.rgb.iter().all(|&c| c.abs_diff(128) <= 2));
        assert_eq!(img.rgb.len(), (W * H * 3) as usize);
    }
}
