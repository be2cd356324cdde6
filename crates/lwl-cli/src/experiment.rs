//! `lwl experiment <name>`: reproduces a paper's experiment and prints its tables.

use anyhow::{Result, bail};

/// Names accepted by `lwl experiment`.
pub const EXPERIMENTS: &[&str] = &[
    "lwpr-cross",
    "rfwr-cross",
    "rfwr-irrelevant",
    "rfwr-shift",
    "rfwr-cross-oracle",
    "rfwr-irrelevant-oracle",
    "projection-mc",
];

/// Arguments of `lwl experiment`.
#[derive(clap::Args, Debug, Clone)]
pub struct ExperimentArgs {
    /// Experiment: lwpr-cross, rfwr-cross, rfwr-irrelevant, rfwr-shift, rfwr-cross-oracle,
    /// rfwr-irrelevant-oracle, projection-mc.
    pub name: String,
    /// Base seed; trial `t` uses `seed + t`.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of trials of the repeated parts (default: the paper's 10).
    #[arg(long)]
    pub trials: Option<usize>,
    /// Training epochs, where the experiment has epochs (default: the experiment's own).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Training points per phase of rfwr-shift (default 50,000), or of the lwpr-cross
    /// streams (default 100,000), or of rfwr-irrelevant's fixed training set (default: a
    /// fresh stream of 500 samples per epoch).
    #[arg(long)]
    pub points: Option<usize>,
    /// Override a learner parameter of the experiment, e.g. --set outlier_phi=3.291.
    #[arg(long = "set", value_parser = crate::algos::parse_set)]
    pub sets: Vec<(String, String)>,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Monte-Carlo repetitions per condition (projection-mc).
    #[arg(long, default_value_t = 100)]
    pub runs: usize,
}

/// What an experiment produces: its JSON object and its readable tables.
pub struct Output {
    pub json: serde_json::Value,
    pub text: String,
}

/// `lwl experiment`.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    if args.name == "projection-mc" {
        return crate::exp_projection::run(args);
    }
    let out = match args.name.as_str() {
        "lwpr-cross" => crate::exp_lwpr::cross(args)?,
        "rfwr-cross" => crate::exp_rfwr::cross(args)?,
        "rfwr-irrelevant" => crate::exp_rfwr::irrelevant(args)?,
        "rfwr-shift" => crate::exp_rfwr::shift(args)?,
        "rfwr-cross-oracle" => crate::exp_rfwr_oracle::cross(args)?,
        "rfwr-irrelevant-oracle" => crate::exp_rfwr_oracle::irrelevant(args)?,
        other => bail!("unknown experiment `{other}` (known: {})", EXPERIMENTS.join(", ")),
    };
    if args.json {
        println!("{}", serde_json::to_string(&out.json)?);
    } else {
        print!("{}", out.text);
    }
    Ok(())
}

/// Mean and population standard deviation.
pub fn mean_sd(v: &[f64]) -> (f64, f64) {
    let m = lwl::metrics::mean(v);
    let var = if v.is_empty() {
        0.0
    } else {
        v.iter().map(|a| (a - m).powi(2)).sum::<f64>() / v.len() as f64
    };
    (m, var.sqrt())
}
