//! Parsing one PhysioNet 2012 record file (`Time,Parameter,Value` CSV).

use super::channels::{self, Param, NUM_CHANNELS};
use crate::util::excerpt::{excerpt, quoted};
use anyhow::{bail, Result};

/// The latest time a record may hold: 48:00, in minutes.
pub const MAX_MINUTE: u16 = 48 * 60;

/// One accepted measurement: minute since admission, channel index, value (natural units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub minute: u16,
    pub channel: u8,
    pub value: f32,
}

/// A parsed record: its id and every plausible, recorded value.
#[derive(Debug, Clone, PartialEq)]
pub struct ParsedRecord {
    pub record_id: u32,
    /// File name as given to the parser (used in messages).
    pub name: String,
    /// Accepted observations in file order (-1 descriptors and implausible values removed).
    pub obs: Vec<Observation>,
    /// Values dropped as implausible, per channel.
    pub implausible: [u32; NUM_CHANNELS],
    /// Values recorded as -1 ("not recorded") per channel (descriptors and Weight).
    pub missing: [u32; NUM_CHANNELS],
}

impl ParsedRecord {
    /// True when any of the 37 time series has an accepted value (Weight at 00:00 counts).
    pub fn has_series(&self) -> bool {
        self.obs.iter().any(|o| (o.channel as usize) < channels::NUM_SERIES)
    }
}

/// One line skipped in lenient mode.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LineIssue {
    pub line: usize,
    pub reason: String,
    pub content: String,
}

/// The lines of one file that were skipped (lenient mode only; strict mode errors out).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LineIssues {
    pub file: String,
    pub lines: Vec<LineIssue>,
}

impl LineIssues {
    pub fn count(&self) -> usize {
        self.lines.len()
    }
    pub fn is_empty(&self) -> bool {
        self.lines.is_empty()
    }
}

/// Parses `hh:mm` (00:00 to 48:00) into minutes.
pub fn parse_time(s: &str) -> std::result::Result<u16, String> {
    let Some((h, m)) = s.split_once(':') else {
        return Err(format!("bad time {} (expected hh:mm)", quoted(s)));
    };
    let digits = |t: &str| !t.is_empty() && t.len() <= 2 && t.bytes().all(|b| b.is_ascii_digit());
    if !digits(h) || m.len() != 2 || !digits(m) {
        return Err(format!("bad time {} (expected hh:mm)", quoted(s)));
    }
    let (h, m): (u16, u16) = (h.parse().unwrap(), m.parse().unwrap());
    if m >= 60 {
        return Err(format!("bad time {} (minutes must be below 60)", quoted(s)));
    }
    let t = h * 60 + m;
    if t > MAX_MINUTE {
        return Err(format!("bad time {} (records span 00:00 to 48:00)", quoted(s)));
    }
    Ok(t)
}

/// A finite value that fits in f32; a number beyond f32's range (e.g. `1e308`) is reported
/// as out of range, not as non-numeric.
pub fn parse_value(v: &str) -> std::result::Result<f32, String> {
    match v.parse::<f64>() {
        Ok(x) if x.is_finite() && x.abs() <= f32::MAX as f64 => Ok(x as f32),
        Ok(x) if x.is_finite() => Err(format!("value {} is out of range (beyond +-3.4e38)", quoted(v))),
        _ => Err(format!("non-numeric value {}", quoted(v))),
    }
}

/// One record file read from bytes: a record, or (lenient mode only) a file skipped whole.
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)] // one short-lived value per file read
pub enum RecordFile {
    Record(ParsedRecord, LineIssues),
    Skipped(SkippedFile),
}

/// A file that lenient mode skipped whole, and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SkippedFile {
    pub file: String,
    pub reason: String,
}

/// Parses one record file's bytes. Beyond [`parse_record_text`]: bytes that are not UTF-8
/// (the error gives the byte offset and line), an empty file (no header), and a file that
/// is no record (no RecordID line and no numeric file name, e.g. a stray `notes.txt`) are
/// errors naming the file; with `lenient` such a file is skipped and returned as
/// [`RecordFile::Skipped`]. A RecordID that contradicts the file name stays an error.
pub fn parse_record_bytes(name: &str, bytes: &[u8], lenient: bool) -> Result<RecordFile> {
    let skip = |reason: String| -> Result<RecordFile> {
        if lenient {
            Ok(RecordFile::Skipped(SkippedFile { file: name.to_string(), reason }))
        } else {
            bail!("{name}: {reason}; fix or remove the file, or pass --lenient to skip it")
        }
    };
    let text = match std::str::from_utf8(bytes) {
        Ok(t) => t,
        Err(e) => {
            let at = e.valid_up_to();
            let line = bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1;
            return skip(format!("not UTF-8 text: byte 0x{:02x} at byte offset {at} (line {line}) is invalid", bytes[at]));
        }
    };
    if text.strip_prefix('\u{feff}').unwrap_or(text).trim().is_empty() {
        return skip("empty file: no header line \"Time,Parameter,Value\" and no data".into());
    }
    if lenient && id_from_name(name).is_none() && !text.lines().any(|l| l.split(',').nth(1).map(str::trim) == Some("RecordID")) {
        return skip("not a record: no RecordID line and no numeric file name".into());
    }
    let (rec, issues) = parse_record_text(name, text, lenient)?;
    Ok(RecordFile::Record(rec, issues))
}

