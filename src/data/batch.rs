//! Mini-batches: padded, normalised, per-step tensors for the models.
//!
//! Each step's data is its own `(B, D)` tensor in a `Vec`, built once from the
//! sequences. Models walk the steps without slicing a large tensor (slicing a
//! tensor per step makes candle's backward pass quadratic in the sequence length).

use candle_core::{DType, Device, Tensor};

use super::{Carried, Normalizer, Sequence};

/// Which channels of the prepared data a model sees, and how they are normalised.
#[derive(Debug, Clone)]
pub struct ChannelView {
    /// Column indices into the prepared data's channels, in model input order.
    pub columns: Vec<usize>,
    /// z-score mean per selected column.
    pub mean: Vec<f32>,
    /// z-score standard deviation per selected column.
    pub std: Vec<f32>,
}

impl ChannelView {
    /// Selects `columns` and takes their statistics from `norm` (fitted on the whole channel set).
    pub fn new(columns: Vec<usize>, norm: &Normalizer) -> Self {
        let mean = columns.iter().map(|&c| norm.mean[c]).collect();
        let std = columns.iter().map(|&c| norm.std[c]).collect();
        Self { columns, mean, std }
    }

    /// Number of model input channels D.
    pub fn width(&self) -> usize {
        self.columns.len()
    }

    /// For each of the data's `d_all` channels, its model input position (`None`: not seen).
    pub fn slots(&self, d_all: usize) -> Vec<Option<usize>> {
        let mut slots = vec![None; d_all];
        for (j, &c) in self.columns.iter().enumerate() {
            if c < d_all {
                slots[c] = Some(j);
            }
        }
        slots
    }
}

/// A padded batch of B sequences with T = the longest length in the batch.
///
/// Padded steps (step >= length) have zero mask, zero gap and `valid = 0`; models
/// keep the hidden state unchanged there, so the state after step T-1 is each
/// patient's state at its own last step.
#[derive(Debug, Clone)]
pub struct Batch {
    /// T tensors of shape (B, D): z-scored values, 0 where unobserved.
    pub x: Vec<Tensor>,
    /// T tensors of shape (B, D): 1 observed, 0 not.
    pub m: Vec<Tensor>,
    /// T tensors of shape (B, D): hours since each channel was last observed; empty in a
    /// batch built [`Batch::without_carried`].
    pub delta: Vec<Tensor>,
    /// T tensors of shape (B, D): (1 - m) * x_last, with x_last the z-scored last
    /// observation (0, the mean, before the first), the part imputation decays (data, so
    /// computed here once instead of in every forward pass); empty in a batch built
    /// [`Batch::without_carried`].
    pub x_last_missing: Vec<Tensor>,
    /// T tensors of shape (B,): hours since the previous step (0 at step 0 and on padding).
    pub gap: Vec<Tensor>,
    /// T tensors of shape (B,): the step's time in hours (padding repeats the last time).
    pub time: Vec<Tensor>,
    /// T tensors of shape (B, 1): 1 where the step is real, 0 on padding.
    pub valid: Vec<Tensor>,
    /// (B, K) labels in {0, 1}.
    pub labels: Tensor,
    /// True sequence lengths, B values.
    pub lengths: Vec<usize>,
    /// Record ids, B values.
    pub record_ids: Vec<u32>,
    /// Where an online batch's predictions are read (`labels` then has one row per label
    /// point, R rows); `None`: one prediction per sequence, after its last step.
    pub label_points: Option<LabelPoints>,
}

/// The label points of an online batch ([`Batch::at_label_points`]): label row r is read
/// from sequence `rows[r]` after its first `seen[r]` steps ([`super::online::steps_seen`]),
/// at `times[r]` hours. Rows are in sequence order, then time order.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelPoints {
    pub rows: Vec<usize>,
    pub seen: Vec<usize>,
    pub times: Vec<f32>,
    /// Hours from the last step a point reads (its time, `seq.times[seen - 1]`) to the
    /// point's time; 0 where it reads no step. A continuous-time model evolves its state
    /// over this span to predict at the label time itself (ODE-RNN).
    pub hours_since_seen: Vec<f32>,
}

