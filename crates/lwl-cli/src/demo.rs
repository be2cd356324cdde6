//! `lwl demo`: LWPR on the 2-D cross, with its learning curve.

use crate::eval::{self, EvalArgs, Order};
use anyhow::Result;

/// Arguments of `lwl demo`.
#[derive(clap::Args, Debug, Clone)]
pub struct DemoArgs {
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
    let eval_args = EvalArgs {
        algo: "lwpr".into(),
        dataset: Some("cross2d".into()),
        points: Some(500),
        epochs: Some(args.epochs),
        stream: None,
        train: None,
        test: None,
        targets: vec![],
        inputs: vec![],
        irrelevant: 0,
        normalize: false,
        order: Order::Shuffle,
        seed: args.seed,
        sets: crate::demo::demo_settings(),
        checkpoints: 20,
        latency: 0,
        json: false,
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
    [("init_d", "50"), ("init_alpha", "250"), ("w_gen", "0.2")]
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}
