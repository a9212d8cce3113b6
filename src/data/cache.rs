//! The HDF5 cache of the prepared data, readable with h5py.
//!
//! Layout (N records, S steps in all, D = 41 channels; see docs/data.md):
//! - `offsets` (N+1,) int64: record i's steps are rows `offsets[i]..offsets[i+1]`.
//! - `times` (S,) f32 hours; `x` (S, D) f32; `m` (S, D) uint8 (1 observed, 0 not). GRU-D's
//!   delta and last values are not stored: they follow from these (`Sequence::carried`).
//! - `record_ids` (N,) uint32; `labels` (N, K) f32; `statics` (N, P) f32 (NaN = not recorded);
//!   `outcomes` (N, 5) f32 [SAPS-I, SOFA, Length_of_stay, Survival, In-hospital_death]
//!   (PhysioNet; (0, 5) for a dataset card). PhysioNet: K = 4, P = 4.
//! - `channels` (D,), `tasks` (K,), `static_names` (P,), `outcome_names` (5,): UTF-8 strings.
//! - `folds/<k>/train|val|test` int64 indices; `folds/<k>/mean|std` (D,) f32.
//! - per-time labels only (a card with `online: true`): `online/offsets` (N+1,) int64 (record
//!   i's label rows are `offsets[i]..offsets[i+1]`), `online/times` (R,) f32 hours,
//!   `online/labels` (R, K) f32.
//! - root attributes: `format`, `format_version`, the settings, `records_sha256`,
//!   `outcomes_sha256`, `report_json`, `content_sha256` (of the datasets themselves, see
//!   [`content_sha256`]; checked on every load, so a damaged cache is never used).

use super::online::{LabelRow, OnlineLabels};
use super::{FoldSplit, Normalizer, Outcome, PrepSettings, PreparedData, PrepareReport};
use anyhow::{bail, ensure, Context, Result};
use hdf5::types::VarLenUnicode;
use hdf5::{Group, H5Type, Location};
use std::path::Path;

/// Bumped whenever the layout or the preparation rules change (3: `m` as uint8, no
/// `delta` or `x_last`; an older cache is rebuilt on first use).
pub const FORMAT_VERSION: u32 = 3;
/// The `format` attribute of every odegrud cache.
pub const FORMAT_NAME: &str = "odegrud-physionet2012";

/// sha256 checksums of the inputs that produced the prepared data.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct InputChecksums {
    /// For a .tar.gz the file's sha256; for a folder a sha256 over sorted names and contents.
    pub records_sha256: String,
    pub outcomes_sha256: String,
}

const OUTCOME_NAMES: [&str; 5] = ["SAPS-I", "SOFA", "Length_of_stay", "Survival", "In-hospital_death"];

fn vstr(s: &str) -> Result<VarLenUnicode> {
    s.parse::<VarLenUnicode>().map_err(|e| anyhow::anyhow!("string {s:?} cannot be stored: {e}"))
}

fn write_ds<T: H5Type>(g: &Group, name: &str, data: &[T], shape: &[usize]) -> Result<()> {
    let ds = match shape {
        [a] => g.new_dataset::<T>().shape(*a).create(name)?,
        [a, b] => g.new_dataset::<T>().shape((*a, *b)).create(name)?,
        _ => bail!("unsupported rank"),
    };
    ensure!(data.len() == shape.iter().product::<usize>(), "{name}: {} values for shape {shape:?}", data.len());
    if !data.is_empty() {
        ds.write_raw(data)?;
    }
    Ok(())
}

fn write_strs(g: &Group, name: &str, items: &[&str]) -> Result<()> {
    let v: Vec<VarLenUnicode> = items.iter().map(|s| vstr(s)).collect::<Result<_>>()?;
    write_ds(g, name, &v, &[v.len()])
}

fn attr<T: H5Type>(l: &Location, name: &str, v: &T) -> Result<()> {
    l.new_attr::<T>().create(name)?.write_scalar(v)?;
    Ok(())
}

fn attr_str(l: &Location, name: &str, v: &str) -> Result<()> {
    attr(l, name, &vstr(v)?)
}

fn read_ds<T: H5Type>(g: &Group, name: &str, shape: &[usize]) -> Result<Vec<T>> {
    let ds = g.dataset(name).with_context(|| format!("dataset {name} missing"))?;
    let got = ds.shape();
    ensure!(got == shape, "dataset {name} has shape {got:?}, expected {shape:?}");
    if shape.iter().product::<usize>() == 0 {
        return Ok(Vec::new());
    }
    Ok(ds.read_raw::<T>()?)
}

