//! Reading a long-format dataset described by a [`dataset_card`](super::dataset_card):
//! observations `id, time, variable, value` (CSV, optionally gzipped), outcomes
//! `id, label_1, ..., label_K` and an optional wide statics table, into the same
//! [`PreparedData`] the PhysioNet reader makes (same tensoriser, folds, z-scores, cache).
//!
//! Bad input (a missing column, a non-numeric id, time or value, a time outside the window,
//! a variable not in the card, a static variable after time 0, a duplicate observation, an
//! unknown id in outcomes) is an error naming the file, line and column; with `lenient` the
//! row is skipped and counted in the report instead. Values outside a variable's range are
//! dropped and counted, as for PhysioNet.

use super::assemble::{assemble, Parts};
use super::dataset_card::{CardVariable, LoadedCard};
use super::record::{LineIssue, LineIssues, Observation};
use super::tensorize::{check_resolution, sequence_from_observations};
use super::{cache, split, InputChecksums, PrepSettings, PreparedData, Sequence};
use anyhow::{bail, Context, Result};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::Read;
use std::path::{Path, PathBuf};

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
struct Row {
    id: u32,
    /// Floored minute since the start of the record.
    minute: u16,
    /// Index into the reader's variable table.
    var: u32,
    value: f32,
    /// The parsed time in minutes (bits), to tell duplicates from same-minute repeats.
    time_bits: u64,
    line: u32,
}

/// The variables met while reading: name -> index, with their card entries.
struct VariableTable {
    spec: VariableSpec,
    index: HashMap<String, u32>,
    vars: Vec<CardVariable>,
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
                "variable {name:?} is not in the card's variables (add it there, or skip such rows with --lenient)"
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

/// A file's bytes (decompressed when gzipped) and the sha256 of what is on disk.
fn read_table(path: &Path, what: &str) -> Result<(Vec<u8>, String)> {
    let raw = std::fs::read(path).with_context(|| format!("cannot read the {what} file {}", path.display()))?;
    let sha = hex(Sha256::digest(&raw));
    if raw.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::with_capacity(raw.len() * 6);
        flate2::read::MultiGzDecoder::new(&raw[..])
            .read_to_end(&mut out)
            .with_context(|| format!("{}: corrupt gzip data", path.display()))?;
        Ok((out, sha))
    } else {
        Ok((raw, sha))
    }
}

fn hex(d: impl AsRef<[u8]>) -> String {
    d.as_ref().iter().map(|b| format!("{b:02x}")).collect()
}

fn csv_reader(bytes: &[u8]) -> csv::Reader<&[u8]> {
    csv::ReaderBuilder::new().has_headers(true).trim(csv::Trim::All).flexible(true).from_reader(bytes)
}

/// The header's column names (a UTF-8 BOM removed).
fn header(r: &mut csv::Reader<&[u8]>, file: &str) -> Result<Vec<String>> {
    let h = r.headers().with_context(|| format!("{file} line 1: cannot read the header"))?;
    let cols: Vec<String> = h.iter().map(|c| c.trim_start_matches('\u{feff}').to_string()).collect();
    if cols.iter().all(|c| c.is_empty()) {
        bail!("{file} line 1: empty header (the first line must name the columns)");
    }
    Ok(cols)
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
    issues: LineIssues,
}

impl Problems {
    fn new(file: &str, lenient: bool) -> Self {
        Self { file: file.to_string(), lenient, issues: LineIssues { file: file.to_string(), lines: Vec::new() } }
    }

    fn report(&mut self, line: u64, column: Option<&str>, reason: String, content: String) -> Result<()> {
        let at = match column {
            Some(c) => format!("{} line {line}, column {c:?}", self.file),
            None => format!("{} line {line}", self.file),
        };
        if self.lenient {
            let reason = match column {
                Some(c) => format!("column {c:?}: {reason}"),
                None => reason,
            };
            self.issues.lines.push(LineIssue { line: line as usize, reason, content });
            Ok(())
        } else {
            bail!("{at}: {reason}, got {content:?}")
        }
    }
}

fn row_text(rec: &csv::ByteRecord) -> String {
    rec.iter().map(|f| String::from_utf8_lossy(f).into_owned()).collect::<Vec<_>>().join(",")
}

fn parse_id(cell: &str) -> std::result::Result<u32, String> {
    cell.parse::<u32>().map_err(|_| format!("id {cell:?} is not a whole number from 0 to {}", u32::MAX))
}

fn parse_value(cell: &str) -> std::result::Result<f32, String> {
    cell.parse::<f32>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("non-numeric value {cell:?}"))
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
    /// Its variable is not one of a trained model's inputs.
    NotAnInput,
}

