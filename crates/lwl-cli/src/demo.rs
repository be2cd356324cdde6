//! `lwl demo [cross2d|figure8]`: LWPR on the 2-D cross with its learning curve (the
//! default), or the figure-8 robot demo.

use crate::eval::{self, EvalArgs};
use anyhow::Result;

/// Arguments of `lwl demo`: a demo name, or the cross2d flags directly.
#[derive(clap::Args, Debug, Clone)]
#[command(args_conflicts_with_subcommands = true)]
pub struct DemoArgs {
    #[command(subcommand)]
    which: Option<Which>,
    #[command(flatten)]
    cross: CrossArgs,
}

#[derive(clap::Subcommand, Debug, Clone)]
enum Which {
    /// LWPR learning the 2-D cross function (the default).
    Cross2d(CrossArgs),
    /// A two-joint arm tracking a figure 8 with learned inverse dynamics as feedforward.
    Figure8(crate::figure8::Figure8Args),
}

/// Arguments of `lwl demo cross2d`.
#[derive(clap::Args, Debug, Clone)]
pub struct CrossArgs {
    /// Seed of the data and the presentation order.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Epochs over the 500 training points.
    #[arg(long, default_value_t = 20)]
    pub epochs: usize,
    /// Where the model, the report and the plots are written.
    #[arg(long, default_value = "lwl-demo")]
    pub out_dir: std::path::PathBuf,
}

/// `lwl demo`.
pub fn run(args: &DemoArgs) -> Result<()> {
    match &args.which {
        None => cross2d(&args.cross),
        Some(Which::Cross2d(c)) => cross2d(c),
        Some(Which::Figure8(f)) => crate::figure8::run(f),
    }
}

fn cross2d(args: &CrossArgs) -> Result<()> {
    let eval_args = EvalArgs {
        points: Some(500),
        epochs: Some(args.epochs),
        ..EvalArgs::lwpr_cross("cross2d", args.seed, demo_settings())
    };
    println!("LWPR learning the 2-D cross function from 500 noisy points (seed {}).", args.seed);
    println!(
        "Settings: {}",
        eval_args.sets.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ")
    );
    let (report, model) = eval::evaluate_model(&eval_args)?;
    eval::print_summary(&report);
    crate::plot::write_demo_outputs(&args.out_dir, &report, model)
}

/// The settings the demo uses.
pub fn demo_settings() -> Vec<(String, String)> {
    // The tuned 2-D settings of the README's figures (also `lwl experiment lwpr-cross`).
    crate::exp_lwpr::settings("cross2d")
}
