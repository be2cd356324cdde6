//! LWPR in the envelope: the parameters are [`LwprParams`]; the state is the number of
//! updates and the receptive fields of each output. The normalisation and the initial metric
//! are derived from the parameters on loading (and the update scratch is rebuilt on the
//! first update), so a file cannot make them disagree.

use super::envelope::{Persist, format};
use crate::Lwpr;
use crate::error::Result;
use crate::lwpr::{LwprParams, OutputModel};
use serde::{Deserialize, Serialize};

/// The learned state of an LWPR model, borrowed for writing.
#[derive(Serialize)]
pub struct LwprStateRef<'a> {
    n_updates: u64,
    outputs: &'a [OutputModel],
}

/// The learned state of an LWPR model, owned after reading.
#[derive(Deserialize)]
pub struct LwprState {
    n_updates: u64,
    outputs: Vec<OutputModel>,
}

/// Memory a model of `n_in` inputs needs before it holds any field (its `n × n` update
/// scratch and initial metric), in bytes.
fn base_bytes(n_in: usize) -> Option<usize> {
    n_in.checked_mul(n_in)?.checked_mul(4 * 8)?.checked_add(n_in.checked_mul(16 * 8)?)
}

/// A file of `file_len` bytes may make the loader allocate this much.
pub(crate) fn budget(file_len: usize) -> usize {
    (64 << 20usize).max(file_len.saturating_mul(64))
}

/// Rejects parameters whose dimensions the file cannot justify, before anything is
/// allocated from them.
pub(crate) fn check_dimensions(p: &LwprParams, file_len: usize) -> Result<()> {
    if p.norm_in.len() != p.n_in || p.norm_out.len() != p.n_out {
        return Err(format(format!(
            "n_in = {}, n_out = {} but norm_in has {} and norm_out {} entries",
            p.n_in,
            p.n_out,
            p.norm_in.len(),
            p.norm_out.len()
        )));
    }
    match base_bytes(p.n_in) {
        Some(b) if b <= budget(file_len) => Ok(()),
        _ => Err(format(format!(
            "n_in = {} needs more memory than a {file_len}-byte file justifies",
            p.n_in
        ))),
    }
}

impl Persist for Lwpr {
    const ALGORITHM: &'static str = "lwpr";
    type Params = LwprParams;
    type ParamsRef<'a> = &'a LwprParams;
    type StateRef<'a> = LwprStateRef<'a>;
    type State = LwprState;

    fn params(&self) -> &LwprParams {
        &self.params
    }

    fn state(&self) -> LwprStateRef<'_> {
        LwprStateRef { n_updates: self.n_updates, outputs: &self.outputs }
    }

    fn from_parts(params: LwprParams, state: LwprState, file_len: usize) -> Result<Self> {
        check_dimensions(&params, file_len)?;
        let mut model = params.build()?;
        model.n_updates = state.n_updates;
        model.outputs = state.outputs;
        model.validate()?;
        Ok(model)
    }
}
