//! Fuzz target `depth`: each depth encoding (png16_mm, u16_mm, f32_m), decoded and round-
//! tripped through the `sgnav-codec` encoders.
//!
//! The body is `sgnav_core::perception::fuzzing::depth_payload`, plain library code, so that
//! `tests/fuzz_corpus.rs` replays this target's corpus (`fuzz/corpus/depth/`) on stable Rust; a
//! broken property comes back as an `Err`, which this target turns into the panic libFuzzer
//! reports as a crash.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(broken) = sgnav_core::perception::fuzzing::depth_payload(data) {
        panic!("property broken: {broken}");
    }
});
