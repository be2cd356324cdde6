//! The experiments of Schaal & Atkeson, *Constructive Incremental Learning From Only Local
//! Information*, §4.1-4.3: the cross function with its penalty sweep (Figure 5b),
//! irrelevant inputs (Figure 6) and shifting input distributions (Figure 8).

use crate::experiment::{ExperimentArgs, Output, mean_sd};
use anyhow::Result;
use lwl::datasets::{self, CrossBenchmark, CrossDim, Dataset};
use lwl::learner::ParamText;
use lwl::rfwr::{Rfwr, RfwrParams};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;
use serde_json::json;
use std::fmt::Write;

/// §4.1's settings: `M_def = 5I` (`D = 25I`), `w_gen = 0.1`, `w_prune = 0.9`, then the
/// user's `--set` overrides.
pub(crate) fn paper_params(
    args: &ExperimentArgs,
    n_in: usize,
    penalty: f64,
    seed: u64,
    extra: impl FnOnce(RfwrParams) -> RfwrParams,
) -> Result<RfwrParams> {
    let base =
        RfwrParams::new(n_in, 1).init_d(25.0).penalty(penalty).w_gen(0.1).w_prune(0.9).seed(seed);
    let mut params = extra(base);
    for (k, v) in &args.sets {
        params.set_text(k, v)?;
    }
    Ok(params)
}

/// The `--set` overrides of a run, for its header (`""` without any), so a printed table
/// never names a setting the run did not use.
pub(crate) fn overrides(args: &ExperimentArgs) -> String {
    if args.sets.is_empty() {
        return String::new();
    }
    let sets: Vec<String> = args.sets.iter().map(|(k, v)| format!("{k}={v}")).collect();
    format!("; overridden by --set {}", sets.join(" "))
}

pub(crate) fn nmse(model: &Rfwr, test: &Dataset) -> Result<f64> {
    let mut pred = vec![0.0; test.len()];
    for (i, p) in pred.iter_mut().enumerate() {
        model.predict(test.xi(i), std::slice::from_mut(p))?;
    }
    Ok(lwl::metrics::nmse(&pred, &test.y, 1)[0])
}

/// Trains for `epochs` reshuffled passes (the order generator matches `lwl eval`), calling
/// `each` after every epoch.
pub(crate) fn train_epochs(
    model: &mut Rfwr,
    data: &Dataset,
    epochs: usize,
    seed: u64,
    mut each: impl FnMut(&Rfwr) -> Result<()>,
) -> Result<()> {
    let mut order_rng = Pcg64::seed_from_u64(seed ^ 0x0D0E_0000);
    let mut idx: Vec<usize> = (0..data.len()).collect();
    let mut y_pred = [0.0];
    for _ in 0..epochs {
        idx.shuffle(&mut order_rng);
        for &i in &idx {
            model.update(data.xi(i), data.yi(i), &mut y_pred)?;
        }
        each(model)?;
    }
    Ok(())
}

/// Epochs shown in the readable tables.
fn shown_epochs(epochs: usize) -> Vec<usize> {
    let mut v: Vec<usize> = [1, 2, 5, 10, 20, 30, 40, 50, 100, 200, 500, 1000]
        .into_iter()
        .filter(|e| *e < epochs)
        .collect();
    v.push(epochs);
    v
}

/// `rfwr-cross`: one run at `γ = 1e-7` plus the sweep over `γ`.
pub fn cross(args: &ExperimentArgs) -> Result<Output> {
    let epochs = args.epochs.unwrap_or(50).max(1);
    let trials = args.trials.unwrap_or(10).max(1);
    let run_one = |penalty: f64, seed: u64| -> Result<(Vec<f64>, Vec<usize>)> {
        let mut bench = CrossBenchmark::new(CrossDim::D2, seed);
        let train = bench.training(500);
        let test = bench.test();
        let mut model = paper_params(args, 2, penalty, seed, |p| p)?.build()?;
        let (mut curve, mut fields) = (Vec::new(), Vec::new());
        train_epochs(&mut model, &train, epochs, seed, |m| {
            curve.push(nmse(m, &test)?);
            fields.push(m.n_fields());
            Ok(())
        })?;
        Ok((curve, fields))
    };
    let (curve, fields) = run_one(1e-7, args.seed)?;
    let mut text = String::new();
    writeln!(
        text,
        "rfwr-cross: 500 noisy points of the cross function, {epochs} epochs, D_def = 25 I, \
         gamma = 1e-7, w_gen 0.1, w_prune 0.9 (seed {}){}",
        args.seed,
        overrides(args)
    )?;
    writeln!(text, "paper: nMSE 0.02 after 50 epochs; 16 fields after 1 epoch, 48 after 50")?;
    writeln!(text, "{:>8} {:>10} {:>8}", "epoch", "nMSE", "fields")?;
    for e in shown_epochs(epochs) {
        writeln!(text, "{:>8} {:>10.4} {:>8}", e, curve[e - 1], fields[e - 1])?;
    }
    let penalties = [1e-6, 1e-7, 1e-8, 1e-10];
    let mut sweep = Vec::new();
    writeln!(
        text,
        "\npenalty sweep (Figure 5b): mean ± sd over {trials} trials (seeds {}..)",
        args.seed
    )?;
    writeln!(text, "{:>8} {:>8} {:>20} {:>16}", "gamma", "epoch", "nMSE", "fields")?;
    for &penalty in &penalties {
        let mut curves = Vec::new();
        let mut counts = Vec::new();
        for t in 0..trials {
            let (c, f) = run_one(penalty, args.seed + t as u64)?;
            curves.push(c);
            counts.push(f);
        }
        let per_epoch = |k: usize| {
            let n: Vec<f64> = curves.iter().map(|c| c[k]).collect();
            let f: Vec<f64> = counts.iter().map(|c| c[k] as f64).collect();
            (mean_sd(&n), mean_sd(&f))
        };
        let stats: Vec<_> = (0..epochs).map(per_epoch).collect();
        for e in shown_epochs(epochs) {
            let ((nm, ns), (fm, fs)) = stats[e - 1];
            writeln!(
                text,
                "{:>8.0e} {:>8} {:>11.4} ± {:<6.4} {:>7.1} ± {:<5.1}",
                penalty, e, nm, ns, fm, fs
            )?;
        }
        sweep.push(json!({
            "penalty": penalty,
            "nmse_mean": stats.iter().map(|s| s.0.0).collect::<Vec<_>>(),
            "nmse_sd": stats.iter().map(|s| s.0.1).collect::<Vec<_>>(),
            "n_rfs_mean": stats.iter().map(|s| s.1.0).collect::<Vec<_>>(),
            "n_rfs_sd": stats.iter().map(|s| s.1.1).collect::<Vec<_>>(),
        }));
    }
    let json = json!({
        "experiment": "rfwr-cross",
        "seed": args.seed,
        "epochs": epochs,
        "trials": trials,
        "run": { "penalty": 1e-7, "nmse": curve, "n_rfs": fields },
        "sweep": sweep,
        "paper": { "nmse": 0.02, "n_rfs_epoch1": 16, "n_rfs": 48 },
        "summary": {
            "nmse": curve[epochs - 1],
            "n_rfs": fields[epochs - 1],
            "n_rfs_epoch1": fields[0],
        },
    });
    Ok(Output { json, text })
}