fn read_len<T: H5Type>(g: &Group, name: &str) -> Result<Vec<T>> {
    let ds = g.dataset(name).with_context(|| format!("dataset {name} missing"))?;
    let n = ds.shape();
    ensure!(n.len() == 1, "dataset {name} should be 1-dimensional, has shape {n:?}");
    if n[0] == 0 {
        return Ok(Vec::new());
    }
    Ok(ds.read_raw::<T>()?)
}

fn read_strs(g: &Group, name: &str) -> Result<Vec<String>> {
    Ok(read_len::<VarLenUnicode>(g, name)?.iter().map(|s| s.as_str().to_string()).collect())
}

fn get_attr<T: H5Type>(l: &Location, name: &str) -> Result<T> {
    l.attr(name).with_context(|| format!("attribute {name} missing"))?.read_scalar::<T>().with_context(|| format!("attribute {name}"))
}

fn get_attr_str(l: &Location, name: &str) -> Result<String> {
    Ok(get_attr::<VarLenUnicode>(l, name)?.as_str().to_string())
}

/// sha256 over everything a cache stores besides its own header: per record the id, the
/// step count, the times and x values (f32 bits, native byte order) and the mask bytes, the
/// labels, statics and outcomes, the channel names, each fold's indices and statistics,
/// and the report as stored (`report_json`). Written as the `content_sha256` attribute and
/// recomputed on load.
pub fn content_sha256(d: &PreparedData, report_json: &str) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    // Whole slices at once (native byte order): hashing 4 bytes per call would cost more
    // than reading the cache.
    let floats = |h: &mut Sha256, v: &[f32]| h.update(bytemuck::cast_slice::<f32, u8>(v));
    let ints = |h: &mut Sha256, v: &[usize]| {
        h.update((v.len() as u64).to_le_bytes());
        h.update(bytemuck::cast_slice::<usize, u8>(v));
    };
    for name in &d.channels {
        h.update(name.as_bytes());
        h.update([0u8]);
    }
    for s in &d.sequences {
        h.update(s.record_id.to_le_bytes());
        h.update((s.len() as u64).to_le_bytes());
        floats(&mut h, &s.times);
        let (x, m) = s.dense();
        floats(&mut h, &x);
        h.update(&m);
    }
    for (l, st) in d.labels.iter().zip(&d.statics) {
        floats(&mut h, l);
        floats(&mut h, st);
    }
    for o in &d.outcomes {
        h.update(o.record_id.to_le_bytes());
        floats(&mut h, &[o.saps1, o.sofa, o.length_of_stay, o.survival, o.in_hospital_death as u8 as f32]);
    }
    for (f, n) in d.folds.iter().zip(&d.normalizers) {
        ints(&mut h, &f.train);
        ints(&mut h, &f.val);
        ints(&mut h, &f.test);
        floats(&mut h, &n.mean);
        floats(&mut h, &n.std);
    }
    if let Some(o) = &d.online {
        // Absent for every other dataset, so their checksums are those of earlier versions.
        h.update(b"online\0");
        for rows in &o.rows {
            h.update((rows.len() as u64).to_le_bytes());
            for r in rows {
                floats(&mut h, &[r.time]);
                floats(&mut h, &r.labels);
            }
        }
    }
    h.update(report_json.as_bytes());
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

fn idx_i64(v: &[usize]) -> Vec<i64> {
    v.iter().map(|&i| i as i64).collect()
}

