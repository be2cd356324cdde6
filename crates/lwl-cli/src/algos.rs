//! The learners `lwl` can drive, built by name from `--set key=value` pairs.

use anyhow::{Result, bail};
use lwl::io::Model;
use lwl::learner::ParamText;

/// Names accepted by `--algo`.
pub const ALGOS: &[&str] = &["lwpr", "rfwr", "lwr", "lwpls"];

/// The learners that store every sample (their training order matters only to blocked
/// cross-validation, which reads storage order as time).
pub const MEMORY_BASED: &[&str] = &["lwr", "lwpls"];

/// Everything needed to build a learner.
pub struct Spec<'a> {
    pub algo: &'a str,
    pub n_in: usize,
    pub n_out: usize,
    pub sets: &'a [(String, String)],
    /// `norm_in` and `norm_out` from the training data, when `--normalize` is given.
    pub normalization: Option<(Vec<f64>, Vec<f64>)>,
    /// Seed of learners that draw random numbers (RFWR's re-initialisation).
    pub seed: u64,
}

fn join(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(",")
}

/// Applies normalisation first, then the user's `--set` pairs (which may override it).
fn apply(params: &mut dyn ParamText, spec: &Spec<'_>) -> Result<()> {
    if let Some((ni, no)) = &spec.normalization {
        params.set_text("norm_in", &join(ni))?;
        params.set_text("norm_out", &join(no))?;
    }
    for (k, v) in spec.sets {
        params.set_text(k, v)?;
    }
    Ok(())
}

/// Builds the learner `spec.algo` as a model that can be saved.
pub fn build_model(spec: &Spec<'_>) -> Result<Model> {
    match spec.algo {
        "lwpr" => {
            let mut p = lwl::LwprParams::new(spec.n_in, spec.n_out);
            apply(&mut p, spec)?;
            Ok(Model::Lwpr(p.build()?))
        }
        "rfwr" => {
            let mut params = lwl::RfwrParams::new(spec.n_in, spec.n_out).seed(spec.seed);
            apply(&mut params, spec)?;
            Ok(Model::Rfwr(params.build()?))
        }
        "lwr" => {
            let mut p = lwl::LwrParams::new(spec.n_in, spec.n_out).seed(spec.seed);
            apply(&mut p, spec)?;
            Ok(Model::Lwr(p.build()?))
        }
        "lwpls" => {
            let mut p = lwl::LwplsParams::new(spec.n_in, spec.n_out).seed(spec.seed);
            apply(&mut p, spec)?;
            Ok(Model::Lwpls(p.build()?))
        }
        other => bail!("unknown algorithm `{other}` (known: {})", ALGOS.join(", ")),
    }
}

/// Parses `key=value`.
pub fn parse_set(s: &str) -> std::result::Result<(String, String), String> {
    match s.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() => Ok((k.trim().to_owned(), v.trim().to_owned())),
        _ => Err(format!("expected key=value, got `{s}`")),
    }
}
