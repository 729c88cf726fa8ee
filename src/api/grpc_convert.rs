//! gRPC requests into the service's own types: frames into the perception layer's raw
//! frame, so both transports share one validation path. Responses go through the
//! contract's own conversions (`sgnav_client::convert`).

use super::pb;
use sgnav_core::navigation::MapImage;

pub use sgnav_client::convert::{
    create_request_from_pb as create_request, decision_page_to_pb as decision_page,
    decision_to_pb as decision, graph_to_pb as graph, session_to_pb as session,
};

pub use crate::contract::raw_frame;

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
