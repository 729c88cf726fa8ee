//! Fuzz bodies for the perception decoders: what the targets in `fuzz/` run on every input,
//! and what the corpus-replay test (`tests/fuzz_corpus.rs` at the repository root) runs on
//! every committed corpus file, on stable Rust.
//!
//! Each body decodes arbitrary bytes and checks the properties the decoders promise (sizes
//! match the camera, values are in range, and where an encoder exists, encoding and decoding
//! again gives back the same values). A broken property is an `Err` naming it; a panic is
//! a bug in the decoder itself.

use base64::Engine;
use sgnav_codec::property::{PropertyResult, ensure};
use sgnav_codec::{encode_f32_m, encode_png16_mm, encode_u16_mm};

use crate::geom::Intrinsics;

use super::codec::Expected;
use super::depth::{DepthEncoding, DepthImage, decode_depth};
use super::error::FieldPath;
use super::frame::{Frame, ImageData, Limits, RawImage, RawMask};
use super::rgb::{RgbEncoding, RgbImage, decode_rgb};
use super::rle::{Mask, decode_rle, encode_rle};

/// Splits off the header every image body starts with: one selector byte (low bits pick the
/// encoding, bit 7 asks for the base64 cross-check, bit 6 sends the payload as base64 text)
/// and the image size, 1 to 16 pixels each way, so that matching payloads are easy to find.
fn image_header(data: &[u8]) -> Option<(u8, Expected, &[u8])> {
    let (&[selector, w, h], payload) = data.split_first_chunk::<3>()?;
    let width = u32::from(w % 16) + 1;
    let height = u32::from(h % 16) + 1;
    let expected = Expected {
        width,
        height,
        pixels: (width * height) as usize,
    };
    Some((selector, expected, payload))
}

fn bytes_image(encoding: &str, payload: &[u8]) -> RawImage {
    RawImage {
        encoding: encoding.to_owned(),
        data: ImageData::Bytes(payload.to_vec()),
    }
}

/// The same bytes as base64 text must decode exactly as the bytes do.
fn base64_agrees<T: PartialEq>(
    encoding: &str,
    payload: &[u8],
    decode: impl Fn(&RawImage) -> Option<T>,
) -> PropertyResult {
    let text = RawImage {
        encoding: encoding.to_owned(),
        data: ImageData::Base64(base64::engine::general_purpose::STANDARD.encode(payload)),
    };
    ensure(
        decode(&bytes_image(encoding, payload)) == decode(&text),
        || format!("{encoding}: base64 text and raw bytes decode differently"),
    )
}

/// Arbitrary text sent as base64 must either fail or give an image of the camera's size.
fn text_payload(selector: u8, encoding: &str, payload: &[u8]) -> Option<RawImage> {
    (selector & 0x40 != 0).then(|| RawImage {
        encoding: encoding.to_owned(),
        data: ImageData::Base64(String::from_utf8_lossy(payload).into_owned()),
    })
}

fn check_depth_image(img: &DepthImage, expected: &Expected, what: &str) -> PropertyResult {
    ensure(
        img.width == expected.width
            && img.height == expected.height
            && img.depth_m.len() == expected.pixels,
        || {
            format!(
                "{what}: {}x{} with {} values for a {}x{} camera",
                img.width,
                img.height,
                img.depth_m.len(),
                expected.width,
                expected.height
            )
        },
    )?;
    ensure(
        img.depth_m.iter().all(|d| d.is_finite() && *d >= 0.0),
        || format!("{what}: a depth is negative or not finite"),
    )
}

/// Raw little-endian u16 millimetres, padded with "no reading" to `pixels`.
fn samples_mm(payload: &[u8], pixels: usize) -> Vec<u16> {
    let (chunks, _) = payload.as_chunks::<2>();
    let mut mm: Vec<u16> = chunks.iter().map(|&c| u16::from_le_bytes(c)).collect();
    mm.resize(pixels, 0);
    mm.truncate(pixels);
    mm
}

/// What the decoder turns a raw `f32_m` sample into: itself, or 0.0 for "no reading".
fn sanitized_m(sample: f32) -> f32 {
    if sample.is_finite() && sample > 0.0 {
        sample
    } else {
        0.0
    }
}