fn write_file(d: &PreparedData, path: &Path) -> Result<()> {
    let f = hdf5::File::create(path)?;
    let dd = d.num_channels();
    let n = d.sequences.len();
    let mut offsets = Vec::with_capacity(n + 1);
    offsets.push(0i64);
    let s_total: usize = d.sequences.iter().map(|s| s.len()).sum();
    let (mut times, mut x, mut m) = (Vec::with_capacity(s_total), Vec::with_capacity(s_total * dd), Vec::with_capacity(s_total * dd));
    for s in &d.sequences {
        ensure!(s.num_channels() == dd, "record {}: {} channels, the data have {dd}", s.record_id, s.num_channels());
        let (sx, sm) = s.dense();
        times.extend_from_slice(&s.times);
        x.extend_from_slice(&sx);
        m.extend_from_slice(&sm);
        offsets.push(times.len() as i64);
    }
    write_ds(&f, "offsets", &offsets, &[n + 1])?;
    write_ds(&f, "times", &times, &[s_total])?;
    write_ds(&f, "x", &x, &[s_total, dd])?;
    write_ds(&f, "m", &m, &[s_total, dd])?;
    let ids: Vec<u32> = d.sequences.iter().map(|s| s.record_id).collect();
    write_ds(&f, "record_ids", &ids, &[n])?;
    write_ds(&f, "labels", &d.labels.concat(), &[n, d.label_names.len()])?;
    write_ds(&f, "statics", &d.statics.concat(), &[n, d.static_names.len()])?;
    let outs: Vec<f32> = d
        .outcomes
        .iter()
        .flat_map(|o| [o.saps1, o.sofa, o.length_of_stay, o.survival, o.in_hospital_death as u8 as f32])
        .collect();
    write_ds(&f, "outcomes", &outs, &[d.outcomes.len(), 5])?;
    let outcome_ids: Vec<u32> = d.outcomes.iter().map(|o| o.record_id).collect();
    write_ds(&f, "outcome_record_ids", &outcome_ids, &[d.outcomes.len()])?;
    let ch: Vec<&str> = d.channels.iter().map(String::as_str).collect();
    write_strs(&f, "channels", &ch)?;
    write_strs(&f, "tasks", &d.label_names.iter().map(String::as_str).collect::<Vec<_>>())?;
    write_strs(&f, "static_names", &d.static_names.iter().map(String::as_str).collect::<Vec<_>>())?;
    write_strs(&f, "outcome_names", &OUTCOME_NAMES)?;
    let folds = f.create_group("folds")?;
    for (k, (fold, norm)) in d.folds.iter().zip(&d.normalizers).enumerate() {
        let g = folds.create_group(&k.to_string())?;
        write_ds(&g, "train", &idx_i64(&fold.train), &[fold.train.len()])?;
        write_ds(&g, "val", &idx_i64(&fold.val), &[fold.val.len()])?;
        write_ds(&g, "test", &idx_i64(&fold.test), &[fold.test.len()])?;
        write_ds(&g, "mean", &norm.mean, &[dd])?;
        write_ds(&g, "std", &norm.std, &[dd])?;
    }
    if let Some(o) = &d.online {
        write_label_rows(&f.create_group("online")?, o)?;
    }
    attr_str(&f, "format", FORMAT_NAME)?;
    attr(&f, "format_version", &FORMAT_VERSION)?;
    let s = &d.settings;
    attr(&f, "resolution_minutes", &s.resolution_minutes)?;
    attr(&f, "seed", &s.seed)?;
    attr(&f, "n_folds", &(s.n_folds as u64))?;
    attr(&f, "val_fraction_denominator", &(s.val_fraction_denominator as u64))?;
    attr(&f, "lenient", &(s.lenient as u8))?;
    attr_str(&f, "records_sha256", &d.input_checksums.records_sha256)?;
    attr_str(&f, "outcomes_sha256", &d.input_checksums.outcomes_sha256)?;
    let report_json = serde_json::to_string(&d.report)?;
    attr_str(&f, "report_json", &report_json)?;
    attr_str(&f, "content_sha256", &content_sha256(d, &report_json))?;
    f.flush()?;
    Ok(())
}

/// The `online/` group: per-time labels as offsets, times and a (R, K) label matrix.
fn write_label_rows(g: &Group, o: &OnlineLabels) -> Result<()> {
    let k = o.task_names.len();
    let mut offsets = vec![0i64];
    let (mut times, mut labels) = (Vec::new(), Vec::new());
    for rows in &o.rows {
        for r in rows {
            times.push(r.time);
            labels.extend_from_slice(&r.labels);
        }
        offsets.push(times.len() as i64);
    }
    write_ds(g, "offsets", &offsets, &[o.rows.len() + 1])?;
    write_ds(g, "times", &times, &[times.len()])?;
    write_ds(g, "labels", &labels, &[times.len(), k])
}

