//! The batch oracle of `lwl::rfwr::oracle` on the experiments of §4.1-4.2: how good the
//! paper's cost (eq. 12) can make the fields of a trained model when it is minimised
//! exactly, in batch, on the training data.
//!
//! `rfwr-cross-oracle`: the model of `rfwr-cross` (§4.1 settings), then its oracle.
//! `rfwr-irrelevant-oracle`: the model of `rfwr-irrelevant`, then its oracle, evaluated by
//! the same Test1 / Test2 code. `--set oracle_full=true` also searches full metrics,
//! `--set oracle_local=true` keeps each field in the basin of its trained metric,
//! `--set oracle_step=S` sets the grid step in `ln D_ii` (default 0.25).

use crate::exp_rfwr::{irrelevant_with, nmse, overrides, paper_params, train_epochs};
use crate::experiment::{ExperimentArgs, Output, mean_sd};
use anyhow::{Result, bail};
use lwl::datasets::{CrossBenchmark, CrossDim};
use lwl::rfwr::Rfwr;
use lwl::rfwr::oracle::{Oracle, OracleOptions, batch_oracle};
use serde_json::json;
use std::fmt::Write;

/// Splits the oracle's own `--set` keys off the learner's.
fn oracle_options(args: &ExperimentArgs) -> Result<(ExperimentArgs, OracleOptions)> {
    let mut opts = OracleOptions::default();
    let mut rest = args.clone();
    rest.sets.clear();
    for (k, v) in &args.sets {
        match k.as_str() {
            "oracle_full" => opts.full = v.parse()?,
            "oracle_local" => opts.local = v.parse()?,
            "oracle_step" => opts.step = v.parse()?,
            k if k.starts_with("oracle_") => bail!("unknown oracle setting `{k}`"),
            _ => rest.sets.push((k.clone(), v.clone())),
        }
    }
    if !(opts.step.is_finite() && opts.step > 0.0) {
        bail!("oracle_step must be a positive number, got {}", opts.step);
    }
    Ok((rest, opts))
}

/// Per-field summary of one oracle: mean eq. 12 at the trained and at the oracle's metric,
/// geometric mean of each `D_ii`.
fn field_summary(o: &Oracle, n: usize) -> (f64, f64, Vec<f64>) {
    let costs = |f: &dyn Fn(&lwl::rfwr::oracle::OracleField) -> f64| {
        let v: Vec<f64> = o.fields.iter().map(f).filter(|v| v.is_finite()).collect();
        lwl::metrics::mean(&v)
    };
    let geo: Vec<f64> = (0..n)
        .map(|i| {
            let logs: Vec<f64> = o.fields.iter().map(|f| f.d[i * n + i].ln()).collect();
            lwl::metrics::mean(&logs).exp()
        })
        .collect();
    (costs(&|f| f.cost_model), costs(&|f| f.cost), geo)
}

/// `rfwr-cross-oracle`: trials of `rfwr-cross` at `γ = 1e-7`, each followed by the oracle
/// on the fields after the first and after the last epoch.
pub fn cross(args: &ExperimentArgs) -> Result<Output> {
    let (args, opts) = oracle_options(args)?;
    let epochs = args.epochs.unwrap_or(50).max(1);
    let trials = args.trials.unwrap_or(10).max(1);
    let mut rows = Vec::new();
    let mut text = String::new();
    writeln!(
        text,
        "rfwr-cross-oracle: rfwr-cross (gamma 1e-7, {epochs} epochs), then every field's metric \
         minimises eq. 12 in batch on the 500 training points (diagonal D{}), beta refitted; \
         {trials} trials (seeds {}..){}",
        if opts.full { ", then full M" } else { "" },
        args.seed,
        overrides(&args)
    )?;
    writeln!(
        text,
        "{:>5} {:>7} {:>10} {:>10} {:>10} {:>10} {:>9} {:>9} {:>15}",
        "seed",
        "fields",
        "model ep1",
        "oracle ep1",
        "model",
        "oracle",
        "J model",
        "J oracle",
        "gm D11, D22"
    )?;
    for t in 0..trials {
        let seed = args.seed + t as u64;
        let mut bench = CrossBenchmark::new(CrossDim::D2, seed);
        let train = bench.training(500);
        let test = bench.test();
        let mut model = paper_params(&args, 2, 1e-7, seed, |p| p)?.build()?;
        let mut first: Option<Rfwr> = None;
        train_epochs(&mut model, &train, epochs, seed, |m| {
            if first.is_none() {
                first = Some(m.clone());
            }
            Ok(())
        })?;
        let first = first.expect("at least one epoch");
        let o1 = batch_oracle(&first, &train.x, &train.y, &opts)?;
        let o = batch_oracle(&model, &train.x, &train.y, &opts)?;
        let (j_model, j_oracle, geo) = field_summary(&o, 2);
        let row = json!({
            "seed": seed,
            "n_rfs": model.n_fields(),
            "model_nmse_epoch1": nmse(&first, &test)?,
            "oracle_nmse_epoch1": nmse(&o1.model, &test)?,
            "model_nmse": nmse(&model, &test)?,
            "oracle_nmse": nmse(&o.model, &test)?,
            "cost_model": j_model,
            "cost_oracle": j_oracle,
            "d_geomean": geo,
            "d_oracle": o.fields.iter().map(|f| [f.d[0], f.d[3]]).collect::<Vec<_>>(),
            "d_model": model.fields().iter().map(|f| [f.metric.d_at(0, 0), f.metric.d_at(1, 1)]).collect::<Vec<_>>(),
        });
        let g = |k: &str| row[k].as_f64().unwrap_or(f64::NAN);
        writeln!(
            text,
            "{:>5} {:>7} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>9.5} {:>9.5} {:>7.1}, {:>6.1}",
            seed,
            model.n_fields(),
            g("model_nmse_epoch1"),
            g("oracle_nmse_epoch1"),
            g("model_nmse"),
            g("oracle_nmse"),
            j_model,
            j_oracle,
            geo[0],
            geo[1]
        )?;
        rows.push(row);
    }
    let col =
        |k: &str| -> Vec<f64> { rows.iter().map(|r| r[k].as_f64().unwrap_or(f64::NAN)).collect() };
    let mut summary = serde_json::Map::new();
    for k in ["model_nmse_epoch1", "oracle_nmse_epoch1", "model_nmse", "oracle_nmse"] {
        let (m, sd) = mean_sd(&col(k));
        summary.insert(k.into(), json!(m));
        summary.insert(format!("{k}_sd"), json!(sd));
    }
    writeln!(
        text,
        "{:>5} {:>7.1} {:>10.4} {:>10.4} {:>10.4} {:>10.4}   (mean; paper: 0.12 after 1 epoch, 0.02 after 50)",
        "mean",
        mean_sd(&col("n_rfs")).0,
        summary["model_nmse_epoch1"].as_f64().unwrap_or(f64::NAN),
        summary["oracle_nmse_epoch1"].as_f64().unwrap_or(f64::NAN),
        summary["model_nmse"].as_f64().unwrap_or(f64::NAN),
        summary["oracle_nmse"].as_f64().unwrap_or(f64::NAN),
    )?;
    let json = json!({
        "experiment": "rfwr-cross-oracle",
        "seed": args.seed,
        "epochs": epochs,
        "trials": trials,
        "full_metric": opts.full,
        "local": opts.local,
        "trials_detail": rows,
        "summary": summary,
    });
    Ok(Output { json, text })
}

