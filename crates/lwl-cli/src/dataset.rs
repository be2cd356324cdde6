//! `lwl dataset`: writes a built-in benchmark instance as CSV files, exactly the data
//! `lwl eval --dataset` trains and tests on, so other tools can be compared on it.

use anyhow::Result;
use lwl::datasets::{CrossData, Dataset};
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `lwl dataset`.
#[derive(clap::Args, Debug, Clone)]
pub struct DatasetArgs {
    /// Built-in benchmark: cross2d, cross10d or cross20d.
    #[arg(long)]
    pub dataset: String,
    /// Number of points of the fixed training set.
    #[arg(long, default_value_t = 500)]
    pub points: usize,
    /// Append this many irrelevant N(0, 0.05²) inputs to training and test data.
    #[arg(long, default_value_t = 0)]
    pub irrelevant: usize,
    /// Seed, as given to `lwl eval`.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Training CSV file to write (atomically).
    #[arg(long)]
    pub train_out: PathBuf,
    /// Test CSV file to write (atomically).
    #[arg(long)]
    pub test_out: PathBuf,
}

/// CSV text of `data`: columns `x1..xn`, then `y` (or `y1..ym`), full precision.
fn csv_text(data: &Dataset) -> Result<Vec<u8>> {
    let mut header: Vec<String> = (1..=data.n_in).map(|i| format!("x{i}")).collect();
    if data.n_out == 1 {
        header.push("y".into());
    } else {
        header.extend((1..=data.n_out).map(|j| format!("y{j}")));
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(&header)?;
    let mut row: Vec<String> = Vec::with_capacity(header.len());
    for i in 0..data.len() {
        row.clear();
        // `Display` of f64 prints the shortest text that parses back to the same bits.
        row.extend(data.xi(i).iter().chain(data.yi(i)).map(|v| v.to_string()));
        w.write_record(&row)?;
    }
    w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))
}

/// `lwl dataset`.
pub fn run(args: &DatasetArgs) -> Result<()> {
    let mut cross = CrossData::named(&args.dataset, args.seed, args.irrelevant)?;
    let test = csv_text(&cross.test())?;
    let train = csv_text(&cross.fixed(args.points))?;
    lwl::io::write_atomically(&args.train_out, |f| f.write_all(&train))?;
    lwl::io::write_atomically(&args.test_out, |f| f.write_all(&test))?;
    Ok(())
}
