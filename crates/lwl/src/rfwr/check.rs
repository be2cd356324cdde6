//! Consistency check of an RFWR state that did not come from `update` (a loaded file):
//! every array has the length the parameters give, every number is finite and in range,
//! the cached `D = MᵀM` agrees with `M`, `P` is symmetric, the derived quantities are the
//! ones the parameters derive, and the random generator is a valid PCG stream. A model
//! that passes cannot make `update` or `predict` index out of bounds.

use super::field::Field;
use super::model::Rfwr;
use crate::error::{Error, Result};
use crate::lwpr::check::check_metric;
use serde::Deserialize;

fn bad(reason: String) -> Error {
    Error::Format { reason }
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

fn non_negative(what: &str, v: &[f64]) -> Result<()> {
    match v.iter().position(|a| *a < 0.0) {
        Some(i) => Err(bad(format!("{what}[{i}] is negative ({})", v[i]))),
        None => Ok(()),
    }
}

fn non_negative_scalar(what: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(bad(format!("{what} must be finite and >= 0, got {v}")))
    }
}

/// `n1 × n1` row-major, finite, exactly symmetric (the RLS step writes both triangles with
/// one value) with a non-negative diagonal.
fn symmetric(what: &str, p: &[f64], n1: usize) -> Result<()> {
    vector(what, p, n1 * n1)?;
    for a in 0..n1 {
        if p[a * n1 + a] < 0.0 {
            return Err(bad(format!("{what}[{a},{a}] is negative ({})", p[a * n1 + a])));
        }
        for b in 0..a {
            if p[a * n1 + b] != p[b * n1 + a] {
                return Err(bad(format!("{what} is not symmetric at ({a},{b})")));
            }
        }
    }
    Ok(())
}

fn check_field(what: &str, f: &Field, model: &Rfwr) -> Result<()> {
    let p = &model.params;
    let (n, m) = (p.n_in, p.n_out);
    let n1 = n + 1;
    vector(&format!("{what}.c"), &f.c, n)?;
    check_metric(&format!("{what}.metric"), &f.metric, n, p.diag_only)?;
    let len = f.metric.storage_len();
    vector(&format!("{what}.beta"), &f.beta, n1 * m)?;
    symmetric(&format!("{what}.p"), &f.p, n1)?;
    vector(&format!("{what}.ridge"), &f.ridge, n1)?;
    non_negative(&format!("{what}.ridge"), &f.ridge)?;
    vector(&format!("{what}.ridge_pending"), &f.ridge_pending, n1)?;
    if !(f.lambda > 0.0 && f.lambda <= 1.0) {
        return Err(bad(format!("{what}.lambda must be in (0, 1], got {}", f.lambda)));
    }
    non_negative_scalar(&format!("{what}.n_data"), f.n_data)?;
    non_negative_scalar(&format!("{what}.w_sum"), f.w_sum)?;
    vector(&format!("{what}.e_out"), &f.e_out, m)?;
    non_negative(&format!("{what}.e_out"), &f.e_out)?;
    non_negative_scalar(&format!("{what}.e_fit"), f.e_fit)?;
    vector(&format!("{what}.h"), &f.h, n1 * m)?;
    vector(&format!("{what}.r"), &f.r, n1 * n1)?;
    vector(&format!("{what}.alpha"), &f.alpha, len)?;
    non_negative(&format!("{what}.alpha"), &f.alpha)?;
    vector(&format!("{what}.meta_b"), &f.meta_b, len)?;
    vector(&format!("{what}.meta_h"), &f.meta_h, len)?;
    Ok(())
}

/// The serde image of `rand_pcg::Pcg64` (a 128-bit LCG state and increment).
#[derive(Deserialize)]
#[cfg_attr(test, derive(serde::Serialize))]
struct PcgImage {
    #[allow(dead_code)]
    state: u128,
    increment: u128,
}

