//! Files some tests read from `../shared/` beside the repository (the authors' population,
//! simglucose's parameters, peer CGM traces), which are not ours to commit. A test asks for
//! one here: when it is absent the test says `SKIPPED` with the reason and passes, unless
//! `TRIAL_REQUIRE_SHARED=1` is set (as `.ci/run` does, since CI always has `../shared`), in
//! which case the skip is a failure. See tests/README.md.

use std::path::PathBuf;

/// The environment variable that turns a skip into a failure.
pub(crate) const REQUIRE: &str = "TRIAL_REQUIRE_SHARED";

/// `../shared/<relative>` if it exists; otherwise `None` after saying that `test` is
/// skipped (or a panic when skips are refused).
#[allow(clippy::print_stderr)] // a test's skip, said where `cargo test` shows it
pub fn shared_input(relative: &str, test: &str) -> Option<PathBuf> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared")
        .join(relative);
    if path.exists() {
        return Some(path);
    }
    let reason = format!("{test}: {} is absent", path.display());
    if std::env::var(REQUIRE).is_ok_and(|v| v == "1") {
        panic!("{reason}, and {REQUIRE}=1 refuses skips");
    }
    eprintln!("SKIPPED {reason}");
    None
}
