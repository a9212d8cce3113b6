//! Typed column access to parquet files for the MEDS reader: every wrong type or missing
//! column is an error naming the file, the row group and the column, and the fix.

use anyhow::{anyhow, bail, Context, Result};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Int64Type, TimestampMicrosecondType};
use arrow_array::{Array, ArrayRef, BooleanArray, Float32Array, Int64Array, RecordBatch, StringArray, TimestampMicrosecondArray};
use arrow_schema::{DataType, Schema, TimeUnit};
use parquet::arrow::arrow_reader::{ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder};
use parquet::arrow::ProjectionMask;
use std::fs::File;
use std::path::{Path, PathBuf};

pub use super::file_walk::parquet_files;

/// Rows per batch: big enough that per-batch costs vanish, small enough for a few MiB.
const BATCH_ROWS: usize = 65_536;

/// One parquet file opened for reading row group by row group.
pub struct ParquetTable {
    pub path: PathBuf,
    file: File,
    meta: ArrowReaderMetadata,
}

/// The columns of one row group, by name, as read.
pub struct RowGroupColumns<'a> {
    table: &'a ParquetTable,
    pub row_group: usize,
    batch: RecordBatch,
}

impl ParquetTable {
    pub fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
        let bytes = file.metadata().with_context(|| format!("cannot read {}", path.display()))?.len();
        if bytes == 0 {
            bail!("{} is empty (0 bytes): write the file again, or remove it", path.display());
        }
        let meta = ArrowReaderMetadata::load(&file, ArrowReaderOptions::new())
            .with_context(|| format!("{} is not a readable parquet file", path.display()))?;
        if meta.schema().fields().is_empty() {
            bail!("{} is empty (a parquet file without columns or rows): write the file again, or remove it", path.display());
        }
        // Columns are read by name: with two of one name, which one is meant is unknown.
        let fields = meta.schema().fields();
        for (j, f) in fields.iter().enumerate() {
            if let Some(i) = fields[..j].iter().position(|g| g.name() == f.name()) {
                bail!(
                    "{}: column `{}` appears twice, as columns {} and {}: rename or remove one copy",
                    path.display(),
                    f.name(),
                    i + 1,
                    j + 1
                );
            }
        }
        Ok(Self { path: path.to_path_buf(), file, meta })
    }

    pub fn schema(&self) -> &Schema {
        self.meta.schema()
    }

    pub fn row_groups(&self) -> usize {
        self.meta.metadata().num_row_groups()
    }

    pub fn has_column(&self, name: &str) -> bool {
        self.schema().column_with_name(name).is_some()
    }

    /// Fails unless every one of `names` is a column, naming the first missing one.
    pub fn require(&self, names: &[&str]) -> Result<()> {
        for n in names {
            if !self.has_column(n) {
                let have: Vec<&str> = self.schema().fields().iter().map(|f| f.name().as_str()).collect();
                bail!("{}: no column `{n}` (columns: {}); MEDS needs it (docs/meds.md)", self.path.display(), have.join(", "));
            }
        }
        Ok(())
    }

    /// Reads the columns `names` (those present) of row group `rg`, as one batch.
    pub fn read(&self, rg: usize, names: &[&str]) -> Result<RowGroupColumns<'_>> {
        let builder = ParquetRecordBatchReaderBuilder::new_with_metadata(self.file.try_clone()?, self.meta.clone());
        let roots: Vec<usize> = names.iter().filter_map(|n| self.schema().index_of(n).ok()).collect();
        let mask = ProjectionMask::roots(builder.parquet_schema(), roots);
        let reader = builder
            .with_projection(mask)
            .with_row_groups(vec![rg])
            .with_batch_size(BATCH_ROWS)
            .build()
            .with_context(|| format!("{} row group {rg}: cannot be read", self.path.display()))?;
        let batches: Vec<RecordBatch> = reader
            .collect::<std::result::Result<_, _>>()
            .with_context(|| format!("{} row group {rg}: cannot be decoded", self.path.display()))?;
        let schema = match batches.first() {
            Some(b) => b.schema(),
            None => std::sync::Arc::new(self.schema().project(&[])?),
        };
        let batch = arrow_select_concat(&schema, &batches)
            .with_context(|| format!("{} row group {rg}: cannot be decoded", self.path.display()))?;
        Ok(RowGroupColumns { table: self, row_group: rg, batch })
    }
}