/// The `online/` group of `n` records with tasks `task_names`, when the cache has one.
fn read_label_rows(f: &hdf5::File, n: usize, task_names: &[String]) -> Result<Option<OnlineLabels>> {
    let Ok(g) = f.group("online") else { return Ok(None) };
    let offsets: Vec<i64> = read_ds(&g, "offsets", &[n + 1])?;
    ensure!(offsets[0] == 0 && offsets.windows(2).all(|w| w[0] <= w[1]), "online/offsets are not increasing from 0");
    let r = *offsets.last().unwrap_or(&0) as usize;
    let k = task_names.len();
    let times: Vec<f32> = read_ds(&g, "times", &[r])?;
    let labels: Vec<f32> = read_ds(&g, "labels", &[r, k])?;
    let rows = offsets
        .windows(2)
        .map(|w| (w[0] as usize..w[1] as usize).map(|j| LabelRow { time: times[j], labels: labels[j * k..(j + 1) * k].to_vec() }).collect())
        .collect();
    Ok(Some(OnlineLabels::from_rows(task_names.to_vec(), rows)))
}

/// Writes the cache atomically: a temp file beside `path`, then a rename.
pub fn save(d: &PreparedData, path: &Path) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    ensure_replaceable(path)?;
    remove_stale_temps(path);
    crate::util::atomic::write_via_temp(path, |tmp| write_file(d, tmp))
}

/// The first bytes of every HDF5 file (at offset 0 when it has no user block, as ours).
const HDF5_SIGNATURE: &[u8] = b"\x89HDF\r\n\x1a\n";

/// Fails unless a file at `path` may be replaced by a cache: none is there, or it is an
/// odegrud cache (of any version, or with damaged datasets), or an HDF5 file too damaged to
/// open (a truncated cache). Anything else (a text file, someone else's HDF5 file, a run's
/// `summary.json`) is not odegrud's to destroy.
pub fn ensure_replaceable(path: &Path) -> Result<()> {
    if !path.exists() {
        return Ok(());
    }
    let what = if path.is_dir() {
        "a folder"
    } else if !starts_with_signature(path) {
        "not an HDF5 file"
    } else {
        match hdf5::File::open(path) {
            Err(_) => return Ok(()),
            Ok(f) if get_attr_str(&f, "format").is_ok_and(|fmt| fmt == FORMAT_NAME) => return Ok(()),
            Ok(_) => "an HDF5 file that is not an odegrud cache",
        }
    };
    bail!(
        "{} exists and is {what}: odegrud replaces only its own caches; give another cache path (prepare --out, \
         data.cache), or move that file away first",
        path.display()
    )
}

fn starts_with_signature(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 8];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head)).is_ok() && head == HDF5_SIGNATURE
}

/// Removes the temporary files (`.<name>.tmp-PID-N`) that killed writers of the cache at
/// `path` left beside it; a live writer's file is kept. Says on stderr what it removed.
pub fn remove_stale_temps(path: &Path) {
    for tmp in crate::util::atomic::stale_temps(path) {
        if std::fs::remove_file(&tmp).is_ok() {
            eprintln!("removed {}, left by an interrupted `prepare`", tmp.display());
        }
    }
}

fn open(path: &Path) -> Result<hdf5::File> {
    if !path.is_file() {
        bail!("cache {} does not exist", path.display());
    }
    let f = hdf5::File::open(path).map_err(|e| anyhow::anyhow!("{}: not a readable HDF5 file ({e})", path.display()))?;
    let fmt = get_attr_str(&f, "format").with_context(|| format!("{}: not an odegrud cache", path.display()))?;
    ensure!(fmt == FORMAT_NAME, "{}: not an odegrud cache (format {fmt:?})", path.display());
    let v: u32 = get_attr(&f, "format_version")?;
    ensure!(v == FORMAT_VERSION, "{}: cache format version {v}, this build reads {FORMAT_VERSION}", path.display());
    Ok(f)
}

fn settings_and_checksums(f: &hdf5::File) -> Result<(PrepSettings, InputChecksums)> {
    let s = PrepSettings {
        resolution_minutes: get_attr(f, "resolution_minutes")?,
        seed: get_attr(f, "seed")?,
        n_folds: get_attr::<u64>(f, "n_folds")? as usize,
        val_fraction_denominator: get_attr::<u64>(f, "val_fraction_denominator")? as usize,
        lenient: get_attr::<u8>(f, "lenient")? != 0,
    };
    let c = InputChecksums { records_sha256: get_attr_str(f, "records_sha256")?, outcomes_sha256: get_attr_str(f, "outcomes_sha256")? };
    Ok((s, c))
}

/// Reads only the settings and input checksums of a cache (to decide whether to reuse it).
pub fn read_header(path: &Path) -> Result<(PrepSettings, InputChecksums)> {
    let f = open(path)?;
    settings_and_checksums(&f).with_context(|| format!("reading cache {}", path.display()))
}

