//! Scenario TOML: the loader reads a file, so each input is written to a per-process file
//! in /dev/shm (paths inside it that point at the committed cohorts and models resolve from
//! the repository root given in TRIAL_ROOT).
#![no_main]
use std::path::PathBuf;
use std::sync::OnceLock;

fn path() -> &'static PathBuf {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| {
        let root = std::env::var("TRIAL_ROOT").unwrap_or_else(|_| "..".into());
        let dir = PathBuf::from(root).join("scenarios");
        dir.join(format!(".fuzz-{}.toml", std::process::id()))
    })
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if std::fs::write(path(), data).is_ok() {
        let _ = trial::scenario::load(path());
    }
});
