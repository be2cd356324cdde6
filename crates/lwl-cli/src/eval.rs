//! `lwl eval`: the reproducible benchmark command.

use crate::algos::{self, Spec};
use anyhow::{Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use lwl::Learner;
use lwl::datasets::{
    CROSS_IRRELEVANT_SD, CrossBenchmark, CrossData, Dataset, irrelevant_input_rng,
};
use lwl::norm::column_std;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_pcg::Pcg64;
use serde::Serialize;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Order in which a fixed training set is presented.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Order {
    /// Reshuffled every epoch (seeded).
    Shuffle,
    /// File order, as a robot sees its data.
    Temporal,
}

/// Arguments of `lwl eval`.
#[derive(clap::Args, Debug, Clone)]
pub struct EvalArgs {
    /// Learner: lwpr.
    #[arg(long, default_value = "lwpr")]
    pub algo: String,
    /// Built-in benchmark: cross2d, cross10d or cross20d.
    #[arg(long)]
    pub dataset: Option<String>,
    /// Train on a fixed set of this many points (with --epochs).
    #[arg(long)]
    pub points: Option<usize>,
    /// Passes over the fixed training set (cross: default 20; CSV: default 1).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Train on this many fresh points instead of a fixed set.
    #[arg(long)]
    pub stream: Option<usize>,
    /// Training CSV file (with a header).
    #[arg(long)]
    pub train: Option<PathBuf>,
    /// Test CSV file (with a header).
    #[arg(long)]
    pub test: Option<PathBuf>,
    /// Target columns of the CSV files.
    #[arg(long, value_delimiter = ',')]
    pub targets: Vec<String>,
    /// Input columns of the CSV files (default: every column that is not a target).
    #[arg(long, value_delimiter = ',')]
    pub inputs: Vec<String>,
    /// Append this many irrelevant N(0, 0.05²) inputs to training and test data.
    #[arg(long, default_value_t = 0)]
    pub irrelevant: usize,
    /// Set norm_in / norm_out from the training data's standard deviations.
    #[arg(long)]
    pub normalize: bool,
    /// Presentation order of a fixed training set (default: shuffle; temporal for the
    /// memory-based lwr and lwpls, whose blocked cross-validation reads storage order as
    /// time and whose predictions do not depend on the order).
    #[arg(long, value_enum)]
    pub order: Option<Order>,
    /// Seed of every random choice (data, order, model).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Set a learner parameter by its documented name, e.g. --set init_d=50.
    #[arg(long = "set", value_parser = algos::parse_set)]
    pub sets: Vec<(String, String)>,
    /// Number of learning-curve points of a stream run.
    #[arg(long, default_value_t = 20)]
    pub checkpoints: usize,
    /// After training, time this many single update and prediction calls and report their
    /// latency percentiles.
    #[arg(long, default_value_t = 0)]
    pub latency: usize,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl EvalArgs {
    /// The presentation order: `--order`, else temporal for the memory-based learners
    /// and shuffled for the others.
    pub fn resolved_order(&self) -> Order {
        self.order.unwrap_or(if algos::MEMORY_BASED.contains(&self.algo.as_str()) {
            Order::Temporal
        } else {
            Order::Shuffle
        })
    }

    /// LWPR on a built-in cross data set: a fixed set of `points` × `epochs`, or a stream
    /// of `stream` points; everything else at its default.
    pub fn lwpr_cross(dataset: &str, seed: u64, sets: Vec<(String, String)>) -> EvalArgs {
        EvalArgs {
            algo: "lwpr".into(),
            dataset: Some(dataset.into()),
            points: None,
            epochs: None,
            stream: None,
            train: None,
            test: None,
            targets: vec![],
            inputs: vec![],
            irrelevant: 0,
            normalize: false,
            order: Some(Order::Shuffle),
            seed,
            sets,
            checkpoints: 20,
            latency: 0,
            json: false,
        }
    }
}

/// Latency percentiles of single calls, in µs.
#[derive(Debug, Clone, Serialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    pub mean: f64,
}

impl Percentiles {
    /// From per-call durations in µs.
    pub fn of(mut us: Vec<f64>) -> Percentiles {
        us.sort_by(f64::total_cmp);
        let at = |q: f64| us[((us.len() as f64 - 1.0) * q).round() as usize];
        let mean = us.iter().sum::<f64>() / us.len() as f64;
        Percentiles { p50: at(0.5), p99: at(0.99), p999: at(0.999), max: us[us.len() - 1], mean }
    }
}

/// Latency of single calls after training.
#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    pub calls: usize,
    pub update_us: Percentiles,
    pub predict_us: Percentiles,
}

