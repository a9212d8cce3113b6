//! The tables of a long-format dataset, read and checked row by row: observations
//! `id, time, variable, value`, the optional wide statics table and the outcomes
//! `id, label_1, ..., label_K` (CSV, optionally gzipped, or parquet read through
//! [`super::parquet_text`]; see docs/own_data.md).
//!
//! Every problem is an error naming the file, line and column, or under `lenient` a skipped
//! row listed in [`LineIssues`]; [`super::long_format`] turns the rows into prepared data.
//! A quote left open is a problem of its own line, not a field that swallows the rest of
//! the file.

use super::dataset_card::{CardVariable, LoadedCard};
use super::parquet_text::{is_parquet, parquet_as_csv};
use super::record::{LineIssue, LineIssues};
use crate::util::excerpt::{excerpt, quoted};
use anyhow::{bail, Context, Result};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::Read;
use std::path::Path;

/// Cells read as a missing label or static value.
const MISSING_CELLS: [&str; 5] = ["", "NA", "NaN", "nan", "null"];

/// Which variables become channels.
#[derive(Debug, Clone)]
pub enum VariableSpec {
    /// The card's list, in order; any other variable is bad input.
    Listed(Vec<CardVariable>),
    /// Every variable observed in the training split of every fold, sorted by name.
    Derived,
    /// Exactly these channels (a trained model's inputs); rows of other variables are dropped.
    Fixed(Vec<CardVariable>),
}

/// One accepted observation row before tensorisation.
#[derive(Debug, Clone, Copy)]
pub(super) struct Row {
    pub(super) id: u32,
    /// Floored minute since the start of the record.
    pub(super) minute: u16,
    /// Index into the reader's variable table.
    pub(super) var: u32,
    pub(super) value: f32,
    /// The parsed time in minutes (bits), to tell duplicates from same-minute repeats.
    pub(super) time_bits: u64,
    pub(super) line: u32,
}

/// The variables met while reading: name -> index, with their card entries.
pub(super) struct VariableTable {
    pub(super) spec: VariableSpec,
    pub(super) index: HashMap<String, u32>,
    pub(super) vars: Vec<CardVariable>,
}

impl VariableTable {
    fn new(spec: VariableSpec) -> Self {
        let vars = match &spec {
            VariableSpec::Listed(v) | VariableSpec::Fixed(v) => v.clone(),
            VariableSpec::Derived => Vec::new(),
        };
        let index = vars.iter().enumerate().map(|(i, v)| (v.name.clone(), i as u32)).collect();
        Self { spec, index, vars }
    }

    /// `Ok(Some(i))`: a channel; `Ok(None)`: dropped (not a model input); `Err`: not in the card.
    fn lookup(&mut self, name: &str, from_statics_table: bool) -> std::result::Result<Option<u32>, String> {
        if let Some(&i) = self.index.get(name) {
            return Ok(Some(i));
        }
        match self.spec {
            VariableSpec::Listed(_) => Err(format!(
                "variable {} is not in the card's variables (add it there, or skip such rows with --lenient)",
                quoted(name)
            )),
            VariableSpec::Fixed(_) => Ok(None),
            VariableSpec::Derived => {
                let i = self.vars.len() as u32;
                self.vars.push(CardVariable { name: name.to_string(), range: None, is_static: from_statics_table });
                self.index.insert(name.to_string(), i);
                Ok(Some(i))
            }
        }
    }
}

/// A table's text and the sha256 of what is on disk.
struct TableText {
    bytes: Vec<u8>,
    sha: String,
    /// Read from parquet: problems are placed by data row, not by line.
    parquet: bool,
}

/// A table's CSV text (decompressed when gzipped, converted when parquet). `time_column`
/// is the column a parquet table must not store as a timestamp.
fn read_table(path: &Path, what: &str, time_column: Option<&str>) -> Result<TableText> {
    let raw = std::fs::read(path).with_context(|| format!("cannot read the {what} file {}", path.display()))?;
    let sha = hex(Sha256::digest(&raw));
    if is_parquet(path) {
        let bytes = parquet_as_csv(path, time_column).with_context(|| format!("cannot read the {what} table"))?;
        return Ok(TableText { bytes, sha, parquet: true });
    }
    if raw.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::with_capacity(raw.len() * 6);
        flate2::read::MultiGzDecoder::new(&raw[..])
            .read_to_end(&mut out)
            .with_context(|| format!("{}: corrupt gzip data", path.display()))?;
        Ok(TableText { bytes: out, sha, parquet: false })
    } else {
        Ok(TableText { bytes: raw, sha, parquet: false })
    }
}