impl LabelPoints {
    /// The points of label times `times[b]` (hours, increasing) of each sequence `seqs[b]`
    /// at a grid of `resolution_minutes`.
    pub fn of(seqs: &[&Sequence], times: &[Vec<f32>], resolution_minutes: u32) -> Self {
        let mut points = Self { rows: Vec::new(), seen: Vec::new(), times: Vec::new(), hours_since_seen: Vec::new() };
        for (b, (seq, ts)) in seqs.iter().zip(times).enumerate() {
            for &t in ts {
                let seen = super::online::steps_seen(seq, t, resolution_minutes);
                points.rows.push(b);
                points.seen.push(seen);
                points.times.push(t);
                points.hours_since_seen.push(if seen == 0 { 0.0 } else { t - seq.times[seen - 1] });
            }
        }
        points
    }

    /// Number of label rows R.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The state each label point reads, (R, H), from the states after every step
    /// `states` (T, B, H): after step `seen - 1`, or the initial state 0 where a point has
    /// seen no step. One gather, so the backward pass is one scatter-add.
    pub fn gather_states(&self, states: &Tensor) -> candle_core::Result<Tensor> {
        let (steps, size, hidden) = states.dims3()?;
        let initial = Tensor::zeros((1, size, hidden), states.dtype(), states.device())?;
        let all = Tensor::cat(&[&initial, states], 0)?.reshape(((steps + 1) * size, hidden))?;
        let index: Vec<u32> = self.rows.iter().zip(&self.seen).map(|(&b, &s)| (s.min(steps) * size + b) as u32).collect();
        all.index_select(&Tensor::new(index, states.device())?, 0)
    }
}

impl Batch {
    /// Builds a batch from sequences and their (K-wide) label rows.
    pub fn new(seqs: &[&Sequence], labels: &[Vec<f32>], view: &ChannelView, device: &Device) -> candle_core::Result<Self> {
        Self::build(seqs, labels, view, device, true)
    }

    /// As [`Batch::new`] without GRU-D's carried values (`delta`, `x_last_missing` stay
    /// empty), for models that read neither (GRU-Mean, ODE-RNN, the Latent ODE): at 1-minute
    /// resolution they are two of a batch's largest tensors, and deriving them is part of
    /// every batch's cost.
    pub fn without_carried(seqs: &[&Sequence], labels: &[Vec<f32>], view: &ChannelView, device: &Device) -> candle_core::Result<Self> {
        Self::build(seqs, labels, view, device, false)
    }

    fn build(seqs: &[&Sequence], labels: &[Vec<f32>], view: &ChannelView, device: &Device, carried: bool) -> candle_core::Result<Self> {
        let b = seqs.len();
        let d = view.width();
        let t_max = seqs.iter().map(|s| s.len()).max().unwrap_or(0).max(1);
        let d_all = seqs.first().map(|s| s.num_channels()).unwrap_or(d);
        let slots = view.slots(d_all);
        let mut steps = StepBuffers::new(t_max, b, d, carried);
        for (row, seq) in seqs.iter().enumerate() {
            steps.fill_row(row, seq, &slots, view);
        }
        let k = labels.first().map(|l| l.len()).unwrap_or(1);
        let flat: Vec<f32> = labels.iter().flatten().copied().collect();
        Ok(Self {
            x: steps.tensors(&steps.x, d, device)?,
            m: steps.tensors(&steps.m, d, device)?,
            delta: steps.tensors(&steps.delta, d, device)?,
            x_last_missing: steps.tensors(&steps.x_last_missing, d, device)?,
            gap: steps.vectors(&steps.gap, device)?,
            time: steps.vectors(&steps.time, device)?,
            valid: steps.tensors(&steps.valid, 1, device)?,
            labels: Tensor::from_vec(flat, (b, k), device)?,
            lengths: seqs.iter().map(|s| s.len()).collect(),
            record_ids: seqs.iter().map(|s| s.record_id).collect(),
            label_points: None,
        })
    }

    /// This batch read at `points`, with one (K-wide) label row per point.
    pub fn at_label_points(mut self, points: LabelPoints, labels: &[Vec<f32>]) -> candle_core::Result<Self> {
        if labels.len() != points.len() {
            candle_core::bail!("{} label rows for {} label points", labels.len(), points.len());
        }
        let k = labels.first().map_or(1, |l| l.len());
        let flat: Vec<f32> = labels.iter().flatten().copied().collect();
        self.labels = Tensor::from_vec(flat, (points.len(), k), self.labels.device())?.to_dtype(self.labels.dtype())?;
        self.label_points = Some(points);
        Ok(self)
    }

    /// The label points of an online batch, or an error naming `model` when it reads
    /// only a sequence's last state.
    pub fn require_no_label_points(&self, model: &str) -> candle_core::Result<()> {
        if self.label_points.is_some() {
            candle_core::bail!("{model} cannot predict at label times inside a stay (an online task)");
        }
        Ok(())
    }

