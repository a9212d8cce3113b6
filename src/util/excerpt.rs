//! Input quoted in messages: at most [`MAX_QUOTED`] bytes of a field or line, with a note
//! of its full length, so that a 50 MB field gives a line of stderr (or of a report), not
//! 100 MB.

/// The most bytes of one input text that a message quotes.
pub const MAX_QUOTED: usize = 200;

/// The longest prefix of `text` of at most [`MAX_QUOTED`] bytes that ends at a character
/// boundary, or `None` when `text` is short enough to quote whole.
fn cut(text: &str) -> Option<&str> {
    if text.len() <= MAX_QUOTED {
        return None;
    }
    let end = (0..=MAX_QUOTED).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
    Some(&text[..end])
}

/// `text` as it is, or its first [`MAX_QUOTED`] bytes and "... (N bytes in all)".
pub fn excerpt(text: &str) -> String {
    match cut(text) {
        None => text.to_string(),
        Some(head) => format!("{head}... ({} bytes in all)", text.len()),
    }
}

/// `text` quoted as `{:?}` quotes it, cut to [`MAX_QUOTED`] bytes with a note of its full
/// length: `"abc"`, or `"abc..."... (52428800 bytes in all)`.
pub fn quoted(text: &str) -> String {
    match cut(text) {
        None => format!("{text:?}"),
        Some(head) => format!("{:?} (the first {} of {} bytes)", format!("{head}..."), head.len(), text.len()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_text_is_quoted_whole_and_long_text_is_cut_at_a_character_boundary() {
        assert_eq!(quoted("HR"), "\"HR\"");
        assert_eq!(excerpt("1,0,HR,80"), "1,0,HR,80");
        let long = format!("{}é{}", "x".repeat(MAX_QUOTED - 1), "y".repeat(1000));
        let q = quoted(&long);
        assert!(q.starts_with(&format!("\"{}...\"", "x".repeat(MAX_QUOTED - 1))), "{q}");
        assert!(q.ends_with(&format!("(the first {} of {} bytes)", MAX_QUOTED - 1, long.len())), "{q}");
        let e = excerpt(&long);
        assert!(e.len() < MAX_QUOTED + 40 && e.ends_with(&format!("... ({} bytes in all)", long.len())), "{e}");
    }
}