pub(super) fn hex(d: impl AsRef<[u8]>) -> String {
    d.as_ref().iter().map(|b| format!("{b:02x}")).collect()
}

fn csv_reader(bytes: &[u8]) -> csv::Reader<&[u8]> {
    csv::ReaderBuilder::new().has_headers(true).trim(csv::Trim::All).flexible(true).from_reader(bytes)
}

/// Whether `line` leaves a quoted field open, as the CSV reader reads it: a `"` that starts
/// a field opens it, `""` inside is a quote, and a lone `"` closes it (a quote inside an
/// unquoted field is text). The reader would take the following lines into that field.
fn leaves_quote_open(line: &[u8]) -> bool {
    let (mut quoted, mut field_start) = (false, true);
    let mut bytes = line.iter().peekable();
    while let Some(&b) = bytes.next() {
        if quoted {
            if b == b'"' && bytes.next_if_eq(&&b'"').is_none() {
                quoted = false;
            }
        } else if b == b'"' && field_start {
            quoted = true;
        }
        field_start = !quoted && b == b',';
    }
    quoted
}

/// The table's bytes with every line that leaves a quote open emptied (its line break
/// kept, so line numbers stay), each one reported: under `lenient` one skipped line, not
/// the rest of the file; strict, an error naming the line. An open quote in the header is
/// always an error. Borrowed unchanged when every quote closes on its line.
fn close_quotes<'a>(bytes: &'a [u8], problems: &mut Problems) -> Result<std::borrow::Cow<'a, [u8]>> {
    const REASON: &str = "unterminated quote (a quoted field must close on its own line)";
    let mut out: Option<Vec<u8>> = None;
    let mut start = 0;
    for (i, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let end = start + line.len();
        if leaves_quote_open(line) {
            let content = String::from_utf8_lossy(line).trim_end_matches('\r').to_string();
            if i == 0 {
                bail!("{} line 1: {REASON} in the header, got {}", problems.file, quoted(&content));
            }
            problems.report(i as u64 + 1, None, REASON.to_string(), content)?;
            let kept = out.get_or_insert_with(|| bytes[..start].to_vec());
            kept.extend_from_slice(&bytes[end..(end + 1).min(bytes.len())]);
        } else if let Some(kept) = out.as_mut() {
            kept.extend_from_slice(&bytes[start..(end + 1).min(bytes.len())]);
        }
        start = end + 1;
    }
    Ok(out.map_or(std::borrow::Cow::Borrowed(bytes), std::borrow::Cow::Owned))
}

/// The header's column names (a UTF-8 BOM removed).
fn header(r: &mut csv::Reader<&[u8]>, file: &str) -> Result<Vec<String>> {
    let h = r.headers().with_context(|| format!("{file} line 1: cannot read the header"))?;
    let cols: Vec<String> = h.iter().map(|c| c.trim_start_matches('\u{feff}').to_string()).collect();
    if cols.iter().all(|c| c.is_empty()) {
        bail!("{file} line 1: empty header (the first line must name the columns)");
    }
    if let Some((name, first, second)) = repeated_column(&cols) {
        bail!(
            "{file} line 1: column {} appears twice, as columns {first} and {second} of the header: \
             rename or remove one copy (which one is meant cannot be guessed)",
            quoted(name)
        );
    }
    Ok(cols)
}

/// The first non-empty column name the header gives twice, with both positions (1-based).
fn repeated_column(cols: &[String]) -> Option<(&str, usize, usize)> {
    let mut seen: HashMap<&str, usize> = HashMap::new();
    for (k, c) in cols.iter().enumerate().filter(|(_, c)| !c.is_empty()) {
        if let Some(first) = seen.insert(c, k + 1) {
            return Some((c, first, k + 1));
        }
    }
    None
}

fn column(cols: &[String], want: &str, key: &str, file: &str, card: &Path) -> Result<usize> {
    cols.iter().position(|c| c == want).with_context(|| {
        format!(
            "{file} line 1: no column {want:?} ({key} in {}); the header has {cols:?}: rename the column or set {key}",
            card.display()
        )
    })
}

