//! Which code made a run or a model file: the odegrud version and the git commit it
//! was built from (recorded by `build.rs`; "unknown" when built outside a git checkout,
//! with "-dirty" when the working tree had uncommitted changes).

use serde::{Deserialize, Serialize};

/// The odegrud version and git commit of this binary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub odegrud_version: String,
    pub git_commit: String,
}

impl Provenance {
    /// The provenance of the running binary.
    pub fn current() -> Self {
        Self { odegrud_version: env!("CARGO_PKG_VERSION").to_string(), git_commit: env!("ODEGRUD_GIT_COMMIT").to_string() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_binary_knows_its_version_and_commit() {
        let p = Provenance::current();
        assert_eq!(p.odegrud_version, env!("CARGO_PKG_VERSION"));
        let hex = p.git_commit.trim_end_matches("-dirty");
        assert!(p.git_commit == "unknown" || (hex.len() == 40 && hex.chars().all(|c| c.is_ascii_hexdigit())), "{}", p.git_commit);
    }
}
