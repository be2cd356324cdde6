//! `lwl convert`: between lwl's JSON and binary files, and from the LWPR C library's files.

use crate::files;
use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `lwl convert`.
#[derive(clap::Args, Debug, Clone)]
pub struct ConvertArgs {
    /// Input: lwl `.json`/`.lwl`, or an LWPR C library binary or XML file (detected from
    /// the content).
    pub input: PathBuf,
    /// Output: `.lwl` (binary) or `.json`, chosen by the extension.
    pub output: PathBuf,
}

/// `lwl convert`.
pub fn run(args: &ConvertArgs) -> Result<()> {
    files::check_model_path(&args.output)?;
    let (file, kind) = files::load_model(&args.input)?;
    files::save_model(&args.output, &file)?;
    eprintln!("read {} as {kind:?}; wrote {}", args.input.display(), args.output.display());
    Ok(())
}
