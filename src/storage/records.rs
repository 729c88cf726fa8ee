//! What one row holds, and how rows become typed records. Frames are kept as the wire
//! protobuf `Frame` (images still encoded as the robot sent them) and decisions as their
//! JSON, both zstd-compressed: the store holds what crossed the wire, so it stays readable
//! by any later release that speaks the same contract.

use super::StorageError;
use prost::Message;
use sgnav_client::pb;
use sgnav_client::wire::{DecisionRecord, SessionInfo};
use sgnav_core::perception::RawFrame;
use sqlx::Row;
use sqlx::any::AnyRow;

/// zstd level: fast, and frames are mostly already-compressed images.
const ZSTD_LEVEL: i32 = 1;
/// Largest decompressed record accepted (a frame is bounded by the body limit well below it).
const MAX_RECORD_BYTES: usize = 256 * 1024 * 1024;

/// A new session's row.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionRecord {
    pub id: String,
    /// The `POST /v1/sessions` body as JSON: the session is rebuilt from it and the
    /// configuration.
    pub request_json: String,
    pub created_at_s: f64,
    /// The name of the key that created it (`None`: authentication was off).
    pub owner: Option<String>,
    /// LLM questions the session may ask (its key's quota when it was created).
    pub llm_question_budget: Option<u64>,
}

/// One acknowledged frame and its decision, compressed.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRecord {
    pub session_id: String,
    /// The ownership epoch the writing node holds the session at (see `lease`).
    pub epoch: i64,
    pub seq: i64,
    pub step: i64,
    pub stored_at_s: f64,
    pub frame_zstd: Vec<u8>,
    pub decision_zstd: Vec<u8>,
    /// The reasoner's answers the frame's step consumed, as JSON, compressed (`None`: the
    /// session's reasoner needs no tape).
    pub tape_zstd: Option<Vec<u8>>,
}

impl FrameRecord {
    /// Compresses `frame_pb` (see [`encode_frame`]), the decision, as the history pages
    /// it, and the reasoner's tape into a record.
    pub fn new(
        session_id: &str,
        epoch: i64,
        frame_pb: &[u8],
        decision: &DecisionRecord,
        tape: Option<&crate::session::tape::FrameTape>,
        stored_at_s: f64,
    ) -> Result<Self, StorageError> {
        let d = &decision.decision;
        let seq = i64::try_from(d.seq)
            .map_err(|_| StorageError::Corrupt(format!("seq {} is above 2^63 - 1", d.seq)))?;
        let step = i64::try_from(d.step).unwrap_or(i64::MAX);
        let json = serde_json::to_vec(decision)
            .map_err(|e| StorageError::Corrupt(format!("decision to JSON: {e}")))?;
        Ok(Self {
            session_id: session_id.to_string(),
            epoch,
            seq,
            step,
            stored_at_s,
            frame_zstd: compress(frame_pb)?,
            decision_zstd: compress(&json)?,
            tape_zstd: tape
                .map(|t| {
                    serde_json::to_vec(t)
                        .map_err(|e| StorageError::Corrupt(format!("tape to JSON: {e}")))
                        .and_then(|json| compress(&json))
                })
                .transpose()?,
        })
    }

    pub fn bytes(&self) -> usize {
        self.frame_zstd.len()
            + self.decision_zstd.len()
            + self.tape_zstd.as_ref().map_or(0, Vec::len)
    }
}

/// A session's state after the frame `seq`, compressed: what a restore starts from, so
/// only the frames after it are replayed.
#[derive(Debug, Clone, PartialEq)]
pub struct SnapshotRecord {
    pub session_id: String,
    /// The ownership epoch of the node that took it (see `lease`).
    pub epoch: i64,
    pub seq: i64,
    pub stored_at_s: f64,
    pub state_zstd: Vec<u8>,
}

impl SnapshotRecord {
    /// Compresses `state` (the navigator's snapshot) into a record.
    pub fn new(
        session_id: &str,
        epoch: i64,
        seq: u64,
        state: &[u8],
        stored_at_s: f64,
    ) -> Result<Self, StorageError> {
        let seq = i64::try_from(seq)
            .map_err(|_| StorageError::Corrupt(format!("seq {seq} is above 2^63 - 1")))?;
        Ok(Self {
            session_id: session_id.to_string(),
            epoch,
            seq,
            stored_at_s,
            state_zstd: compress(state)?,
        })
    }
}

/// The latest snapshot of a session as read back.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredSnapshot {
    pub seq: u64,
    pub state_zstd: Vec<u8>,
}

impl StoredSnapshot {
    pub fn state(&self) -> Result<Vec<u8>, StorageError> {
        decompress(&self.state_zstd)
    }
}

/// A frame's decision without the frame: what a restore from a snapshot needs of the
/// frames the snapshot already holds.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredDecision {
    pub seq: u64,
    pub decision_zstd: Vec<u8>,
}

impl StoredDecision {
    pub fn decision(&self) -> Result<DecisionRecord, StorageError> {
        let bytes = decompress(&self.decision_zstd)?;
        serde_json::from_slice(&bytes)
            .map_err(|e| StorageError::Corrupt(format!("decision seq {}: {e}", self.seq)))
    }
}

