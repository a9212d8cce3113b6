//! Boosting one LightGBM model with early stopping, through LightGBM's C API
//! (`lightgbm3-sys`), because `lightgbm3`'s own loop builds its datasets without the
//! training parameters (so `min_data_in_leaf`, `max_bin`, ... differ from what Python's
//! `lightgbm.train` bins with) and keeps every tree when the round limit comes before
//! early stopping. Here the datasets get the same parameter string as the booster, as
//! Python's `lightgbm.train` does, and the booster is always rolled back to its best
//! round, as Python's `early_stopping` callback's `best_iteration` is. What comes out is
//! the model text (loaded for prediction by `lightgbm3::Booster::from_string`) and the
//! validation AUROC after every round.

use std::ffi::{c_void, CStr, CString};

use anyhow::{bail, Result};
use lightgbm3_sys as sys;

/// A trained model: its text (the best round's) and the validation AUROC after each round.
pub struct Boosted {
    pub model_text: String,
    pub val_auroc: Vec<f64>,
}

/// The data of one booster: (N, F) row-major features and N labels.
pub struct Rows<'a> {
    pub x: &'a [f32],
    pub y: &'a [f32],
}

/// Boosts at most `rounds` rounds on `train` with `params` (LightGBM's `key=value ...`,
/// which must name `metric=auc`), stopping after `patience` rounds without a better
/// validation AUROC (strictly better, as Python's callback), and keeps the best round.
pub fn boost(params: &str, features: usize, train: &Rows, val: &Rows, rounds: usize, patience: usize) -> Result<Boosted> {
    let params_c = CString::new(params)?;
    let train_set = DatasetHandle::new(train, features, &params_c, None)?;
    let val_set = DatasetHandle::new(val, features, &params_c, Some(&train_set))?;
    let booster = BoosterHandle::new(&train_set, &params_c)?;
    check(unsafe { sys::LGBM_BoosterAddValidData(booster.0, val_set.0) })?;
    let (mut best, mut best_round, mut history) = (f64::NEG_INFINITY, 0usize, Vec::new());
    for round in 1..=rounds {
        let mut finished = 0i32;
        check(unsafe { sys::LGBM_BoosterUpdateOneIter(booster.0, &mut finished) })?;
        if finished != 0 {
            break; // no split improves the training loss any more
        }
        let auroc = booster.validation_auroc()?;
        history.push(auroc);
        if auroc > best {
            (best, best_round) = (auroc, round);
        } else if round - best_round >= patience {
            break;
        }
    }
    if best_round == 0 {
        bail!("LightGBM made no tree: the training split has no split to make (too few records, or one class only?)");
    }
    for _ in best_round..history.len() {
        check(unsafe { sys::LGBM_BoosterRollbackOneIter(booster.0) })?;
    }
    Ok(Boosted { model_text: booster.model_text()?, val_auroc: history })
}

/// LightGBM's last error when `code` is not 0.
fn check(code: i32) -> Result<()> {
    if code == 0 {
        return Ok(());
    }
    let message = unsafe { CStr::from_ptr(sys::LGBM_GetLastError()) }.to_string_lossy().into_owned();
    bail!("LightGBM: {message}")
}

/// An owned LightGBM dataset, freed on drop.
struct DatasetHandle(sys::DatasetHandle);

impl DatasetHandle {
    fn new(rows: &Rows, features: usize, params: &CStr, reference: Option<&DatasetHandle>) -> Result<Self> {
        let n = rows.y.len();
        if n == 0 || rows.x.len() != n * features {
            bail!("a LightGBM dataset of {n} rows needs {} feature values, got {}", n * features, rows.x.len());
        }
        let mut handle = std::ptr::null_mut();
        let reference = reference.map_or(std::ptr::null_mut(), |r| r.0);
        check(unsafe {
            sys::LGBM_DatasetCreateFromMat(
                rows.x.as_ptr() as *const c_void,
                sys::C_API_DTYPE_FLOAT32 as i32,
                n as i32,
                features as i32,
                1,
                params.as_ptr(),
                reference,
                &mut handle,
            )
        })?;
        let set = Self(handle);
        let label = CString::new("label")?;
        check(unsafe { sys::LGBM_DatasetSetField(set.0, label.as_ptr(), rows.y.as_ptr() as *const c_void, n as i32, sys::C_API_DTYPE_FLOAT32 as i32) })?;
        Ok(set)
    }
}

impl Drop for DatasetHandle {
    fn drop(&mut self) {
        unsafe { sys::LGBM_DatasetFree(self.0) };
    }
}

/// An owned LightGBM booster, freed on drop.
struct BoosterHandle(sys::BoosterHandle);

impl BoosterHandle {
    fn new(train: &DatasetHandle, params: &CStr) -> Result<Self> {
        let mut handle = std::ptr::null_mut();
        check(unsafe { sys::LGBM_BoosterCreate(train.0, params.as_ptr(), &mut handle) })?;
        Ok(Self(handle))
    }

    /// The first metric (AUROC) on the first validation set.
    fn validation_auroc(&self) -> Result<f64> {
        let mut count = 0i32;
        check(unsafe { sys::LGBM_BoosterGetEvalCounts(self.0, &mut count) })?;
        if count < 1 {
            bail!("LightGBM evaluates no metric: the parameters must name metric=auc");
        }
        let mut values = vec![0f64; count as usize];
        let mut written = 0i32;
        check(unsafe { sys::LGBM_BoosterGetEval(self.0, 1, &mut written, values.as_mut_ptr()) })?;
        Ok(values[0])
    }

    /// The model as LightGBM's text format (every round the booster holds).
    fn model_text(&self) -> Result<String> {
        let mut size = 0i64;
        check(unsafe { sys::LGBM_BoosterSaveModelToString(self.0, 0, -1, 0, 0, &mut size, std::ptr::null_mut()) })?;
        let mut buffer = vec![0u8; size as usize];
        check(unsafe { sys::LGBM_BoosterSaveModelToString(self.0, 0, -1, 0, size, &mut size, buffer.as_mut_ptr() as *mut std::ffi::c_char) })?;
        let text = CStr::from_bytes_until_nul(&buffer).map_err(|_| anyhow::anyhow!("LightGBM's model text is not terminated"))?;
        Ok(text.to_string_lossy().into_owned())
    }
}

impl Drop for BoosterHandle {
    fn drop(&mut self) {
        unsafe { sys::LGBM_BoosterFree(self.0) };
    }
}