/// Collects skipped rows (lenient) or turns the first problem into an error (strict).
struct Problems {
    file: String,
    lenient: bool,
    /// Places problems by parquet data row (`line - 1`) instead of by line.
    by_row: bool,
    issues: LineIssues,
}

impl Problems {
    /// Problems of `file`, placed by data row when it is a parquet file (`by_row`).
    fn new(file: &str, lenient: bool, by_row: bool) -> Self {
        Self { file: file.to_string(), lenient, by_row, issues: LineIssues { file: file.to_string(), lines: Vec::new() } }
    }

    /// Problems of `table`: by row when it was read from parquet.
    fn of(file: &str, lenient: bool, table: &TableText) -> Self {
        Self::new(file, lenient, table.parquet)
    }

    /// Where text line `line` is: ("line", N), or ("row", N) of a parquet file (the text's
    /// line 1 is the header, so row = line - 1).
    fn position(&self, line: u64) -> (&'static str, u64) {
        if self.by_row {
            ("row", line.saturating_sub(1))
        } else {
            ("line", line)
        }
    }

    /// "line N" or "row N" (see [`Self::position`]).
    fn place(&self, line: u64) -> String {
        let (word, n) = self.position(line);
        format!("{word} {n}")
    }

    fn report(&mut self, line: u64, column: Option<&str>, reason: String, content: String) -> Result<()> {
        let at = match column {
            Some(c) => format!("{} {}, column {c:?}", self.file, self.place(line)),
            None => format!("{} {}", self.file, self.place(line)),
        };
        let (_, line) = self.position(line);
        if self.lenient {
            let reason = match column {
                Some(c) => format!("column {c:?}: {reason}"),
                None => reason,
            };
            self.issues.lines.push(LineIssue { line: line as usize, reason, content: excerpt(&content) });
            Ok(())
        } else {
            bail!("{at}: {reason}, got {}", quoted(&content))
        }
    }

    /// The skipped lines in line order (an unterminated quote is found before the rows).
    fn into_issues(mut self) -> LineIssues {
        self.issues.lines.sort_by_key(|l| l.line);
        self.issues
    }
}

fn row_text(rec: &csv::ByteRecord) -> String {
    rec.iter().map(|f| String::from_utf8_lossy(f).into_owned()).collect::<Vec<_>>().join(",")
}

fn parse_id(cell: &str) -> std::result::Result<u32, String> {
    cell.parse::<u32>().map_err(|_| format!("id {} is not a whole number from 0 to {}", quoted(cell), u32::MAX))
}

/// A finite value, read as f32 (as it always was). A number beyond f32's range (`1e308`,
/// `-1e400`) is out of range, as in record files, not "non-numeric"; `inf` and `NaN` are
/// no values at all.
fn parse_value(cell: &str) -> std::result::Result<f32, String> {
    match cell.parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) if v.is_infinite() && !names_infinity(cell) => {
            Err(format!("value {} is out of range (beyond +-3.4e38)", quoted(cell)))
        }
        _ => Err(format!("non-numeric value {}", quoted(cell))),
    }
}

/// `inf`, `-Infinity` and the like: Rust reads them as numbers, a table means no value.
fn names_infinity(cell: &str) -> bool {
    let word = cell.trim_start_matches(['+', '-']).to_ascii_lowercase();
    word == "inf" || word == "infinity"
}

/// What a well-formed observation row turned into.
enum Parsed {
    Row(Row),
    /// Dropped by the card's choice (the id still names a record).
    Dropped(u32, Drop),
}

/// Why a well-formed row was dropped.
enum Drop {
    /// Its time is outside the window and the card says `drop_outside_window: true`.
    OutsideWindow,
    /// Its variable is not in the card and the card says `drop_other_variables: true`.
    OtherVariable,
    /// Its variable (named) is not one of a trained model's inputs.
    NotAnInput(String),
}

/// Ids met and rows dropped by the card's choice, while reading.
#[derive(Default)]
pub(super) struct Counts {
    /// Every id with a well-formed row (observations or statics), even if all were dropped.
    pub(super) ids: HashSet<u32>,
    pub(super) outside_window: u64,
    pub(super) other_variables: u64,
    /// Rows per variable that is not one of a trained model's inputs (a fixed spec only).
    pub(super) not_inputs: std::collections::BTreeMap<String, u64>,
}

