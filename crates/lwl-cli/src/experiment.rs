//! `lwl experiment NAME`: reproductions of the papers' experiments.

use crate::exp_projection;
use anyhow::{Result, bail};

/// Arguments of `lwl experiment`.
#[derive(clap::Args, Debug, Clone)]
pub struct ExperimentArgs {
    /// Experiment: projection-mc.
    pub name: String,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Monte-Carlo repetitions per condition.
    #[arg(long, default_value_t = 100)]
    pub runs: usize,
}

/// Runs the named experiment.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    match args.name.as_str() {
        "projection-mc" => exp_projection::run(args),
        other => bail!("unknown experiment `{other}` (known: projection-mc)"),
    }
}