/// Depth target: `[selector, w, h, payload...]`, selector % 3 picks png16_mm, u16_mm, f32_m.
///
/// - any payload: an accepted image has exactly `w * h` finite, non-negative depths;
/// - u16_mm: re-encoding the decoded depths gives back the payload byte for byte;
/// - f32_m: each depth is the sample, or 0.0 where the sample is not a positive number;
/// - png16_mm: re-encoding the decoded depths and decoding again gives the same depths;
/// - encode direction: the payload read as samples, encoded with `sgnav-codec`, decodes to
///   exactly those samples;
/// - base64 text of the payload decodes exactly as the bytes do.
pub fn depth_payload(data: &[u8]) -> PropertyResult {
    let Some((selector, expected, payload)) = image_header(data) else {
        return Ok(());
    };
    let encoding = match selector % 3 {
        0 => DepthEncoding::Png16Mm,
        1 => DepthEncoding::U16Mm,
        _ => DepthEncoding::F32M,
    };
    let name = encoding.as_str();
    let decode = |raw: &RawImage| decode_depth(raw, &expected).ok();
    if let Some(img) = decode(&bytes_image(name, payload)) {
        check_depth_image(&img, &expected, name)?;
        match encoding {
            DepthEncoding::U16Mm => ensure(encode_u16_mm(&img.depth_m) == payload, || {
                "u16_mm: re-encoding the decoded depths changed the payload".into()
            })?,
            DepthEncoding::F32M => {
                let (samples, _) = payload.as_chunks::<4>();
                let agree = samples
                    .iter()
                    .zip(&img.depth_m)
                    .all(|(&s, d)| sanitized_m(f32::from_le_bytes(s)).to_bits() == d.to_bits());
                ensure(agree, || "f32_m: a depth is not its sample".into())?;
            }
            DepthEncoding::Png16Mm => {
                let again = encode_png16_mm(&img.depth_m, expected.width, expected.height)
                    .map_err(|e| format!("png16_mm: cannot re-encode a decoded image: {e}"))?;
                let back = decode(&bytes_image(name, &again));
                ensure(back.as_ref() == Some(&img), || {
                    "png16_mm: decode(encode(decode(x))) differs from decode(x)".into()
                })?;
            }
        }
    }
    if let Some(text) = text_payload(selector, name, payload)
        && let Some(img) = decode(&text)
    {
        check_depth_image(&img, &expected, name)?;
    }
    if selector & 0x80 != 0 {
        base64_agrees(name, payload, decode)?;
    }
    depth_round_trip(encoding, payload, &expected)
}

/// The payload as samples of `encoding`, through the `sgnav-codec` encoder and back.
fn depth_round_trip(
    encoding: DepthEncoding,
    payload: &[u8],
    expected: &Expected,
) -> PropertyResult {
    let name = encoding.as_str();
    let (depth_m, encoded) = match encoding {
        DepthEncoding::F32M => {
            let (chunks, _) = payload.as_chunks::<4>();
            let mut depth_m: Vec<f32> = chunks.iter().map(|&c| f32::from_le_bytes(c)).collect();
            depth_m.resize(expected.pixels, 0.0);
            depth_m.truncate(expected.pixels);
            let encoded = encode_f32_m(&depth_m);
            (depth_m.into_iter().map(sanitized_m).collect(), encoded)
        }
        DepthEncoding::U16Mm | DepthEncoding::Png16Mm => {
            let depth_m: Vec<f32> = samples_mm(payload, expected.pixels)
                .into_iter()
                .map(|mm| f32::from(mm) * 0.001)
                .collect();
            let encoded = if encoding == DepthEncoding::U16Mm {
                encode_u16_mm(&depth_m)
            } else {
                encode_png16_mm(&depth_m, expected.width, expected.height)
                    .map_err(|e| format!("{name}: cannot encode {e}"))?
            };
            (depth_m, encoded)
        }
    };
    let img = decode_depth(&bytes_image(name, &encoded), expected)
        .map_err(|e| format!("{name}: an encoded image does not decode: {e}"))?;
    let same = img.depth_m.len() == depth_m.len()
        && img
            .depth_m
            .iter()
            .zip(&depth_m)
            .all(|(a, b)| a.to_bits() == b.to_bits());
    ensure(same, || format!("{name}: decode(encode(depth)) != depth"))
}

