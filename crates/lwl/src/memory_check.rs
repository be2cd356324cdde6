//! Restoring the state of a memory-based learner (LWR, LWPLS) from a file and checking it.
//!
//! What is stored is what cannot be derived: the samples (normalised), the frozen metric
//! scales, the bandwidth `h`, the last leave-one-out search and how many rows the k-d tree
//! covered. The running column statistics are replayed from the samples, the column
//! normalisation and the forward columns come from the parameters, and the k-d tree is
//! rebuilt over the same rows; nothing derived is trusted from the file.

use crate::bandwidth::BandwidthSearch;
use crate::error::{Error, Result};
use crate::index::SpatialIndex;
use crate::local_model::LocalModel;
use crate::local_params::LocalParams;
use crate::memory::{Columns, Memory};

fn bad(reason: String) -> Error {
    Error::Format { reason }
}

fn positive(what: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(format!("{what} must be finite and > 0, got {v}")))
    }
}

/// The parts of a [`LocalModel`] a file holds.
pub(crate) struct LocalState {
    pub rows: Vec<f64>,
    pub scale: Option<Vec<f64>>,
    pub h: f64,
    pub indexed: Option<usize>,
    pub search: Option<BandwidthSearch>,
}

impl LocalModel {
    /// Rebuilds a model from checked-for-size parameters and a file's state, then
    /// validates it.
    pub(crate) fn restore(params: LocalParams, state: LocalState) -> Result<LocalModel> {
        let mut model = LocalModel::new(params)?;
        model.memory = Memory::from_rows(model.params.n_in, model.params.n_out, state.rows)?;
        model.scale = state.scale;
        model.h = state.h;
        model.search = state.search;
        if let Some(n) = state.indexed {
            if n == 0 || n > model.memory.len() {
                return Err(bad(format!(
                    "the index covers {n} rows of a memory of {}",
                    model.memory.len()
                )));
            }
            let Some(scale) = &model.scale else {
                return Err(bad("an index without frozen metric scales".into()));
            };
            if scale.len() != model.memory.n_cols() {
                return Err(bad(format!(
                    "{} metric scales for {} columns",
                    scale.len(),
                    model.memory.n_cols()
                )));
            }
            let inputs = model.columns.inputs().to_vec();
            if !model.params.index.uses_tree(inputs.len()) {
                return Err(bad(format!("an index, but index = {:?}", model.params.index)));
            }
            let s: Vec<f64> = inputs.iter().map(|&c| scale[c]).collect();
            model.index = SpatialIndex::build_prefix(&model.memory, &inputs, &s, n);
        }
        model.validate()?;
        Ok(model)
    }

    /// The state a file needs to restore this model.
    pub(crate) fn indexed_rows(&self) -> Option<usize> {
        self.index.as_ref().map(SpatialIndex::n_indexed)
    }

    /// Checks that the model is one `learn`/`finish_training` could have produced in
    /// shape: parameters valid, derived quantities the ones the parameters give, scales,
    /// `h` and the search finite and of the right lengths, the index over the stored
    /// rows. Returns [`Error::Format`] or the parameter error naming the first fault.
    pub(crate) fn validate(&self) -> Result<()> {
        let p = &self.params;
        p.check()?;
        let col_norm: Vec<f64> = p.norm_in.iter().chain(&p.norm_out).copied().collect();
        if self.col_norm != col_norm {
            return Err(bad("column normalisation differs from norm_in/norm_out".into()));
        }
        if self.columns != Columns::forward(p.n_in, p.n_out) {
            return Err(bad("columns are not the forward columns".into()));
        }
        if self.memory.n_in() != p.n_in || self.memory.n_out() != p.n_out {
            return Err(bad("memory dimensions differ from n_in/n_out".into()));
        }
        if let Some(i) = self.memory.rows().iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("stored value {i} is not finite")));
        }
        if let Some(scale) = &self.scale {
            if scale.len() != self.memory.n_cols() {
                return Err(bad(format!(
                    "{} metric scales for {} columns",
                    scale.len(),
                    self.memory.n_cols()
                )));
            }
            for (c, &s) in scale.iter().enumerate() {
                positive(&format!("metric scale {c}"), s)?;
            }
        }
        positive("h", self.h)?;
        if let Some(idx) = &self.index
            && idx.n_indexed() > self.memory.len()
        {
            return Err(bad("the index covers rows that are not stored".into()));
        }
        if let Some(s) = &self.search {
            check_search(s, p.n_in)?;
        }
        Ok(())
    }
}

