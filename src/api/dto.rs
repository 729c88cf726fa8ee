//! The HTTP frame body (`sgnav_client::wire::FrameJson`) into the perception layer's raw
//! frame, and the health body. Numbers that must be finite arrive as `Option<f64>` so that
//! `null`/NaN reach validation and come back as a 422 naming the field.

use serde::Serialize;
pub use sgnav_client::wire::{FrameJson, SessionList};
use sgnav_core::perception::{ImageData, RawDetection, RawFrame, RawImage, RawMask};

#[derive(Debug, Clone, Serialize)]
pub struct Health {
    pub status: &'static str,
    pub sessions: usize,
    /// The store behind the sessions: `sqlite`, `postgres`, or `none` (memory only).
    pub storage: &'static str,
}

/// Wrong-length arrays become a non-finite entry so validation reports the field.
fn fixed<const N: usize>(v: &[Option<f64>]) -> Option<[f64; N]> {
    if v.len() != N {
        return None;
    }
    let mut out = [f64::NAN; N];
    for (o, x) in out.iter_mut().zip(v) {
        *o = x.unwrap_or(f64::NAN);
    }
    Some(out)
}

/// The HTTP shape to the transport-neutral raw frame; shape errors are returned as the
/// JSON path that is wrong.
pub fn raw_frame(f: FrameJson) -> Result<RawFrame, (&'static str, String)> {
    let position = fixed::<3>(&f.pose.position).ok_or((
        "pose.position",
        "must be an array of 3 numbers [x, y, z]".to_string(),
    ))?;
    let orientation = fixed::<4>(&f.pose.orientation).ok_or((
        "pose.orientation",
        "must be an array of 4 numbers [qx, qy, qz, qw]".to_string(),
    ))?;
    let mut detections = Vec::with_capacity(f.detections.len());
    for d in f.detections {
        let bbox = match d.bbox {
            None => None,
            Some(b) => Some(
                fixed::<4>(&b)
                    .ok_or(("detections.bbox", "must be [x0, y0, x1, y1]".to_string()))?,
            ),
        };
        detections.push(RawDetection {
            label: d.label,
            score: d.score.unwrap_or(f64::NAN),
            bbox,
            mask: d.mask.map(|m| RawMask {
                size: m.size,
                counts: m.counts,
            }),
        });
    }
    Ok(RawFrame {
        seq: f.seq,
        timestamp_s: f.timestamp_s.unwrap_or(f64::NAN),
        position,
        orientation_xyzw: orientation,
        depth: RawImage {
            encoding: f.depth.encoding,
            data: ImageData::Base64(f.depth.data),
        },
        rgb: f.rgb.map(|r| RawImage {
            encoding: r.encoding,
            data: ImageData::Base64(r.data),
        }),
        detections,
    })
}
