//! `odegrud labels`: an online problem's label rows (`record_id,time,label_<task>`) and
//! their counts, so that a user can see exactly what each hour is asked to predict.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{bail, Result};

use super::config_args::ConfigArgs;
use crate::data::online::OnlineLabels;
use crate::data::{DataArgs, PreparedData};
use crate::train::session::load_data;
use crate::util::atomic::write_atomic;

#[derive(Debug, clap::Args)]
pub struct LabelsArgs {
    /// A config of an online problem (`data.problem: mortality_online` or `aki_online`).
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// Output CSV of the label rows (only the counts are printed when not given).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub data: DataArgs,
}

pub fn run(args: LabelsArgs) -> Result<()> {
    let cfg = args.cfg.load(&[])?;
    let problem = cfg.data.problem;
    if !problem.is_online() {
        bail!("data.problem = {} has one label per stay; `labels` lists the rows of an online problem (mortality_online, aki_online)", problem.name());
    }
    let data = load_data(&cfg, &args.data)?;
    let labels = problem.online_labels(&data)?.expect("an online problem has label rows");
    println!("{}", serde_json::to_string_pretty(&labels.counts())?);
    if let Some(path) = &args.out {
        write_atomic(path, label_rows_csv(&data, &labels).as_bytes())?;
        eprintln!("wrote {} ({} label rows)", path.display(), labels.counts().rows);
    }
    Ok(())
}

/// `record_id,time,label_<task>...`, one line per label row, records in the data's order.
pub fn label_rows_csv(data: &PreparedData, labels: &OnlineLabels) -> String {
    let mut out = String::from("record_id,time");
    for task in &labels.task_names {
        let _ = write!(out, ",label_{task}");
    }
    out.push('\n');
    for (seq, rows) in data.sequences.iter().zip(&labels.rows) {
        for row in rows {
            let _ = write!(out, "{},{}", seq.record_id, row.time);
            for v in &row.labels {
                let _ = write!(out, ",{v}");
            }
            out.push('\n');
        }
    }
    out
}
