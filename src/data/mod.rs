//! PhysioNet 2012 data: reading, tensorisation, folds, HDF5 cache and batches.

// TEMPORARY stand-in for the data pipeline's types (branch `data`); replaced on merge.
pub mod batch;

pub struct Sequence {
    pub record_id: u32,
    pub times: Vec<f32>,
    pub x: Vec<f32>,
    pub m: Vec<f32>,
    pub delta: Vec<f32>,
    pub x_last: Vec<f32>,
}
impl Sequence {
    pub fn len(&self) -> usize {
        self.times.len()
    }
}
pub struct FoldSplit { pub train: Vec<usize>, pub val: Vec<usize>, pub test: Vec<usize> }
pub struct PreparedData { pub channels: Vec<String>, pub sequences: Vec<Sequence>, pub labels: Vec<[f32; 4]>, pub folds: Vec<FoldSplit>, pub normalizers: Vec<Normalizer> }
pub struct Normalizer {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}