    /// Number of sequences B.
    pub fn size(&self) -> usize {
        self.lengths.len()
    }

    /// Number of padded steps T.
    pub fn steps(&self) -> usize {
        self.x.len()
    }

    /// Whether step `t` is real for every sequence (no padding to mask).
    pub fn all_valid(&self, t: usize) -> bool {
        self.lengths.iter().all(|&l| l > t)
    }

    /// Model input channels D.
    pub fn channels(&self) -> usize {
        self.x.first().map(|t| t.dim(1).unwrap_or(0)).unwrap_or(0)
    }

    /// Converts every tensor to `dtype` (the builders make f32).
    pub fn to_dtype(&self, dtype: DType) -> candle_core::Result<Self> {
        let conv = |v: &[Tensor]| v.iter().map(|t| t.to_dtype(dtype)).collect::<candle_core::Result<Vec<_>>>();
        Ok(Self {
            x: conv(&self.x)?,
            m: conv(&self.m)?,
            delta: conv(&self.delta)?,
            x_last_missing: conv(&self.x_last_missing)?,
            gap: conv(&self.gap)?,
            time: conv(&self.time)?,
            valid: conv(&self.valid)?,
            labels: self.labels.to_dtype(dtype)?,
            lengths: self.lengths.clone(),
            record_ids: self.record_ids.clone(),
            label_points: self.label_points.clone(),
        })
    }
}

/// Step-major host buffers: `x[t][row * d + j]`; `delta` and `x_last_missing` empty
/// (no steps) when the batch is built without carried values.
struct StepBuffers {
    x: Vec<Vec<f32>>,
    m: Vec<Vec<f32>>,
    delta: Vec<Vec<f32>>,
    x_last_missing: Vec<Vec<f32>>,
    gap: Vec<Vec<f32>>,
    time: Vec<Vec<f32>>,
    valid: Vec<Vec<f32>>,
}

impl StepBuffers {
    fn new(t: usize, b: usize, d: usize, carried: bool) -> Self {
        let zeros = |w: usize| vec![vec![0f32; b * w]; t];
        let carried_zeros = |w: usize| if carried { zeros(w) } else { Vec::new() };
        Self {
            x: zeros(d),
            m: zeros(d),
            delta: carried_zeros(d),
            x_last_missing: carried_zeros(d),
            gap: zeros(1),
            time: zeros(1),
            valid: zeros(1),
        }
    }

    fn fill_row(&mut self, row: usize, seq: &Sequence, slots: &[Option<usize>], view: &ChannelView) {
        let d = view.width();
        let len = seq.len();
        let carried = (!self.delta.is_empty()).then(|| seq.carried());
        let d_all = slots.len();
        for t in 0..self.x.len() {
            if t >= len {
                // Padding: keep the last time so that time-based inputs stay put.
                self.time[t][row] = seq.times.last().copied().unwrap_or(0.0);
                continue;
            }
            self.valid[t][row] = 1.0;
            self.time[t][row] = seq.times[t];
            self.gap[t][row] = if t == 0 { 0.0 } else { seq.times[t] - seq.times[t - 1] };
            for (c, v) in seq.step(t) {
                if let Some(j) = slots[c] {
                    self.m[t][row * d + j] = 1.0;
                    self.x[t][row * d + j] = (v - view.mean[j]) / view.std[j];
                }
            }
            if let Some(Carried { delta, x_last }) = &carried {
                for (j, &c) in view.columns.iter().enumerate() {
                    let (src, dst) = (t * d_all + c, row * d + j);
                    let last = x_last[src];
                    let last = if last.is_nan() { 0.0 } else { (last - view.mean[j]) / view.std[j] };
                    self.x_last_missing[t][dst] = if self.m[t][dst] != 0.0 { 0.0 } else { last };
                    self.delta[t][dst] = delta[src];
                }
            }
        }
    }

    fn tensors(&self, bufs: &[Vec<f32>], w: usize, device: &Device) -> candle_core::Result<Vec<Tensor>> {
        bufs.iter()
            .map(|v| Tensor::from_slice(v, (v.len() / w, w), device))
            .collect()
    }

    fn vectors(&self, bufs: &[Vec<f32>], device: &Device) -> candle_core::Result<Vec<Tensor>> {
        bufs.iter().map(|v| Tensor::from_slice(v, v.len(), device)).collect()
    }
}