/// Everything read from the observation and statics tables.
pub(super) struct ReadRows {
    pub(super) rows: Vec<Row>,
    pub(super) table: VariableTable,
    /// Per variable index: values dropped as outside the range.
    pub(super) implausible: Vec<u64>,
    pub(super) issues: Vec<LineIssues>,
    pub(super) counts: Counts,
}

fn utf8(field: &[u8]) -> std::result::Result<&str, String> {
    std::str::from_utf8(field).map_err(|_| "not UTF-8 text".to_string())
}

/// Reads the observation table into rows (window, variables, ranges checked).
fn read_observations(
    card: &LoadedCard,
    path: &Path,
    table: &mut VariableTable,
    lenient: bool,
    implausible: &mut Vec<u64>,
    counts: &mut Counts,
) -> Result<(Vec<Row>, LineIssues)> {
    let file = path.display().to_string();
    let c = &card.card.columns;
    let text = read_table(path, "observations", Some(&c.time))?;
    let mut problems = Problems::of(&file, lenient, &text);
    let bytes = close_quotes(&text.bytes, &mut problems)?;
    let mut r = csv_reader(&bytes);
    let cols = header(&mut r, &file)?;
    let ci = column(&cols, &c.id, "columns.id", &file, &card.path)?;
    let ct = column(&cols, &c.time, "columns.time", &file, &card.path)?;
    let cv = column(&cols, &c.variable, "columns.variable", &file, &card.path)?;
    let cx = column(&cols, &c.value, "columns.value", &file, &card.path)?;
    let unit = card.time_unit();
    let window = card.window_minutes();
    let mut rows = Vec::with_capacity(bytes.len() / 20);
    let mut rec = csv::ByteRecord::new();
    loop {
        match r.read_byte_record(&mut rec) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => bail!("{file}: malformed CSV: {e}"),
        }
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        if rec.len() == 1 && rec[0].is_empty() {
            continue;
        }
        if rec.len() != cols.len() {
            let reason = format!("expected {} comma-separated fields, got {}", cols.len(), rec.len());
            problems.report(line, None, reason, row_text(&rec))?;
            continue;
        }
        let parsed = (|| -> std::result::Result<Parsed, (String, String)> {
            let at = |col: &String| {
                let col = col.clone();
                move |reason: String| (col, reason)
            };
            let id = utf8(&rec[ci]).and_then(parse_id).map_err(at(&c.id))?;
            let tcell = utf8(&rec[ct]).map_err(at(&c.time))?;
            let t = unit.minutes(tcell).map_err(at(&c.time))?;
            if t < -1e-9 || t > window + 1e-9 {
                if card.card.drop_outside_window {
                    return Ok(Parsed::Dropped(id, Drop::OutsideWindow));
                }
                return Err((
                    c.time.clone(),
                    format!(
                        "time {} is outside the observation window [0, {} h] (window_hours in {})",
                        quoted(tcell),
                        card.card.window_hours,
                        card.path.display()
                    ),
                ));
            }
            let name = utf8(&rec[cv]).map_err(at(&c.variable))?;
            if name.is_empty() {
                // Not a variable of its own (it would become a channel named "").
                return Err((c.variable.clone(), "empty variable name (every row must name its variable)".into()));
            }
            let var = match table.lookup(name, false) {
                Ok(Some(v)) => v,
                Ok(None) => return Ok(Parsed::Dropped(id, Drop::NotAnInput(name.to_string()))),
                Err(_) if card.card.drop_other_variables => return Ok(Parsed::Dropped(id, Drop::OtherVariable)),
                Err(e) => return Err((c.variable.clone(), e)),
            };
            let value = utf8(&rec[cx]).and_then(parse_value).map_err(at(&c.value))?;
            let minute = (t.max(0.0) + 1e-9).floor() as u16;
            if table.vars[var as usize].is_static && minute != 0 {
                return Err((c.time.clone(), format!("{} is a static variable, observed at time 0 only", quoted(name))));
            }
            Ok(Parsed::Row(Row { id, minute, var, value, time_bits: t.max(0.0).to_bits(), line: line as u32 }))
        })();
        match parsed {
            Ok(Parsed::Row(row)) => {
                counts.ids.insert(row.id);
                if implausible.len() < table.vars.len() {
                    implausible.resize(table.vars.len(), 0);
                }
                if in_range(&table.vars[row.var as usize], row.value) {
                    rows.push(row);
                } else {
                    implausible[row.var as usize] += 1;
                }
            }
            Ok(Parsed::Dropped(id, why)) => {
                counts.ids.insert(id);
                match why {
                    Drop::OutsideWindow => counts.outside_window += 1,
                    Drop::OtherVariable => counts.other_variables += 1,
                    Drop::NotAnInput(name) => *counts.not_inputs.entry(name).or_default() += 1,
                }
            }
            Err((col, reason)) => problems.report(line, Some(&col), reason, row_text(&rec))?,
        }
    }
    Ok((rows, problems.into_issues()))
}

