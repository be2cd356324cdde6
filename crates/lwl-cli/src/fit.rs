//! `lwl fit`: learn a model from a CSV file and save it.

use crate::algos::{self, Spec};
use crate::eval::Order;
use crate::files;
use anyhow::{Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use lwl::Learner;
use lwl::datasets::Dataset;
use lwl::io::{Meta, ModelFile};
use lwl::norm::column_std;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_pcg::Pcg64;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Arguments of `lwl fit`.
#[derive(clap::Args, Debug, Clone)]
pub struct FitArgs {
    /// Learner: lwpr, rfwr, lwr or lwpls.
    #[arg(long, default_value = "lwpr")]
    pub algo: String,
    /// Training CSV file (with a header).
    #[arg(long)]
    pub data: PathBuf,
    /// Target columns.
    #[arg(long, value_delimiter = ',', required = true)]
    pub targets: Vec<String>,
    /// Input columns (default: every column that is not a target).
    #[arg(long, value_delimiter = ',')]
    pub inputs: Vec<String>,
    /// Set norm_in / norm_out from the data's standard deviations.
    #[arg(long)]
    pub normalize: bool,
    /// Passes over the data.
    #[arg(long, default_value_t = 1)]
    pub epochs: usize,
    /// Presentation order within each pass.
    #[arg(long, value_enum, default_value = "shuffle")]
    pub order: Order,
    /// Set a learner parameter by its documented name, e.g. --set init_d=50.
    #[arg(long = "set", value_parser = algos::parse_set)]
    pub sets: Vec<(String, String)>,
    /// Seed of the presentation order.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Model file to write: `.lwl` (binary) or `.json`.
    #[arg(long)]
    pub out: PathBuf,
}

/// The named columns of a table as a data set, with the input names resolved.
pub fn dataset(
    table: &lwl::Table,
    inputs: &[String],
    targets: &[String],
) -> Result<(Vec<String>, Dataset)> {
    let inputs: Vec<String> = if inputs.is_empty() {
        table.names.iter().filter(|n| !targets.contains(n)).cloned().collect()
    } else {
        inputs.to_vec()
    };
    if inputs.is_empty() {
        bail!("{}: no input columns left after the targets", table.source);
    }
    let data = table.dataset(&inputs, targets)?;
    if data.is_empty() {
        bail!("{}: no data rows", table.source);
    }
    Ok((inputs, data))
}

/// Presents `data` `epochs` times; stops early (with an error) on Ctrl-C.
pub fn learn(
    model: &mut dyn Learner,
    data: &Dataset,
    epochs: usize,
    order: Order,
    seed: u64,
    stop: &AtomicBool,
) -> Result<()> {
    let total = (epochs * data.len()) as u64;
    let bar = if total < 2000 { ProgressBar::hidden() } else { ProgressBar::new(total) };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}").expect("valid template"),
    );
    let mut rng = Pcg64::seed_from_u64(seed ^ 0x0D0E_0000);
    let mut idx: Vec<usize> = (0..data.len()).collect();
    let start = Instant::now();
    let mut done = 0u64;
    for _ in 0..epochs {
        if order == Order::Shuffle {
            idx.shuffle(&mut rng);
        }
        for &i in &idx {
            if stop.load(Ordering::Relaxed) {
                bar.abandon();
                return files::interrupted();
            }
            model.learn(data.xi(i), data.yi(i))?;
            done += 1;
            if done.is_multiple_of(512) {
                bar.set_position(done);
                let rate = done as f64 / start.elapsed().as_secs_f64().max(1e-9);
                bar.set_message(format!("{rate:.0} samples/s, fields {:?}", model.n_fields()));
            }
        }
    }
    model.finish_training()?;
    bar.finish_and_clear();
    Ok(())
}

/// `lwl fit`.
pub fn run(args: &FitArgs) -> Result<()> {
    files::check_model_path(&args.out)?;
    let stop = files::interrupt_flag();
    let table = files::read_table(&args.data)?;
    let (inputs, data) = dataset(&table, &args.inputs, &args.targets)?;
    let normalization =
        args.normalize.then(|| (column_std(&data.x, data.n_in), column_std(&data.y, data.n_out)));
    let spec = Spec {
        algo: &args.algo,
        n_in: data.n_in,
        n_out: data.n_out,
        sets: &args.sets,
        normalization,
        seed: args.seed,
    };
    let mut model = algos::build_model(&spec)?;
    let start = Instant::now();
    learn(model.learner_mut(), &data, args.epochs, args.order, args.seed, &stop)?;
    let secs = start.elapsed().as_secs_f64();
    let file =
        ModelFile { meta: Meta { input_names: inputs, output_names: args.targets.clone() }, model };
    files::save_model(&args.out, &file)?;
    eprintln!(
        "learned {} samples x {} epochs in {secs:.2} s; fields {:?}; wrote {}",
        data.len(),
        args.epochs,
        file.model.learner().n_fields(),
        args.out.display()
    );
    Ok(())
}
