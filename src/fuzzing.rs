//! Fuzz bodies for the service's own input paths: a frame body as the HTTP route reads it, a
//! frame message as the gRPC route reads it, and an LLM reply as the reasoning layer reads
//! it. The targets in `fuzz/` run them on every generated input; `tests/fuzz_corpus.rs`
//! runs them on every committed corpus file, on stable Rust.
//!
//! Both frame bodies take exactly the route's path (the HTTP route's `json::parse` and
//! `dto::raw_frame`, the gRPC route's `prost` decoding and `grpc_convert::raw_frame`), then
//! the registry's `decode_frame`, and check what an accepted frame promises with
//! [`sgnav_core::perception::fuzzing::check_frame`]. A broken property is an `Err` naming it.

use prost::Message;
use sgnav_codec::property::{PropertyResult, ensure};
use sgnav_core::geom::Intrinsics;
use sgnav_core::perception::fuzzing::check_frame;
use sgnav_core::perception::{Limits, RawFrame, decode_frame};

use crate::api::{dto, grpc_convert, json, pb};
use crate::llm::prompts::{
    ReplyError, extract_json, parse_edge_reply, parse_relations, parse_reply,
};
use crate::llm::query::{Query, Reply, SubgraphText};

/// A 4x3 camera, so that a matching depth payload is 24 bytes and easy for a fuzzer to find.
pub fn fuzz_camera() -> Intrinsics {
    Intrinsics::from_hfov(4, 3, 1.2)
}

/// Tight limits, so that every limit can be reached by a small input.
pub fn fuzz_limits() -> Limits {
    Limits {
        max_detections: 4,
        max_label_len: 8,
        min_detection_score: 0.25,
        max_image_pixels: 64,
    }
}

fn decode_and_check(raw: &RawFrame) -> PropertyResult {
    let (camera, limits) = (fuzz_camera(), fuzz_limits());
    match decode_frame(raw, &camera, &limits) {
        Ok(frame) => {
            ensure(frame.seq == raw.seq, || "seq changed".into())?;
            check_frame(&frame, &camera, &limits)
        }
        Err(_) => Ok(()),
    }
}

/// HTTP frame body: JSON bytes → `FrameJson` → raw frame → validated frame.
pub fn frame_json(data: &[u8]) -> PropertyResult {
    let Ok(body) = json::parse::<dto::FrameJson>(data) else {
        return Ok(());
    };
    let Ok(raw) = dto::raw_frame(body) else {
        return Ok(());
    };
    decode_and_check(&raw)
}

/// gRPC `Frame` message: protobuf bytes → `pb::Frame` → raw frame → validated frame.
///
/// Also checks that the message re-encodes canonically: encoding the decoded message and
/// decoding that gives the same bytes again (compared as bytes, since NaN != NaN).
pub fn grpc_frame(data: &[u8]) -> PropertyResult {
    let Ok(message) = pb::Frame::decode(data) else {
        return Ok(());
    };
    let bytes = message.encode_to_vec();
    let again = pb::Frame::decode(bytes.as_slice())
        .map_err(|e| format!("a re-encoded Frame does not decode: {e}"))?;
    ensure(again.encode_to_vec() == bytes, || {
        "encode(decode(encode(m))) != encode(m)".into()
    })?;
    decode_and_check(&grpc_convert::raw_frame(message))
}

/// Longest text an LLM reply keeps in a field (`prompts::MAX_TEXT_CHARS`).
const MAX_REPLY_TEXT_CHARS: usize = 400;

fn check_text(text: &str, what: &str) -> PropertyResult {
    ensure(
        !text.is_empty()
            && text.chars().count() <= MAX_REPLY_TEXT_CHARS
            && !text.chars().any(char::is_control),
        || format!("{what} {text:?} is empty, too long or has control characters"),
    )
}

fn check_relations(rels: &[Option<String>], expected: usize) -> PropertyResult {
    ensure(rels.len() == expected, || {
        format!("{} relations for {expected} pairs", rels.len())
    })?;
    for rel in rels.iter().flatten() {
        check_text(rel, "relation")?;
        ensure(rel != "none" && *rel == rel.to_lowercase(), || {
            format!("relation {rel:?} is 'none' or not lowercase")
        })?;
    }
    Ok(())
}

