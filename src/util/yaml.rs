//! Reading the project's YAML files (configs, dataset cards, search spaces) with
//! serde-saphyr, whose messages for two cases speak of its own options ("set
//! DuplicateKeyPolicy in Options", "rejected by the configured policy"): those are said
//! in the user's terms here (the key, the file, both lines), every other message is kept.

use serde::de::DeserializeOwned;
use serde_saphyr::Error;

/// Parses `text`, the contents of `file` (a `what`: "config", "dataset card", ...).
pub fn from_str<T: DeserializeOwned>(text: &str, what: &str, file: &str) -> anyhow::Result<T> {
    serde_saphyr::from_str(text).map_err(|e| anyhow::anyhow!("{}", message(&e, text, what, file)))
}

/// The message of a parse error of `text`.
fn message(e: &Error, text: &str, what: &str, file: &str) -> String {
    match original(e) {
        Error::DuplicateMappingKey { key: Some(key), location } => {
            let line = location.line() as usize;
            let lines = match first_line_of(text, key, line, location.column() as usize) {
                Some(first) if first != line => format!("lines {first} and {line}"),
                _ => format!("line {line}, and before it"),
            };
            format!("key `{key}` appears twice in {what} {file} ({lines}): keep one of them")
        }
        Error::NonFiniteFloat { value, location } => {
            let line = location.line() as usize;
            let key = text.lines().nth(line.saturating_sub(1)).and_then(key_of_line).map(|k| format!(", key `{k}`")).unwrap_or_default();
            format!("{what} {file} line {line}{key}: `{value}` is not a finite number: write a finite one")
        }
        _ => format!("{what} {file}: {e}"),
    }
}

/// The key a block-mapping line `  key: value` (or `- key: value`) sets.
fn key_of_line(line: &str) -> Option<&str> {
    let (key, _) = line.trim_start().trim_start_matches("- ").split_once(':')?;
    (!key.is_empty() && !key.contains(' ')).then_some(key)
}

/// The error under serde-saphyr's wrappers (the source snippet, an alias).
fn original(mut e: &Error) -> &Error {
    loop {
        match e {
            Error::WithSnippet { error, .. } | Error::AliasError { error, .. } => e = error,
            other => return other,
        }
    }
}

/// The line (1-based) of the first `key:` of the block mapping whose repeat of it is at
/// `line`, `column` (1-based): the nearest line above at the same column in that
/// mapping (no line above it starts further left in between).
fn first_line_of(text: &str, key: &str, line: usize, column: usize) -> Option<usize> {
    let lines: Vec<&str> = text.lines().collect();
    let col = column.checked_sub(1)?;
    for n in (0..line.saturating_sub(1).min(lines.len())).rev() {
        let l = lines[n];
        let rest = l.get(col..).unwrap_or("");
        let unquoted = [key.to_string(), format!("\"{key}\""), format!("'{key}'")];
        if unquoted.iter().any(|k| rest.strip_prefix(k.as_str()).is_some_and(|r| r.trim_start().starts_with(':'))) {
            return Some(n + 1);
        }
        let indent = l.len() - l.trim_start().len();
        let blank = l.trim().is_empty() || l.trim_start().starts_with('#');
        if !blank && indent < col {
            return None;
        }
    }
    None
}