/// A walk with `N(0, step²)` increments reflected into `[-0.1, 0.1]`.
fn brownian(state: &mut f64, rng: &mut Pcg64, step: &Normal<f64>) -> f64 {
    let mut v = *state + step.sample(rng);
    if v > 0.1 {
        v = 0.2 - v;
    }
    if v < -0.1 {
        v = -0.2 - v;
    }
    *state = v.clamp(-0.1, 0.1);
    *state
}

/// The three irrelevant inputs of §4.2 for input `x1`: a near-constant `N(0.1, 0.001)`, a
/// Brownian walk in `[-0.1, 0.1]`, and `x1 + N(0, 0.0025)` (second arguments are variances).
struct Irrelevant {
    constant: Normal<f64>,
    copy_noise: Normal<f64>,
    step: Normal<f64>,
    walk: f64,
}

impl Irrelevant {
    fn new() -> Self {
        Irrelevant {
            constant: Normal::new(0.1, 0.001f64.sqrt()).expect("valid"),
            copy_noise: Normal::new(0.0, 0.05).expect("valid"),
            step: Normal::new(0.0, 0.02).expect("valid"),
            walk: 0.0,
        }
    }

    fn row(&mut self, x1: f64, x2: f64, offset: f64, rng: &mut Pcg64) -> [f64; 5] {
        let c = self.constant.sample(rng);
        let b = brownian(&mut self.walk, rng, &self.step);
        let copy = x1 + self.copy_noise.sample(rng);
        [x1, x2, c + offset, b + offset, copy + offset]
    }
}

/// The input of Test1 at grid point `(x1, x2)`: the irrelevant inputs at the values of
/// their training distributions' means — the constant at 0.1, the walk at 0 (the centre of
/// `[-0.1, 0.1]`), the copy at `x1` (without its noise). §4.2 says only that Test1 predicts
/// "by using only the regression coefficients of the relevant inputs, i.e., β_0, β_1, β_2, on
/// the same 1681 point test set as in the experiment of Section 4.1", a 2-D set: the local
/// models drop `β_3..β_5`, and the activations, which need all five inputs, see these noise-free
/// typical values. (Fresh irrelevant inputs without the offset are Test2's "no offset"
/// variant.)
pub(crate) fn test1_row(x1: f64, x2: f64) -> [f64; 5] {
    [x1, x2, 0.1, 0.0, x1]
}

/// Experiment-only ridge learning rate `α_r` of `rfwr-irrelevant` (the paper gives none).
/// The library default (1e-3) leaves the ridges where they started: eq. 21 is `O(1/W)`.
/// Measured over 10 trials on the stream (docs/rfwr.md): 0.1, 0.3, 1 and 3 all move the
/// ridges as §4.2 says; 0.3 gave the smallest irrelevant coefficients.
const IRRELEVANT_RIDGE_RATE: f64 = 0.3;

/// Inputs of `rfwr-irrelevant`, in the order of the model's inputs.
const IRRELEVANT_INPUTS: [&str; 5] = ["x1", "x2", "constant", "walk", "copy of x1"];

/// Per-field statistics of one input (or of the constant term, last) over all trials.
#[derive(Default)]
struct InputStats {
    beta: Vec<f64>,
    ridge: Vec<f64>,
    d: Vec<f64>,
}