fn check_search(s: &BandwidthSearch, n_in: usize) -> Result<()> {
    if s.grid.len() != s.loo_nmse.len() {
        return Err(bad(format!(
            "bandwidth search: {} candidates but {} errors",
            s.grid.len(),
            s.loo_nmse.len()
        )));
    }
    for (k, &h) in s.grid.iter().enumerate() {
        positive(&format!("bandwidth search candidate {k}"), h)?;
    }
    positive("bandwidth search best_h", s.best_h)?;
    let stats = [
        ("best_loo_nmse", s.best_loo_nmse),
        ("mean_sum_w", s.mean_sum_w),
        ("mean_neighbours", s.mean_neighbours),
        ("mean_projections", s.mean_projections),
    ];
    let errors = s.loo_nmse.iter().flatten().map(|e| ("a leave-one-out error", *e));
    let descent = s.descent.iter().map(|(_, e)| ("the descent's error", *e));
    for (what, v) in stats.into_iter().chain(errors).chain(descent) {
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad(format!("bandwidth search: {what} must be finite and >= 0, got {v}")));
        }
    }
    if let Some((factors, _)) = &s.descent {
        if factors.len() != n_in {
            return Err(bad(format!(
                "bandwidth search: {} descent factors for {n_in} inputs",
                factors.len()
            )));
        }
        for (j, &f) in factors.iter().enumerate() {
            positive(&format!("descent factor {j}"), f)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::Learner;
    use crate::lwr::{Lwr, LwrParams};

    fn trained() -> Lwr {
        let mut m = LwrParams::new(2, 1).loo_points(50).build().unwrap();
        for i in 0..200 {
            let x = [((i * 7) % 20) as f64 / 10.0 - 1.0, ((i * 3) % 19) as f64 / 9.0 - 1.0];
            m.learn(&x, &[x[0] * x[1]]).unwrap();
        }
        m.finish_training().unwrap();
        m
    }

    #[test]
    fn a_trained_model_is_consistent() {
        let m = trained();
        assert!(m.model.index.is_some() && m.model.search.is_some());
        m.model.validate().unwrap();
    }

    #[test]
    fn each_kind_of_corruption_is_caught() {
        let base = trained();
        type Corruption = Box<dyn Fn(&mut Lwr)>;
        let corruptions: Vec<Corruption> = vec![
            Box::new(|m| m.model.col_norm[0] = 2.0),
            Box::new(|m| m.model.scale.as_mut().unwrap().pop().map(|_| ()).unwrap_or(())),
            Box::new(|m| m.model.scale.as_mut().unwrap()[0] = 0.0),
            Box::new(|m| m.model.scale.as_mut().unwrap()[1] = f64::NAN),
            Box::new(|m| m.model.h = -1.0),
            Box::new(|m| m.model.h = f64::INFINITY),
            Box::new(|m| m.model.params.cutoff = 2.0),
            Box::new(|m| m.model.search.as_mut().unwrap().grid.push(1.0)),
            Box::new(|m| m.model.search.as_mut().unwrap().best_h = 0.0),
            Box::new(|m| m.model.search.as_mut().unwrap().descent = Some((vec![1.0], 0.0))),
            Box::new(|m| m.model.search.as_mut().unwrap().loo_nmse[0] = Some(f64::NAN)),
            Box::new(|m| m.model.search.as_mut().unwrap().mean_sum_w = -1.0),
        ];
        for (i, corrupt) in corruptions.iter().enumerate() {
            let mut m = base.clone();
            corrupt(&mut m);
            assert!(m.model.validate().is_err(), "corruption {i} not detected");
        }
    }
}
