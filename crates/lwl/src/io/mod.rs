//! Saving and loading models: lwl's own versioned format (JSON or compact binary, both
//! lossless) with crash-safe writes, and import of the reference LWPR C library's binary
//! and XML files.
//!
//! ```
//! use lwl::io::{Encoding, Meta, Model, ModelFile};
//! let mut lwpr = lwl::LwprParams::new(1, 1).build().unwrap();
//! let mut yp = [0.0];
//! for i in 0..200 {
//!     let x = i as f64 / 100.0;
//!     lwpr.update(&[x], &[x * x], &mut yp).unwrap();
//! }
//! let file = ModelFile { meta: Meta::default_names(1, 1), model: Model::Lwpr(lwpr) };
//! for enc in [Encoding::Json, Encoding::Binary] {
//!     let bytes = file.to_bytes(enc).unwrap();
//!     let (back, _) = ModelFile::from_bytes(&bytes).unwrap();
//!     assert_eq!(back, file);
//! }
//! ```

mod atomic;
mod envelope;
mod lwpr_c;
mod lwpr_state;
mod lwpr_xml;
mod memory_state;
mod rfwr_state;

pub use atomic::write_atomically;
pub use envelope::{BINARY_MAGIC, FORMAT_VERSION, JSON_MAGIC, Persist};
pub use lwpr_c::{LWPR_C_BINARY_MAGIC, LwprCModel, LwprCRf};
pub use lwpr_state::{LwprState, LwprStateRef};
pub use memory_state::{LwplsParamsRef, LwrParamsRef, MemoryState, MemoryStateRef};
pub use rfwr_state::{RfwrState, RfwrStateRef};

use crate::error::{Error, Result};
use crate::learner::Learner;
use crate::{Lwpls, Lwpr, Lwr, Rfwr};
use envelope::format;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// What a model file says about the data, besides the model: the column names it was
/// fitted with, so that `predict` can read its inputs by name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// Input column names, `n_in` of them.
    pub input_names: Vec<String>,
    /// Output column names, `n_out` of them.
    pub output_names: Vec<String>,
}

impl Meta {
    /// `x1..xn` and `y1..ym` (the names of an imported model).
    pub fn default_names(n_in: usize, n_out: usize) -> Self {
        Meta {
            input_names: (1..=n_in).map(|i| format!("x{i}")).collect(),
            output_names: (1..=n_out).map(|i| format!("y{i}")).collect(),
        }
    }

    /// Checks that there are `n_in` input and `n_out` output names, none empty and none
    /// repeated within its list (what loading demands of a file).
    pub fn check(&self, n_in: usize, n_out: usize) -> Result<()> {
        for (what, names, n) in
            [("input", &self.input_names, n_in), ("output", &self.output_names, n_out)]
        {
            if names.len() != n {
                return Err(format(format!("{} {what} names for {n} {what}s", names.len())));
            }
            for (i, name) in names.iter().enumerate() {
                if name.is_empty() {
                    return Err(format(format!("{what} name {i} is empty")));
                }
                if names[..i].contains(name) {
                    return Err(format(format!("{what} name {name:?} appears twice")));
                }
            }
        }
        Ok(())
    }
}

/// A model of any learner lwl can save.
///
/// Adding a learner: a variant here, an `impl Persist` for it, and one arm in each `match`
/// of this module (they are marked `// each learner`).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
#[allow(clippy::large_enum_variant)] // one model per file or run; boxing buys nothing
pub enum Model {
    /// Locally weighted projection regression.
    Lwpr(Lwpr),
    /// Receptive field weighted regression.
    Rfwr(Rfwr),
    /// Memory-based locally weighted regression.
    Lwr(Lwr),
    /// Memory-based locally weighted PLS.
    Lwpls(Lwpls),
}

