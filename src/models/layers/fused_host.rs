//! Plumbing shared by the fused right-hand-side ops: reading an f32 CPU operand as a
//! slice, copying a tensor to the host, and the per-row scale (a solve's durations)
//! that the ops fold into their output.

use std::sync::{Arc, Mutex, MutexGuard};

use candle_core::{CpuStorage, DType, Device, Layout, Result, Storage, Tensor};

/// The f32 values of a contiguous CPU operand of a fused op, with its expected length.
pub fn f32_operand<'a>(op: &str, what: &str, storage: &'a CpuStorage, layout: &Layout, len: usize) -> Result<&'a [f32]> {
    let CpuStorage::F32(all) = storage else {
        candle_core::bail!("{op}: {what} must be f32 (the taped path handles other dtypes)")
    };
    let (start, end) = layout
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::Msg(format!("{op}: {what} must be contiguous")))?;
    if end - start != len {
        candle_core::bail!("{op}: {what} has {} values, expected {len}", end - start);
    }
    Ok(&all[start..end])
}

/// A tensor's values in row-major order on the host (f32).
pub fn host_f32(t: &Tensor) -> Result<Vec<f32>> {
    t.flatten_all()?.to_vec1::<f32>()
}

/// Runs `f` on a tensor's f32 values in row-major order: in place for a contiguous
/// f32 CPU tensor (the parameters and incoming gradients of a fused op's backward,
/// which would otherwise be copied once per evaluation), else on a host copy.
pub fn with_host_f32<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> Result<R> {
    {
        let (storage, layout) = t.storage_and_layout();
        if let (Storage::Cpu(CpuStorage::F32(all)), Some((start, end))) = (&*storage, layout.contiguous_offsets()) {
            return Ok(f(&all[start..end]));
        }
    }
    Ok(f(&host_f32(t)?))
}

/// `row` repeated `rows` times ((rows, row.len()) row-major): a bias broadcast over a
/// batch, the starting value of a matrix product that adds to it.
pub fn repeat_rows(row: &[f32], rows: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows * row.len());
    for _ in 0..rows {
        out.extend_from_slice(row);
    }
    out
}

/// A host vector as an f32 CPU tensor of `shape`.
pub fn tensor_f32(values: Vec<f32>, shape: &[usize]) -> Result<Tensor> {
    Tensor::from_vec(values, shape, &Device::Cpu)
}

/// The parameters of a fused op flattened into one vector (P,), in the given order;
/// built once per forward pass (one taped op whose backward splits the gradient).
pub fn pack(params: &[&Tensor]) -> Result<Tensor> {
    let flat = params.iter().map(|p| p.flatten_all()).collect::<Result<Vec<_>>>()?;
    Tensor::cat(&flat, 0)
}

/// Whether the fused ops can run on tensors of `dtype` on `device` (f32 on the CPU).
pub fn fused_ops_supported(dtype: DType, device: &Device) -> bool {
    dtype == DType::F32 && device.is_cpu()
}

/// One factor per row of a (rows, width) output, not differentiated: the
/// per-sample durations of a rescaled solve (MODELS.md 2.7), or none (all 1).
#[derive(Debug, Clone, Default)]
pub struct RowScale(Option<Arc<Vec<f32>>>);

impl RowScale {
    /// No scaling.
    pub fn none() -> Self {
        Self(None)
    }

    /// Row `b` is multiplied by `factors[b]`.
    pub fn new(factors: Vec<f32>) -> Self {
        Self(Some(Arc::new(factors)))
    }

    /// Row b's factor is `a[b] * b[b]` (a duration times a step share).
    pub fn product(a: &[f64], b: &[f64]) -> Self {
        Self::new(a.iter().zip(b).map(|(x, y)| (x * y) as f32).collect())
    }

    /// The factor of row `row`.
    #[inline]
    pub fn get(&self, row: usize) -> f32 {
        self.0.as_ref().map_or(1.0, |f| f[row])
    }

    /// Checks that there is one factor per row.
    pub fn check(&self, op: &str, rows: usize) -> Result<()> {
        match &self.0 {
            Some(f) if f.len() != rows => candle_core::bail!("{op}: {} row scales for {rows} rows", f.len()),
            _ => Ok(()),
        }
    }
}

/// What a fused op's forward pass keeps for its backward pass.
pub struct SavedForward<T>(Mutex<Option<T>>);

impl<T> SavedForward<T> {
    pub fn empty() -> Self {
        Self(Mutex::new(None))
    }

    pub fn store(&self, op: &str, value: T) -> Result<()> {
        *self.lock(op)? = Some(value);
        Ok(())
    }

    /// The saved values; an error if the forward pass did not run.
    pub fn lock(&self, op: &str) -> Result<MutexGuard<'_, Option<T>>> {
        self.0.lock().map_err(|_| candle_core::Error::Msg(format!("{op}: saved state poisoned")))
    }
}

/// Adds the column sums of `a` ((rows, out.len()) row-major) to `out`.
pub fn add_column_sums(out: &mut [f32], a: &[f32]) {
    for row in a.chunks_exact(out.len()) {
        out.iter_mut().zip(row).for_each(|(o, v)| *o += v);
    }
}

/// The rows of a batch whose scale is not 0. Rows that a solve has finished
/// ([`crate::ode::solve_rows`] gives them factor 0) have an exactly zero derivative,
/// so the fused ops compute only the active rows and write zeros elsewhere.
#[derive(Debug, Clone)]
pub struct ActiveRows {
    /// Indices of the active rows; `None` when every row is active.
    rows: Option<Vec<usize>>,
    total: usize,
}

impl ActiveRows {
    pub fn of(scale: &RowScale, total: usize) -> Self {
        let rows: Vec<usize> = (0..total).filter(|&r| scale.get(r) != 0.0).collect();
        Self { rows: (rows.len() < total).then_some(rows), total }
    }

    /// Number of active rows.
    pub fn count(&self) -> usize {
        self.rows.as_ref().map_or(self.total, Vec::len)
    }

    /// The active rows of `values` ((total, width) row-major), compacted; borrowed
    /// when every row is active.
    pub fn gather<'a>(&self, values: &'a [f32], width: usize) -> std::borrow::Cow<'a, [f32]> {
        match &self.rows {
            None => std::borrow::Cow::Borrowed(values),
            Some(rows) => rows.iter().flat_map(|&r| values[r * width..(r + 1) * width].iter().copied()).collect(),
        }
    }

    /// The compacted rows put back into a (total, width) array of zeros.
    pub fn scatter(&self, compact: Vec<f32>, width: usize) -> Vec<f32> {
        match &self.rows {
            None => compact,
            Some(rows) => {
                let mut out = vec![0f32; self.total * width];
                for (i, &r) in rows.iter().enumerate() {
                    out[r * width..(r + 1) * width].copy_from_slice(&compact[i * width..(i + 1) * width]);
                }
                out
            }
        }
    }

    /// The scale of the active rows, compacted.
    pub fn compact_scale(&self, scale: &RowScale) -> RowScale {
        match &self.rows {
            None => scale.clone(),
            Some(rows) => RowScale::new(rows.iter().map(|&r| scale.get(r)).collect()),
        }
    }
}