/// One question of every kind, so that each reply validator runs (also the stand-in LLM
/// host's check that its answers parse).
pub(crate) fn fuzz_queries() -> Vec<Query> {
    let subgraph = SubgraphText {
        nodes: vec!["sofa".into(), "tv".into()],
        edges: vec!["sofa opposite to tv".into()],
    };
    vec![
        Query::Relation {
            object1: "chair".into(),
            object2: "table".into(),
        },
        Query::ObjectDistance {
            object: "sofa".into(),
            goal: "tv".into(),
        },
        Query::Question {
            object: "sofa".into(),
            goal: "tv".into(),
        },
        Query::Answer {
            subgraph: subgraph.clone(),
            question: "is there a tv?".into(),
        },
        Query::SubgraphDistance {
            subgraph,
            goal: "tv".into(),
            object: "sofa".into(),
            object_distance: "2 m".into(),
            question: "is there a tv?".into(),
            answer: "yes".into(),
        },
        Query::RoomType {
            objects: vec!["bed".into()],
            choices: vec!["Bedroom".into(), "kitchen".into()],
        },
    ]
}

fn check_reply(query: &Query, reply: &Reply) -> PropertyResult {
    match reply {
        Reply::Relation(rel) => check_relations(std::slice::from_ref(rel), 1),
        Reply::Distance { distance_m, reason } => {
            ensure(
                distance_m.is_finite() && (0.0..=100.0).contains(distance_m),
                || format!("distance {distance_m} m out of [0, 100]"),
            )?;
            ensure(
                reason.chars().count() <= MAX_REPLY_TEXT_CHARS
                    && !reason.chars().any(char::is_control),
                || format!("reason {reason:?} too long or has control characters"),
            )
        }
        Reply::Question(text) => check_text(text, "question"),
        Reply::Answer(text) => check_text(text, "answer"),
        Reply::RoomType { room, confidence } => {
            let Query::RoomType { choices, .. } = query else {
                return Err(format!("a room reply to a {} question", query.kind()));
            };
            ensure(choices.contains(room), || {
                format!("room {room:?} is not a choice")
            })?;
            ensure((0.0..=1.0).contains(confidence), || {
                format!("confidence {confidence} out of [0, 1]")
            })
        }
    }
}

/// LLM reply repair and validation: any text through `extract_json`, `parse_edge_reply`,
/// `parse_relations` and `parse_reply` for every kind of question.
///
/// - text that is JSON as it stands is extracted unchanged;
/// - an accepted edge reply has one relation per pair, each lowercase, non-empty, without
///   control characters, at most 400 characters and never "none";
/// - `parse_edge_reply` is `parse_relations` of `extract_json`;
/// - every accepted reply is in range: distances in [0, 100] m, rooms among the choices,
///   confidences in [0, 1], texts non-empty, bounded and free of control characters.
pub fn llm_reply(data: &[u8]) -> PropertyResult {
    let text = String::from_utf8_lossy(data);
    let extracted = extract_json(&text);
    if let Ok(whole) = serde_json::from_str::<serde_json::Value>(text.trim()) {
        ensure(extracted.as_ref() == Ok(&whole), || {
            "valid JSON was not extracted as it stands".into()
        })?;
    }
    for expected in 1..=3 {
        let edge = parse_edge_reply(&text, expected);
        let direct: Result<_, ReplyError> = extracted
            .clone()
            .and_then(|v| parse_relations(&v, expected));
        ensure(edge == direct, || {
            "parse_edge_reply disagrees with parse_relations(extract_json)".into()
        })?;
        if let Ok(rels) = edge {
            check_relations(&rels, expected)?;
        }
    }
    for query in fuzz_queries() {
        if let Ok(reply) = parse_reply(&query, &text) {
            check_reply(&query, &reply)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bodies_accept_valid_inputs() {
        assert_eq!(
            llm_reply(br#"```json {"relationships": ["on"]} ```"#),
            Ok(())
        );
        assert_eq!(llm_reply(br#"{"distance": 2.5, "reason": "near"}"#), Ok(()));
        assert_eq!(frame_json(b"{}"), Ok(()));
        assert_eq!(grpc_frame(&[8, 1]), Ok(()));
    }
}
