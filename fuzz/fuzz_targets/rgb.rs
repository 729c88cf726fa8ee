//! Fuzz target `rgb`: each colour encoding (jpeg, png, rgb8), decoded, and PNG round-tripped.
//!
//! The body is `sgnav_core::perception::fuzzing::rgb_payload`, plain library code, so that
//! `tests/fuzz_corpus.rs` replays this target's corpus (`fuzz/corpus/rgb/`) on stable Rust; a
//! broken property comes back as an `Err`, which this target turns into the panic libFuzzer
//! reports as a crash.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(broken) = sgnav_core::perception::fuzzing::rgb_payload(data) {
        panic!("property broken: {broken}");
    }
});