fn load_inner(f: &hdf5::File) -> Result<PreparedData> {
    let (settings, input_checksums) = settings_and_checksums(f)?;
    let channels = read_strs(f, "channels")?;
    let dd = channels.len();
    let ids: Vec<u32> = read_len(f, "record_ids")?;
    let n = ids.len();
    let offsets: Vec<i64> = read_ds(f, "offsets", &[n + 1])?;
    let s_total = *offsets.last().unwrap_or(&0) as usize;
    ensure!(offsets[0] == 0 && offsets.windows(2).all(|w| w[0] < w[1]), "offsets are not strictly increasing from 0");
    let times: Vec<f32> = read_ds(f, "times", &[s_total])?;
    let x: Vec<f32> = read_ds(f, "x", &[s_total, dd])?;
    let m: Vec<u8> = read_ds(f, "m", &[s_total, dd])?;
    // Kept sparse in memory (`Sequence`), dense in the file for h5py users.
    let sequences = (0..n)
        .map(|i| {
            let (a, b) = (offsets[i] as usize, offsets[i + 1] as usize);
            super::Sequence::from_dense(ids[i], &times[a..b], &x[a * dd..b * dd], &m[a * dd..b * dd], dd)
        })
        .collect::<Result<Vec<_>>>()?;
    drop((x, m));
    let label_names = read_strs(f, "tasks")?;
    let static_names = read_strs(f, "static_names")?;
    let rows = |v: Vec<f32>, w: usize| v.chunks_exact(w.max(1)).take(n).map(<[f32]>::to_vec).collect::<Vec<_>>();
    let labels = rows(read_ds(f, "labels", &[n, label_names.len()])?, label_names.len());
    let statics = if static_names.is_empty() {
        vec![Vec::new(); n]
    } else {
        rows(read_ds(f, "statics", &[n, static_names.len()])?, static_names.len())
    };
    let outcome_ids: Vec<u32> = read_len(f, "outcome_record_ids")?;
    let outs: Vec<f32> = read_ds(f, "outcomes", &[outcome_ids.len(), 5])?;
    let outcomes = outs
        .chunks_exact(5)
        .zip(&outcome_ids)
        .map(|(c, &id)| Outcome { record_id: id, saps1: c[0], sofa: c[1], length_of_stay: c[2], survival: c[3], in_hospital_death: c[4] > 0.5 })
        .collect();
    let fg = f.group("folds")?;
    let (mut folds, mut normalizers) = (Vec::new(), Vec::new());
    for k in 0..settings.n_folds {
        let g = fg.group(&k.to_string()).with_context(|| format!("group folds/{k} missing"))?;
        let idx = |name: &str| -> Result<Vec<usize>> {
            let v: Vec<i64> = read_len(&g, name)?;
            ensure!(v.iter().all(|&i| i >= 0 && (i as usize) < n), "folds/{k}/{name} holds an index out of range");
            Ok(v.into_iter().map(|i| i as usize).collect())
        };
        folds.push(FoldSplit { train: idx("train")?, val: idx("val")?, test: idx("test")? });
        normalizers.push(Normalizer { mean: read_ds(&g, "mean", &[dd])?, std: read_ds(&g, "std", &[dd])? });
    }
    let report: PrepareReport = serde_json::from_str(&get_attr_str(f, "report_json")?).context("attribute report_json")?;
    let online = read_label_rows(f, n, &label_names)?;
    Ok(PreparedData {
        channels,
        sequences,
        labels,
        label_names,
        statics,
        static_names,
        outcomes,
        online,
        folds,
        normalizers,
        settings,
        input_checksums,
        report,
    })
}

/// Reads a whole cache; any problem is an error naming the file.
pub fn load(path: &Path) -> Result<PreparedData> {
    let f = open(path)?;
    let d = load_inner(&f).with_context(|| format!("reading cache {}: corrupt or incomplete", path.display()))?;
    let want = get_attr_str(&f, "content_sha256").with_context(|| format!("cache {}: no content_sha256 attribute", path.display()))?;
    let got = content_sha256(&d, &get_attr_str(&f, "report_json")?);
    ensure!(
        got == want,
        "cache {} is corrupt: its datasets have sha256 {got}, the file recorded {want}; `prepare` and `train` rebuild it from the inputs",
        path.display()
    );
    Ok(d)
}
