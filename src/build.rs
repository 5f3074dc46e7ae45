//! This build's identity (made by `build.rs`; docs/outputs.md, "Build identity"): what
//! journals, part files and run.json record, and what `trial merge` and `--resume` compare so
//! that results of two different builds are never put together unless asked
//! (`--allow-other-build`).

/// SHA-256 of the source tree, lock file, compiler version and profile: compared.
pub(crate) const SOURCE_SHA256: &str = env!("TRIAL_SOURCE_SHA256");

/// The git commit built (`-modified` when the source differs from it; `unknown` outside a
/// checkout): shown, never compared.
pub(crate) const GIT_COMMIT: &str = env!("TRIAL_GIT_COMMIT");

/// The identity as people read it: version, commit and the source hash's first 16 digits.
pub fn describe() -> String {
    format!(
        "{} (commit {GIT_COMMIT}, source {})",
        env!("CARGO_PKG_VERSION"),
        &SOURCE_SHA256[..16]
    )
}

/// Which builds' results a command may keep.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Builds {
    /// Only this build's (the default).
    #[default]
    ThisOnly,
    /// Any build's (`--allow-other-build`; run.json then lists the others).
    Any,
}

impl Builds {
    pub fn from_flag(allow_other_build: bool) -> Builds {
        if allow_other_build {
            Builds::Any
        } else {
            Builds::ThisOnly
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_identity_names_a_full_source_hash() {
        assert_eq!(super::SOURCE_SHA256.len(), 64);
        assert!(super::SOURCE_SHA256.chars().all(|c| c.is_ascii_hexdigit()));
        assert!(super::describe().contains(&super::SOURCE_SHA256[..16]));
    }
}
