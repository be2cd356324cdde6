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

/// The CSV text of the predictions.
fn predictions(args: &PredictArgs) -> Result<Vec<u8>> {
    let (file, _) = files::load_model(&args.model)?;
    let table = files::read_table(&args.data)?;
    let x = table.select(&file.meta.input_names)?;
    let (names_in, names_out) = (&file.meta.input_names, &file.meta.output_names);
    let (n, m) = (names_in.len(), names_out.len());
    let detailed = args.confidence || args.jacobian;
    let lwpr = match &file.model {
        Model::Lwpr(l) => Some(l),
        #[allow(unreachable_patterns)]
        _ => None,
    };
    if detailed && lwpr.is_none() {
        bail!("--confidence and --jacobian need an LWPR model, this is {}", file.model.algorithm());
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
    let mut pred = Prediction::new(n, m);
    let mut row: Vec<String> = Vec::with_capacity(header.len());
    for xi in x.chunks(n.max(1)).take(table.rows()) {
        row.clear();
        match lwpr {
            Some(l) if detailed => {
                l.predict_detailed(xi, &mut pred)?;
                row.extend(pred.y.iter().map(|v| v.to_string()));
                if args.confidence {
                    row.extend(pred.conf.iter().map(|v| v.to_string()));
                }
                if args.jacobian {
                    row.extend(pred.jacobian.iter().map(|v| v.to_string()));
                }
            }
            _ => {
                file.model.learner().predict(xi, &mut y)?;
                row.extend(y.iter().map(|v| v.to_string()));
            }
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