/// `rfwr-irrelevant`: §4.2, Figure 6.
///
/// Protocol: the paper says only that, apart from the three extra inputs and the lower
/// noise, "training data was generated uniformly by the function (20)", and one extra input
/// is a Brownian walk, a signal in time. By default every epoch is 500 **fresh** samples (the
/// walk continues), so the pre-update error `e_cv` of eqs. 16-17 and 21 is the error on a
/// sample the field has not learned — what the leave-one-out approximation assumes.
/// `--points N` instead re-presents one fixed set of `N` points in every epoch, the protocol
/// of §4.1: there each point is seen again after the field has fitted it, `e_cv` becomes a
/// training error, and eq. 21 shrinks *every* ridge (docs/rfwr.md measures both).
pub fn irrelevant(args: &ExperimentArgs) -> Result<Output> {
    irrelevant_with(args, "rfwr-irrelevant", |model, _| Ok(model))
}

/// [`irrelevant`] with every trained model passed through `transform` (given the samples
/// it was trained on) before the tests; `name` labels the output.
pub(crate) fn irrelevant_with(
    args: &ExperimentArgs,
    name: &str,
    mut transform: impl FnMut(Rfwr, &Dataset) -> Result<Rfwr>,
) -> Result<Output> {
    let epochs = args.epochs.unwrap_or(IRRELEVANT_EPOCHS).max(1);
    let trials = args.trials.unwrap_or(10).max(1);
    let fixed = args.points.map(|n| n.max(1));
    let (mut test1, mut test2, mut test2_masked) = (Vec::new(), Vec::new(), Vec::new());
    let mut test1_restricted = Vec::new();
    let mut test2_split: [Vec<f64>; 4] = Default::default();
    let (mut fields, mut reinit) = (Vec::new(), Vec::new());
    let mut stats: [InputStats; 6] = Default::default();
    let mut coupling = Vec::new();
    for t in 0..trials {
        let seed = args.seed + t as u64;
        let mut rng = Pcg64::seed_from_u64(seed ^ 0x1AA0_0000);
        let noise = Normal::new(0.0, 0.05).expect("valid");
        let mut inputs = Irrelevant::new();
        let mut sample = |rng: &mut Pcg64| {
            let (x1, x2) = (rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0));
            let row = inputs.row(x1, x2, 0.0, rng);
            (row, datasets::cross(x1, x2) + noise.sample(rng))
        };
        let params = paper_params(args, 5, 1e-7, seed, |p| {
            p.init_ridge(0.25).update_ridge(true).ridge_rate(IRRELEVANT_RIDGE_RATE)
        })?;
        let mut model = params.build()?;
        let mut train = Dataset::new(5, 1);
        match fixed {
            Some(n) => {
                for _ in 0..n {
                    let (row, y) = sample(&mut rng);
                    train.push(&row, &[y]);
                }
                train_epochs(&mut model, &train, epochs, seed, |_| Ok(()))?;
            }
            None => {
                let mut y_pred = [0.0];
                for _ in 0..epochs * 500 {
                    let (row, y) = sample(&mut rng);
                    model.update(&row, &[y], &mut y_pred)?;
                    train.push(&row, &[y]);
                }
            }
        }
        let model = transform(model, &train)?;
        // Test1: the grid with the irrelevant inputs at their typical values, predicting
        // with beta_0, beta_1, beta_2 only. Test2: fresh irrelevant inputs offset by +0.1,
        // full prediction; "masked" is Test2's inputs with Test1's coefficients, i.e. what
        // the offset does through the activations alone.
        let (mut p1, mut p2, mut pm, mut target) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        // Test1 read as the model restricted to x1, x2: activations without the irrelevant
        // inputs too (as if every field saw them at its centre).
        let mut p1r = Vec::new();
        // split[0]: Test2's fresh irrelevant inputs without the offset; split[k]: the offset
        // on irrelevant input k only.
        let mut split: [Vec<f64>; 4] = Default::default();
        let mut test_inputs = Irrelevant::new();
        let use_input = [true, true, false, false, false];
        for i in 0..41 {
            for j in 0..41 {
                let (x1, x2) = (-1.0 + 0.05 * i as f64, -1.0 + 0.05 * j as f64);
                let mut y = [0.0];
                model.predict_with_inputs(&test1_row(x1, x2), &use_input, &mut y)?;
                p1.push(y[0]);
                model.predict_on_inputs(&test1_row(x1, x2), &use_input, &mut y)?;
                p1r.push(y[0]);
                // The irrelevant inputs are drawn once; the variants of Test2 add the
                // offset to all, none or one of them (same draws, so they are comparable).
                let fresh = test_inputs.row(x1, x2, 0.0, &mut rng);
                let mut row = fresh;
                for v in &mut row[2..] {
                    *v += 0.1;
                }
                model.predict(&row, &mut y)?;
                p2.push(y[0]);
                model.predict_with_inputs(&row, &use_input, &mut y)?;
                pm.push(y[0]);
                for (k, p) in split.iter_mut().enumerate() {
                    let mut r = fresh;
                    if k > 0 {
                        r[1 + k] += 0.1;
                    }
                    model.predict(&r, &mut y)?;
                    p.push(y[0]);
                }
                target.push(datasets::cross(x1, x2));
            }
        }
        test1.push(lwl::metrics::nmse(&p1, &target, 1)[0]);
        test1_restricted.push(lwl::metrics::nmse(&p1r, &target, 1)[0]);
        test2.push(lwl::metrics::nmse(&p2, &target, 1)[0]);
        test2_masked.push(lwl::metrics::nmse(&pm, &target, 1)[0]);
        for (acc, p) in test2_split.iter_mut().zip(&split) {
            acc.push(lwl::metrics::nmse(p, &target, 1)[0]);
        }
        fields.push(model.n_fields() as f64);
        reinit.push(model.stats().reinitialised as f64);
        for f in model.fields() {
            for (i, s) in stats.iter_mut().enumerate() {
                s.beta.push(f.beta[i]);
                s.ridge.push(f.ridge[i]);
                if i < 5 {
                    s.d.push(f.metric.d_at(i, i));
                }
            }
            coupling.push(f.metric.d_at(0, 4) / (f.metric.d_at(0, 0) * f.metric.d_at(4, 4)).sqrt());
        }
    }
    let (t1m, t1s) = mean_sd(&test1);
    let (t2m, t2s) = mean_sd(&test2);
    let (tmm, tms) = mean_sd(&test2_masked);
    let (trm, trs) = mean_sd(&test1_restricted);
    let abs: Vec<f64> = stats[2..5].iter().flat_map(|s| s.beta.iter().map(|v| v.abs())).collect();
    let (abs_m, abs_s) = mean_sd(&abs);
    let protocol = match fixed {
        Some(n) => format!("one fixed set of {n} points re-presented every epoch"),
        None => "500 fresh samples per epoch".to_string(),
    };
    let mut text = String::new();
    writeln!(
        text,
        "{name}: cross function + 3 irrelevant inputs, noise N(0, 0.0025), ridge \
         initialised at 0.25, ridge_rate {IRRELEVANT_RIDGE_RATE}; {protocol}; \
         {epochs} epochs (paper: 1000), {trials} trials (seeds {}..){}",
        args.seed,
        overrides(args)
    )?;
    writeln!(text, "{:>44} {:>10} {:>10}", "", "mean", "sd")?;
    writeln!(text, "{:>44} {:>10.4} {:>10.4}", "Test1 nMSE (beta_0..beta_2 only)", t1m, t1s)?;
    writeln!(text, "{:>44} {:>10.4} {:>10.4}", "Test2 nMSE (irrelevant inputs +0.1)", t2m, t2s)?;
    writeln!(
        text,
        "{:>44} {:>10.4} {:>10.4}",
        "Test2 inputs, beta_0..beta_2 only (activations)", tmm, tms
    )?;
    writeln!(text, "{:>44} {:>10.2}", "Test2 / Test1", t2m / t1m)?;
    writeln!(
        text,
        "{:>44} {:>10.4} {:>10.4}  (Test2 / it: {:.2})",
        "Test1 read as the model on x1, x2 alone",
        trm,
        trs,
        t2m / trm
    )?;
    let split_names = ["no offset", "offset on constant only", "on walk only", "on copy only"];
    let split_stats: Vec<(f64, f64)> = test2_split.iter().map(|v| mean_sd(v)).collect();
    for (name, (m, sd)) in split_names.iter().zip(&split_stats) {
        writeln!(
            text,
            "{:>44} {:>10.4} {:>10.4}  ({:.2} x Test1)",
            format!("Test2, {name}"),
            m,
            sd,
            m / t1m
        )?;
    }
    writeln!(text, "{:>44} {:>10.4} {:>10.4}", "|irrelevant beta|", abs_m, abs_s)?;
    writeln!(
        text,
        "{:>22} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "per field, input", "beta mean", "beta sd", "|beta|", "ridge r", "D_ii", "sd D_ii"
    )?;
    let mut per_input = Vec::new();
    for (i, s) in stats.iter().enumerate() {
        let name = IRRELEVANT_INPUTS.get(i).copied().unwrap_or("constant term");
        let (bm, bs) = mean_sd(&s.beta);
        let babs = lwl::metrics::mean(&s.beta.iter().map(|v| v.abs()).collect::<Vec<_>>());
        let rm = mean_sd(&s.ridge).0;
        let (dm, dsd) = if s.d.is_empty() { (f64::NAN, f64::NAN) } else { mean_sd(&s.d) };
        writeln!(
            text,
            "{:>22} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>10.1} {:>10.1}",
            name, bm, bs, babs, rm, dm, dsd
        )?;
        per_input.push(json!({
            "input": name, "beta_mean": bm, "beta_sd": bs, "abs_beta": babs,
            "ridge_mean": rm, "d_mean": if s.d.is_empty() { None } else { Some(dm) },
            "d_sd": if s.d.is_empty() { None } else { Some(dsd) },
        }));
    }
    let (cm, cs) = mean_sd(&coupling);
    writeln!(text, "{:>44} {:>10.3} {:>10.3}", "D(x1, copy) / sqrt(D_11 D_copy)", cm, cs)?;
    writeln!(text, "{:>44} {:>10.1}", "fields", mean_sd(&fields).0)?;
    writeln!(text, "{:>44} {:>10.1}", "re-initialisations", mean_sd(&reinit).0)?;
    let names = ["beta_3 (constant)", "beta_4 (brownian)", "beta_5 (copy of x)"];
    let coef_json: Vec<_> = names
        .iter()
        .zip(&stats[2..5])
        .map(|(name, s)| {
            let (m, sd) = mean_sd(&s.beta);
            json!({ "name": name, "mean": m, "sd": sd })
        })
        .collect();
    let json = json!({
        "experiment": name,
        "seed": args.seed,
        "epochs": epochs,
        "trials": trials,
        "protocol": if fixed.is_some() { "fixed" } else { "stream" },
        "fixed_points": fixed,
        "test1_nmse": test1,
        "test2_nmse": test2,
        "test2_masked_nmse": test2_masked,
        "test1_restricted_nmse": test1_restricted,
        "test2_split": split_names.iter().zip(&split_stats).map(|(n, (m, sd))| {
            json!({ "variant": n, "nmse_mean": m, "nmse_sd": sd, "to_test1": m / t1m })
        }).collect::<Vec<_>>(),
        "irrelevant_coefficients": coef_json,
        "per_input": per_input,
        "ridge_mean_per_input": stats[..5].iter().map(|s| mean_sd(&s.ridge).0).collect::<Vec<_>>(),
        "x1_copy_metric_correlation": cm,
        "n_rfs": fields,
        "reinitialised": reinit,
        "summary": {
            "test1_nmse": t1m,
            "test1_nmse_sd": t1s,
            "test2_nmse": t2m,
            "test2_nmse_sd": t2s,
            "test2_masked_nmse": tmm,
            "test2_to_test1": t2m / t1m,
            "test1_restricted_nmse": trm,
            "irrelevant_abs_beta": abs_m,
            "irrelevant_abs_beta_sd": abs_s,
        },
    });
    Ok(Output { json, text })
}