impl Model {
    /// The name in the envelope.
    pub fn algorithm(&self) -> &'static str {
        match self {
            // each learner
            Model::Lwpr(_) => Lwpr::ALGORITHM,
            Model::Rfwr(_) => Rfwr::ALGORITHM,
            Model::Lwr(_) => Lwr::ALGORITHM,
            Model::Lwpls(_) => Lwpls::ALGORITHM,
        }
    }

    /// The model behind the common learner interface.
    pub fn learner(&self) -> &dyn Learner {
        match self {
            // each learner
            Model::Lwpr(m) => m,
            Model::Rfwr(m) => m,
            Model::Lwr(m) => m,
            Model::Lwpls(m) => m,
        }
    }

    /// The model behind the common learner interface, mutably.
    pub fn learner_mut(&mut self) -> &mut dyn Learner {
        match self {
            // each learner
            Model::Lwpr(m) => m,
            Model::Rfwr(m) => m,
            Model::Lwr(m) => m,
            Model::Lwpls(m) => m,
        }
    }

    /// The model as a boxed learner.
    pub fn into_learner(self) -> Box<dyn Learner> {
        match self {
            // each learner
            Model::Lwpr(m) => Box::new(m),
            Model::Rfwr(m) => Box::new(m),
            Model::Lwr(m) => Box::new(m),
            Model::Lwpls(m) => Box::new(m),
        }
    }

    fn to_bytes(&self, meta: &Meta, encoding: Encoding) -> Result<Vec<u8>> {
        match self {
            // each learner
            Model::Lwpr(m) => encode(meta, m, encoding),
            Model::Rfwr(m) => encode(meta, m, encoding),
            Model::Lwr(m) => encode(meta, m, encoding),
            Model::Lwpls(m) => encode(meta, m, encoding),
        }
    }

    fn from_json(algorithm: &str, bytes: &[u8]) -> Result<Model> {
        match algorithm {
            // each learner
            Lwpr::ALGORITHM => Ok(Model::Lwpr(envelope::from_json(bytes)?)),
            Rfwr::ALGORITHM => Ok(Model::Rfwr(envelope::from_json(bytes)?)),
            Lwr::ALGORITHM => Ok(Model::Lwr(envelope::from_json(bytes)?)),
            Lwpls::ALGORITHM => Ok(Model::Lwpls(envelope::from_json(bytes)?)),
            other => Err(unknown_algorithm(other)),
        }
    }

    fn from_binary(head: &envelope::BinaryHead<'_>, file_len: usize) -> Result<Model> {
        let (v, rest) = (head.version, head.rest);
        match head.algorithm.as_str() {
            // each learner
            Lwpr::ALGORITHM => Ok(Model::Lwpr(envelope::from_binary(v, rest, file_len)?)),
            Rfwr::ALGORITHM => Ok(Model::Rfwr(envelope::from_binary(v, rest, file_len)?)),
            Lwr::ALGORITHM => Ok(Model::Lwr(envelope::from_binary(v, rest, file_len)?)),
            Lwpls::ALGORITHM => Ok(Model::Lwpls(envelope::from_binary(v, rest, file_len)?)),
            other => Err(unknown_algorithm(other)),
        }
    }
}

/// Every algorithm name this build can load.
pub const ALGORITHMS: &[&str] =
    &[Lwpr::ALGORITHM, Rfwr::ALGORITHM, Lwr::ALGORITHM, Lwpls::ALGORITHM]; // each learner

fn unknown_algorithm(name: &str) -> Error {
    format(format!("unknown algorithm {name:?} (this build reads: {})", ALGORITHMS.join(", ")))
}

/// The encodings of lwl's own format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// Readable JSON (`.json`).
    Json,
    /// Compact checksummed binary (`.lwl`).
    Binary,
}

impl Encoding {
    /// `.json` → JSON, `.lwl` → binary; anything else is an error.
    pub fn from_path(path: &Path) -> Result<Encoding> {
        match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("json") => Ok(Encoding::Json),
            Some("lwl") => Ok(Encoding::Binary),
            _ => Err(Error::Io {
                path: path.display().to_string(),
                reason: "model files must end in .lwl (binary) or .json".into(),
            }),
        }
    }
}

/// The kinds of file [`ModelFile::from_bytes`] recognises from their content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// lwl's JSON encoding.
    Json,
    /// lwl's binary encoding.
    Binary,
    /// The LWPR C library's binary file (`lwpr_write_binary`).
    LwprCBinary,
    /// The LWPR C library's XML file (`lwpr_write_xml`).
    LwprCXml,
}