fn in_range(v: &CardVariable, x: f32) -> bool {
    v.range.is_none_or(|[lo, hi]| x >= lo && x <= hi)
}

/// Reads the wide statics table into time-0 rows.
fn read_statics(
    card: &LoadedCard,
    path: &Path,
    table: &mut VariableTable,
    lenient: bool,
    implausible: &mut Vec<u64>,
    ids: &mut HashSet<u32>,
) -> Result<(Vec<Row>, LineIssues)> {
    let file = path.display().to_string();
    let text = read_table(path, "statics", None)?;
    let mut problems = Problems::of(&file, lenient, &text);
    let bytes = close_quotes(&text.bytes, &mut problems)?;
    let mut r = csv_reader(&bytes);
    let cols = header(&mut r, &file)?;
    let id_col = &card.card.columns.id;
    let ci = column(&cols, id_col, "columns.id", &file, &card.path)?;
    let mut vars: Vec<(usize, Option<u32>)> = Vec::new();
    for (k, name) in cols.iter().enumerate().filter(|&(k, _)| k != ci) {
        if name.is_empty() {
            bail!("{file} line 1: column {} has no name: name every column of the statics table (it is a variable's name)", k + 1);
        }
        let v = table.lookup(name, true).map_err(|e| anyhow::anyhow!("{file} line 1, column {}: {e}", quoted(name)))?;
        vars.push((k, v));
    }
    implausible.resize(table.vars.len().max(implausible.len()), 0);
    let mut seen: HashMap<u32, u64> = HashMap::new();
    let mut rows = Vec::new();
    let mut rec = csv::ByteRecord::new();
    while r.read_byte_record(&mut rec).with_context(|| format!("{file}: malformed CSV"))? {
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        if rec.len() != cols.len() {
            problems.report(line, None, format!("expected {} comma-separated fields, got {}", cols.len(), rec.len()), row_text(&rec))?;
            continue;
        }
        let id = match utf8(&rec[ci]).and_then(parse_id) {
            Ok(id) => id,
            Err(e) => {
                problems.report(line, Some(id_col), e, row_text(&rec))?;
                continue;
            }
        };
        if let Some(prev) = seen.insert(id, line) {
            bail!("{file} line {line}, column {id_col:?}: id {id} already has a row (line {prev}): one row per id");
        }
        ids.insert(id);
        let mut row_values = Vec::new();
        let mut bad = None;
        for &(k, var) in &vars {
            let cell = String::from_utf8_lossy(&rec[k]);
            if MISSING_CELLS.contains(&cell.as_ref()) {
                continue;
            }
            match (parse_value(&cell), var) {
                (Ok(x), Some(v)) => row_values.push((v, x)),
                (Ok(_), None) => {}
                (Err(e), _) => {
                    bad = Some((cols[k].clone(), e));
                    break;
                }
            }
        }
        if let Some((col, e)) = bad {
            problems.report(line, Some(&col), e, row_text(&rec))?;
            continue;
        }
        for (var, value) in row_values {
            if in_range(&table.vars[var as usize], value) {
                rows.push(Row { id, minute: 0, var, value, time_bits: 0, line: line as u32 });
            } else {
                implausible[var as usize] += 1;
            }
        }
    }
    Ok((rows, problems.into_issues()))
}