/// One point of a learning curve.
#[derive(Debug, Clone, Serialize)]
pub struct CurvePoint {
    pub presentations: u64,
    pub nmse_mean: f64,
    pub nmse: Vec<f64>,
    pub n_rfs: Vec<usize>,
    pub mean_projections: Option<f64>,
}

/// What `lwl eval --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub algo: String,
    pub dataset: String,
    pub seed: u64,
    pub n_in: usize,
    pub n_out: usize,
    pub order: Option<Order>,
    pub irrelevant: usize,
    pub normalize: bool,
    pub params: Vec<(String, String)>,
    pub presentations: u64,
    pub n_test: usize,
    pub nmse: Vec<f64>,
    pub nmse_mean: f64,
    pub n_rfs: Vec<usize>,
    pub mean_projections: Option<f64>,
    pub train_s: f64,
    pub update_us: f64,
    pub predict_us: f64,
    pub curve: Vec<CurvePoint>,
    /// Learner-specific figures (see `Learner::diagnostics`).
    pub diagnostics: std::collections::BTreeMap<String, f64>,
    /// With `--latency N`: percentiles of N single update and prediction calls.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency: Option<Latency>,
}

/// Where training samples come from.
pub enum TrainSource {
    /// A fixed set presented `epochs` times.
    Fixed { data: Dataset, epochs: usize, order: Order },
    /// Fresh cross points, `count` of them, with `irrelevant` noise inputs appended.
    Stream { bench: Box<CrossBenchmark>, count: usize, irrelevant: usize, checkpoints: usize },
}

/// A benchmark problem: training source and test set.
pub struct Problem {
    pub name: String,
    pub train: TrainSource,
    pub test: Dataset,
}

impl Problem {
    pub fn n_in(&self) -> usize {
        self.test.n_in
    }

    pub fn n_out(&self) -> usize {
        self.test.n_out
    }

    /// Standard deviations of the training inputs and outputs (a stream is sampled).
    pub fn training_std(&self, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let sample;
        let data = match &self.train {
            TrainSource::Fixed { data, .. } => data,
            TrainSource::Stream { bench, irrelevant, .. } => {
                let mut b = (**bench).clone();
                let mut rng = Pcg64::seed_from_u64(seed ^ 0xA11);
                sample = b.training(10_000).with_noise_inputs(
                    *irrelevant,
                    CROSS_IRRELEVANT_SD,
                    &mut rng,
                );
                &sample
            }
        };
        (column_std(&data.x, data.n_in), column_std(&data.y, data.n_out))
    }
}

/// Builds the problem the arguments describe.
pub fn problem(args: &EvalArgs) -> Result<Problem> {
    if let Some(name) = &args.dataset {
        if args.train.is_some() || args.test.is_some() {
            bail!("give either --dataset or --train/--test, not both");
        }
        let mut cross = CrossData::named(name, args.seed, args.irrelevant)?;
        let test = cross.test();
        let train = match (args.stream, args.points) {
            (Some(_), Some(_)) => bail!("give either --stream or --points"),
            (Some(count), None) => TrainSource::Stream {
                bench: Box::new(cross.into_bench()),
                count,
                irrelevant: args.irrelevant,
                checkpoints: args.checkpoints.max(1),
            },
            (None, points) => {
                let data = cross.fixed(points.unwrap_or(500));
                TrainSource::Fixed {
                    data,
                    epochs: args.epochs.unwrap_or(20),
                    order: args.resolved_order(),
                }
            }
        };
        return Ok(Problem { name: name.clone(), train, test });
    }
    let (Some(train_path), Some(test_path)) = (&args.train, &args.test) else {
        bail!("give --dataset NAME or both --train A.csv and --test B.csv");
    };
    if args.targets.is_empty() {
        bail!("--targets is required with CSV files");
    }
    let mut noise_rng = irrelevant_input_rng(args.seed);
    let train_t = lwl::Table::from_csv_path(train_path)?;
    let test_t = lwl::Table::from_csv_path(test_path)?;
    let inputs: Vec<String> = if args.inputs.is_empty() {
        train_t.names.iter().filter(|n| !args.targets.contains(n)).cloned().collect()
    } else {
        args.inputs.clone()
    };
    let train = train_t.dataset(&inputs, &args.targets)?.with_noise_inputs(
        args.irrelevant,
        CROSS_IRRELEVANT_SD,
        &mut noise_rng,
    );
    let test = test_t.dataset(&inputs, &args.targets)?.with_noise_inputs(
        args.irrelevant,
        CROSS_IRRELEVANT_SD,
        &mut noise_rng,
    );
    if train.is_empty() || test.is_empty() {
        bail!("training and test files must hold at least one row each");
    }
    let name = train_path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    Ok(Problem {
        name,
        train: TrainSource::Fixed {
            data: train,
            epochs: args.epochs.unwrap_or(1),
            order: args.resolved_order(),
        },
        test,
    })
}