impl FileKind {
    /// Recognises a file from its first bytes.
    pub fn detect(bytes: &[u8]) -> Option<FileKind> {
        if bytes.starts_with(BINARY_MAGIC) {
            return Some(FileKind::Binary);
        }
        if bytes.starts_with(LWPR_C_BINARY_MAGIC) {
            return Some(FileKind::LwprCBinary);
        }
        let text = bytes.trim_ascii_start();
        if text.starts_with(b"{") {
            Some(FileKind::Json)
        } else if text.starts_with(b"<") {
            Some(FileKind::LwprCXml)
        } else {
            None
        }
    }
}

/// A model with its metadata: what a model file holds.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFile {
    /// Column names.
    pub meta: Meta,
    /// The model.
    pub model: Model,
}

impl ModelFile {
    /// Encodes the model in lwl's own format.
    pub fn to_bytes(&self, encoding: Encoding) -> Result<Vec<u8>> {
        self.model.to_bytes(&self.meta, encoding)
    }

    /// Decodes a file of any [`FileKind`], detected from its content, and checks it
    /// completely. Any malformed, inconsistent or hostile input gives an error.
    pub fn from_bytes(bytes: &[u8]) -> Result<(ModelFile, FileKind)> {
        let kind = FileKind::detect(bytes).ok_or_else(|| {
            format("not a model file (neither lwl JSON/binary nor an LWPR C library file)")
        })?;
        let file = match kind {
            FileKind::Json => {
                let head = envelope::json_head(bytes)?;
                let model = Model::from_json(&head.algorithm, bytes)?;
                ModelFile { meta: head.meta, model }
            }
            FileKind::Binary => {
                let head = envelope::binary_head(bytes)?;
                let model = Model::from_binary(&head, bytes.len())?;
                ModelFile { meta: head.meta, model }
            }
            FileKind::LwprCBinary => lwpr_c::import(&LwprCModel::from_binary(bytes)?, bytes.len())?,
            FileKind::LwprCXml => lwpr_c::import(&lwpr_xml::parse(bytes)?, bytes.len())?,
        };
        let l = file.model.learner();
        file.meta.check(l.n_in(), l.n_out())?;
        Ok((file, kind))
    }

    /// Writes the file atomically, in the encoding its extension names (`.json`, `.lwl`).
    pub fn save(&self, path: &Path) -> Result<()> {
        save_with(path, |enc| self.to_bytes(enc))
    }

    /// Reads a model file of any [`FileKind`].
    pub fn load(path: &Path) -> Result<(ModelFile, FileKind)> {
        let bytes = std::fs::read(path)
            .map_err(|e| Error::Io { path: path.display().to_string(), reason: e.to_string() })?;
        ModelFile::from_bytes(&bytes).map_err(|e| match e {
            Error::Format { reason } => {
                Error::Format { reason: format!("{}: {reason}", path.display()) }
            }
            other => other,
        })
    }
}

/// Encodes a borrowed model with its metadata: the bytes
/// `ModelFile { meta, model: Model::X(model) }.to_bytes(encoding)` gives, without moving the
/// model into a [`ModelFile`] (a binding that keeps the model elsewhere saves a copy).
///
/// The column names are not checked here; [`Meta::check`] them first, or loading the file
/// will refuse it.
///
/// ```
/// use lwl::io::{Encoding, Meta, Model, ModelFile};
/// let rfwr = lwl::RfwrParams::new(2, 1).build().unwrap();
/// let meta = Meta::default_names(2, 1);
/// let bytes = lwl::io::encode(&meta, &rfwr, Encoding::Binary).unwrap();
/// let file = ModelFile { meta, model: Model::Rfwr(rfwr) };
/// assert_eq!(bytes, file.to_bytes(Encoding::Binary).unwrap());
/// ```
pub fn encode<T: Persist>(meta: &Meta, model: &T, encoding: Encoding) -> Result<Vec<u8>> {
    match encoding {
        Encoding::Json => envelope::to_json(meta, model),
        Encoding::Binary => envelope::to_binary(meta, model),
    }
}

/// Writes a borrowed model atomically, in the encoding the extension of `path` names: what
/// [`ModelFile::save`] writes for the same model and metadata.
pub fn save<T: Persist>(path: &Path, meta: &Meta, model: &T) -> Result<()> {
    save_with(path, |enc| encode(meta, model, enc))
}

fn save_with(path: &Path, encode: impl FnOnce(Encoding) -> Result<Vec<u8>>) -> Result<()> {
    let bytes = encode(Encoding::from_path(path)?)?;
    write_atomically(path, |f| f.write_all(&bytes))
}