/// Ids met and rows dropped by the card's choice, while reading.
#[derive(Default)]
struct Counts {
    /// Every id with a well-formed row (observations or statics), even if all were dropped.
    ids: HashSet<u32>,
    outside_window: u64,
    other_variables: u64,
}

/// Everything read from the observation and statics tables.
struct ReadRows {
    rows: Vec<Row>,
    table: VariableTable,
    /// Per variable index: values dropped as outside the range.
    implausible: Vec<u64>,
    issues: Vec<LineIssues>,
    counts: Counts,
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
    let (bytes, _) = read_table(path, "observations")?;
    let c = &card.card.columns;
    let mut r = csv_reader(&bytes);
    let cols = header(&mut r, &file)?;
    let ci = column(&cols, &c.id, "columns.id", &file, &card.path)?;
    let ct = column(&cols, &c.time, "columns.time", &file, &card.path)?;
    let cv = column(&cols, &c.variable, "columns.variable", &file, &card.path)?;
    let cx = column(&cols, &c.value, "columns.value", &file, &card.path)?;
    let unit = card.card.time_unit;
    let window = card.window_minutes();
    let mut problems = Problems::new(&file, lenient);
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
                        "time {tcell:?} is outside the observation window [0, {} h] (window_hours in {})",
                        card.card.window_hours,
                        card.path.display()
                    ),
                ));
            }
            let name = utf8(&rec[cv]).map_err(at(&c.variable))?;
            let var = match table.lookup(name, false) {
                Ok(Some(v)) => v,
                Ok(None) => return Ok(Parsed::Dropped(id, Drop::NotAnInput)),
                Err(_) if card.card.drop_other_variables => return Ok(Parsed::Dropped(id, Drop::OtherVariable)),
                Err(e) => return Err((c.variable.clone(), e)),
            };
            let value = utf8(&rec[cx]).and_then(parse_value).map_err(at(&c.value))?;
            let minute = (t.max(0.0) + 1e-9).floor() as u16;
            if table.vars[var as usize].is_static && minute != 0 {
                return Err((c.time.clone(), format!("{name:?} is a static variable, observed at time 0 only")));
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
                    Drop::NotAnInput => {}
                }
            }
            Err((col, reason)) => problems.report(line, Some(&col), reason, row_text(&rec))?,
        }
    }
    Ok((rows, problems.issues))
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
    let (bytes, _) = read_table(path, "statics")?;
    let mut r = csv_reader(&bytes);
    let cols = header(&mut r, &file)?;
    let id_col = &card.card.columns.id;
    let ci = column(&cols, id_col, "columns.id", &file, &card.path)?;
    let mut vars: Vec<(usize, Option<u32>)> = Vec::new();
    for (k, name) in cols.iter().enumerate().filter(|&(k, _)| k != ci) {
        let v = table.lookup(name, true).map_err(|e| anyhow::anyhow!("{file} line 1, column {name:?}: {e}"))?;
        vars.push((k, v));
    }
    implausible.resize(table.vars.len().max(implausible.len()), 0);
    let mut problems = Problems::new(&file, lenient);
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
    Ok((rows, problems.issues))
}

/// Reads observations (and statics) and checks for duplicate observations.
fn read_rows(card: &LoadedCard, observations: &Path, statics: Option<&Path>, spec: VariableSpec, lenient: bool) -> Result<ReadRows> {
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
    let dup_issues = drop_duplicates(&mut rows, &observations.display().to_string(), lenient)?;
    issues.push(dup_issues);
    issues.retain(|i| !i.is_empty());
    Ok(ReadRows { rows, table, implausible, issues, counts })
}

