//! `lwl inspect`: what a model file holds.

use crate::files;
use anyhow::Result;
use lwl::io::{Model, Persist};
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

/// One RFWR receptive field (shared by all outputs), in the units of the data.
#[derive(Serialize)]
struct RfwrFieldSummary {
    center: Vec<f64>,
    /// Diagonal of the distance metric `D`.
    d_diagonal: Vec<f64>,
    n_data: f64,
    sum_weights: f64,
    trustworthy: bool,
    lambda: f64,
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
    /// RFWR's receptive fields (one set for all outputs).
    #[serde(skip_serializing_if = "Option::is_none")]
    fields: Option<Vec<RfwrFieldSummary>>,
    /// The learner's own diagnostics (counters, selected bandwidth, stored samples, ...).
    diagnostics: serde_json::Map<String, serde_json::Value>,
}

fn rfwr_fields(m: &lwl::Rfwr) -> Vec<RfwrFieldSummary> {
    let p = m.params();
    let n = p.n_in;
    // norm_in may hold one divisor for every input.
    let norm = |i: usize| if p.norm_in.len() == 1 { p.norm_in[0] } else { p.norm_in[i] };
    m.fields()
        .iter()
        .map(|f| RfwrFieldSummary {
            center: (0..n).map(|i| f.c[i] * norm(i)).collect(),
            d_diagonal: (0..n).map(|i| f.metric.d_at(i, i) / (norm(i) * norm(i))).collect(),
            n_data: f.n_data,
            sum_weights: f.w_sum,
            trustworthy: f.n_data >= 2.0 * (n + 1) as f64,
            lambda: f.lambda,
        })
        .collect()
}

fn summary(args: &InspectArgs) -> Result<Summary> {
    let (file, kind) = files::load_model(&args.model)?;
    let bytes = std::fs::metadata(&args.model)?.len();
    let mut fields = None;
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
        Model::Rfwr(m) => {
            fields = Some(rfwr_fields(m));
            (serde_json::to_value(Persist::params(m))?, m.stats().updates, Vec::new())
        }
        Model::Lwr(m) => {
            let stored = m.model().memory().len() as u64;
            (serde_json::to_value(Persist::params(m))?, stored, Vec::new())
        }
        Model::Lwpls(m) => {
            let stored = m.model().memory().len() as u64;
            (serde_json::to_value(Persist::params(m))?, stored, Vec::new())
        }
        other => anyhow::bail!("no summary for {} models", other.algorithm()),
    };
    let diagnostics = file
        .model
        .learner()
        .diagnostics()
        .into_iter()
        .map(|(k, v)| (k, serde_json::json!(v)))
        .collect();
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
        fields,
        diagnostics,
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
        let skip = ["n_in", "n_out", "local"];
        let text: Vec<String> = map
            .iter()
            .filter(|(k, _)| !skip.contains(&k.as_str()))
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        println!("  parameters: {}", text.join(" "));
        if let Some(serde_json::Value::Object(local)) = map.get("local") {
            let text: Vec<String> = local
                .iter()
                .filter(|(k, _)| !skip.contains(&k.as_str()))
                .map(|(k, v)| format!("{k}={v}"))
                .collect();
            println!("  parameters: {}", text.join(" "));
        }
    }
    if !s.diagnostics.is_empty() {
        let text: Vec<String> = s.diagnostics.iter().map(|(k, v)| format!("{k}={v}")).collect();
        println!("  diagnostics: {}", text.join(" "));
    }
    if let Some(fields) = &s.fields {
        let trusted = fields.iter().filter(|f| f.trustworthy).count();
        let mean = fields.iter().map(|f| f.n_data).sum::<f64>() / fields.len().max(1) as f64;
        println!(
            "  receptive fields (shared by all outputs): {} ({trusted} trustworthy, mean n_data {mean:.1})",
            fields.len()
        );
    }
    if s.per_output.is_empty() {
        return Ok(());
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
