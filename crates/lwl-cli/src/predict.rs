//! `lwl predict`: predictions (and optionally confidences and Jacobians) for every row of a
//! CSV file, written as CSV.

use crate::files;
use anyhow::{Result, bail};
use lwl::io::Model;
use lwl::lwpr::Prediction;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `lwl predict`.
#[derive(clap::Args, Debug, Clone)]
pub struct PredictArgs {
    /// The model (any file `lwl` reads).
    #[arg(long)]
    pub model: PathBuf,
    /// CSV file holding the model's input columns (others are ignored).
    #[arg(long)]
    pub data: PathBuf,
    /// Add a `<output>_conf` column per output: one standard deviation of a new observation.
    #[arg(long)]
    pub confidence: bool,
    /// Add `d<output>_d<input>` columns: the Jacobian of the prediction.
    #[arg(long)]
    pub jacobian: bool,
    /// Output CSV file (written atomically); standard output when absent.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Reusable buffers of the detailed predictions of one learner.
struct Detail {
    y: Vec<f64>,
    conf: Vec<f64>,
    jacobian: Vec<f64>,
    lwpr: Prediction,
    rfwr: lwl::rfwr::Prediction,
}

impl Detail {
    fn new(n: usize, m: usize) -> Self {
        Detail {
            y: vec![0.0; m],
            conf: vec![0.0; m],
            jacobian: vec![0.0; n * m],
            lwpr: Prediction::new(n, m),
            rfwr: lwl::rfwr::Prediction::new(n, m),
        }
    }

    /// Fills `y`, `conf` (where the learner has one) and `jacobian` (outputs × inputs).
    fn fill(&mut self, model: &Model, x: &[f64]) -> Result<()> {
        match model {
            Model::Lwpr(l) => {
                l.predict_detailed(x, &mut self.lwpr)?;
                self.y.copy_from_slice(&self.lwpr.y);
                self.conf.copy_from_slice(&self.lwpr.conf);
                self.jacobian.copy_from_slice(&self.lwpr.jacobian);
            }
            Model::Rfwr(r) => {
                r.predict_full(x, &mut self.rfwr)?;
                self.y.copy_from_slice(&self.rfwr.y);
                self.conf.copy_from_slice(&self.rfwr.confidence);
                self.jacobian.copy_from_slice(&self.rfwr.jacobian);
            }
            Model::Lwr(l) => {
                l.predict_full(x, &mut self.y, &mut self.jacobian)?;
            }
            Model::Lwpls(l) => {
                l.predict_full(x, &mut self.y, &mut self.jacobian)?;
            }
            other => bail!("{} models have no detailed prediction", other.algorithm()),
        }
        Ok(())
    }
}

/// Whether the learner of `model` offers a confidence and a Jacobian.
fn offers(model: &Model) -> (bool, bool) {
    match model {
        Model::Lwpr(_) | Model::Rfwr(_) => (true, true),
        // The memory learners' slope is the Jacobian of the local model at the query.
        Model::Lwr(_) | Model::Lwpls(_) => (false, true),
        _ => (false, false),
    }
}

/// The CSV text of the predictions.
fn predictions(args: &PredictArgs) -> Result<Vec<u8>> {
    let (file, _) = files::load_model(&args.model)?;
    let table = files::read_table(&args.data)?;
    let x = table.select(&file.meta.input_names)?;
    let (names_in, names_out) = (&file.meta.input_names, &file.meta.output_names);
    let (n, m) = (names_in.len(), names_out.len());
    let detailed = args.confidence || args.jacobian;
    let (has_conf, has_jac) = offers(&file.model);
    if args.confidence && !has_conf {
        bail!(
            "--confidence: {} models have no confidence (lwpr and rfwr have)",
            file.model.algorithm()
        );
    }
    if args.jacobian && !has_jac {
        bail!("--jacobian: {} models have no Jacobian", file.model.algorithm());
    }
    let mut header: Vec<String> = names_out.clone();
    if args.confidence {
        header.extend(names_out.iter().map(|o| format!("{o}_conf")));
    }
    if args.jacobian {
        for o in names_out {
            header.extend(names_in.iter().map(|i| format!("d{o}_d{i}")));
        }
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(&header)?;
    let mut y = vec![0.0; m];
    let mut detail = Detail::new(n, m);
    let mut row: Vec<String> = Vec::with_capacity(header.len());
    for xi in x.chunks(n.max(1)).take(table.rows()) {
        row.clear();
        if detailed {
            detail.fill(&file.model, xi)?;
            row.extend(detail.y.iter().map(|v| v.to_string()));
            if args.confidence {
                row.extend(detail.conf.iter().map(|v| v.to_string()));
            }
            if args.jacobian {
                row.extend(detail.jacobian.iter().map(|v| v.to_string()));
            }
        } else {
            file.model.learner().predict(xi, &mut y)?;
            row.extend(y.iter().map(|v| v.to_string()));
        }
        w.write_record(&row)?;
    }
    w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))
}

/// `lwl predict`.
pub fn run(args: &PredictArgs) -> Result<()> {
    // Everything is computed before anything is written, so a bad row writes nothing.
    let text = predictions(args)?;
    match &args.out {
        Some(path) => lwl::io::write_atomically(path, |f| f.write_all(&text))?,
        None => std::io::stdout().write_all(&text)?,
    }
    Ok(())
}