impl Rfwr {
    /// Checks that a state assembled from a file is one `update` could have produced in
    /// shape: parameters valid, normalisation, default metric, ridge and sample threshold
    /// derived from them, every field's arrays of the right length and finite. Returns
    /// [`Error::Format`] or the parameter error naming the first fault.
    pub(crate) fn validate(&self) -> Result<()> {
        let p = &self.params;
        p.check()?;
        if self.norm != p.normalization()? {
            return Err(bad("normalisation differs from norm_in/norm_out".into()));
        }
        if self.default_metric != p.default_metric()? {
            return Err(bad("default metric differs from the one init_d gives".into()));
        }
        if self.ridge0 != p.ridge_inputs()? {
            return Err(bad("initial ridge differs from init_ridge/bias_ridge".into()));
        }
        if self.min_samples != p.min_samples_value() {
            return Err(bad("sample threshold differs from min_samples".into()));
        }
        for (k, f) in self.fields.iter().enumerate() {
            check_field(&format!("field {k}"), f, self)?;
        }
        // A PCG increment is odd by construction; an even one would be a degenerate stream.
        let bytes = postcard::to_allocvec(&self.rng)
            .map_err(|e| bad(format!("cannot encode the random generator: {e}")))?;
        let image: PcgImage = postcard::from_bytes(&bytes)
            .map_err(|e| bad(format!("random generator state: {e}")))?;
        if image.increment.is_multiple_of(2) {
            return Err(bad("random generator increment is even (not a PCG stream)".into()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metric::Metric;
    use crate::rfwr::RfwrParams;

    fn trained(diag: bool) -> Rfwr {
        let mut m = RfwrParams::new(2, 1).init_d(20.0).diag_only(diag).build().unwrap();
        let mut yp = [0.0];
        for i in 0..600 {
            let x = [((i * 7) % 20) as f64 / 10.0 - 1.0, ((i * 3) % 19) as f64 / 9.0 - 1.0];
            m.update(&x, &[x[0] * x[1]], &mut yp).unwrap();
        }
        assert!(m.n_fields() > 1);
        m
    }

    #[test]
    fn a_trained_model_is_consistent() {
        trained(true).validate().unwrap();
        trained(false).validate().unwrap();
    }

    #[test]
    fn each_kind_of_corruption_is_caught() {
        for diag in [true, false] {
            let base = trained(diag);
            type Corruption = Box<dyn Fn(&mut Rfwr)>;
            let corruptions: Vec<Corruption> = vec![
                Box::new(|m| m.fields[0].c.push(0.0)),
                Box::new(|m| m.fields[0].beta[1] = f64::NAN),
                Box::new(|m| m.fields[0].p.pop().map(|_| ()).unwrap_or(())),
                Box::new(|m| m.fields[0].p[1] += 1.0),
                Box::new(|m| m.fields[0].p[0] = -1.0),
                Box::new(|m| m.fields[0].ridge[0] = -0.5),
                Box::new(|m| m.fields[0].ridge_pending.clear()),
                Box::new(|m| m.fields[0].lambda = 0.0),
                Box::new(|m| m.fields[0].n_data = f64::INFINITY),
                Box::new(|m| m.fields[0].w_sum = -1.0),
                Box::new(|m| m.fields[0].e_out.push(0.0)),
                Box::new(|m| m.fields[0].e_fit = -1.0),
                Box::new(|m| m.fields[0].h.clear()),
                Box::new(|m| m.fields[0].r[0] = f64::NAN),
                Box::new(|m| m.fields[0].alpha[0] = -1.0),
                Box::new(|m| m.fields[0].meta_b.pop().map(|_| ()).unwrap_or(())),
                Box::new(|m| m.fields[0].meta_h.push(0.0)),
                Box::new(|m| m.fields[0].metric.m_mut()[0] *= 2.0),
                Box::new(|m| {
                    let diag = m.params.diag_only;
                    m.fields[0].metric = Metric::scaled_identity(2, 1.0, !diag).unwrap()
                }),
                Box::new(|m| m.params.w_gen = 2.0),
                Box::new(|m| m.default_metric = Metric::scaled_identity(2, 7.0, true).unwrap()),
                Box::new(|m| m.ridge0[0] *= 2.0),
                Box::new(|m| m.min_samples += 1.0),
            ];
            for (i, corrupt) in corruptions.iter().enumerate() {
                let mut m = base.clone();
                corrupt(&mut m);
                assert!(m.validate().is_err(), "corruption {i} (diag {diag}) not detected");
            }
        }
    }

    #[test]
    fn an_even_pcg_increment_is_caught() {
        let m = trained(true);
        let image = PcgImage { state: 12345, increment: 4 };
        let mut bad = m.clone();
        bad.rng = postcard::from_bytes(&postcard::to_allocvec(&image).unwrap()).unwrap();
        assert!(bad.validate().is_err());
    }
}