/// Same id, time, variable and value twice is an extraction error (e.g. a join that
/// repeated rows); same-time rows with different values are kept and averaged.
fn drop_duplicates(rows: &mut Vec<Row>, file: &str, lenient: bool) -> Result<LineIssues> {
    let mut problems = Problems::new(file, lenient);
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
                problems.report(b.line as u64, None, format!("duplicate observation (the same as line {})", a.line), content)?;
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
struct ReadOutcomes {
    /// id -> K labels, `None` where any of them is missing.
    labels: BTreeMap<u32, Option<Vec<f32>>>,
    rows: usize,
    unknown_ids: Vec<u32>,
    issues: LineIssues,
}

fn read_outcomes(card: &LoadedCard, path: &Path, known: &HashSet<u32>, lenient: bool) -> Result<(ReadOutcomes, String)> {
    let file = path.display().to_string();
    let (bytes, sha) = read_table(path, "outcomes")?;
    let mut r = csv_reader(&bytes);
    let cols = header(&mut r, &file)?;
    let id_col = &card.card.columns.id;
    let ci = column(&cols, id_col, "columns.id", &file, &card.path)?;
    let label_cols: Vec<usize> =
        card.card.labels.iter().map(|l| column(&cols, l, "labels", &file, &card.path)).collect::<Result<_>>()?;
    let mut problems = Problems::new(&file, lenient);
    let mut out = ReadOutcomes { labels: BTreeMap::new(), rows: 0, unknown_ids: Vec::new(), issues: LineIssues::default() };
    let mut lines: HashMap<u32, u64> = HashMap::new();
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
        let mut labels = Some(Vec::with_capacity(label_cols.len()));
        let mut bad = None;
        for &k in &label_cols {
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
                _ => {
                    bad = Some((cols[k].clone(), format!("label {cell:?} must be 0, 1 or empty (missing)")));
                    break;
                }
            }
        }
        if let Some((col, e)) = bad {
            problems.report(line, Some(&col), e, row_text(&rec))?;
            continue;
        }
        if let Some(prev) = lines.insert(id, line) {
            bail!("{file} line {line}, column {id_col:?}: id {id} already has an outcome row (line {prev})");
        }
        out.rows += 1;
        out.labels.insert(id, labels);
    }
    out.issues = problems.issues;
    Ok((out, sha))
}

/// sha256 over the card's bytes and its observation and statics files: what decides the
/// prepared data besides the outcomes (stored in the cache as `records_sha256`).
pub fn card_checksums(card: &LoadedCard) -> Result<InputChecksums> {
    let mut files = vec![card.observations()];
    files.extend(card.statics());
    let outcomes = card.outcomes();
    let o = std::fs::read(&outcomes).with_context(|| format!("cannot read {}", outcomes.display()))?;
    Ok(InputChecksums { records_sha256: files_checksum(&card.bytes, &files)?, outcomes_sha256: hex(Sha256::digest(&o)) })
}

/// sha256 over a tag, the card's bytes and each file's length and bytes.
fn files_checksum(card_bytes: &[u8], files: &[PathBuf]) -> Result<String> {
    let mut h = Sha256::new();
    h.update(b"odegrud-dataset-card\0");
    h.update((card_bytes.len() as u64).to_le_bytes());
    h.update(card_bytes);
    for f in files {
        let bytes = std::fs::read(f).with_context(|| format!("cannot read {}", f.display()))?;
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(&bytes);
    }
    Ok(hex(h.finalize()))
}

/// The variables of a [`VariableSpec::Derived`] card: those observed in the training split
/// of every fold (the folds depend on the labels only, so they are known before the channels).
fn derive_channels(
    table: &VariableTable,
    by_record: &BTreeMap<u32, &[Row]>,
    labelled: &[u32],
    strata: &[bool],
    settings: &PrepSettings,
) -> Result<Vec<u32>> {
    let folds = split::stratified_folds(strata, settings.n_folds, settings.val_fraction_denominator, settings.seed)?;
    let mut keep: Vec<bool> = vec![true; table.vars.len()];
    for f in &folds {
        let mut seen = vec![false; table.vars.len()];
        for &i in &f.train {
            for r in by_record[&labelled[i]].iter() {
                seen[r.var as usize] = true;
            }
        }
        for (k, s) in keep.iter_mut().zip(seen) {
            *k &= s;
        }
    }
    let mut chosen: Vec<u32> = (0..table.vars.len() as u32).filter(|&v| keep[v as usize]).collect();
    let left_out: Vec<&str> = (0..table.vars.len()).filter(|&v| !keep[v]).map(|v| table.vars[v].name.as_str()).collect();
    if !left_out.is_empty() {
        eprintln!(
            "note: {} variable(s) are not observed in the training split of every fold and are left out: {}",
            left_out.len(),
            left_out.join(", ")
        );
    }
    chosen.sort_by(|&a, &b| table.vars[a as usize].name.cmp(&table.vars[b as usize].name));
    if chosen.len() > super::dataset_card::MAX_VARIABLES {
        bail!("{} variables occur in the data; at most {} are supported: list the ones to use under variables:", chosen.len(), super::dataset_card::MAX_VARIABLES);
    }
    Ok(chosen)
}

/// The rows of each known id (none for an id whose rows were all dropped), by id.
fn rows_by_record<'a>(rows: &'a [Row], ids: &HashSet<u32>) -> BTreeMap<u32, &'a [Row]> {
    let mut by_record: BTreeMap<u32, &[Row]> = ids.iter().map(|&id| (id, &[][..])).collect();
    for chunk in rows.chunk_by(|a, b| a.id == b.id) {
        by_record.insert(chunk[0].id, chunk);
    }
    by_record
}

