//! Reading data and models, writing models crash-safely, and Ctrl-C handling shared by the
//! commands that learn.

use anyhow::{Context, Result, bail};
use lwl::io::{FileKind, ModelFile, write_atomically};
use std::io::Write;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Loads a model file of any kind lwl reads.
pub fn load_model(path: &Path) -> Result<(ModelFile, FileKind)> {
    ModelFile::load(path).with_context(|| format!("cannot load model {}", path.display()))
}

/// Test hook: when set to a number of milliseconds, saves are written in 1 KiB pieces with
/// that pause between them, so a test can kill the process in the middle of a save.
const SLOW_SAVE_ENV: &str = "LWL_TEST_SLOW_SAVE_MS";

/// Saves atomically in the encoding the extension names (`.lwl` or `.json`).
pub fn save_model(path: &Path, file: &ModelFile) -> Result<()> {
    let enc = lwl::io::Encoding::from_path(path)?;
    let bytes = file.to_bytes(enc)?;
    let pause = std::env::var(SLOW_SAVE_ENV).ok().and_then(|v| v.parse::<u64>().ok());
    write_atomically(path, |f| match pause {
        None => f.write_all(&bytes),
        Some(ms) => {
            for chunk in bytes.chunks(1024) {
                f.write_all(chunk)?;
                f.flush()?;
                std::thread::sleep(std::time::Duration::from_millis(ms));
            }
            Ok(())
        }
    })
    .with_context(|| format!("cannot save {}", path.display()))
}

/// Refuses an output path whose extension names no format, before any work is done.
pub fn check_model_path(path: &Path) -> Result<()> {
    lwl::io::Encoding::from_path(path)?;
    Ok(())
}

/// Reads a CSV file with a header.
pub fn read_table(path: &Path) -> Result<lwl::Table> {
    Ok(lwl::Table::from_csv_path(path)?)
}

/// Set by Ctrl-C; learning loops poll it and stop without writing anything.
pub fn interrupt_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    // A second handler cannot be installed; then Ctrl-C keeps its default effect (the
    // process dies before anything was written, which is equally safe).
    let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
    flag
}

/// The error a learning loop returns when Ctrl-C stopped it.
pub fn interrupted() -> Result<()> {
    bail!("interrupted: nothing was written")
}
