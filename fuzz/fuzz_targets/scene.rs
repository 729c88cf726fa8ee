//! Fuzz target `scene`: the simulator's scene file (`SceneFile::from_json_str`, which
//! validates) and ProcTHOR metadata (`procthor::parse_metadata`).
//!
//! The body is `sgnav_sim::fuzzing::scene_input`, plain library code, so that
//! `tests/fuzz_corpus.rs` replays this target's corpus (`fuzz/corpus/scene/`) on stable Rust; a
//! broken property comes back as an `Err`, which this target turns into the panic libFuzzer
//! reports as a crash.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(broken) = sgnav_sim::fuzzing::scene_input(data) {
        panic!("property broken: {broken}");
    }
});
