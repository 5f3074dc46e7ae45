//! Part-file bytes: decode must return a result or an error, never panic.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = trial::run::parts::decode(std::path::Path::new("fuzz.part"), data);
});