fn arrow_select_concat(schema: &std::sync::Arc<Schema>, batches: &[RecordBatch]) -> Result<RecordBatch> {
    if batches.len() == 1 {
        return Ok(batches[0].clone());
    }
    Ok(arrow_select::concat::concat_batches(schema, batches)?)
}

impl RowGroupColumns<'_> {
    /// Every column read, as one batch.
    pub fn batch(&self) -> &RecordBatch {
        &self.batch
    }

    pub fn rows(&self) -> usize {
        self.batch.num_rows()
    }

    fn column(&self, name: &str) -> Result<&ArrayRef> {
        self.batch.column_by_name(name).ok_or_else(|| anyhow!("{}: no column `{name}`", self.where_()))
    }

    fn where_(&self) -> String {
        format!("{} row group {}", self.table.path.display(), self.row_group)
    }

    fn wrong_type(&self, name: &str, want: &str, got: &DataType) -> anyhow::Error {
        anyhow!("{}: column `{name}` is {got}, but MEDS stores it as {want}: rewrite the column with that type", self.where_())
    }

    /// An int64 column without nulls (`subject_id`).
    pub fn int64(&self, name: &str) -> Result<Int64Array> {
        let c = self.column(name)?;
        let a = c.as_primitive_opt::<Int64Type>().ok_or_else(|| self.wrong_type(name, "int64", c.data_type()))?;
        if a.null_count() > 0 {
            let row = (0..a.len()).find(|&i| a.is_null(i)).unwrap_or(0);
            bail!("{}: column `{name}` is empty at row {row}; every row needs one", self.where_());
        }
        Ok(a.clone())
    }

    /// A timestamp column in microseconds (other units are converted; nulls kept).
    pub fn timestamp_us(&self, name: &str) -> Result<TimestampMicrosecondArray> {
        let c = self.column(name)?;
        let converted;
        let c = match c.data_type() {
            DataType::Timestamp(TimeUnit::Microsecond, _) => c,
            DataType::Timestamp(_, tz) => {
                converted = arrow_cast::cast(c, &DataType::Timestamp(TimeUnit::Microsecond, tz.clone()))?;
                &converted
            }
            other => return Err(self.wrong_type(name, "timestamp[us]", other)),
        };
        Ok(c.as_primitive::<TimestampMicrosecondType>().clone())
    }

    /// A string column (utf8, large or view, or dictionary-encoded), as utf8.
    pub fn strings(&self, name: &str) -> Result<StringArray> {
        let c = self.column(name)?;
        let stringy = |t: &DataType| matches!(t, DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View);
        let ok = match c.data_type() {
            t if stringy(t) => true,
            DataType::Dictionary(_, v) => stringy(v),
            _ => false,
        };
        if !ok {
            return Err(self.wrong_type(name, "string", c.data_type()));
        }
        let s = arrow_cast::cast(c, &DataType::Utf8)?;
        Ok(s.as_string::<i32>().clone())
    }

    /// A nullable float column as float32 (float64 is narrowed); None if it is absent.
    pub fn float32_opt(&self, name: &str) -> Result<Option<Float32Array>> {
        let Some(c) = self.batch.column_by_name(name) else { return Ok(None) };
        match c.data_type() {
            DataType::Float32 => Ok(Some(c.as_primitive::<Float32Type>().clone())),
            DataType::Float64 | DataType::Float16 | DataType::Null => {
                Ok(Some(arrow_cast::cast(c, &DataType::Float32)?.as_primitive::<Float32Type>().clone()))
            }
            other => Err(self.wrong_type(name, "float32", other)),
        }
    }

    /// A nullable boolean column.
    pub fn booleans(&self, name: &str) -> Result<BooleanArray> {
        let c = self.column(name)?;
        c.as_boolean_opt().cloned().ok_or_else(|| self.wrong_type(name, "bool", c.data_type()))
    }

    /// True when column `name` is present and holds a non-null value.
    pub fn any_value(&self, name: &str) -> bool {
        self.batch.column_by_name(name).is_some_and(|c| c.null_count() < c.len())
    }
}