/// A session's row as read back.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredSession {
    pub id: String,
    pub request_json: String,
    pub created_at_s: f64,
    pub closed_at_s: Option<f64>,
    pub close_reason: Option<String>,
    pub final_info: Option<SessionInfo>,
    pub owner: Option<String>,
    pub llm_question_budget: Option<u64>,
    /// The node that owns it and the epoch it owns it at (`None`, 0: never owned, a row
    /// written before ownership was recorded).
    pub owner_node: Option<String>,
    pub epoch: i64,
    /// When the owner's lease runs out, Unix seconds.
    pub lease_until_s: Option<f64>,
}

/// A frame's row as read back, still compressed (decoded on use).
#[derive(Debug, Clone, PartialEq)]
pub struct StoredFrame {
    pub seq: u64,
    pub step: u64,
    pub stored_at_s: f64,
    pub frame_zstd: Vec<u8>,
    pub decision_zstd: Vec<u8>,
    pub tape_zstd: Option<Vec<u8>>,
}

impl StoredFrame {
    /// The frame as the robot sent it.
    pub fn raw_frame(&self) -> Result<RawFrame, StorageError> {
        let bytes = decompress(&self.frame_zstd)?;
        let msg = pb::Frame::decode(bytes.as_slice())
            .map_err(|e| StorageError::Corrupt(format!("frame seq {}: {e}", self.seq)))?;
        Ok(crate::contract::raw_frame(msg))
    }

    /// The reasoner's answers its step consumed, when the session was taped.
    pub fn tape(&self) -> Result<Option<crate::session::tape::FrameTape>, StorageError> {
        self.tape_zstd
            .as_ref()
            .map(|z| {
                let bytes = decompress(z)?;
                serde_json::from_slice(&bytes)
                    .map_err(|e| StorageError::Corrupt(format!("tape seq {}: {e}", self.seq)))
            })
            .transpose()
    }

    /// The decision that was acknowledged for it, with where the agent was.
    pub fn decision(&self) -> Result<DecisionRecord, StorageError> {
        let bytes = decompress(&self.decision_zstd)?;
        serde_json::from_slice(&bytes)
            .map_err(|e| StorageError::Corrupt(format!("decision seq {}: {e}", self.seq)))
    }
}

/// The frame as protobuf bytes, images as bytes (base64 from JSON already decoded by the
/// validation that accepted the frame).
pub fn encode_frame(raw: &RawFrame) -> Result<Vec<u8>, StorageError> {
    let msg = crate::contract::raw_frame_to_pb(raw)
        .map_err(|e| StorageError::Corrupt(format!("frame seq {}: {e}", raw.seq)))?;
    Ok(msg.encode_to_vec())
}

pub fn compress(bytes: &[u8]) -> Result<Vec<u8>, StorageError> {
    zstd::bulk::compress(bytes, ZSTD_LEVEL).map_err(|e| StorageError::Corrupt(format!("zstd: {e}")))
}

pub fn decompress(bytes: &[u8]) -> Result<Vec<u8>, StorageError> {
    zstd::stream::decode_all(bytes)
        .map_err(|e| StorageError::Corrupt(format!("zstd: {e}")))
        .and_then(|v| {
            if v.len() > MAX_RECORD_BYTES {
                Err(StorageError::Corrupt("record larger than any frame".into()))
            } else {
                Ok(v)
            }
        })
}

fn to_u64(v: i64, what: &str) -> Result<u64, StorageError> {
    u64::try_from(v).map_err(|_| StorageError::Corrupt(format!("negative {what}: {v}")))
}

/// A closed session's final state, as the `final_info` column keeps it (JSON).
pub(super) fn final_info_of(text: &str) -> Result<SessionInfo, StorageError> {
    serde_json::from_str(text)
        .map_err(|e| StorageError::Corrupt(format!("final session info: {e}")))
}

pub(super) fn session_from_row(r: &AnyRow) -> Result<StoredSession, StorageError> {
    let final_info: Option<String> = r.try_get("final_info")?;
    let final_info = final_info.as_deref().map(final_info_of).transpose()?;
    Ok(StoredSession {
        id: r.try_get("id")?,
        request_json: r.try_get("request")?,
        created_at_s: r.try_get("created_at_s")?,
        closed_at_s: r.try_get("closed_at_s")?,
        close_reason: r.try_get("close_reason")?,
        final_info,
        owner: r.try_get("owner")?,
        llm_question_budget: r
            .try_get::<Option<i64>, _>("llm_question_budget")?
            .map(|n| u64::try_from(n).unwrap_or(0)),
        owner_node: r.try_get("owner_node")?,
        epoch: r.try_get("epoch")?,
        lease_until_s: r.try_get("lease_until_s")?,
    })
}

pub(super) fn frame_from_row(r: &AnyRow) -> Result<StoredFrame, StorageError> {
    Ok(StoredFrame {
        seq: to_u64(r.try_get("seq")?, "seq")?,
        step: to_u64(r.try_get("step")?, "step")?,
        stored_at_s: r.try_get("stored_at_s")?,
        frame_zstd: r.try_get("frame")?,
        decision_zstd: r.try_get("decision")?,
        tape_zstd: r.try_get("reasoner_tape")?,
    })
}
