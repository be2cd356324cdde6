//! The envelope around every saved model, in its two encodings.
//!
//! JSON: one object `{"magic": "lwl-model", "format_version": 2, "algorithm": "...",
//! "meta": {...}, "params": {...}, "state": {...}}`. Floats are written in their shortest
//! round-tripping form and parsed exactly, so a JSON file is as lossless as the binary one.
//!
//! Binary (all integers little-endian):
//!
//! | bytes | content |
//! |---|---|
//! | 0..8 | magic `LWLMODEL` |
//! | 8..12 | format version (u32) |
//! | 12..20 | payload length in bytes (u64) |
//! | 20..24 | CRC-32 (IEEE) of the payload (u32) |
//! | 24.. | payload: postcard encodings of `(algorithm, meta)`, then `params`, then `state` |
//!
//! The file must be exactly `24 + payload length` bytes long and the checksum must match
//! before anything is decoded. Postcard's length prefixes are checked against the bytes
//! that remain before a sequence is preallocated, so a hostile length cannot make the
//! loader reserve more than the file can fill.

use super::Meta;
use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Magic of the JSON encoding (the `magic` member).
pub const JSON_MAGIC: &str = "lwl-model";
/// Magic of the binary encoding (its first 8 bytes).
pub const BINARY_MAGIC: &[u8; 8] = b"LWLMODEL";
/// The format version this build writes.
///
/// Version 2 added parameters (`cv_folds` of LWR/LWPLS, `reference_steps` and
/// `bounded_steps` of LWPR); version 3 added RFWR's `transient_damping` parameter and its
/// fields' `e_fit` trace (absent, they read `false` and 0: the model goes on learning as the
/// build that wrote it did); version 4 added RFWR's `trace_penalty` (absent: `false`, eq.
/// 12's penalty, the only one before). JSON names its members, so older JSON files still
/// load; the binary encoding is positional, so a binary file older than its learner's layout
/// ([`Persist::OLDEST_BINARY`]: 2 for LWPR, LWR and LWPLS, 4 for RFWR) cannot be read and is
/// refused with a message that says so.
pub const FORMAT_VERSION: u32 = 4;
/// The oldest JSON format version this build reads.
const OLDEST_JSON_VERSION: u32 = 1;
/// The oldest binary format version any learner's layout is still read from.
const OLDEST_BINARY_VERSION: u32 = 2;
const HEADER_LEN: usize = 24;

/// A learner whose state can be saved in the envelope.
///
/// Implementations live next to the learner's own I/O glue (`io/lwpr_state.rs` for LWPR).
/// `from_parts` must re-validate everything: it is the only gate between an untrusted file
/// and a model.
pub trait Persist: Sized {
    /// The name in the envelope's `algorithm` member.
    const ALGORITHM: &'static str;
    /// The oldest binary format version whose parameter and state layout is this build's.
    const OLDEST_BINARY: u32 = OLDEST_BINARY_VERSION;
    /// The learner's parameter struct, for reading.
    type Params: DeserializeOwned;
    /// A borrowed view of the parameters, for writing (same encoding as `Params`).
    type ParamsRef<'a>: Serialize
    where
        Self: 'a;
    /// A borrowed view of the learned state, for writing.
    type StateRef<'a>: Serialize
    where
        Self: 'a;
    /// The owned learned state, for reading (same encoding as `StateRef`).
    type State: DeserializeOwned;
    /// The parameters.
    fn params(&self) -> Self::ParamsRef<'_>;
    /// The learned state.
    fn state(&self) -> Self::StateRef<'_>;
    /// Rebuilds and fully validates a model; `file_len` is the size of the file it came
    /// from, which bounds the memory the model may need.
    fn from_parts(params: Self::Params, state: Self::State, file_len: usize) -> Result<Self>;
}

pub(crate) fn format(reason: impl Into<String>) -> Error {
    Error::Format { reason: reason.into() }
}

#[derive(Serialize)]
struct JsonOut<'a, P, S> {
    magic: &'a str,
    format_version: u32,
    algorithm: &'a str,
    meta: &'a Meta,
    params: P,
    state: S,
}

/// The members needed before the algorithm is known (others are ignored at this stage).
#[derive(Deserialize)]
pub(crate) struct JsonHead {
    magic: String,
    format_version: u32,
    pub algorithm: String,
    pub meta: Meta,
}

#[derive(Deserialize)]
struct JsonBody<P, S> {
    params: P,
    state: S,
}

/// Writes `model` as JSON.
pub(crate) fn to_json<T: Persist>(meta: &Meta, model: &T) -> Result<Vec<u8>> {
    let out = JsonOut {
        magic: JSON_MAGIC,
        format_version: FORMAT_VERSION,
        algorithm: T::ALGORITHM,
        meta,
        params: model.params(),
        state: model.state(),
    };
    serde_json::to_vec(&out).map_err(|e| format(format!("cannot encode JSON: {e}")))
}