/// Default epochs of `rfwr-irrelevant` (the paper's 1000 take ~10× longer for the same
/// picture; `--epochs 1000` runs them).
const IRRELEVANT_EPOCHS: usize = 100;

/// The x1 ranges of T1, T2, T3 (§4.3).
const REGIONS: [(f64, f64); 3] = [(-1.0, -0.2), (-0.4, 0.4), (0.2, 1.0)];

fn region_test(seen: &[usize]) -> Dataset {
    let mut d = Dataset::new(2, 1);
    for i in 0..41 {
        for j in 0..41 {
            let (x1, x2) = (-1.0 + 0.05 * i as f64, -1.0 + 0.05 * j as f64);
            let inside = seen.iter().any(|&r| {
                let (lo, hi) = REGIONS[r];
                x1 >= lo - 1e-9 && x1 <= hi + 1e-9
            });
            if inside {
                d.push(&[x1, x2], &[datasets::cross(x1, x2)]);
            }
        }
    }
    d
}

/// Forgetting annealing rate of `rfwr-shift` (library default 0.9999).
const SHIFT_TAU_LAMBDA: f64 = 0.999;
/// Growth guard of `rfwr-shift` (library default 10): no field larger than `D_def`.
const SHIFT_MAX_GROWTH: f64 = 1.0;