/// `rfwr-irrelevant-oracle`: `rfwr-irrelevant` with every trained model replaced by its
/// oracle (fitted on all the samples the model was trained on) before the tests.
pub fn irrelevant(args: &ExperimentArgs) -> Result<Output> {
    let (args, opts) = oracle_options(args)?;
    let mut costs = (Vec::new(), Vec::new());
    let mut out = irrelevant_with(&args, "rfwr-irrelevant-oracle", |model, data| {
        let o = batch_oracle(&model, &data.x, &data.y, &opts)?;
        let (jm, jo, _) = field_summary(&o, 5);
        costs.0.push(jm);
        costs.1.push(jo);
        Ok(o.model)
    })?;
    let (jm, jo) = (mean_sd(&costs.0).0, mean_sd(&costs.1).0);
    writeln!(
        out.text,
        "oracle (diagonal D{}): mean eq. 12 per field {jm:.5} at the trained metric, {jo:.5} at \
         the oracle's",
        if opts.full { ", then full M" } else { "" }
    )?;
    out.json["oracle"] = json!({ "full_metric": opts.full, "cost_model": jm, "cost_oracle": jo });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(sets: &[(&str, &str)]) -> ExperimentArgs {
        ExperimentArgs {
            name: "rfwr-cross-oracle".into(),
            seed: 4,
            trials: Some(1),
            epochs: Some(3),
            points: None,
            sets: sets.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
            json: true,
            runs: 1,
        }
    }

    #[test]
    fn oracle_settings_are_split_from_the_learner_settings() {
        let (rest, opts) = oracle_options(&args(&[
            ("oracle_full", "true"),
            ("penalty", "1e-6"),
            ("oracle_step", "0.5"),
        ]))
        .unwrap();
        assert!(opts.full && !opts.local && opts.step == 0.5);
        assert_eq!(rest.sets, vec![("penalty".to_string(), "1e-6".to_string())]);
        assert!(oracle_options(&args(&[("oracle_step", "0")])).is_err());
        assert!(oracle_options(&args(&[("oracle_typo", "1")])).is_err());
    }

    #[test]
    fn cross_oracle_trains_the_rfwr_cross_model_and_lowers_every_cost() {
        let out = cross(&args(&[])).unwrap().json;
        let plain = crate::exp_rfwr::cross(&args(&[])).unwrap().json;
        let row = &out["trials_detail"][0];
        // Same model as rfwr-cross (seed 4, 3 epochs, gamma 1e-7).
        assert_eq!(row["model_nmse"], plain["summary"]["nmse"]);
        assert_eq!(row["n_rfs"], plain["summary"]["n_rfs"]);
        // The batch search lowers the mean cost of eq. 12 (the trained metrics are full, so
        // they are not points of its diagonal search space), and its prediction differs.
        assert!(row["cost_oracle"].as_f64().unwrap() < row["cost_model"].as_f64().unwrap());
        assert_ne!(row["oracle_nmse"], row["model_nmse"]);
    }
}
