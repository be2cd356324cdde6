//! `lwl`: locally weighted learning from the command line.

mod algos;
mod demo;
mod eval;
mod exp_lwpr;
mod exp_projection;
mod exp_rfwr;
mod experiment;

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
    /// Train LWPR on cross2d and print its learning curve.
    Demo(demo::DemoArgs),
    /// Reproduce a paper's experiment (lwpr-cross, rfwr-cross, rfwr-irrelevant, rfwr-shift,
    /// projection-mc).
    Experiment(experiment::ExperimentArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Eval(args) => eval::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Experiment(args) => experiment::run(&args),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