/// One record's rows tensorised over `channels` (variable indices, in channel order); also
/// returns the observations it was made from. A record with none gets one empty step at t = 0.
fn tensorise(id: u32, rows: &[Row], channel_of: &[u16], d: usize, res: u32) -> (Sequence, Vec<Observation>) {
    let obs: Vec<Observation> = rows
        .iter()
        .filter(|r| channel_of[r.var as usize] <= u8::MAX as u16)
        .map(|r| Observation { minute: r.minute, channel: channel_of[r.var as usize] as u8, value: r.value })
        .collect();
    (sequence_from_observations(id, &obs, d, res), obs)
}

/// Variable index -> channel index (above 255: not a channel).
fn channel_map(channels: &[u32], n_vars: usize) -> Vec<u16> {
    let mut channel_of = vec![u8::MAX as u16 + 1; n_vars];
    for (c, &v) in channels.iter().enumerate() {
        channel_of[v as usize] = c as u16;
    }
    channel_of
}

/// The card's variables (or the spec given) as the reader's starting table.
fn spec_of(card: &LoadedCard) -> VariableSpec {
    match &card.card.variables {
        Some(v) => VariableSpec::Listed(v.clone()),
        None => VariableSpec::Derived,
    }
}

/// Reads a dataset card's files and prepares them (no cache).
pub fn prepare_card(card: &LoadedCard, settings: &PrepSettings) -> Result<PreparedData> {
    prepare_files(card, &card.observations(), card.statics().as_deref(), &card.outcomes(), spec_of(card), settings)
}

/// As [`prepare_card`] for other files in the card's format (e.g. a new cohort scored by
/// `evaluate --records`), with the channels given by `spec`.
pub fn prepare_files(
    card: &LoadedCard,
    observations: &Path,
    statics: Option<&Path>,
    outcomes: &Path,
    spec: VariableSpec,
    settings: &PrepSettings,
) -> Result<PreparedData> {
    check_resolution(settings.resolution_minutes)?;
    let read = read_rows(card, observations, statics, spec, settings.lenient)?;
    report_dropped(card, &read.counts);
    let (outs, outcomes_sha) = read_outcomes(card, outcomes, &read.counts.ids, settings.lenient)?;
    let by_record = rows_by_record(&read.rows, &read.counts.ids);
    let mut labelled: Vec<u32> = Vec::new();
    let mut labels: Vec<Vec<f32>> = Vec::new();
    let mut without_outcome: Vec<u32> = Vec::new();
    for &id in by_record.keys() {
        match outs.labels.get(&id) {
            Some(Some(l)) => {
                labelled.push(id);
                labels.push(l.clone());
            }
            _ => without_outcome.push(id),
        }
    }
    if labelled.is_empty() {
        bail!("no record in {} has all of the labels {:?} in {}", observations.display(), card.card.labels, outcomes.display());
    }
    let strata: Vec<bool> = labels.iter().map(|l| l[0] > 0.5).collect();
    let channels: Vec<u32> = match read.table.spec {
        VariableSpec::Derived => derive_channels(&read.table, &by_record, &labelled, &strata, settings)?,
        _ => (0..read.table.vars.len() as u32).collect(),
    };
    let channel_of = channel_map(&channels, read.table.vars.len());
    let var = |c: usize| &read.table.vars[channels[c] as usize];
    let static_channels: Vec<usize> = (0..channels.len()).filter(|&c| var(c).is_static).collect();
    let mut sequences = Vec::with_capacity(labelled.len());
    let mut static_rows = Vec::with_capacity(labelled.len());
    for id in &labelled {
        let (seq, obs) = tensorise(*id, by_record[id], &channel_of, channels.len(), settings.resolution_minutes);
        static_rows.push(static_means(&obs, &static_channels));
        sequences.push(seq);
    }
    for l in &outs.issues.lines {
        eprintln!("warning: {} line {}: {}, got {:?}; skipped (--lenient)", outs.issues.file, l.line, l.reason, l.content);
    }
    let mut files = vec![observations.to_path_buf()];
    files.extend(statics.map(Path::to_path_buf));
    let records_sha256 = files_checksum(&card.bytes, &files)?;
    let parts = Parts {
        channels: (0..channels.len()).map(|c| var(c).name.clone()).collect(),
        is_static: (0..channels.len()).map(|c| var(c).is_static).collect(),
        sequences,
        labels,
        label_names: card.card.labels.clone(),
        statics: static_rows,
        static_names: static_channels.iter().map(|&c| var(c).name.clone()).collect(),
        outcomes: Vec::new(),
        implausible: channels.iter().map(|&v| read.implausible[v as usize]).collect(),
        missing: vec![0; channels.len()],
        records_path: observations.display().to_string(),
        outcomes_path: outcomes.display().to_string(),
        record_files: by_record.len(),
        outcome_rows: outs.rows,
        without_outcome,
        without_record: outs.unknown_ids,
        length_of_stay_unknown: 0,
        issues: read.issues,
        outcome_lines_skipped: outs.issues.count(),
    };
    assemble(parts, settings, InputChecksums { records_sha256, outcomes_sha256: outcomes_sha })
}

