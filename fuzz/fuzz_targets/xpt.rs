//! SAS transport bytes: parse must return a dataset or an error, never panic.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = trial::meals::xpt::parse(std::path::Path::new("fuzz.xpt"), data);
});