fn check_rgb_image(img: &RgbImage, expected: &Expected, what: &str) -> PropertyResult {
    ensure(
        img.width == expected.width
            && img.height == expected.height
            && Some(img.rgb.len()) == expected.pixels.checked_mul(3),
        || {
            format!(
                "{what}: {}x{} with {} bytes for a {}x{} camera",
                img.width,
                img.height,
                img.rgb.len(),
                expected.width,
                expected.height
            )
        },
    )
}

/// 8-bit RGB PNG of packed pixels, the format `png` colour frames use.
fn encode_png_rgb8(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(rgb).map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())?;
    Ok(out)
}

/// Colour target: `[selector, w, h, payload...]`, selector % 3 picks jpeg, png, rgb8.
///
/// - any payload: an accepted image has exactly `3 * w * h` bytes;
/// - rgb8: the decoded pixels are the payload;
/// - png: re-encoding the decoded pixels as PNG and decoding again gives the same pixels;
/// - encode direction: the payload as pixels, PNG-encoded, decodes to exactly those pixels;
/// - base64 text of the payload decodes exactly as the bytes do.
pub fn rgb_payload(data: &[u8]) -> PropertyResult {
    let Some((selector, expected, payload)) = image_header(data) else {
        return Ok(());
    };
    let encoding = match selector % 3 {
        0 => RgbEncoding::Jpeg,
        1 => RgbEncoding::Png,
        _ => RgbEncoding::Rgb8,
    };
    let name = encoding.as_str();
    let decode = |raw: &RawImage| decode_rgb(raw, &expected).ok();
    let png_of = |rgb: &[u8]| encode_png_rgb8(rgb, expected.width, expected.height);
    if let Some(img) = decode(&bytes_image(name, payload)) {
        check_rgb_image(&img, &expected, name)?;
        match encoding {
            RgbEncoding::Rgb8 => ensure(img.rgb == payload, || {
                "rgb8: decoded pixels are not the payload".into()
            })?,
            RgbEncoding::Png => {
                let back = decode(&bytes_image(name, &png_of(&img.rgb)?));
                ensure(back.as_ref() == Some(&img), || {
                    "png: decode(encode(decode(x))) differs from decode(x)".into()
                })?;
            }
            RgbEncoding::Jpeg => {}
        }
    }
    if let Some(text) = text_payload(selector, name, payload)
        && let Some(img) = decode(&text)
    {
        check_rgb_image(&img, &expected, name)?;
    }
    if selector & 0x80 != 0 {
        base64_agrees(name, payload, decode)?;
    }
    let mut pixels = payload.to_vec();
    pixels.resize(expected.pixels * 3, 0);
    let img = decode(&bytes_image("png", &png_of(&pixels)?));
    ensure(img.is_some_and(|i| i.rgb == pixels), || {
        "png: decode(encode(pixels)) != pixels".into()
    })
}

/// Reads `[h_lo, h_hi, w_lo, w_hi, counts as u16 LE...]` as a COCO mask.
fn raw_mask(data: &[u8]) -> Option<RawMask> {
    let (&[h0, h1, w0, w1], rest) = data.split_first_chunk::<4>()?;
    let (counts, _) = rest.as_chunks::<2>();
    Some(RawMask {
        size: [
            u32::from(u16::from_le_bytes([h0, h1])),
            u32::from(u16::from_le_bytes([w0, w1])),
        ],
        counts: counts
            .iter()
            .map(|&c| u32::from(u16::from_le_bytes(c)))
            .collect(),
    })
}

/// Largest mask the RLE body decodes, in pixels.
const MAX_MASK_PIXELS: u64 = 1 << 18;

