//! Consistency check of a model state that did not come from `update` (a loaded or imported
//! file): every array length agrees with the parameters, every number is finite and in its
//! range, and the cached quantities agree with what they cache.

use super::model::Lwpr;
use crate::error::{Error, Result};
use crate::metric::Metric;

pub(crate) use super::field::{Field, Projection};

/// Relative tolerance of the checks of cached quantities (`D = MᵀM`, `‖u‖`). The caches are
/// recomputed by the same code that wrote them, so they agree far better than this; the
/// slack admits files written by other implementations.
const CACHE_TOL: f64 = 1e-9;

fn bad(reason: String) -> Error {
    Error::Format { reason }
}

fn finite(what: &str, v: f64) -> Result<()> {
    if v.is_finite() { Ok(()) } else { Err(bad(format!("{what} is not finite ({v})"))) }
}

fn non_negative(what: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(bad(format!("{what} must be finite and >= 0, got {v}")))
    }
}

fn vector(what: &str, v: &[f64], len: usize) -> Result<()> {
    if v.len() != len {
        return Err(bad(format!("{what} has length {}, expected {len}", v.len())));
    }
    match v.iter().position(|a| !a.is_finite()) {
        Some(i) => Err(bad(format!("{what}[{i}] is not finite ({})", v[i]))),
        None => Ok(()),
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= CACHE_TOL * (1.0 + a.abs().max(b.abs()))
}

/// Checks a metric of dimension `n` in the storage `diag` asks for, with `D = MᵀM`.
pub(crate) fn check_metric(what: &str, m: &Metric, n: usize, diag: bool) -> Result<()> {
    if m.n() != n {
        return Err(bad(format!("{what}: dimension {}, expected {n}", m.n())));
    }
    if m.is_diagonal() != diag {
        return Err(bad(format!(
            "{what}: {} storage, but the parameters say diag_only = {diag}",
            if m.is_diagonal() { "diagonal" } else { "full" }
        )));
    }
    let len = if diag { n } else { n * n };
    vector(&format!("{what}.m"), m.m(), len)?;
    vector(&format!("{what}.d"), m.d(), len)?;
    let (mm, dd) = (m.m(), m.d());
    if diag {
        for i in 0..n {
            if !close(dd[i], mm[i] * mm[i]) {
                return Err(bad(format!(
                    "{what}: D[{i}] = {} is not M[{i}]² = {}",
                    dd[i],
                    mm[i] * mm[i]
                )));
            }
        }
        return Ok(());
    }
    for i in 0..n {
        for j in 0..n {
            if j < i && mm[i * n + j] != 0.0 {
                return Err(bad(format!("{what}: M is not upper triangular at ({i},{j})")));
            }
            let s: f64 = (0..=i.min(j)).map(|k| mm[k * n + i] * mm[k * n + j]).sum();
            if !close(dd[i * n + j], s) {
                return Err(bad(format!(
                    "{what}: D[{i},{j}] = {} is not (MᵀM) = {s}",
                    dd[i * n + j]
                )));
            }
        }
    }
    Ok(())
}

fn check_projection(what: &str, p: &Projection, n: usize) -> Result<()> {
    for (name, v) in [("u", &p.u), ("sz", &p.sz), ("p", &p.p), ("t", &p.t), ("c", &p.c)] {
        vector(&format!("{what}.{name}"), v, n)?;
    }
    let norm = p.u.iter().map(|a| a * a).sum::<f64>().sqrt();
    if !close(p.u_norm, norm) {
        return Err(bad(format!("{what}.u_norm = {} but |u| = {norm}", p.u_norm)));
    }
    if !(p.ss.is_finite() && p.ss > 0.0) {
        return Err(bad(format!("{what}.ss must be finite and > 0, got {}", p.ss)));
    }
    for (name, v) in [("sr", p.sr), ("beta", p.beta), ("h", p.h), ("r", p.r)] {
        finite(&format!("{what}.{name}"), v)?;
    }
    for (name, v) in
        [("sse", p.sse), ("w_sum", p.w_sum), ("n_data", p.n_data), ("stat_w", p.stat_w), ("e", p.e)]
    {
        non_negative(&format!("{what}.{name}"), v)?;
    }
    Ok(())
}

fn check_field(what: &str, f: &Field, model: &Lwpr) -> Result<()> {
    let p = &model.params;
    let n = p.n_in;
    vector(&format!("{what}.c"), &f.c, n)?;
    vector(&format!("{what}.x0"), &f.x0, n)?;
    check_metric(&format!("{what}.metric"), &f.metric, n, p.diag_only)?;
    let storage = f.metric.storage_len();
    vector(&format!("{what}.alpha"), &f.alpha, storage)?;
    if let Some(a) = f.alpha.iter().find(|a| **a < 0.0) {
        return Err(bad(format!("{what}.alpha holds a negative learning rate {a}")));
    }
    vector(&format!("{what}.meta_h"), &f.meta_h, if p.meta { storage } else { 0 })?;
    if !(f.lambda > 0.0 && f.lambda <= 1.0) {
        return Err(bad(format!("{what}.lambda must be in (0, 1], got {}", f.lambda)));
    }
    non_negative(&format!("{what}.w_sum"), f.w_sum)?;
    non_negative(&format!("{what}.n_data"), f.n_data)?;
    non_negative(&format!("{what}.sum_e2"), f.sum_e2)?;
    non_negative(&format!("{what}.sum_e_cv2"), f.sum_e_cv2)?;
    finite(&format!("{what}.beta0"), f.beta0)?;
    if f.proj.is_empty() || f.proj.len() > p.max_projections {
        return Err(bad(format!(
            "{what} has {} projections, expected 1..={}",
            f.proj.len(),
            p.max_projections
        )));
    }
    for (r, pj) in f.proj.iter().enumerate() {
        check_projection(&format!("{what}.proj[{r}]"), pj, n)?;
    }
    Ok(())
}

impl Lwpr {
    /// Checks that a state assembled from a file is one `update` could have produced in
    /// shape: parameters valid, normalisation and initial metric derived from them, one set
    /// of fields per output, every length and range right. Returns [`Error::Format`] or the
    /// parameter error naming the first fault.
    pub(crate) fn validate(&self) -> Result<()> {
        let p = &self.params;
        p.check()?;
        if self.norm.norm_in() != p.norm_in.as_slice()
            || self.norm.norm_out() != p.norm_out.as_slice()
        {
            return Err(bad("normalisation differs from norm_in/norm_out".into()));
        }
        if self.init_metric != p.initial_metric()? {
            return Err(bad("initial metric differs from the one init_d gives".into()));
        }
        if self.outputs.len() != p.n_out {
            return Err(bad(format!(
                "{} output models, expected n_out = {}",
                self.outputs.len(),
                p.n_out
            )));
        }
        for (j, out) in self.outputs.iter().enumerate() {
            for (k, f) in out.fields.iter().enumerate() {
                check_field(&format!("output {j} field {k}"), f, self)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::LwprParams;

    fn trained() -> Lwpr {
        let mut m = LwprParams::new(2, 1).init_d(30.0).build().unwrap();
        let mut yp = [0.0];
        for i in 0..400 {
            let x = [(i % 20) as f64 / 10.0 - 1.0, (i / 20) as f64 / 10.0 - 1.0];
            m.update(&x, &[x[0] * x[1]], &mut yp).unwrap();
        }
        m
    }

    #[test]
    fn a_trained_model_is_consistent() {
        trained().validate().unwrap();
    }

    #[test]
    fn each_kind_of_corruption_is_caught() {
        let base = trained();
        type Corruption = Box<dyn Fn(&mut Lwpr)>;
        let corruptions: Vec<Corruption> = vec![
            Box::new(|m| m.outputs[0].fields[0].c.push(0.0)),
            Box::new(|m| m.outputs[0].fields[0].x0[1] = f64::NAN),
            Box::new(|m| m.outputs[0].fields[0].proj[0].u_norm *= 2.0),
            Box::new(|m| m.outputs[0].fields[0].proj[0].ss = 0.0),
            Box::new(|m| m.outputs[0].fields[0].proj.clear()),
            Box::new(|m| m.outputs[0].fields[0].lambda = 1.5),
            Box::new(|m| m.outputs[0].fields[0].alpha.pop().map(|_| ()).unwrap_or(())),
            Box::new(|m| m.outputs[0].fields[0].metric.m_mut()[0] *= 2.0),
            Box::new(|m| {
                m.outputs[0].fields[0].metric = Metric::scaled_identity(2, 1.0, false).unwrap()
            }),
            Box::new(|m| m.outputs[0].fields[0].meta_h = vec![0.0; 2]),
            Box::new(|m| m.outputs.push(m.outputs[0].clone())),
            Box::new(|m| m.params.w_gen = 2.0),
            Box::new(|m| m.init_metric = Metric::scaled_identity(2, 7.0, true).unwrap()),
        ];
        for (i, corrupt) in corruptions.iter().enumerate() {
            let mut m = base.clone();
            corrupt(&mut m);
            assert!(m.validate().is_err(), "corruption {i} not detected");
        }
    }
}
