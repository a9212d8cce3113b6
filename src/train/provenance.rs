//! Which code made a run or a model file: the odegrud version, the git commit it was
//! built from (recorded by `build.rs`; "unknown" when built outside a git checkout, with
//! "-dirty" when the working tree had uncommitted changes), whether the tree was dirty,
//! and the exact command line that ran.

use serde::{Deserialize, Serialize};

/// The odegrud version, git commit and command line of this process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub odegrud_version: String,
    /// 40 hex digits, "-dirty" appended when the tree had uncommitted changes; or "unknown".
    pub git_commit: String,
    /// True when the binary was built from a tree with uncommitted changes to tracked files
    /// (false in records written before this field existed: read `git_commit`'s suffix too).
    #[serde(default)]
    pub git_dirty: bool,
    /// The command line, shell-quoted (empty in records written before it was recorded).
    #[serde(default)]
    pub command: String,
}

impl Provenance {
    /// The provenance of the running binary and its command line.
    pub fn current() -> Self {
        let git_commit = env!("ODEGRUD_GIT_COMMIT").to_string();
        Self {
            odegrud_version: env!("CARGO_PKG_VERSION").to_string(),
            git_dirty: git_commit.ends_with("-dirty"),
            git_commit,
            command: shell_join(std::env::args()),
        }
    }

    /// The commit without the "-dirty" suffix.
    pub fn clean_commit(&self) -> &str {
        self.git_commit.trim_end_matches("-dirty")
    }

    /// Dirty by either record (the flag or the suffix of older records).
    pub fn is_dirty(&self) -> bool {
        self.git_dirty || self.git_commit.ends_with("-dirty")
    }
}

/// Words joined into one shell command line: a word with characters outside a safe set
/// is single-quoted, so that the line can be pasted back into a shell.
pub fn shell_join(words: impl IntoIterator<Item = String>) -> String {
    let safe = |c: char| c.is_ascii_alphanumeric() || "-_./=:,@+%".contains(c);
    words
        .into_iter()
        .map(|w| if !w.is_empty() && w.chars().all(safe) { w } else { format!("'{}'", w.replace('\'', r"'\''")) })
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_binary_knows_its_version_commit_and_command() {
        let p = Provenance::current();
        assert_eq!(p.odegrud_version, env!("CARGO_PKG_VERSION"));
        let hex = p.clean_commit();
        assert!(p.git_commit == "unknown" || (hex.len() == 40 && hex.chars().all(|c| c.is_ascii_hexdigit())), "{}", p.git_commit);
        assert_eq!(p.git_dirty, p.git_commit.ends_with("-dirty"));
        let argv0 = std::env::args().next().unwrap();
        assert!(p.command.contains(argv0.rsplit('/').next().unwrap()), "{}", p.command);
    }

    #[test]
    fn commands_are_quoted_only_where_a_shell_needs_it() {
        let words = ["odegrud", "train", "--set", "training.epochs=60", "a b", "it's", ""].map(String::from);
        assert_eq!(shell_join(words), r"odegrud train --set training.epochs=60 'a b' 'it'\''s' ''");
    }

    #[test]
    fn older_records_without_the_new_fields_still_read() {
        let p: Provenance = serde_json::from_str(r#"{"odegrud_version": "0.1.0", "git_commit": "abc-dirty"}"#).unwrap();
        assert!(p.is_dirty() && !p.git_dirty && p.command.is_empty());
        assert_eq!(p.clean_commit(), "abc");
    }
}