/// The numeric id in a file name like `set-a/132539.txt`, if it has one.
fn id_from_name(name: &str) -> Option<u32> {
    let base = name.rsplit(['/', '\\']).next().unwrap_or(name);
    let stem = base.strip_suffix(".txt").unwrap_or(base);
    stem.parse().ok()
}

/// A RecordID value as an id: a whole number from 0 to `u32::MAX`, written as an integer,
/// maybe with a zero fraction (`132539.0`). Read from the text, not through a float, so
/// that nothing else (`4294967296`, `4294967296.4`) is rounded or clamped onto an id.
fn parse_record_id(v: &str) -> Option<u32> {
    let whole = match v.split_once('.') {
        Some((whole, fraction)) if fraction.bytes().all(|b| b == b'0') => whole,
        Some(_) => return None,
        None => v,
    };
    whole.parse().ok()
}

/// Parses one record file's text. `name` is used in error messages and to check RecordID.
///
/// A malformed line (wrong field count, bad time, non-numeric value, unknown parameter) is
/// an error naming the file, the line and its content; with `lenient` it is skipped and
/// listed in the returned [`LineIssues`] instead. A RecordID that disagrees with a numeric
/// file name is always an error.
pub fn parse_record_text(name: &str, text: &str, lenient: bool) -> Result<(ParsedRecord, LineIssues)> {
    let mut rec = ParsedRecord {
        record_id: 0,
        name: name.to_string(),
        obs: Vec::with_capacity(text.len() / 14),
        implausible: [0; NUM_CHANNELS],
        missing: [0; NUM_CHANNELS],
    };
    let mut issues = LineIssues { file: name.to_string(), lines: Vec::new() };
    let mut record_id: Option<u32> = None;
    let mut seen_header = false;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);

    for (i, raw) in text.lines().enumerate() {
        let lineno = i + 1;
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        let problem = |reason: String, issues: &mut LineIssues| -> Result<()> {
            if lenient {
                issues.lines.push(LineIssue { line: lineno, reason, content: excerpt(line) });
                Ok(())
            } else {
                bail!("{name} line {lineno}: {reason}, got {}", quoted(line))
            }
        };
        if !seen_header {
            seen_header = true;
            let is_header = {
                let mut f = line.split(',').map(str::trim);
                f.next() == Some("Time") && f.next() == Some("Parameter") && f.next() == Some("Value") && f.next().is_none()
            };
            if is_header {
                continue;
            }
            problem("missing header line \"Time,Parameter,Value\"".into(), &mut issues)?;
            // Lenient: fall through and treat the line as data.
        }
        let mut fields = line.split(',');
        let (Some(t), Some(p), Some(v), None) = (fields.next(), fields.next(), fields.next(), fields.next()) else {
            problem("expected 3 comma-separated fields (Time,Parameter,Value)".into(), &mut issues)?;
            continue;
        };
        let (t, p, v) = (t.trim(), p.trim(), v.trim());
        let minute = match parse_time(t) {
            Ok(m) => m,
            Err(e) => {
                problem(e, &mut issues)?;
                continue;
            }
        };
        let Some(param) = channels::lookup(p) else {
            problem(
                format!(
                    "unknown parameter {} (the {} known names are listed in src/data/channels.rs)",
                    quoted(p),
                    channels::NUM_PARAMETERS
                ),
                &mut issues,
            )?;
            continue;
        };
        let value: f32 = match parse_value(v) {
            Ok(x) => x,
            Err(reason) => {
                problem(reason, &mut issues)?;
                continue;
            }
        };
        match param {
            Param::RecordId => {
                let Some(id) = parse_record_id(v) else {
                    problem(format!("RecordID {} is not a whole number from 0 to {}", quoted(v), u32::MAX), &mut issues)?;
                    continue;
                };
                if let Some(prev) = record_id {
                    if prev != id {
                        bail!("{name} line {lineno}: a second RecordID {id} differs from {prev}");
                    }
                }
                record_id = Some(id);
            }
            Param::Channel(c) => {
                if value == -1.0 && channels::minus_one_is_missing(c) {
                    rec.missing[c] += 1;
                } else if !channels::plausible(c, value) {
                    rec.implausible[c] += 1;
                } else {
                    rec.obs.push(Observation { minute, channel: c as u8, value });
                }
            }
        }
    }
    let from_name = id_from_name(name);
    rec.record_id = match (record_id, from_name) {
        (Some(id), Some(f)) if id != f => bail!("{name}: RecordID {id} does not match the file name (id {f})"),
        (Some(id), _) => id,
        (None, Some(f)) => f,
        (None, None) => bail!("{name}: no RecordID line and no numeric file name to take the id from"),
    };
    Ok((rec, issues))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times() {
        assert_eq!(parse_time("00:00"), Ok(0));
        assert_eq!(parse_time("00:07"), Ok(7));
        assert_eq!(parse_time("47:59"), Ok(47 * 60 + 59));
        assert_eq!(parse_time("48:00"), Ok(2880));
        for bad in ["48:01", "12:7x", "99", "12:60", "1:2", ":00", "-1:00", "12:00:00", "123:00"] {
            assert!(parse_time(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn id_from_file_name() {
        assert_eq!(id_from_name("set-a/132539.txt"), Some(132539));
        assert_eq!(id_from_name("132540.txt"), Some(132540));
        assert_eq!(id_from_name("patient.txt"), None);
    }
}
