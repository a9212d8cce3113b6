//! Real batches of PhysioNet 2012 set-a for the numerical tests of the ODE models.
//! Finds the data through PHYSIONET_DIR or `../shared/data/physionet2012`; FAILS
//! (with a message) if it is absent.

use std::path::PathBuf;

use candle_core::{DType, Device};
use odegrud::data::batch::{Batch, ChannelView};
use odegrud::data::{DataPaths, PrepSettings, PreparedData, Sequence};

pub fn data_dir() -> PathBuf {
    let dir = std::env::var_os("PHYSIONET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/physionet2012"));
    assert!(
        dir.join("Outcomes-a.txt").is_file() && (dir.join("set-a.tar.gz").is_file() || dir.join("set-a").is_dir()),
        "PhysioNet 2012 set-a not found in {} (set PHYSIONET_DIR, or fetch it with scripts/fetch_physionet.sh DIR)",
        dir.display()
    );
    dir
}

/// set-a prepared at `resolution_minutes`.
pub fn prepared(resolution_minutes: u32) -> PreparedData {
    let p = DataPaths::resolve(Some(&data_dir()), None, None, None, "a").unwrap();
    PreparedData::prepare(&p.records, &p.outcomes, &PrepSettings { resolution_minutes, ..PrepSettings::default() }).unwrap()
}

/// The first `n` training records of fold 0 as one batch (all 41 channels, fold 0's
/// normalisation, mortality labels) in `dtype`.
pub fn batch(data: &PreparedData, n: usize, dtype: DType) -> Batch {
    let idx = &data.folds[0].train[..n];
    let seqs: Vec<&Sequence> = idx.iter().map(|&i| &data.sequences[i]).collect();
    let labels: Vec<Vec<f32>> = idx.iter().map(|&i| vec![data.labels[i][0]]).collect();
    let view = ChannelView::new((0..data.normalizers[0].mean.len()).collect(), &data.normalizers[0]);
    Batch::new(&seqs, &labels, &view, &Device::Cpu).unwrap().to_dtype(dtype).unwrap()
}
