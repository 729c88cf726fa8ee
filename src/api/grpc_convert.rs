//! gRPC requests into the service's own types: frames into the perception layer's raw
//! frame, so both transports share one validation path. Responses go through the
//! contract's own conversions (`sgnav_client::convert`).

use super::pb;
use sgnav_core::navigation::MapImage;
use sgnav_core::perception::{ImageData, RawDetection, RawFrame, RawImage, RawMask};

pub use sgnav_client::convert::{
    create_request_from_pb as create_request, decision_page_to_pb as decision_page,
    decision_to_pb as decision, graph_to_pb as graph, session_to_pb as session,
};

/// Arrays of the wrong length become NaN-filled so validation names the field.
fn fixed<const N: usize>(v: &[f64]) -> [f64; N] {
    let mut out = [f64::NAN; N];
    if v.len() == N {
        out.copy_from_slice(v);
    }
    out
}

pub fn raw_frame(f: pb::Frame) -> RawFrame {
    let pose = f.pose.unwrap_or_default();
    let depth = f.depth.unwrap_or_default();
    RawFrame {
        seq: f.seq,
        timestamp_s: f.timestamp_s,
        position: fixed::<3>(&pose.position),
        orientation_xyzw: fixed::<4>(&pose.orientation),
        depth: RawImage {
            encoding: depth.encoding,
            data: ImageData::Bytes(depth.data),
        },
        rgb: f.rgb.map(|r| RawImage {
            encoding: r.encoding,
            data: ImageData::Bytes(r.data),
        }),
        detections: f
            .detections
            .into_iter()
            .map(|d| RawDetection {
                label: d.label,
                score: d.score,
                bbox: if d.bbox.is_empty() {
                    None
                } else {
                    Some(fixed::<4>(&d.bbox))
                },
                mask: d.mask.map(|m| RawMask {
                    size: [
                        m.size.first().copied().unwrap_or(0),
                        m.size.get(1).copied().unwrap_or(0),
                    ],
                    counts: m.counts,
                }),
            })
            .collect(),
    }
}

pub fn map_image(m: MapImage) -> pb::MapImage {
    pb::MapImage {
        content_type: "image/png".to_string(),
        data: m.png,
        origin_x_m: m.origin_x_m,
        origin_y_m: m.origin_y_m,
        cell_m: m.cell_m,
        step: None,
    }
}
