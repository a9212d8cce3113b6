//! `odegrud prepare`: placeholder, replaced by the data pipeline.

#[derive(Debug, clap::Args)]
pub struct PrepareArgs {}

pub fn run(_args: PrepareArgs) -> anyhow::Result<()> {
    anyhow::bail!("prepare is not implemented yet")
}
