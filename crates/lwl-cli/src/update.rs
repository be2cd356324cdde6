//! `lwl update`: continue learning a saved model on more data and write it back atomically.

use crate::eval::Order;
use crate::{files, fit};
use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `lwl update`.
#[derive(clap::Args, Debug, Clone)]
pub struct UpdateArgs {
    /// The model to continue (any file `lwl` reads).
    #[arg(long)]
    pub model: PathBuf,
    /// CSV file with the model's input and output columns.
    #[arg(long)]
    pub data: PathBuf,
    /// Passes over the data.
    #[arg(long, default_value_t = 1)]
    pub epochs: usize,
    /// Presentation order within each pass (default: file order, as new experience arrives).
    #[arg(long, value_enum, default_value = "temporal")]
    pub order: Order,
    /// Seed of a shuffled order.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write here instead of back to --model (`.lwl` or `.json`).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `lwl update`.
pub fn run(args: &UpdateArgs) -> Result<()> {
    let out = args.out.clone().unwrap_or_else(|| args.model.clone());
    files::check_model_path(&out)?;
    let stop = files::interrupt_flag();
    let (mut file, _) = files::load_model(&args.model)?;
    let table = files::read_table(&args.data)?;
    let (_, data) = fit::dataset(&table, &file.meta.input_names, &file.meta.output_names)?;
    fit::learn(file.model.learner_mut(), &data, args.epochs, args.order, args.seed, &stop)?;
    files::save_model(&out, &file)?;
    eprintln!(
        "learned {} more samples; fields {:?}; wrote {}",
        data.len() * args.epochs,
        file.model.learner().n_fields(),
        out.display()
    );
    Ok(())
}
