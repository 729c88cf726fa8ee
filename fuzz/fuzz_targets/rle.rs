//! Fuzz target `rle`: COCO uncompressed RLE decoding, checked against the encoder and the
//! mask's own views.
//!
//! The body is `sgnav_core::perception::fuzzing::rle_mask`, plain library code, so that
//! `tests/fuzz_corpus.rs` replays this target's corpus (`fuzz/corpus/rle/`) on stable Rust; a
//! broken property comes back as an `Err`, which this target turns into the panic libFuzzer
//! reports as a crash.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(broken) = sgnav_core::perception::fuzzing::rle_mask(data) {
        panic!("property broken: {broken}");
    }
});
