//! Where the user says the data are: `--data-dir` or `--records` and `--outcomes`. The
//! subcommands that read PhysioNet files flatten these flags into their own; the loaders
//! above the data (training's session, the Python package) take the same struct, so it
//! lives with the data rather than with the command line.

use std::path::PathBuf;

use anyhow::Result;

use super::source::DataPaths;

/// `--data-dir DIR` or `--records PATH --outcomes PATH`; otherwise the config's
/// `data.dir`, then `PHYSIONET_DIR`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct DataArgs {
    /// Folder holding set-<set>.tar.gz (or set-<set>/) and Outcomes-<set>.txt.
    #[arg(long)]
    pub data_dir: Option<PathBuf>,
    /// Records: a .tar.gz or a folder of <RecordID>.txt files.
    #[arg(long)]
    pub records: Option<PathBuf>,
    /// An Outcomes-*.txt file.
    #[arg(long)]
    pub outcomes: Option<PathBuf>,
}

impl DataArgs {
    /// Resolves the paths with precedence flags > `config_dir` > `PHYSIONET_DIR`.
    pub fn resolve(&self, config_dir: Option<&std::path::Path>, set: &str) -> Result<DataPaths> {
        DataPaths::resolve(
            self.data_dir.as_deref(),
            self.records.as_deref(),
            self.outcomes.as_deref(),
            config_dir,
            set,
        )
    }
}