/// Predicts the whole test set; returns (nMSE per output, mean µs per prediction).
pub fn test(model: &dyn Learner, test: &Dataset) -> Result<(Vec<f64>, f64)> {
    let mut pred = vec![0.0; test.y.len()];
    let start = Instant::now();
    for (i, out) in pred.chunks_mut(test.n_out).enumerate() {
        model.predict(test.xi(i), out)?;
    }
    let us = start.elapsed().as_secs_f64() * 1e6 / test.len() as f64;
    Ok((lwl::metrics::nmse(&pred, &test.y, test.n_out), us))
}

fn curve_point(model: &dyn Learner, test_set: &Dataset, presentations: u64) -> Result<CurvePoint> {
    let (nmse, _) = test(model, test_set)?;
    Ok(CurvePoint {
        presentations,
        nmse_mean: lwl::metrics::mean(&nmse),
        nmse,
        n_rfs: model.n_fields(),
        mean_projections: model.mean_projections(),
    })
}

/// Trains `model` on the problem's source, recording a learning curve; returns
/// (presentations, time spent in `learn`, curve).
pub fn train(
    model: &mut dyn Learner,
    problem: &mut Problem,
    seed: u64,
    bar: &ProgressBar,
) -> Result<(u64, Duration, Vec<CurvePoint>)> {
    let mut spent = Duration::ZERO;
    let mut curve = Vec::new();
    let mut presented = 0u64;
    match &mut problem.train {
        TrainSource::Fixed { data, epochs, order } => {
            bar.set_length((*epochs * data.len()) as u64);
            let mut order_rng = Pcg64::seed_from_u64(seed ^ 0x0D0E_0000);
            let mut idx: Vec<usize> = (0..data.len()).collect();
            for _ in 0..*epochs {
                if *order == Order::Shuffle {
                    idx.shuffle(&mut order_rng);
                }
                let start = Instant::now();
                for &i in &idx {
                    model.learn(data.xi(i), data.yi(i))?;
                }
                spent += start.elapsed();
                presented += data.len() as u64;
                bar.set_position(presented);
                update_bar(bar, model, presented, spent);
                curve.push(curve_point(&*model, &problem.test, presented)?);
            }
        }
        TrainSource::Stream { bench, count, irrelevant, checkpoints } => {
            bar.set_length(*count as u64);
            let mut noise_rng = Pcg64::seed_from_u64(seed ^ 0x57E4_0000);
            let every = (*count).div_ceil(*checkpoints).max(1);
            let mut next_check = every;
            while (presented as usize) < *count {
                let chunk =
                    (next_check - presented as usize).min(1000).min(*count - presented as usize);
                let data = bench.training(chunk).with_noise_inputs(
                    *irrelevant,
                    CROSS_IRRELEVANT_SD,
                    &mut noise_rng,
                );
                let start = Instant::now();
                for i in 0..data.len() {
                    model.learn(data.xi(i), data.yi(i))?;
                }
                spent += start.elapsed();
                presented += chunk as u64;
                bar.set_position(presented);
                update_bar(bar, model, presented, spent);
                if presented as usize >= next_check || presented as usize == *count {
                    curve.push(curve_point(&*model, &problem.test, presented)?);
                    next_check += every;
                }
            }
        }
    }
    model.finish_training()?;
    Ok((presented, spent, curve))
}

fn update_bar(bar: &ProgressBar, model: &dyn Learner, presented: u64, spent: Duration) {
    let rate = presented as f64 / spent.as_secs_f64().max(1e-9);
    bar.set_message(format!("{rate:.0} samples/s, fields {:?}", model.n_fields()));
}

/// A progress bar on stderr, hidden for JSON output or short runs.
pub fn progress(hidden: bool) -> ProgressBar {
    if hidden {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}").expect("valid template"),
    );
    bar
}

/// Runs one evaluation and returns its report.
pub fn evaluate(args: &EvalArgs) -> Result<Report> {
    Ok(evaluate_model(args)?.0)
}

