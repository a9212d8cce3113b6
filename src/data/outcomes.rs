//! Reading `Outcomes-*.txt`: `RecordID,SAPS-I,SOFA,Length_of_stay,Survival,In-hospital_death`.

use crate::util::excerpt::quoted;
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// One patient's outcome row. -1 means unknown (Length_of_stay is -1 for 60 set-a rows).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Outcome {
    pub record_id: u32,
    pub saps1: f32,
    pub sofa: f32,
    pub length_of_stay: f32,
    pub survival: f32,
    pub in_hospital_death: bool,
}

/// Reads an outcomes file. Columns are found by name in the header, so their order may
/// differ; a malformed row is an error naming file, line and content (skipped and counted
/// with `lenient`). Returns the outcomes by record id and the number of skipped lines.
pub fn read_outcomes(path: &Path, lenient: bool) -> Result<(BTreeMap<u32, Outcome>, usize)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading outcomes file {}", path.display()))?;
    parse_outcomes_text(&path.display().to_string(), &text, lenient)
}

/// Parses the text of an outcomes file; `name` is used in messages.
pub fn parse_outcomes_text(name: &str, text: &str, lenient: bool) -> Result<(BTreeMap<u32, Outcome>, usize)> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else { bail!("{name}: empty outcomes file") };
    let cols: Vec<&str> = header.trim().split(',').map(str::trim).collect();
    let col = |want: &str| -> Result<usize> {
        cols.iter().position(|c| *c == want).with_context(|| {
            format!("{name} line 1: header lacks column {want:?}, got {}", quoted(header.trim()))
        })
    };
    let (ci, cs, cf, cl, cv, cd) =
        (col("RecordID")?, col("SAPS-I")?, col("SOFA")?, col("Length_of_stay")?, col("Survival")?, col("In-hospital_death")?);
    let mut out = BTreeMap::new();
    let mut skipped = 0usize;
    for (i, raw) in lines {
        let line = raw.trim();
        let row = (|| -> std::result::Result<Outcome, String> {
            let f: Vec<&str> = line.split(',').map(str::trim).collect();
            if f.len() != cols.len() {
                return Err(format!("expected {} comma-separated fields, got {}", cols.len(), f.len()));
            }
            let num = |k: usize| -> std::result::Result<f32, String> {
                super::record::parse_value(f[k]).map_err(|e| format!("{e} in column {}", cols[k]))
            };
            let id: u32 = f[ci].parse().map_err(|_| format!("bad RecordID {}", quoted(f[ci])))?;
            let death = match f[cd] {
                "0" => false,
                "1" => true,
                other => return Err(format!("In-hospital_death must be 0 or 1, not {}", quoted(other))),
            };
            Ok(Outcome {
                record_id: id,
                saps1: num(cs)?,
                sofa: num(cf)?,
                length_of_stay: num(cl)?,
                survival: num(cv)?,
                in_hospital_death: death,
            })
        })();
        match row {
            Ok(o) => {
                if out.insert(o.record_id, o).is_some() {
                    bail!("{name} line {}: duplicate RecordID {}", i + 1, o.record_id);
                }
            }
            Err(reason) if lenient => {
                eprintln!("warning: {name} line {}: {reason}, got {}; skipped (--lenient)", i + 1, quoted(line));
                skipped += 1;
            }
            Err(reason) => bail!("{name} line {}: {reason}, got {}", i + 1, quoted(line)),
        }
    }
    Ok((out, skipped))
}
