//! `prepare`'s data report for the HTML report: from `odegrud prepare --json` output,
//! or from the HDF5 cache a run trained on (which stores it as the `report_json` attribute).

use std::path::Path;

use anyhow::{Context, Result};
use hdf5::types::VarLenUnicode;

use crate::data::PrepareReport;

/// Reads a report from a `.json` file (`prepare --json`) or an `.h5` cache.
pub fn read_data_report(path: &Path) -> Result<PrepareReport> {
    let is_h5 = path.extension().is_some_and(|e| e == "h5");
    let text = if is_h5 {
        let file = hdf5::File::open(path).with_context(|| format!("cannot open the cache {}", path.display()))?;
        let attr = file.attr("report_json").with_context(|| format!("{} has no report_json attribute: not an odegrud cache", path.display()))?;
        attr.read_scalar::<VarLenUnicode>().with_context(|| format!("{}: report_json is not a string", path.display()))?.as_str().to_string()
    } else {
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?
    };
    serde_json::from_str(&text).with_context(|| format!("{} does not hold a prepare report (write one with `odegrud prepare --json`)", path.display()))
}
