//! Replays every committed fuzz corpus (`fuzz/corpus/<target>/`) through its target's body on
//! stable Rust, so that `cargo test` keeps every input libFuzzer ever found interesting (and
//! every crash it found, once fixed) passing without nightly or libFuzzer.
// Test helpers, outside `#[test]` functions, fail loudly too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use sgnav_codec::property::PropertyResult;

/// Runs `body` on every file of `fuzz/corpus/<target>/`; an empty or missing corpus fails,
/// so that a renamed directory cannot turn the replay into a silent no-op.
fn replay(target: &str, body: fn(&[u8]) -> PropertyResult) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut entries: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|entry| entry.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    entries.sort();
    assert!(!entries.is_empty(), "{} holds no inputs", dir.display());
    for path in &entries {
        let data = std::fs::read(path).unwrap();
        if let Err(broken) = body(&data) {
            panic!("{target}: {} breaks a property: {broken}", path.display());
        }
    }
}

#[test]
fn frame_json_corpus() {
    replay("frame_json", sgnav::fuzzing::frame_json);
}

#[test]
fn grpc_frame_corpus() {
    replay("grpc_frame", sgnav::fuzzing::grpc_frame);
}

#[test]
fn depth_corpus() {
    replay("depth", sgnav_core::perception::fuzzing::depth_payload);
}

#[test]
fn rgb_corpus() {
    replay("rgb", sgnav_core::perception::fuzzing::rgb_payload);
}

#[test]
fn rle_corpus() {
    replay("rle", sgnav_core::perception::fuzzing::rle_mask);
}

#[test]
fn scene_corpus() {
    replay("scene", sgnav_sim::fuzzing::scene_input);
}

#[test]
fn llm_reply_corpus() {
    replay("llm_reply", sgnav::fuzzing::llm_reply);
}
