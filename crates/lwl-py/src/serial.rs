//! INTERIM model bytes for pickling and `save`/`load`, until `lwl::io` (the versioned model-file
//! format of the core) is merged; then `to_bytes`/`from_bytes` become calls into `lwl::io` and
//! this file goes away.
//!
//! Layout: the magic `LWLPY0`, one byte with the length of the model kind, the kind (`lwpr`,
//! ...), then the model in postcard. The kind makes loading an RFWR file as LWPR an error
//! rather than garbage.

use serde::Serialize;
use serde::de::DeserializeOwned;

const MAGIC: &[u8] = b"LWLPY0";

/// The bytes of model `m` of kind `kind`.
pub fn to_bytes<M: Serialize>(kind: &str, m: &M) -> Result<Vec<u8>, String> {
    let body = postcard::to_allocvec(m).map_err(|e| format!("cannot serialise the model: {e}"))?;
    let mut out = Vec::with_capacity(MAGIC.len() + 1 + kind.len() + body.len());
    out.extend_from_slice(MAGIC);
    out.push(kind.len() as u8);
    out.extend_from_slice(kind.as_bytes());
    out.extend_from_slice(&body);
    Ok(out)
}

/// The model of kind `kind` in `bytes`; an error names what is wrong.
pub fn from_bytes<M: DeserializeOwned>(kind: &str, bytes: &[u8]) -> Result<M, String> {
    let rest =
        bytes.strip_prefix(MAGIC).ok_or_else(|| "not an lwl model (bad magic bytes)".to_owned())?;
    let (&len, rest) = rest.split_first().ok_or("truncated model header")?;
    let len = len as usize;
    if rest.len() < len {
        return Err("truncated model header".into());
    }
    let found = String::from_utf8_lossy(&rest[..len]);
    if found != kind {
        return Err(format!("this is a `{found}` model, not `{kind}`"));
    }
    let (model, tail) = postcard::take_from_bytes::<M>(&rest[len..])
        .map_err(|e| format!("corrupt `{kind}` model: {e}"))?;
    if !tail.is_empty() {
        return Err(format!("corrupt `{kind}` model: {} trailing bytes", tail.len()));
    }
    Ok(model)
}
