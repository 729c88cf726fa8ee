//! Fuzz target `frame_json`: an HTTP frame body (JSON bytes) through the route's own parsing
//! (`api::json::parse` into the wire DTO, `api::dto::raw_frame`) and `decode_frame`, the root
//! `sgnav` package's path.
//!
//! The body is `sgnav::fuzzing::frame_json`, plain library code, so that `tests/fuzz_corpus.rs`
//! replays this target's corpus (`fuzz/corpus/frame_json/`) on stable Rust; a broken property
//! comes back as an `Err`, which this target turns into the panic libFuzzer reports as a crash.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(broken) = sgnav::fuzzing::frame_json(data) {
        panic!("property broken: {broken}");
    }
});
