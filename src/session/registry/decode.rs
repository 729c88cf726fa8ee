//! Per-frame decoding on the compute pool, and a compute job that gave no value as the
//! frame's error.

use super::FrameError;
use crate::compute::ComputeError;
use crate::session::{SessionError, SessionInfo};
use sgnav_core::geom::Intrinsics;
use sgnav_core::perception::{self, Frame, Limits, RawFrame};
use std::time::Instant;
use tokio::sync::watch;

/// Decodes a frame (and, when there is a store, its protobuf record) on a compute thread,
/// unless its seq is older than the session's last; the time is the decoding's own,
/// without the wait for the thread.
pub(super) fn decode(
    raw: &RawFrame,
    camera: &Intrinsics,
    limits: &Limits,
    keep: bool,
    info: &watch::Receiver<SessionInfo>,
) -> Result<(Frame, Option<Vec<u8>>, f64), FrameError> {
    let last_seq = info.borrow().last_seq;
    if let Some(last) = last_seq
        && raw.seq < last
    {
        return Err(SessionError::StaleSequence { seq: raw.seq, last }.into());
    }
    let started = Instant::now();
    let frame = perception::decode_frame(raw, camera, limits)?;
    let frame_pb = if keep {
        if i64::try_from(raw.seq).is_err() {
            return Err(FrameError::SeqOutOfRange(raw.seq));
        }
        Some(crate::storage::encode_frame(raw).map_err(|e| SessionError::Storage(e.to_string()))?)
    } else {
        None
    };
    Ok((frame, frame_pb, started.elapsed().as_secs_f64() * 1000.0))
}

/// A compute job that gave no value, as the frame's error: the panic text goes to the
/// log, the client gets an incident id.
pub(super) fn compute_failed(id: &str, what: &str, e: ComputeError) -> FrameError {
    let incident = crate::incident::new_id();
    match &e {
        ComputeError::Panicked(payload) => tracing::error!(
            session_id = id,
            %incident,
            panic = %crate::session::actor::panic_message(payload.as_ref()),
            "{what} panicked"
        ),
        ComputeError::Stopped => tracing::error!(session_id = id, %incident, "{what}: {e}"),
    }
    FrameError::Internal(format!(
        "internal error while {what} (incident {incident}); the service's log has the details"
    ))
}
