//! `lwl experiment lwpr-cross`: the LWPR paper's cross evaluations in 2-D, 10-D (rotated)
//! and 20-D (rotated plus 10 irrelevant inputs): learning curves over a stream of fresh
//! points with field counts and mean projections.

use crate::eval::{self, EvalArgs, Report};
use crate::experiment::{ExperimentArgs, Output};
use anyhow::Result;
use serde_json::json;
use std::fmt::Write;

/// The settings used per variant (documented in the README): the 2-D ones tuned on cross2d,
/// the 10-D/20-D ones a full metric with IDBD, as in the reference library's examples.
pub fn settings(dataset: &str) -> Vec<(String, String)> {
    let pairs: &[(&str, &str)] = match dataset {
        "cross2d" => &[
            ("init_d", "50"),
            ("init_alpha", "250"),
            ("w_gen", "0.3"),
            ("init_lambda", "0.99"),
            ("kernel", "bisquare"),
        ],
        "cross10d" => &[
            ("init_d", "50"),
            ("init_alpha", "250"),
            ("w_gen", "0.2"),
            ("diag_only", "false"),
            ("meta", "true"),
            ("w_prune", "0.7"),
        ],
        _ => &[
            ("init_d", "20"),
            ("init_alpha", "250"),
            ("w_gen", "0.2"),
            ("diag_only", "false"),
            ("meta", "true"),
            ("w_prune", "0.7"),
            ("penalty", "1e-7"),
        ],
    };
    pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect()
}

fn run_one(args: &ExperimentArgs, dataset: &str) -> Result<Report> {
    let mut sets = settings(dataset);
    sets.extend(args.sets.iter().cloned());
    let eval_args = EvalArgs {
        stream: Some(args.points.unwrap_or(100_000)),
        json: true,
        ..EvalArgs::lwpr_cross(dataset, args.seed, sets)
    };
    eval::evaluate(&eval_args)
}

/// `lwpr-cross`.
pub fn cross(args: &ExperimentArgs) -> Result<Output> {
    let mut text = String::new();
    let mut tables = serde_json::Map::new();
    let mut finals = Vec::new();
    for dataset in ["cross2d", "cross10d", "cross20d"] {
        let r = run_one(args, dataset)?;
        writeln!(
            text,
            "{dataset} (seed {}), settings: {}",
            args.seed,
            r.params.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ")
        )?;
        writeln!(
            text,
            "  {:>14} {:>10} {:>8} {:>12}",
            "presentations", "nMSE", "fields", "projections"
        )?;
        for c in &r.curve {
            writeln!(
                text,
                "  {:>14} {:>10.5} {:>8} {:>12.2}",
                c.presentations,
                c.nmse_mean,
                c.n_rfs[0],
                c.mean_projections.unwrap_or(0.0)
            )?;
        }
        writeln!(text, "  {:.3} µs/update, {:.3} µs/prediction\n", r.update_us, r.predict_us)?;
        tables.insert(dataset.into(), serde_json::to_value(&r)?);
        finals.push((r.nmse_mean, r.mean_projections.unwrap_or(0.0)));
    }
    let json = json!({
        "experiment": "lwpr-cross",
        "seed": args.seed,
        "runs": tables,
        "summary": {
            "nmse_2d": finals[0].0,
            "nmse_10d": finals[1].0,
            "nmse_20d": finals[2].0,
            "mean_projections_20d": finals[2].1,
        }
    });
    Ok(Output { json, text })
}
