//! Depth payloads: `png16_mm` (16-bit grey PNG, millimetres, 0 = no reading), `u16_mm` (raw
//! little-endian u16 millimetres) and `f32_m` (raw little-endian f32 metres), row-major.

/// Why a depth image could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    #[error("{values} depth values cannot form a {width}x{height} image")]
    Size {
        values: usize,
        width: u32,
        height: u32,
    },
    #[error("png encoding failed: {0}")]
    Png(#[from] png::EncodingError),
}

/// Millimetres as sent on the wire; unrepresentable depths (NaN, below 1 mm, above 65.535 m)
/// become 0 (no reading) rather than saturating into a false far surface.
#[inline]
pub fn m_to_mm(depth_m: f32) -> u16 {
    let mm = (depth_m * 1000.0).round();
    if mm.is_finite() && mm >= 1.0 && mm <= f32::from(u16::MAX) {
        mm as u16
    } else {
        0
    }
}

/// Raw `u16_mm` payload for a row-major depth image in metres.
pub fn encode_u16_mm(depth_m: &[f32]) -> Vec<u8> {
    depth_m
        .iter()
        .flat_map(|&d| m_to_mm(d).to_le_bytes())
        .collect()
}

/// Raw `f32_m` payload for a row-major depth image in metres.
pub fn encode_f32_m(depth_m: &[f32]) -> Vec<u8> {
    depth_m.iter().flat_map(|d| d.to_le_bytes()).collect()
}

/// `png16_mm` payload for a row-major depth image in metres.
pub fn encode_png16_mm(depth_m: &[f32], width: u32, height: u32) -> Result<Vec<u8>, EncodeError> {
    let pixels = u64::from(width) * u64::from(height);
    if width == 0 || height == 0 || depth_m.len() as u64 != pixels {
        return Err(EncodeError::Size {
            values: depth_m.len(),
            width,
            height,
        });
    }
    let samples: Vec<u8> = depth_m
        .iter()
        .flat_map(|&d| m_to_mm(d).to_be_bytes())
        .collect();
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(png::BitDepth::Sixteen);
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(&samples)?;
    writer.finish()?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn millimetres_and_byte_order() {
        assert_eq!(m_to_mm(1.2344), 1234);
        assert_eq!(m_to_mm(f32::NAN), 0);
        assert_eq!(m_to_mm(70.0), 0);
        assert_eq!(m_to_mm(-1.0), 0);
        assert_eq!(encode_u16_mm(&[0.258]), vec![2, 1]);
        assert_eq!(encode_f32_m(&[1.0]), 1.0f32.to_le_bytes().to_vec());
        assert!(encode_png16_mm(&[1.0; 3], 2, 2).is_err());
        let png = encode_png16_mm(&[1.0; 4], 2, 2).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}