/// Says on stderr how many rows the card's `drop_*` choices left out.
fn report_dropped(card: &LoadedCard, counts: &Counts) {
    if counts.outside_window > 0 {
        eprintln!(
            "note: {} observation row(s) outside the window [0, {} h] dropped (drop_outside_window in {})",
            counts.outside_window,
            card.card.window_hours,
            card.path.display()
        );
    }
    if counts.other_variables > 0 {
        eprintln!(
            "note: {} observation row(s) of variables not in the card dropped (drop_other_variables in {})",
            counts.other_variables,
            card.path.display()
        );
    }
}

/// Per static channel, the mean of its values in `obs` (NaN if none).
fn static_means(obs: &[Observation], static_channels: &[usize]) -> Vec<f32> {
    static_channels
        .iter()
        .map(|&c| {
            let (mut sum, mut n) = (0f64, 0u32);
            for o in obs.iter().filter(|o| o.channel as usize == c) {
                sum += o.value as f64;
                n += 1;
            }
            if n > 0 {
                (sum / n as f64) as f32
            } else {
                f32::NAN
            }
        })
        .collect()
}

/// Tensorised records of an observation file (no outcomes): for `predict`. Channels are
/// `channels` (a model's inputs, by name); rows of other variables are dropped.
pub fn read_unlabelled(card: &LoadedCard, observations: &Path, channels: &[String], resolution_minutes: u32, lenient: bool) -> Result<(Vec<Sequence>, usize)> {
    check_resolution(resolution_minutes)?;
    let read = read_rows(card, observations, None, fixed_spec(card, channels), lenient)?;
    report_dropped(card, &read.counts);
    let n_vars = read.table.vars.len();
    let channel_of = channel_map(&(0..n_vars as u32).collect::<Vec<_>>(), n_vars);
    let seqs = rows_by_record(&read.rows, &read.counts.ids)
        .into_iter()
        .map(|(id, rows)| tensorise(id, rows, &channel_of, n_vars, resolution_minutes).0)
        .collect();
    let skipped = read.issues.iter().map(|i| i.count()).sum();
    Ok((seqs, skipped))
}

/// A trained model's channels as a [`VariableSpec::Fixed`], with the card's ranges and
/// static flags where it lists the variable.
pub fn fixed_spec(card: &LoadedCard, channels: &[String]) -> VariableSpec {
    let listed: HashMap<&str, &CardVariable> =
        card.card.variables.iter().flatten().map(|v| (v.name.as_str(), v)).collect();
    VariableSpec::Fixed(
        channels
            .iter()
            .map(|n| listed.get(n.as_str()).map(|v| (*v).clone()).unwrap_or(CardVariable { name: n.clone(), range: None, is_static: false }))
            .collect(),
    )
}

/// Uses the HDF5 cache at `cache` if it was built from the same card, files and settings;
/// otherwise prepares and (re)writes it, saying why on stderr.
pub fn load_or_prepare_card(card: &LoadedCard, cache_path: &Path, settings: &PrepSettings) -> Result<PreparedData> {
    check_resolution(settings.resolution_minutes)?;
    if cache_path.exists() {
        let want = card_checksums(card)?;
        match cache::read_header(cache_path) {
            Ok((s, c)) if s == *settings && c == want => match cache::load(cache_path) {
                Ok(d) => return Ok(d),
                Err(e) => eprintln!("cache {} is unreadable ({e:#}); rebuilding", cache_path.display()),
            },
            Ok(_) => eprintln!("cache {} was built from other inputs/settings; rebuilding", cache_path.display()),
            Err(e) => eprintln!("cache {} is unreadable ({e:#}); rebuilding", cache_path.display()),
        }
    }
    let data = prepare_card(card, settings)?;
    cache::save(&data, cache_path).with_context(|| format!("writing cache {}", cache_path.display()))?;
    Ok(data)
}
