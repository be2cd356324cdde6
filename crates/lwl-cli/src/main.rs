//! `lwl`: locally weighted learning from the command line.

mod algos;
mod bench_realtime;
mod convert;
mod dataset;
mod demo;
mod eval;
mod exp_lwpr;
mod exp_projection;
mod exp_rfwr;
mod exp_rfwr_oracle;
mod experiment;
mod figure8;
mod figure8_plot;
mod files;
mod fit;
mod inspect;
mod plot;
mod predict;
mod update;

use clap::{Parser, Subcommand};

/// Locally weighted learning (LWPR and friends) from the command line.
#[derive(Parser)]
#[command(name = "lwl", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train and test a learner on a benchmark or on CSV files; print the figures.
    Eval(Box<eval::EvalArgs>),
    /// Write a built-in benchmark's training and test sets as CSV files.
    Dataset(dataset::DatasetArgs),
    /// Train LWPR on cross2d, print its learning curve and plot it.
    Demo(demo::DemoArgs),
    /// Learn a model from a CSV file and save it (.lwl or .json).
    Fit(fit::FitArgs),
    /// Continue learning a saved model on more data; write it back atomically.
    Update(update::UpdateArgs),
    /// Predict every row of a CSV file with a saved model.
    Predict(predict::PredictArgs),
    /// Show what a model file holds.
    Inspect(inspect::InspectArgs),
    /// Convert between .lwl and .json, or import an LWPR C library file.
    Convert(convert::ConvertArgs),
    /// Plot a learning curve or a 2-D model's receptive fields (PNG or SVG).
    Plot(plot::PlotArgs),
    /// Reproduce a paper's experiment (lwpr-cross, rfwr-cross, rfwr-irrelevant, rfwr-shift,
    /// rfwr-cross-oracle, rfwr-irrelevant-oracle, projection-mc).
    Experiment(experiment::ExperimentArgs),
    /// Real-time benchmarks: `lwl bench realtime`, `lwl bench growth`.
    Bench(bench_realtime::BenchArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Eval(args) => eval::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Dataset(args) => dataset::run(&args),
        Command::Experiment(args) => experiment::run(&args),
        Command::Fit(args) => fit::run(&args),
        Command::Update(args) => update::run(&args),
        Command::Predict(args) => predict::run(&args),
        Command::Inspect(args) => inspect::run(&args),
        Command::Convert(args) => convert::run(&args),
        Command::Plot(args) => plot::run(&args),
        Command::Bench(args) => bench_realtime::run(&args),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