/// The canonical form of `counts`: empty runs after the first merge their neighbours, so
/// that it is what an encoder writes for the same mask.
fn canonical_counts(counts: &[u32]) -> Vec<u32> {
    // A mask without pixels encodes as no runs at all.
    if counts.iter().all(|&c| c == 0) {
        return Vec::new();
    }
    let mut out: Vec<u32> = Vec::with_capacity(counts.len());
    // Runs alternate unset/set; `set` tracks what the last pushed run was.
    let mut set = true;
    for (i, &c) in counts.iter().enumerate() {
        let this_set = i % 2 == 1;
        if c == 0 && i > 0 {
            continue;
        }
        match out.last_mut() {
            Some(last) if set == this_set => *last = last.saturating_add(c),
            _ => {
                out.push(c);
                set = this_set;
            }
        }
    }
    out
}

/// RLE target: `[height u16, width u16, counts u16...]`.
///
/// - an accepted mask has the declared size and as many set pixels as the odd runs sum to;
/// - its pixels, bounds, row iterator and bitmap agree with each other;
/// - encoding it gives the canonical form of the input counts, and that decodes to the
///   same mask.
pub fn rle_mask(data: &[u8]) -> PropertyResult {
    let Some(raw) = raw_mask(data) else {
        return Ok(());
    };
    let [height, width] = raw.size;
    // The service matches a mask to the camera first; a bitmap of a 1-pixel-wide mask takes
    // a word per row, so sizes beyond a camera's are left out to keep runs fast.
    if u64::from(height) * u64::from(width) > MAX_MASK_PIXELS {
        return Ok(());
    }
    let field = FieldPath::Frame("mask.counts");
    let Ok(mask) = decode_rle(&raw, field) else {
        return Ok(());
    };
    ensure(mask.width() == width && mask.height() == height, || {
        format!(
            "mask is {}x{}, declared {width}x{height}",
            mask.width(),
            mask.height()
        )
    })?;
    let set_runs: u64 = raw
        .counts
        .iter()
        .skip(1)
        .step_by(2)
        .map(|&c| u64::from(c))
        .sum();
    ensure(mask.pixel_count() as u64 == set_runs, || {
        format!("{} pixels set, the runs set {set_runs}", mask.pixel_count())
    })?;
    check_mask_views(&mask)?;
    let encoded = mask.to_rle();
    ensure(encoded.counts == canonical_counts(&raw.counts), || {
        format!(
            "encoding gives {:?}, canonical input is {:?}",
            encoded.counts,
            canonical_counts(&raw.counts)
        )
    })?;
    let again = decode_rle(&encoded, field).map_err(|e| format!("re-encoded mask fails: {e}"))?;
    ensure(again == mask, || "decode(encode(mask)) != mask".into())
}

/// The ways of reading a mask must agree: iterator, rows, bounds, bitmap, counts.
fn check_mask_views(mask: &Mask) -> PropertyResult {
    let pixels: Vec<(u32, u32)> = mask.iter().collect();
    ensure(pixels.len() == mask.pixel_count(), || {
        format!(
            "iter gives {} pixels, count is {}",
            pixels.len(),
            mask.pixel_count()
        )
    })?;
    ensure(pixels.iter().all(|&(u, v)| mask.contains(u, v)), || {
        "iter yields a pixel that contains() denies".into()
    })?;
    let by_rows: Vec<(u32, u32)> = (0..mask.height()).flat_map(|v| mask.iter_row(v)).collect();
    ensure(by_rows == pixels, || "iter_row disagrees with iter".into())?;
    let tight = pixels.iter().fold(None, |b: Option<[u32; 4]>, &(u, v)| {
        Some(match b {
            None => [u, v, u + 1, v + 1],
            Some([x0, y0, x1, y1]) => [x0.min(u), y0.min(v), x1.max(u + 1), y1.max(v + 1)],
        })
    });
    ensure(mask.bounds() == tight, || {
        format!("bounds {:?}, pixels span {tight:?}", mask.bounds())
    })?;
    let bits = mask.to_rowmajor();
    ensure(
        bits.iter().filter(|b| **b).count() == mask.pixel_count(),
        || "bitmap count disagrees".into(),
    )?;
    ensure(
        Mask::from_rowmajor(&bits, mask.width(), mask.height()).as_ref() == Some(mask),
        || "from_rowmajor(to_rowmajor(mask)) != mask".into(),
    )?;
    ensure(
        encode_rle(&bits, mask.height(), mask.width()) == mask.to_rle(),
        || "encode_rle of the bitmap disagrees with to_rle".into(),
    )
}

