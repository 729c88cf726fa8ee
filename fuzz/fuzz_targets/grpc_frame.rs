//! Fuzz target `grpc_frame`: arbitrary bytes prost-decoded as the gRPC `Frame` message, then
//! `api::grpc_convert::raw_frame` and the same `decode_frame` as HTTP.
//!
//! The body is `sgnav::fuzzing::grpc_frame`, plain library code, so that `tests/fuzz_corpus.rs`
//! replays this target's corpus (`fuzz/corpus/grpc_frame/`) on stable Rust; a broken property
//! comes back as an `Err`, which this target turns into the panic libFuzzer reports as a crash.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(broken) = sgnav::fuzzing::grpc_frame(data) {
        panic!("property broken: {broken}");
    }
});
