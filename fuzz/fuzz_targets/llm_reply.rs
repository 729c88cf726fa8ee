//! Fuzz target `llm_reply`: LLM reply repair and validation (`llm::prompts::extract_json`,
//! `parse_reply`, `parse_edge_reply`, `parse_relations`) in the root `sgnav` package.
//!
//! The body is `sgnav::fuzzing::llm_reply`, plain library code, so that `tests/fuzz_corpus.rs`
//! replays this target's corpus (`fuzz/corpus/llm_reply/`) on stable Rust; a broken property
//! comes back as an `Err`, which this target turns into the panic libFuzzer reports as a crash.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(broken) = sgnav::fuzzing::llm_reply(data) {
        panic!("property broken: {broken}");
    }
});
