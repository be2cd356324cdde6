//! RFWR in the envelope: the parameters are [`RfwrParams`]; the state is the receptive
//! fields, the random generator (so re-initialisations continue the same stream) and the
//! counters. The normalisation, default metric, initial ridge and sample threshold are
//! derived from the parameters on loading, and the update scratch is rebuilt, so a file
//! cannot make them disagree.

use super::envelope::{Persist, format};
use super::lwpr_state::budget;
use crate::error::Result;
use crate::rfwr::{Field, Rfwr, RfwrParams, RfwrStats};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

/// The learned state of an RFWR model, borrowed for writing.
#[derive(Serialize)]
pub struct RfwrStateRef<'a> {
    fields: &'a [Field],
    rng: &'a Pcg64,
    stats: RfwrStats,
}

/// The learned state of an RFWR model, owned after reading.
#[derive(Deserialize)]
pub struct RfwrState {
    fields: Vec<Field>,
    rng: Pcg64,
    stats: RfwrStats,
}

/// Memory an RFWR model of `n_in` inputs and `n_out` outputs needs before it holds any
/// field (default metric, update and gradient scratch, a prediction's Jacobian), in bytes.
fn base_bytes(n_in: usize, n_out: usize) -> Option<usize> {
    let n1 = n_in.checked_add(1)?;
    let sq = n1.checked_mul(n1)?.checked_mul(8)?;
    let cross = n1.checked_mul(n_out)?.checked_mul(4)?;
    let lin = n1.checked_add(n_out)?.checked_mul(16)?;
    sq.checked_add(cross)?.checked_add(lin)?.checked_mul(8)
}

/// Rejects dimensions the file cannot justify, before `check()` allocates the default
/// metric from them.
fn check_dimensions(p: &RfwrParams, file_len: usize) -> Result<()> {
    match base_bytes(p.n_in, p.n_out) {
        Some(b) if b <= budget(file_len) => Ok(()),
        _ => Err(format(format!(
            "n_in = {}, n_out = {} need more memory than a {file_len}-byte file justifies",
            p.n_in, p.n_out
        ))),
    }
}

impl Persist for Rfwr {
    const ALGORITHM: &'static str = "rfwr";
    /// Version 3 added `transient_damping` and the fields' `e_fit`, version 4
    /// `trace_penalty`.
    const OLDEST_BINARY: u32 = 4;
    type Params = RfwrParams;
    type ParamsRef<'a> = &'a RfwrParams;
    type StateRef<'a> = RfwrStateRef<'a>;
    type State = RfwrState;

    fn params(&self) -> &RfwrParams {
        &self.params
    }

    fn state(&self) -> RfwrStateRef<'_> {
        RfwrStateRef { fields: &self.fields, rng: &self.rng, stats: self.stats }
    }

    fn from_parts(params: RfwrParams, state: RfwrState, file_len: usize) -> Result<Self> {
        check_dimensions(&params, file_len)?;
        let mut model = params.build()?;
        model.fields = state.fields;
        model.rng = state.rng;
        model.stats = state.stats;
        model.validate()?;
        Ok(model)
    }
}
