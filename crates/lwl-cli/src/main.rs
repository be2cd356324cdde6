//! `lwl`: locally weighted learning from the command line.

mod algos;
mod bench_realtime;
mod demo;
mod eval;
mod figure8;
mod figure8_plot;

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
    /// Real-time benchmarks: `lwl bench realtime`, `lwl bench growth`.
    Bench(bench_realtime::BenchArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Eval(args) => eval::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Bench(args) => bench_realtime::run(&args),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