/// Runs one evaluation and returns its report and the trained model.
pub fn evaluate_model(args: &EvalArgs) -> Result<(Report, lwl::io::Model)> {
    let mut problem = problem(args)?;
    let normalization = args.normalize.then(|| problem.training_std(args.seed));
    let spec = Spec {
        algo: &args.algo,
        n_in: problem.n_in(),
        n_out: problem.n_out(),
        sets: &args.sets,
        normalization,
        seed: args.seed,
    };
    let mut trained = algos::build_model(&spec)?;
    let model = trained.learner_mut();
    let bar = progress(args.json);
    let (presentations, spent, curve) = train(model, &mut problem, args.seed, &bar)?;
    bar.finish_and_clear();
    let (nmse, predict_us) = test(&*model, &problem.test)?;
    let diagnostics = model.diagnostics().into_iter().collect();
    let (n_rfs, mean_projections) = (model.n_fields(), model.mean_projections());
    let latency = if args.latency > 0 {
        Some(measure_latency(model, &mut problem, args.latency, args.seed)?)
    } else {
        None
    };
    let report = Report {
        algo: args.algo.clone(),
        dataset: problem.name.clone(),
        seed: args.seed,
        n_in: problem.n_in(),
        n_out: problem.n_out(),
        order: matches!(problem.train, TrainSource::Fixed { .. }).then_some(args.resolved_order()),
        irrelevant: args.irrelevant,
        normalize: args.normalize,
        params: args.sets.clone(),
        presentations,
        n_test: problem.test.len(),
        nmse_mean: lwl::metrics::mean(&nmse),
        nmse,
        n_rfs,
        mean_projections,
        train_s: spent.as_secs_f64(),
        update_us: spent.as_secs_f64() * 1e6 / presentations.max(1) as f64,
        predict_us,
        curve,
        diagnostics,
        latency,
    };
    Ok((report, trained))
}

/// Times `calls` single updates (on fresh or recycled training samples) and `calls` single
/// predictions (cycling through the test set).
fn measure_latency(
    model: &mut dyn Learner,
    problem: &mut Problem,
    calls: usize,
    seed: u64,
) -> Result<Latency> {
    let data = match &mut problem.train {
        TrainSource::Fixed { data, .. } => data.clone(),
        TrainSource::Stream { bench, irrelevant, .. } => {
            let mut rng = Pcg64::seed_from_u64(seed ^ 0x1A7E);
            bench.training(calls).with_noise_inputs(*irrelevant, CROSS_IRRELEVANT_SD, &mut rng)
        }
    };
    let mut update = Vec::with_capacity(calls);
    for i in 0..calls {
        let k = i % data.len();
        let start = Instant::now();
        model.learn(data.xi(k), data.yi(k))?;
        update.push(start.elapsed().as_secs_f64() * 1e6);
    }
    let mut predict = Vec::with_capacity(calls);
    let mut y = vec![0.0; problem.test.n_out];
    for i in 0..calls {
        let k = i % problem.test.len();
        let start = Instant::now();
        model.predict(problem.test.xi(k), &mut y)?;
        predict.push(start.elapsed().as_secs_f64() * 1e6);
    }
    Ok(Latency { calls, update_us: Percentiles::of(update), predict_us: Percentiles::of(predict) })
}

/// Prints a readable summary.
pub fn print_summary(r: &Report) {
    println!(
        "{} on {} (seed {}), {} presentations, {} inputs, {} outputs",
        r.algo, r.dataset, r.seed, r.presentations, r.n_in, r.n_out
    );
    println!("  {:>14} {:>10} {:>22}", "presentations", "nMSE", "fields");
    for c in &r.curve {
        println!(
            "  {:>14} {:>10.5} {:>22}",
            c.presentations,
            c.nmse_mean,
            format!("{:?}", c.n_rfs)
        );
    }
    println!(
        "  nMSE per output: {}",
        r.nmse.iter().map(|v| format!("{v:.5}")).collect::<Vec<_>>().join(" ")
    );
    println!(
        "  nMSE mean {:.5}, fields {:?}, mean projections {}",
        r.nmse_mean,
        r.n_rfs,
        r.mean_projections.map_or("-".into(), |p| format!("{p:.2}"))
    );
    println!(
        "  training {:.2} s, {:.3} µs/update, {:.3} µs/prediction",
        r.train_s, r.update_us, r.predict_us
    );
}

/// `lwl eval`.
pub fn run(args: &EvalArgs) -> Result<()> {
    let report = evaluate(args)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_summary(&report);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_learners_store_csv_rows_in_file_order_unless_told_otherwise() {
        let mut args = EvalArgs::lwpr_cross("cross2d", 1, vec![]);
        args.order = None;
        assert_eq!(args.resolved_order(), Order::Shuffle);
        for algo in ["lwr", "lwpls"] {
            args.algo = algo.into();
            assert_eq!(args.resolved_order(), Order::Temporal);
        }
        args.order = Some(Order::Shuffle);
        assert_eq!(args.resolved_order(), Order::Shuffle);
    }
}
