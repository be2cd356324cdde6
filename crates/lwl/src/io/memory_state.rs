//! LWR and LWPLS in the envelope. The parameters are [`LwrParams`] / [`LwplsParams`]; the
//! state is what `learn` and `finish_training` produced: the stored samples (divided by
//! `norm_in` / `norm_out`, row-major `[x; y]`), the frozen metric scales `1/σ` (absent
//! before `finish_training`), the bandwidth `h`, the last leave-one-out search and the
//! number of rows the k-d tree covered. The tree itself, the running column statistics
//! and the LWPLS fit settings are rebuilt on loading.

use super::envelope::{Persist, format};
use super::lwpr_state::budget;
use crate::bandwidth::BandwidthSearch;
use crate::error::Result;
use crate::local_model::LocalModel;
use crate::local_params::LocalParams;
use crate::lwpls::{Lwpls, LwplsFit, LwplsParams};
use crate::lwr::{Lwr, LwrParams};
use crate::memory_check::LocalState;
use serde::{Deserialize, Serialize};

/// [`LwrParams`], borrowed for writing.
#[derive(Serialize)]
pub struct LwrParamsRef<'a> {
    local: &'a LocalParams,
}

/// [`LwplsParams`], borrowed for writing.
#[derive(Serialize)]
pub struct LwplsParamsRef<'a> {
    local: &'a LocalParams,
    phi: f64,
    n_projections: usize,
}

/// The learned state of a memory-based model, borrowed for writing.
#[derive(Serialize)]
pub struct MemoryStateRef<'a> {
    rows: &'a [f64],
    scale: Option<&'a [f64]>,
    h: f64,
    indexed: Option<usize>,
    search: Option<&'a BandwidthSearch>,
}

/// The learned state of a memory-based model, owned after reading.
#[derive(Deserialize)]
pub struct MemoryState {
    rows: Vec<f64>,
    scale: Option<Vec<f64>>,
    h: f64,
    indexed: Option<usize>,
    search: Option<BandwidthSearch>,
}

fn state_of(m: &LocalModel) -> MemoryStateRef<'_> {
    MemoryStateRef {
        rows: m.memory.rows(),
        scale: m.scale.as_deref(),
        h: m.h,
        indexed: m.indexed_rows(),
        search: m.search.as_ref(),
    }
}

/// Rejects dimensions the file cannot justify, before anything is allocated from them: a
/// local fit works on `n × n` systems of the `n = n_in + n_out` columns.
fn restore(local: LocalParams, state: MemoryState, file_len: usize) -> Result<LocalModel> {
    let fits = local
        .n_in
        .checked_add(local.n_out)
        .and_then(|n| n.checked_mul(n))
        .and_then(|nn| nn.checked_mul(4 * 8))
        .is_some_and(|b| b <= budget(file_len));
    if !fits {
        return Err(format(format!(
            "n_in = {}, n_out = {} need more memory than a {file_len}-byte file justifies",
            local.n_in, local.n_out
        )));
    }
    let state = LocalState {
        rows: state.rows,
        scale: state.scale,
        h: state.h,
        indexed: state.indexed,
        search: state.search,
    };
    LocalModel::restore(local, state)
}

impl Persist for Lwr {
    const ALGORITHM: &'static str = "lwr";
    type Params = LwrParams;
    type ParamsRef<'a> = LwrParamsRef<'a>;
    type StateRef<'a> = MemoryStateRef<'a>;
    type State = MemoryState;

    fn params(&self) -> LwrParamsRef<'_> {
        LwrParamsRef { local: &self.model.params }
    }

    fn state(&self) -> MemoryStateRef<'_> {
        state_of(&self.model)
    }

    fn from_parts(params: LwrParams, state: MemoryState, file_len: usize) -> Result<Self> {
        params.check()?;
        Ok(Lwr { model: restore(params.local, state, file_len)? })
    }
}

impl Persist for Lwpls {
    const ALGORITHM: &'static str = "lwpls";
    type Params = LwplsParams;
    type ParamsRef<'a> = LwplsParamsRef<'a>;
    type StateRef<'a> = MemoryStateRef<'a>;
    type State = MemoryState;

    fn params(&self) -> LwplsParamsRef<'_> {
        LwplsParamsRef {
            local: &self.model.params,
            phi: self.fit.phi,
            n_projections: self.fit.n_projections,
        }
    }

    fn state(&self) -> MemoryStateRef<'_> {
        state_of(&self.model)
    }

    fn from_parts(params: LwplsParams, state: MemoryState, file_len: usize) -> Result<Self> {
        params.check()?;
        let fit = LwplsFit { phi: params.phi, n_projections: params.n_projections };
        Ok(Lwpls { model: restore(params.local, state, file_len)?, fit })
    }
}