/// `rfwr-shift`: §4.3, Figure 8. The paper chooses "all parameters as in 4.1" and gives no
/// forgetting schedule; we run it with a long memory (`tau_lambda = 0.999`, so `λ` reaches
/// `final_lambda` within a few thousand updates instead of the library's ~10⁵: with the
/// library schedule a field's memory is still ~500 updates after the 10⁴ it receives in a
/// phase, and fields at the overlap re-fit to the new region) and no field growth beyond
/// `D_def` (`max_growth = 1`: fields that grow along the flat directions of T1 reach into
/// T2). `--set` overrides both (docs/rfwr.md reports the library defaults too).
pub fn shift(args: &ExperimentArgs) -> Result<Output> {
    let points = args.points.unwrap_or(50_000).max(1);
    let trials = args.trials.unwrap_or(10).max(1);
    let checkpoints = 10;
    let tests: Vec<Dataset> = (0..3).map(|r| region_test(&[r])).collect();
    let seen_tests: Vec<Dataset> =
        (0..3).map(|p| region_test(&(0..=p).collect::<Vec<_>>())).collect();
    let mut after_learned = vec![Vec::new(); 3];
    let mut after_t3 = vec![Vec::new(); 3];
    // by_phase[p][r]: nMSE on region r after phase p.
    let mut by_phase = vec![vec![Vec::new(); 3]; 3];
    let mut all_after_t3 = Vec::new();
    let mut curves: Vec<Vec<f64>> = Vec::new();
    let mut counts: Vec<Vec<f64>> = Vec::new();
    for t in 0..trials {
        let seed = args.seed + t as u64;
        let mut rng = Pcg64::seed_from_u64(seed ^ 0x5A1F_0000);
        let noise = Normal::new(0.0, 0.1).expect("valid");
        let mut model = paper_params(args, 2, 1e-7, seed, |p| {
            p.tau_lambda(SHIFT_TAU_LAMBDA).max_growth(SHIFT_MAX_GROWTH)
        })?
        .build()?;
        let (mut curve, mut count) = (Vec::new(), Vec::new());
        let mut y_pred = [0.0];
        for (phase, &(lo, hi)) in REGIONS.iter().enumerate() {
            for k in 0..points {
                let x1 = rng.random_range(lo..hi);
                let x2 = rng.random_range(-1.0..1.0);
                let y = datasets::cross(x1, x2) + noise.sample(&mut rng);
                model.update(&[x1, x2], &[y], &mut y_pred)?;
                if (k + 1) % (points / checkpoints).max(1) == 0 {
                    curve.push(nmse(&model, &seen_tests[phase])?);
                    count.push(model.n_fields() as f64);
                }
            }
            after_learned[phase].push(nmse(&model, &tests[phase])?);
            for r in 0..=phase {
                by_phase[phase][r].push(nmse(&model, &tests[r])?);
            }
        }
        for r in 0..3 {
            after_t3[r].push(nmse(&model, &tests[r])?);
        }
        all_after_t3.push(nmse(&model, &seen_tests[2])?);
        curves.push(curve);
        counts.push(count);
    }
    let learned: Vec<(f64, f64)> = after_learned.iter().map(|v| mean_sd(v)).collect();
    let final_: Vec<(f64, f64)> = after_t3.iter().map(|v| mean_sd(v)).collect();
    let (all_m, all_s) = mean_sd(&all_after_t3);
    let mean_learned = lwl::metrics::mean(&learned.iter().map(|v| v.0).collect::<Vec<_>>());
    let mut text = String::new();
    writeln!(
        text,
        "rfwr-shift: {points} points on each of T1 = x1 in (-1,-0.2), T2 = (-0.4,0.4), \
         T3 = (0.2,1), in turn; {trials} trials (seeds {}..); tau_lambda {SHIFT_TAU_LAMBDA}, \
         max_growth {SHIFT_MAX_GROWTH}{}",
        args.seed,
        overrides(args)
    )?;
    writeln!(
        text,
        "{:>8} {:>24} {:>24} {:>6}",
        "region", "nMSE right after learned", "nMSE after T3", "ratio"
    )?;
    let region_ratio: Vec<f64> = (0..3).map(|r| final_[r].0 / learned[r].0).collect();
    for r in 0..3 {
        writeln!(
            text,
            "{:>8} {:>15.4} ± {:<6.4} {:>15.4} ± {:<6.4} {:>6.2}",
            format!("T{}", r + 1),
            learned[r].0,
            learned[r].1,
            final_[r].0,
            final_[r].1,
            region_ratio[r]
        )?;
    }
    writeln!(
        text,
        "T1∪T2∪T3 after T3: {all_m:.4} ± {all_s:.4} (ratio to the mean right-after value {:.2})",
        all_m / mean_learned
    )?;
    writeln!(text, "\nper trial: nMSE right after learned / after T3, per region; union after T3")?;
    writeln!(
        text,
        "{:>6} {:>17} {:>17} {:>17} {:>8} {:>6}",
        "seed", "T1", "T2", "T3", "union", "ratio"
    )?;
    let mut per_trial = Vec::new();
    for t in 0..trials {
        let learned_t: Vec<f64> = (0..3).map(|r| after_learned[r][t]).collect();
        let final_t: Vec<f64> = (0..3).map(|r| after_t3[r][t]).collect();
        let ratio = all_after_t3[t] / lwl::metrics::mean(&learned_t);
        let cell = |r: usize| format!("{:.4} / {:.4}", learned_t[r], final_t[r]);
        writeln!(
            text,
            "{:>6} {:>17} {:>17} {:>17} {:>8.4} {:>6.2}",
            args.seed + t as u64,
            cell(0),
            cell(1),
            cell(2),
            all_after_t3[t],
            ratio
        )?;
        per_trial.push(json!({
            "seed": args.seed + t as u64,
            "nmse_each_after_learned": learned_t,
            "nmse_each_after_t3": final_t,
            "nmse_all_after_t3": all_after_t3[t],
            "ratio_all_to_mean_learned": ratio,
        }));
    }
    writeln!(text, "\nnMSE per region after each phase (mean over trials)")?;
    writeln!(text, "{:>10} {:>10} {:>10} {:>10}", "after", "T1", "T2", "T3")?;
    let mut matrix = Vec::new();
    for (p, row) in by_phase.iter().enumerate() {
        let means: Vec<Option<f64>> =
            row.iter().map(|v| (!v.is_empty()).then(|| mean_sd(v).0)).collect();
        let cells: Vec<String> =
            means.iter().map(|m| m.map_or("-".into(), |v| format!("{v:.4}"))).collect();
        writeln!(
            text,
            "{:>10} {:>10} {:>10} {:>10}",
            format!("T{}", p + 1),
            cells[0],
            cells[1],
            cells[2]
        )?;
        matrix.push(means);
    }
    let n_points = curves[0].len();
    let curve_stats: Vec<((f64, f64), (f64, f64))> = (0..n_points)
        .map(|k| {
            let n: Vec<f64> = curves.iter().map(|c| c[k]).collect();
            let f: Vec<f64> = counts.iter().map(|c| c[k]).collect();
            (mean_sd(&n), mean_sd(&f))
        })
        .collect();
    writeln!(text, "\nlearning curve on the regions seen so far (Figure 8b)")?;
    writeln!(text, "{:>12} {:>20} {:>16}", "points", "nMSE", "fields")?;
    let step = (points / checkpoints).max(1);
    for (k, ((nm, ns), (fm, fs))) in curve_stats.iter().enumerate() {
        writeln!(
            text,
            "{:>12} {:>11.4} ± {:<6.4} {:>7.1} ± {:<5.1}",
            (k + 1) * step,
            nm,
            ns,
            fm,
            fs
        )?;
    }
    let json = json!({
        "experiment": "rfwr-shift",
        "seed": args.seed,
        "points_per_phase": points,
        "trials": trials,
        "curve": {
            "points": (1..=n_points).map(|k| k * step).collect::<Vec<_>>(),
            "nmse_mean": curve_stats.iter().map(|s| s.0.0).collect::<Vec<_>>(),
            "nmse_sd": curve_stats.iter().map(|s| s.0.1).collect::<Vec<_>>(),
            "n_rfs_mean": curve_stats.iter().map(|s| s.1.0).collect::<Vec<_>>(),
            "n_rfs_sd": curve_stats.iter().map(|s| s.1.1).collect::<Vec<_>>(),
        },
        "nmse_region_after_phase": matrix,
        "trials_detail": per_trial,
        "nmse_each_after_learned_sd": learned.iter().map(|v| v.1).collect::<Vec<_>>(),
        "nmse_each_after_t3": final_.iter().map(|v| v.0).collect::<Vec<_>>(),
        "nmse_each_after_t3_sd": final_.iter().map(|v| v.1).collect::<Vec<_>>(),
        "summary": {
            "nmse_all_after_t3": all_m,
            "nmse_all_after_t3_sd": all_s,
            "nmse_each_after_learned": learned.iter().map(|v| v.0).collect::<Vec<_>>(),
            "ratio_all_to_mean_learned": all_m / mean_learned,
            "ratio_each_after_t3_to_learned": region_ratio,
        },
    });
    Ok(Output { json, text })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shift_args(sets: &[(&str, &str)]) -> ExperimentArgs {
        ExperimentArgs {
            name: "rfwr-shift".into(),
            seed: 3,
            trials: Some(2),
            epochs: None,
            points: Some(1500),
            sets: sets.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
            json: true,
            runs: 1,
        }
    }

    fn irrelevant_args(
        points: Option<usize>,
        epochs: usize,
        sets: &[(&str, &str)],
    ) -> ExperimentArgs {
        ExperimentArgs {
            name: "rfwr-irrelevant".into(),
            seed: 1,
            trials: Some(2),
            epochs: Some(epochs),
            points,
            sets: sets.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
            json: true,
            runs: 1,
        }
    }

    #[test]
    fn shift_uses_its_documented_settings_and_reports_consistent_ratios() {
        let run = shift(&shift_args(&[])).unwrap();
        let out = run.json;
        // The experiment's settings are exactly tau_lambda 0.999 and max_growth 1 ...
        let explicit =
            shift(&shift_args(&[("tau_lambda", "0.999"), ("max_growth", "1")])).unwrap().json;
        assert_eq!(out, explicit);
        // ... and --set overrides them, which the table's header then says.
        let library =
            shift(&shift_args(&[("tau_lambda", "0.9999"), ("max_growth", "10")])).unwrap();
        assert!(!run.text.contains("overridden"), "{}", run.text);
        let header = library.text.lines().next().unwrap();
        assert!(
            header.ends_with("; overridden by --set tau_lambda=0.9999 max_growth=10"),
            "{header}"
        );
        let library = library.json;
        assert_ne!(out["trials_detail"], library["trials_detail"]);
        let trials = out["trials_detail"].as_array().unwrap();
        assert_eq!(trials.len(), 2);
        let col = |key: &str, r: usize| -> Vec<f64> {
            trials.iter().map(|t| t[key][r].as_f64().unwrap()).collect()
        };
        for t in trials {
            let learned: Vec<f64> =
                (0..3).map(|r| t["nmse_each_after_learned"][r].as_f64().unwrap()).collect();
            let ratio = t["nmse_all_after_t3"].as_f64().unwrap() / lwl::metrics::mean(&learned);
            assert!((t["ratio_all_to_mean_learned"].as_f64().unwrap() - ratio).abs() < 1e-12);
        }
        let summary = &out["summary"];
        for r in 0..3 {
            let learned = lwl::metrics::mean(&col("nmse_each_after_learned", r));
            let after = lwl::metrics::mean(&col("nmse_each_after_t3", r));
            let got = summary["ratio_each_after_t3_to_learned"][r].as_f64().unwrap();
            assert!((got - after / learned).abs() < 1e-12, "region {r}");
            let shown = summary["nmse_each_after_learned"][r].as_f64().unwrap();
            assert!((shown - learned).abs() < 1e-12);
        }
        // The last region is never trained on again, so it cannot change after it is learned.
        assert_eq!(col("nmse_each_after_learned", 2), col("nmse_each_after_t3", 2));
    }

    #[test]
    fn irrelevant_ridges_move_as_section_4_2_says_on_the_stream_only() {
        let ridges = |out: &serde_json::Value| -> Vec<f64> {
            out["ridge_mean_per_input"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        };
        let stream = irrelevant(&irrelevant_args(None, 5, &[])).unwrap().json;
        assert_eq!(stream["protocol"], "stream");
        // The experiment's ridge rate is exactly the documented one, and --set overrides it.
        let explicit =
            irrelevant(&irrelevant_args(None, 5, &[("ridge_rate", "0.3")])).unwrap().json;
        assert_eq!(stream, explicit);
        // Fresh samples: the ridges of x1, x2 fall below their initial 0.25 and those of the
        // constant, the walk and the copy of x1 rise above it ("they increased for the
        // irrelevant inputs and decreased to zero for the relevant inputs").
        let r = ridges(&stream);
        assert!(r[0] < 0.24 && r[1] < 0.24, "{r:?}");
        assert!(r[2..].iter().all(|v| *v > 0.255), "{r:?}");
        // Without ridge learning the irrelevant coefficients are larger.
        let frozen =
            irrelevant(&irrelevant_args(None, 5, &[("update_ridge", "false")])).unwrap().json;
        let abs = |o: &serde_json::Value| o["summary"]["irrelevant_abs_beta"].as_f64().unwrap();
        assert!(abs(&stream) < 0.8 * abs(&frozen), "{} vs {}", abs(&stream), abs(&frozen));
        // One fixed set re-presented every epoch (the protocol of §4.1): once each point has
        // been seen many times, eq. 21 lowers every ridge, the irrelevant ones included, and
        // the irrelevant coefficients grow.
        let fixed = irrelevant(&irrelevant_args(Some(500), 40, &[])).unwrap().json;
        assert_eq!(fixed["protocol"], "fixed");
        assert!(ridges(&fixed).iter().all(|v| *v < 0.24), "{:?}", ridges(&fixed));
        assert!(abs(&fixed) > 2.0 * abs(&stream), "{} vs {}", abs(&fixed), abs(&stream));
        // Test2's two parts: the masked variant differs from Test2 only in the coefficients.
        let s = &stream["summary"];
        let (t1, t2) = (s["test1_nmse"].as_f64().unwrap(), s["test2_nmse"].as_f64().unwrap());
        assert!((s["test2_to_test1"].as_f64().unwrap() - t2 / t1).abs() < 1e-12);
        assert!(s["test2_masked_nmse"].as_f64().unwrap() > 0.0);
    }

    #[test]
    fn irrelevant_test1_is_the_grid_with_typical_irrelevant_values_and_relevant_slopes() {
        assert_eq!(test1_row(-0.35, 0.6), [-0.35, 0.6, 0.1, 0.0, -0.35]);
        // Test1 recomputed from a model trained as the experiment trains it: the 41 x 41
        // grid, irrelevant inputs at (0.1, 0, x1) in the activations, beta_3..beta_5 dropped.
        let args = irrelevant_args(None, 2, &[]);
        let mut kept = Vec::new();
        let out = irrelevant_with(&args, "probe", |model, _| {
            kept.push(model.clone());
            Ok(model)
        })
        .unwrap()
        .json;
        let use_input = [true, true, false, false, false];
        let restricted = out["test1_restricted_nmse"].as_array().unwrap();
        for ((model, got), got_r) in
            kept.iter().zip(out["test1_nmse"].as_array().unwrap()).zip(restricted)
        {
            let (mut pred, mut target) = (Vec::new(), Vec::new());
            let (mut other, mut on_relevant) = (Vec::new(), Vec::new());
            for i in 0..41 {
                for j in 0..41 {
                    let (x1, x2) = (-1.0 + 0.05 * i as f64, -1.0 + 0.05 * j as f64);
                    let mut y = [0.0];
                    model.predict_with_inputs(&[x1, x2, 0.1, 0.0, x1], &use_input, &mut y).unwrap();
                    pred.push(y[0]);
                    // Another reading (the walk at 0.1 instead of 0) gives another number.
                    model.predict_with_inputs(&[x1, x2, 0.1, 0.1, x1], &use_input, &mut y).unwrap();
                    other.push(y[0]);
                    // The restricted reading ignores the irrelevant inputs' values.
                    model.predict_on_inputs(&[x1, x2, 9.0, -9.0, 9.0], &use_input, &mut y).unwrap();
                    on_relevant.push(y[0]);
                    target.push(datasets::cross(x1, x2));
                }
            }
            let want = lwl::metrics::nmse(&pred, &target, 1)[0];
            assert_eq!(got.as_f64().unwrap(), want);
            assert_ne!(lwl::metrics::nmse(&other, &target, 1)[0], want);
            let want_r = lwl::metrics::nmse(&on_relevant, &target, 1)[0];
            assert_eq!(got_r.as_f64().unwrap(), want_r);
            assert_ne!(want_r, want);
        }
        assert_eq!(kept.len(), 2);
    }

    #[test]
    fn irrelevant_test2_split_moves_only_the_irrelevant_inputs() {
        // Fields blind to the irrelevant inputs (tiny fixed metric along them) and with a
        // strong fixed prior on their coefficients: no variant of Test2 may differ from
        // Test1, which holds only if every variant offsets irrelevant inputs only.
        let sets = [
            ("init_d", "25,25,1e-10,1e-10,1e-10"),
            ("update_d", "false"),
            ("update_ridge", "false"),
            ("init_ridge", "0.25,0.25,1e4,1e4,1e4"),
        ];
        let out = irrelevant(&irrelevant_args(None, 2, &sets)).unwrap().json;
        let t1 = out["summary"]["test1_nmse"].as_f64().unwrap();
        let split = out["test2_split"].as_array().unwrap();
        assert_eq!(split.len(), 4);
        for v in split.iter().chain([&out["summary"]["test2_masked_nmse"]]) {
            let m = v.get("nmse_mean").unwrap_or(v).as_f64().unwrap();
            assert!((m - t1).abs() < 1e-6 * t1, "{v} vs Test1 {t1}");
        }
        // With the default metric the fields see the offsets: each variant is its own.
        let out = irrelevant(&irrelevant_args(None, 2, &[])).unwrap().json;
        let split: Vec<f64> = out["test2_split"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v["nmse_mean"].as_f64().unwrap())
            .collect();
        for (i, a) in split.iter().enumerate() {
            for b in &split[i + 1..] {
                assert!(a != b, "{split:?}");
            }
        }
    }
}