/// Reads observations (and statics) and checks for duplicate observations.
pub(super) fn read_rows(card: &LoadedCard, observations: &Path, statics: Option<&Path>, spec: VariableSpec, lenient: bool) -> Result<ReadRows> {
    let mut table = VariableTable::new(spec);
    let mut implausible = vec![0u64; table.vars.len()];
    let mut counts = Counts::default();
    let (mut rows, obs_issues) = read_observations(card, observations, &mut table, lenient, &mut implausible, &mut counts)?;
    let mut issues = vec![obs_issues];
    if let Some(s) = statics {
        let (srows, s_issues) = read_statics(card, s, &mut table, lenient, &mut implausible, &mut counts.ids)?;
        rows.extend(srows);
        issues.push(s_issues);
    }
    implausible.resize(table.vars.len(), 0);
    // Stable: rows of one record keep their file order (the order bins average in).
    rows.sort_by_key(|r| r.id);
    let dup_issues = drop_duplicates(&mut rows, observations, lenient)?;
    issues.push(dup_issues);
    issues.retain(|i| !i.is_empty());
    Ok(ReadRows { rows, table, implausible, issues, counts })
}

/// Same id, time, variable and value twice is an extraction error (e.g. a join that
/// repeated rows); same-time rows with different values are kept and averaged.
fn drop_duplicates(rows: &mut Vec<Row>, path: &Path, lenient: bool) -> Result<LineIssues> {
    let file = path.display().to_string();
    let mut problems = Problems::new(&file, lenient, is_parquet(path));
    let mut drop = vec![false; rows.len()];
    let mut start = 0;
    while start < rows.len() {
        let end = start + rows[start..].iter().take_while(|r| r.id == rows[start].id).count();
        let mut order: Vec<usize> = (start..end).collect();
        let key = |r: &Row| (r.var, r.time_bits, r.value.to_bits());
        order.sort_by_key(|&i| (key(&rows[i]), rows[i].line));
        for w in order.windows(2) {
            let (a, b) = (&rows[w[0]], &rows[w[1]]);
            if key(a) == key(b) {
                let content = format!("id {}, time {} min, value {}", b.id, f64::from_bits(b.time_bits), b.value);
                let first = problems.place(a.line as u64);
                problems.report(b.line as u64, None, format!("duplicate observation (the same as {first})"), content)?;
                drop[w[1]] = true;
            }
        }
        start = end;
    }
    let mut i = 0;
    rows.retain(|_| {
        i += 1;
        !drop[i - 1]
    });
    Ok(problems.issues)
}

/// Labels by id, read from the outcomes table.
pub(super) struct ReadOutcomes {
    /// id -> K labels, `None` where any of them is missing (one row per id).
    pub(super) labels: BTreeMap<u32, Option<Vec<f32>>>,
    /// A card with `online: true`: id -> its label rows in file order (several per id).
    pub(super) timed: BTreeMap<u32, Vec<TimedLabel>>,
    pub(super) rows: usize,
    pub(super) unknown_ids: Vec<u32>,
    pub(super) issues: LineIssues,
    /// Label rows dropped: a missing label, or (`drop_outside_window`) a time outside the window.
    pub(super) rows_dropped: usize,
}

/// One label row of per-time labels.
#[derive(Debug, Clone)]
pub(super) struct TimedLabel {
    /// Minutes since the start of the record, as the time column gives them.
    pub(super) minutes: f64,
    pub(super) labels: Vec<f32>,
    /// Where it was read ("line N" or "row N"), for messages.
    pub(super) place: String,
}

/// The K label cells of a row: `Ok(None)` when any is missing, `Err((column, reason))` for
/// a value other than 0, 1 or missing.
fn label_cells(rec: &csv::ByteRecord, label_cols: &[usize], cols: &[String]) -> std::result::Result<Option<Vec<f32>>, (String, String)> {
    let mut labels = Some(Vec::with_capacity(label_cols.len()));
    for &k in label_cols {
        let cell = String::from_utf8_lossy(&rec[k]);
        if MISSING_CELLS.contains(&cell.as_ref()) {
            labels = None;
            continue;
        }
        match cell.parse::<f64>() {
            Ok(v) if v == 0.0 || v == 1.0 => {
                if let Some(l) = labels.as_mut() {
                    l.push(v as f32)
                }
            }
            _ => return Err((cols[k].clone(), format!("label {} must be 0, 1 or empty (missing)", quoted(&cell)))),
        }
    }
    Ok(labels)
}