/// Reads and checks the head of a JSON file.
pub(crate) fn json_head(bytes: &[u8]) -> Result<JsonHead> {
    let head: JsonHead =
        serde_json::from_slice(bytes).map_err(|e| format(format!("invalid JSON envelope: {e}")))?;
    if head.magic != JSON_MAGIC {
        return Err(format(format!("magic is {:?}, expected {JSON_MAGIC:?}", head.magic)));
    }
    if !(OLDEST_JSON_VERSION..=FORMAT_VERSION).contains(&head.format_version) {
        return Err(format(format!(
            "format version {} is not supported (this build reads JSON versions \
             {OLDEST_JSON_VERSION}-{FORMAT_VERSION})",
            head.format_version
        )));
    }
    Ok(head)
}

/// Decodes the body of a JSON file whose head named algorithm `T`.
pub(crate) fn from_json<T: Persist>(bytes: &[u8]) -> Result<T> {
    let body: JsonBody<T::Params, T::State> = serde_json::from_slice(bytes)
        .map_err(|e| format(format!("invalid {} model: {e}", T::ALGORITHM)))?;
    T::from_parts(body.params, body.state, bytes.len())
}

fn check_binary_version(v: u32, oldest: u32, algorithm: &str) -> Result<()> {
    if (oldest..=FORMAT_VERSION).contains(&v) {
        Ok(())
    } else if v < oldest {
        Err(format(format!(
            "binary format version {v} was written by an earlier lwl whose {algorithm} \
             parameters are laid out differently; this build reads {algorithm} binary versions \
             {oldest}-{FORMAT_VERSION} (JSON files of version {v} still load: save the model as \
             .json with the build that wrote it)"
        )))
    } else {
        Err(format(format!(
            "format version {v} is not supported (this build reads version {FORMAT_VERSION})"
        )))
    }
}

/// Writes `model` in the binary encoding.
pub(crate) fn to_binary<T: Persist>(meta: &Meta, model: &T) -> Result<Vec<u8>> {
    let enc = |e: postcard::Error| format(format!("cannot encode: {e}"));
    let mut payload = postcard::to_allocvec(&(T::ALGORITHM, meta)).map_err(enc)?;
    payload.extend(postcard::to_allocvec(&model.params()).map_err(enc)?);
    payload.extend(postcard::to_allocvec(&model.state()).map_err(enc)?);
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(BINARY_MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// The checked payload of a binary file, split after its head.
pub(crate) struct BinaryHead<'a> {
    pub version: u32,
    pub algorithm: String,
    pub meta: Meta,
    pub rest: &'a [u8],
}

/// Checks magic, version, length and checksum and decodes the head.
pub(crate) fn binary_head(bytes: &[u8]) -> Result<BinaryHead<'_>> {
    if bytes.len() < HEADER_LEN {
        return Err(format(format!("file is {} bytes, shorter than the header", bytes.len())));
    }
    if &bytes[..8] != BINARY_MAGIC {
        return Err(format("not an lwl binary model (bad magic)"));
    }
    let u32_at =
        |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    let version = u32_at(8);
    check_binary_version(version, OLDEST_BINARY_VERSION, "model")?;
    let mut len = [0u8; 8];
    len.copy_from_slice(&bytes[12..20]);
    let declared = u64::from_le_bytes(len);
    let payload = &bytes[HEADER_LEN..];
    if declared != payload.len() as u64 {
        return Err(format(format!(
            "payload is {} bytes but the header declares {declared} (truncated or padded file)",
            payload.len()
        )));
    }
    let crc = u32_at(20);
    let actual = crc32fast::hash(payload);
    if crc != actual {
        return Err(format(format!("checksum mismatch (stored {crc:08x}, computed {actual:08x})")));
    }
    let ((algorithm, meta), rest): ((String, Meta), &[u8]) =
        postcard::take_from_bytes(payload).map_err(|e| format(format!("invalid head: {e}")))?;
    Ok(BinaryHead { version, algorithm, meta, rest })
}

/// Decodes parameters and state of algorithm `T` from the rest of a binary payload of
/// format `version`.
pub(crate) fn from_binary<T: Persist>(version: u32, rest: &[u8], file_len: usize) -> Result<T> {
    check_binary_version(version, T::OLDEST_BINARY, T::ALGORITHM)?;
    let dec =
        |what: &str, e: postcard::Error| format(format!("invalid {} {what}: {e}", T::ALGORITHM));
    let (params, rest): (T::Params, &[u8]) =
        postcard::take_from_bytes(rest).map_err(|e| dec("parameters", e))?;
    let (state, rest): (T::State, &[u8]) =
        postcard::take_from_bytes(rest).map_err(|e| dec("state", e))?;
    if !rest.is_empty() {
        return Err(format(format!("{} unexpected bytes after the state", rest.len())));
    }
    T::from_parts(params, state, file_len)
}
