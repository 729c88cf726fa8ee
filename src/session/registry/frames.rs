//! Frames into the registry: admitted, parsed and decoded on the compute pool in the
//! session's turn, then queued for the session's actor, whose decision is awaited.

use super::decode::{compute_failed, decode};
use super::{Admission, FrameError, Registry, SessionHandle, SubmitError};
use crate::session::SessionError;
use crate::session::actor::Command;
use sgnav_client::wire::Decision;
use sgnav_core::perception::{Frame, RawFrame};
use std::sync::Arc;
use tokio::sync::{mpsc, oneshot};

impl Registry {
    /// Admits, validates and decodes `raw`, then queues it.
    pub async fn submit_frame(
        self: &Arc<Self>,
        id: &str,
        raw: RawFrame,
    ) -> Result<Arc<Decision>, FrameError> {
        self.load(id).await?;
        let admission = self.admit(id)?;
        self.submit_admitted(admission, raw).await
    }

    /// Validates and decodes `raw` against the session's camera, then queues it for the
    /// actor; the admission is released when the decision is back.
    pub async fn submit_admitted(
        &self,
        admission: Admission,
        raw: RawFrame,
    ) -> Result<Arc<Decision>, FrameError> {
        let parsed = self
            .submit_parsed(admission, move || Ok::<_, std::convert::Infallible>(raw))
            .await;
        parsed.map_err(|e| match e {
            SubmitError::Parse(never) => match never {},
            SubmitError::Frame(e) => e,
        })
    }

    /// Parses a frame with `parse` (its body, say), validates and decodes it against the
    /// session's camera, all in one job on the compute pool in the session's turn, then
    /// queues it for the actor; the admission is released when the decision is back. A
    /// frame admitted before draining began but whose body arrived after is refused as
    /// draining too: nothing of it has started, and only frames already queued for an
    /// actor are in flight.
    pub async fn submit_parsed<E, P>(
        &self,
        admission: Admission,
        parse: P,
    ) -> Result<Arc<Decision>, SubmitError<E>>
    where
        E: Send + 'static,
        P: FnOnce() -> Result<RawFrame, E> + Send + 'static,
    {
        if self.is_draining() {
            return Err(SubmitError::Frame(SessionError::Draining.into()));
        }
        let handle = &admission.handle;
        let id = handle.id.as_ref();
        let info = handle.info.clone();
        let camera = handle.spec.intrinsics();
        let limits = self.limits;
        let keep = self.storage.is_some();
        let decoded = self
            .compute
            .run(&handle.id, move || {
                let raw = parse().map_err(SubmitError::Parse)?;
                decode(&raw, &camera, &limits, keep, &info).map_err(SubmitError::Frame)
            })
            .await
            .map_err(|e| SubmitError::Frame(compute_failed(id, "decoding a frame", e)))??;
        self.queue(handle, decoded)
            .await
            .map_err(SubmitError::Frame)
    }

    /// Hands a decoded frame to its actor and waits for the decision.
    async fn queue(
        &self,
        handle: &SessionHandle,
        (frame, frame_pb, decode_ms): (Frame, Option<Vec<u8>>, f64),
    ) -> Result<Arc<Decision>, FrameError> {
        let id = handle.id.as_ref();
        self.metrics.observe_stage("decode", decode_ms);
        let (reply, answer) = oneshot::channel();
        let cmd = Command::Frame {
            frame: Box::new(frame),
            frame_pb,
            decode_ms,
            reply,
        };
        handle.tx.try_send(cmd).map_err(|e| match e {
            mpsc::error::TrySendError::Full(_) => SessionError::Busy {
                id: id.to_string(),
                capacity: self.cfg.session.mailbox_capacity,
            },
            mpsc::error::TrySendError::Closed(_) => SessionError::Closed(id.to_string()),
        })?;
        let decision = answer
            .await
            .map_err(|_| SessionError::Closed(id.to_string()))??;
        Ok(decision)
    }
}