/// Reads the outcomes table: one row per id, or with `online: true` rows `id, time,
/// label...` (several per id, one per time; a repeated `(id, time)` is an error naming both
/// lines).
pub(super) fn read_outcomes(card: &LoadedCard, path: &Path, known: &HashSet<u32>, lenient: bool) -> Result<(ReadOutcomes, String)> {
    let file = path.display().to_string();
    let online = card.is_online();
    let time_col = &card.card.columns.time;
    let text = read_table(path, "outcomes", online.then_some(time_col.as_str()))?;
    let sha = text.sha.clone();
    let mut problems = Problems::of(&file, lenient, &text);
    let bytes = close_quotes(&text.bytes, &mut problems)?;
    let mut r = csv_reader(&bytes);
    let cols = header(&mut r, &file)?;
    let id_col = &card.card.columns.id;
    let ci = column(&cols, id_col, "columns.id", &file, &card.path)?;
    let ct = if online {
        let hint = "columns.time (a card with online: true reads each label row's time)";
        Some(column(&cols, time_col, hint, &file, &card.path)?)
    } else {
        None
    };
    let label_cols: Vec<usize> =
        card.card.labels.iter().map(|l| column(&cols, l, "labels", &file, &card.path)).collect::<Result<_>>()?;
    let mut out = ReadOutcomes {
        labels: BTreeMap::new(),
        timed: BTreeMap::new(),
        rows: 0,
        unknown_ids: Vec::new(),
        issues: LineIssues::default(),
        rows_dropped: 0,
    };
    let mut lines: HashMap<u32, u64> = HashMap::new();
    let mut timed_lines: HashMap<(u32, u64), u64> = HashMap::new();
    let (unit, window) = (card.time_unit(), card.window_minutes());
    let mut rec = csv::ByteRecord::new();
    while r.read_byte_record(&mut rec).with_context(|| format!("{file}: malformed CSV"))? {
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        if rec.len() != cols.len() {
            problems.report(line, None, format!("expected {} comma-separated fields, got {}", cols.len(), rec.len()), row_text(&rec))?;
            continue;
        }
        let id = match utf8(&rec[ci]).and_then(parse_id) {
            Ok(id) => id,
            Err(e) => {
                problems.report(line, Some(id_col), e, row_text(&rec))?;
                continue;
            }
        };
        if !known.contains(&id) {
            let reason = format!("unknown id {id}: no observation or statics row has it");
            problems.report(line, Some(id_col), reason, row_text(&rec))?;
            out.unknown_ids.push(id);
            continue;
        }
        let labels = match label_cells(&rec, &label_cols, &cols) {
            Ok(l) => l,
            Err((col, e)) => {
                problems.report(line, Some(&col), e, row_text(&rec))?;
                continue;
            }
        };
        let Some(ct) = ct else {
            if let Some(prev) = lines.insert(id, line) {
                bail!("{file} line {line}, column {id_col:?}: id {id} already has an outcome row (line {prev}); \
                       for several label times per id set `online: true` in the card and give a {time_col:?} column");
            }
            out.rows += 1;
            out.labels.insert(id, labels);
            continue;
        };
        let tcell = String::from_utf8_lossy(&rec[ct]).into_owned();
        let minutes = match unit.minutes(&tcell) {
            Ok(t) => t,
            Err(e) => {
                problems.report(line, Some(time_col), e, row_text(&rec))?;
                continue;
            }
        };
        out.rows += 1;
        if minutes < -1e-9 || minutes > window + 1e-9 {
            if card.card.drop_outside_window {
                out.rows_dropped += 1;
                continue;
            }
            let reason = format!(
                "label time {} is outside the observation window [0, {} h] (window_hours in {})",
                quoted(&tcell),
                card.card.window_hours,
                card.path.display()
            );
            problems.report(line, Some(time_col), reason, row_text(&rec))?;
            continue;
        }
        if let Some(prev) = timed_lines.insert((id, minutes.to_bits()), line) {
            let first = problems.place(prev);
            bail!(
                "{file} {}, column {time_col:?}: id {id} already has a label row at time {} ({first}): keep one row per id and time",
                problems.place(line),
                quoted(&tcell)
            );
        }
        let Some(labels) = labels else {
            out.rows_dropped += 1;
            continue;
        };
        out.timed.entry(id).or_default().push(TimedLabel { minutes, labels, place: problems.place(line) });
    }
    out.issues = problems.into_issues();
    Ok((out, sha))
}
