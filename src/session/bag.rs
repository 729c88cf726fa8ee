//! The session bag: one session as a file, for `GET /v1/sessions/{id}/export` and
//! `sgnav replay`. Newline-delimited JSON, so any tool can read it line by line:
//! - the first line, [`BagHeader`]: the format, the session's creation request, when it
//!   was created and (if it is) closed, and its final state;
//! - then one [`BagFrame`] per acknowledged frame, in `seq` order: the frame exactly as the
//!   store keeps it (the wire protobuf `Frame`, base64) and the decision it got.
//!
//! A `reasoner: llm` session's frames carry their reasoner tapes (the answers each step
//! consumed), so `sgnav replay` runs such a session without an LLM.

use crate::session::tape::FrameTape;
use crate::storage::{StorageError, StoredFrame, StoredSession};
use base64::Engine;
use serde::{Deserialize, Serialize};
use sgnav_client::wire::{Decision, DecisionRecord, SessionInfo};

/// The `format` every bag's header carries.
pub const BAG_FORMAT: &str = "sgnav-bag";
/// The bag layout this build writes and reads.
pub const BAG_VERSION: u32 = 1;

/// A bag's first line.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BagHeader {
    pub format: String,
    pub version: u32,
    pub session_id: String,
    /// The `POST /v1/sessions` body the session was created with.
    pub request: serde_json::Value,
    pub created_at_s: f64,
    pub closed_at_s: Option<f64>,
    pub close_reason: Option<String>,
    /// The session as it ended; `None` while it is open.
    pub final_info: Option<SessionInfo>,
    /// The API key that created it (`None`: authentication was off).
    pub owner: Option<String>,
    /// Frames in the lines that follow.
    pub frames: u64,
}

/// One frame line.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BagFrame {
    pub seq: u64,
    pub stored_at_s: f64,
    /// The frame as the wire protobuf `Frame`, standard base64 (images as the robot sent
    /// them).
    pub frame_pb: String,
    /// The decision that was acknowledged for it.
    pub decision: DecisionRecord,
    /// For a `reasoner: llm` session, the reasoner's answers the frame's step consumed
    /// (see `session::tape`); absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reasoner_tape: Option<FrameTape>,
}

impl BagHeader {
    pub fn new(stored: &StoredSession, frames: u64) -> Result<Self, StorageError> {
        let request = serde_json::from_str(&stored.request_json)
            .map_err(|e| StorageError::Corrupt(format!("stored request: {e}")))?;
        Ok(Self {
            format: BAG_FORMAT.to_string(),
            version: BAG_VERSION,
            session_id: stored.id.clone(),
            request,
            created_at_s: stored.created_at_s,
            closed_at_s: stored.closed_at_s,
            close_reason: stored.close_reason.clone(),
            final_info: stored.final_info.clone(),
            owner: stored.owner.clone(),
            frames,
        })
    }
}

impl BagFrame {
    pub fn new(stored: &StoredFrame) -> Result<Self, StorageError> {
        let frame = crate::storage::decompress(&stored.frame_zstd)?;
        Ok(Self {
            seq: stored.seq,
            stored_at_s: stored.stored_at_s,
            frame_pb: base64::engine::general_purpose::STANDARD.encode(frame),
            decision: stored.decision()?,
            reasoner_tape: stored.tape()?,
        })
    }

    /// The frame as the robot sent it.
    pub fn raw_frame(&self) -> Result<sgnav_core::perception::RawFrame, String> {
        use prost::Message;
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(&self.frame_pb)
            .map_err(|e| format!("frame seq {}: frame_pb is not base64: {e}", self.seq))?;
        let msg = sgnav_client::pb::Frame::decode(bytes.as_slice())
            .map_err(|e| format!("frame seq {}: {e}", self.seq))?;
        Ok(crate::contract::raw_frame(msg))
    }
}

/// One line of JSON followed by `\n`.
pub fn line<T: Serialize>(value: &T) -> Result<Vec<u8>, StorageError> {
    let mut out =
        serde_json::to_vec(value).map_err(|e| StorageError::Corrupt(format!("to JSON: {e}")))?;
    out.push(b'\n');
    Ok(out)
}

/// A bag read back: its header and frames.
#[derive(Debug, Clone)]
pub struct Bag {
    pub header: BagHeader,
    pub frames: Vec<BagFrame>,
}

/// Parses a whole bag; errors name the line at fault.
pub fn parse(text: &str) -> Result<Bag, String> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, first) = lines.next().ok_or("the bag is empty")?;
    let header: BagHeader =
        serde_json::from_str(first).map_err(|e| format!("line 1 (the header): {e}"))?;
    if header.format != BAG_FORMAT || header.version != BAG_VERSION {
        return Err(format!(
            "not a {BAG_FORMAT} version {BAG_VERSION} file (format {:?}, version {})",
            header.format, header.version
        ));
    }
    let frames = lines
        .map(|(n, l)| serde_json::from_str(l).map_err(|e| format!("line {}: {e}", n + 1)))
        .collect::<Result<Vec<BagFrame>, String>>()?;
    Ok(Bag { header, frames })
}

/// Decisions equal but for their timings, which no replay reproduces.
pub fn same_decision(a: &Decision, b: &Decision) -> bool {
    let mut a = a.clone();
    a.timings_ms = b.timings_ms;
    a == *b
}