/// What [`decode_frame`](super::decode_frame) promises about a frame it accepted from
/// `camera` under `limits`, whichever transport it came by.
pub fn check_frame(frame: &Frame, camera: &Intrinsics, limits: &Limits) -> PropertyResult {
    let (w, h) = (camera.width, camera.height);
    let pixels = (w as usize).saturating_mul(h as usize);
    ensure(frame.timestamp_s.is_finite(), || {
        "timestamp not finite".into()
    })?;
    let iso = &frame.pose.iso;
    let pose_ok = iso.translation.vector.iter().all(|v| v.is_finite())
        && iso.rotation.coords.iter().all(|v| v.is_finite())
        && (iso.rotation.coords.norm() - 1.0).abs() < 1e-3;
    ensure(pose_ok, || {
        format!("pose {iso:?} is not a finite rigid motion")
    })?;
    let depth = &frame.depth;
    ensure(
        depth.width == w && depth.height == h && depth.depth_m.len() == pixels,
        || {
            format!(
                "depth {}x{} ({} values) for camera {w}x{h}",
                depth.width,
                depth.height,
                depth.depth_m.len()
            )
        },
    )?;
    ensure(
        depth.depth_m.iter().all(|d| d.is_finite() && *d >= 0.0),
        || "a depth is negative or not finite".into(),
    )?;
    if let Some(rgb) = &frame.rgb {
        ensure(
            rgb.width == w && rgb.height == h && rgb.rgb.len() == pixels * 3,
            || {
                format!(
                    "rgb {}x{} ({} bytes) for camera {w}x{h}",
                    rgb.width,
                    rgb.height,
                    rgb.rgb.len()
                )
            },
        )?;
    }
    ensure(frame.detections.len() <= limits.max_detections, || {
        format!(
            "{} detections, limit {}",
            frame.detections.len(),
            limits.max_detections
        )
    })?;
    for d in &frame.detections {
        let label_ok = !d.label.is_empty()
            && d.label.chars().count() <= limits.max_label_len
            && !d.label.chars().any(char::is_control)
            && d.label == d.label.trim();
        ensure(label_ok, || {
            format!("label {:?} breaks the label rules", d.label)
        })?;
        let score = f64::from(d.score);
        ensure(
            (0.0..=1.0).contains(&d.score) && score >= limits.min_detection_score - 1e-6,
            || format!("score {} out of range", d.score),
        )?;
        let [x0, y0, x1, y1] = d.bbox;
        let (wf, hf) = (w as f32, h as f32);
        ensure(
            0.0 <= x0 && x0 < x1 && x1 <= wf && 0.0 <= y0 && y0 < y1 && y1 <= hf,
            || format!("bbox {:?} not inside {w}x{h}", d.bbox),
        )?;
        if let Some(mask) = &d.mask {
            ensure(
                mask.width() == w && mask.height() == h && !mask.is_empty(),
                || format!("mask {}x{} for camera {w}x{h}", mask.width(), mask.height()),
            )?;
            check_mask_views(mask)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_counts_merge_empty_runs() {
        assert_eq!(canonical_counts(&[0, 2, 0, 3, 1]), vec![0, 5, 1]);
        assert_eq!(canonical_counts(&[2, 0, 3]), vec![5]);
        assert_eq!(canonical_counts(&[3, 2, 1]), vec![3, 2, 1]);
        assert_eq!(canonical_counts(&[0]), Vec::<u32>::new());
    }

    #[test]
    fn bodies_accept_valid_inputs() {
        let mut depth = vec![1, 1, 1];
        depth.extend(encode_u16_mm(&[1.0, 2.0, 0.0, 0.5]));
        assert_eq!(depth_payload(&depth), Ok(()));
        let mut rgb = vec![2, 1, 1];
        rgb.extend([7u8; 12]);
        assert_eq!(rgb_payload(&rgb), Ok(()));
        assert_eq!(rle_mask(&[2, 0, 2, 0, 1, 0, 2, 0, 1, 0]), Ok(()));
    }
}
