//! `lwl inspect`: what a model file holds.

use crate::files;
use anyhow::Result;
use lwl::io::Model;
use serde::Serialize;
use std::path::PathBuf;

/// Arguments of `lwl inspect`.
#[derive(clap::Args, Debug, Clone)]
pub struct InspectArgs {
    /// The model (any file `lwl` reads).
    pub model: PathBuf,
    /// Print one JSON object (with every field) instead of a summary.
    #[arg(long)]
    pub json: bool,
}

/// One receptive field, in the units of the data.
#[derive(Serialize)]
struct FieldSummary {
    center: Vec<f64>,
    /// Diagonal of the distance metric `D`.
    d_diagonal: Vec<f64>,
    projections: usize,
    n_data: f64,
    sum_weights: f64,
    trustworthy: bool,
    lambda: f64,
}

#[derive(Serialize)]
struct OutputSummary {
    name: String,
    fields: usize,
    trustworthy: usize,
    /// `projections[r]`: number of fields with `r + 1` projections.
    projections: Vec<usize>,
    mean_n_data: f64,
    field_list: Vec<FieldSummary>,
}

#[derive(Serialize)]
struct Summary {
    file: String,
    kind: String,
    bytes: u64,
    algorithm: &'static str,
    inputs: Vec<String>,
    outputs: Vec<String>,
    samples_learned: u64,
    params: serde_json::Value,
    per_output: Vec<OutputSummary>,
}

fn summary(args: &InspectArgs) -> Result<Summary> {
    let (file, kind) = files::load_model(&args.model)?;
    let bytes = std::fs::metadata(&args.model)?.len();
    let (params, samples, per_output) = match &file.model {
        Model::Lwpr(m) => {
            let p = m.params();
            let outs = file
                .meta
                .output_names
                .iter()
                .enumerate()
                .map(|(j, name)| {
                    let fields: Vec<FieldSummary> = m
                        .fields(j)
                        .map(|f| FieldSummary {
                            center: f.center().iter().zip(&p.norm_in).map(|(c, s)| c * s).collect(),
                            d_diagonal: (0..p.n_in)
                                .map(|i| f.metric().d_at(i, i) / (p.norm_in[i] * p.norm_in[i]))
                                .collect(),
                            projections: f.n_projections(),
                            n_data: f.n_data(),
                            sum_weights: f.sum_weights(),
                            trustworthy: f.trustworthy(),
                            lambda: f.lambda(),
                        })
                        .collect();
                    let mut hist = vec![0; p.n_in];
                    fields.iter().for_each(|f| hist[f.projections - 1] += 1);
                    while hist.len() > 1 && hist.last() == Some(&0) {
                        hist.pop();
                    }
                    OutputSummary {
                        name: name.clone(),
                        fields: fields.len(),
                        trustworthy: fields.iter().filter(|f| f.trustworthy).count(),
                        projections: hist,
                        mean_n_data: fields.iter().map(|f| f.n_data).sum::<f64>()
                            / fields.len().max(1) as f64,
                        field_list: fields,
                    }
                })
                .collect();
            (serde_json::to_value(p)?, m.n_updates(), outs)
        }
        #[allow(unreachable_patterns)]
        other => (serde_json::Value::Null, 0, {
            let _ = other;
            Vec::new()
        }),
    };
    Ok(Summary {
        file: args.model.display().to_string(),
        kind: format!("{kind:?}"),
        bytes,
        algorithm: file.model.algorithm(),
        inputs: file.meta.input_names.clone(),
        outputs: file.meta.output_names.clone(),
        samples_learned: samples,
        params,
        per_output,
    })
}

/// `lwl inspect`.
pub fn run(args: &InspectArgs) -> Result<()> {
    let s = summary(args)?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(());
    }
    println!("{} ({}, {} bytes): {} model", s.file, s.kind, s.bytes, s.algorithm);
    println!("  inputs  ({}): {}", s.inputs.len(), s.inputs.join(","));
    println!("  outputs ({}): {}", s.outputs.len(), s.outputs.join(","));
    println!("  samples learned: {}", s.samples_learned);
    if let serde_json::Value::Object(map) = &s.params {
        let skip = ["n_in", "n_out"];
        let text: Vec<String> = map
            .iter()
            .filter(|(k, _)| !skip.contains(&k.as_str()))
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        println!("  parameters: {}", text.join(" "));
    }
    println!(
        "  {:>12} {:>7} {:>12} {:>12}  projections (fields with 1, 2, ...)",
        "output", "fields", "trustworthy", "mean n_data"
    );
    for o in &s.per_output {
        println!(
            "  {:>12} {:>7} {:>12} {:>12.1}  {:?}",
            o.name, o.fields, o.trustworthy, o.mean_n_data, o.projections
        );
    }
    Ok(())
}
