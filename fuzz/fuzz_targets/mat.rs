//! MAT-file bytes (zlib included): read must return matrices or an error, never panic.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = trial::cohort::mat::read(data);
});
