//! Import of models saved by the reference LWPR C library (`lwpr_write_binary`), and the
//! mapping of its receptive-field state onto ours (shared with the XML import).
//!
//! # Binary layout
//! Native-endian C `int`s (4 bytes) and `double`s; matrices column-major, `rows` doubles per
//! column. `"LWPR"`, version `-1`, `nIn`, `nOut`, kernel (0 Gaussian, 1 BiSquare), name
//! length and name bytes, `n_data`, `mean_x[nIn]`, `var_x[nIn]`, `diag_only`, `update_D`,
//! `meta`, `meta_rate`, `penalty`, `init_alpha[nIn×nIn]`, `norm_in[nIn]`, `norm_out[nOut]`,
//! `init_D[nIn×nIn]`, `init_M[nIn×nIn]`, `w_gen`, `w_prune`, `init_lambda`, `final_lambda`,
//! `tau_lambda`, `init_S2`, `add_threshold`; then per output `"SUBM"`, its index,
//! `numRFS`, `n_pruned` and `numRFS` records; then `"RPWL"`. A record is `"[RF]"`, `nReg`,
//! `D`, `M`, `alpha` (`nIn×nIn`), `beta0`, `beta[nReg]`, `c[nIn]`, `SXresYres[nIn×nReg]`,
//! `SSs2[nReg]`, `SSYres[nReg]`, `SSXres[nIn×nReg]`, `U[nIn×nReg]`, `P[nIn×nReg]`,
//! `H[nReg]`, `r[nReg]`, `h[nIn×nIn]`, `b[nIn×nIn]`, `sum_w[nReg]`, `sum_e_cv2[nReg]`,
//! `sum_e2`, `SSp`, `n_data[nReg]`, `trustworthy` (int), `lambda[nReg]`, `mean_x[nIn]`,
//! `var_x[nIn]`, `w`, `s[nReg]`.
//!
//! # What carries over
//! | C library | lwl |
//! |---|---|
//! | `c`, `mean_x`, `beta0`, `trustworthy` | field centre, `x0`, `β0`, trustworthy |
//! | `M` (upper triangle, or diagonal) | metric `M`; `D = MᵀM` is recomputed (the file's `D` must agree) |
//! | `alpha` | learning rates of the stored entries of `M` |
//! | `h` (with `meta`) | IDBD traces; `b = ln alpha` is derived, not read |
//! | `SXresYres` column r | raw `u_r` (`‖u_r‖` recomputed); the file's normalised `U` must agree with it |
//! | `SSs2`, `SSYres`, `SSXres`, `P`, `beta` | `SS_r`, `SR_r`, `SZ_r`, `p_r`, `β_r` |
//! | `sum_w[r]`, `n_data[r]` | per-projection weight sums and counts; `[0]` also the field's `W` and count |
//! | `sum_e_cv2[r]` | `E_r` (leave-one-out error sums) and the per-projection error sums that decide when to add a projection (the C library decides with the same quantity) |
//! | `sum_e2`, `sum_e_cv2[last]` | the field's transient-detection sums |
//! | `H`, `r` | `H_r`, `R_r` |
//! | `lambda[0]` | the field's forgetting factor (the C library keeps one per projection, all updated alike) |
//! | model `n_data`, parameters | `n_updates`, [`crate::LwprParams`] (`init_alpha` from its `(0,0)` entry; `init_D` as given) |
//!
//! Not carried over: the direction-gradient sums `T_r`, `C_r` (the C library has none; they
//! start at zero and matter only with `direction_terms`), `var_x`, `w`, `s`, `SSp` (transient
//! or diagnostic), `n_pruned`, the model's `mean_x`/`var_x` statistics and its name. The
//! activation cutoff is the C library's default prediction cutoff, 0.001.

use super::envelope::format;
use super::lwpr_state::check_dimensions;
use super::{Meta, Model, ModelFile};
use crate::error::Result;
use crate::kernel::Kernel;
use crate::lwpr::check::{Field, Projection};
use crate::lwpr::{InitD, Lwpr, LwprParams, OutputModel};
use crate::metric::Metric;

/// First bytes of a C library binary file.
pub const LWPR_C_BINARY_MAGIC: &[u8; 4] = b"LWPR";
const VERSION: i32 = -1;

/// One receptive field as the C library stores it; matrices column-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LwprCRf {
    /// Number of projections.
    pub n_reg: usize,
    /// `D`, `M`, `alpha`, `h` (`nIn×nIn`).
    pub d: Vec<f64>,
    /// See `d`.
    pub m: Vec<f64>,
    /// See `d`.
    pub alpha: Vec<f64>,
    /// See `d`.
    pub meta_h: Vec<f64>,
    /// `beta0`.
    pub beta0: f64,
    /// `beta[nReg]`.
    pub beta: Vec<f64>,
    /// Centre.
    pub c: Vec<f64>,
    /// `SXresYres`, `SSXres`, `U`, `P` (`nIn×nReg`).
    pub sxres_yres: Vec<f64>,
    /// See `sxres_yres`.
    pub ssxres: Vec<f64>,
    /// See `sxres_yres`.
    pub u: Vec<f64>,
    /// See `sxres_yres`.
    pub p: Vec<f64>,
    /// `SSs2`, `SSYres`, `H`, `r`, `sum_w`, `sum_e_cv2`, `n_data`, `lambda` (`nReg`).
    pub sss2: Vec<f64>,
    /// See `sss2`.
    pub ssyres: Vec<f64>,
    /// See `sss2`.
    pub big_h: Vec<f64>,
    /// See `sss2`.
    pub r: Vec<f64>,
    /// See `sss2`.
    pub sum_w: Vec<f64>,
    /// See `sss2`.
    pub sum_e_cv2: Vec<f64>,
    /// See `sss2`.
    pub n_data: Vec<f64>,
    /// See `sss2`.
    pub lambda: Vec<f64>,
    /// `sum_e2`.
    pub sum_e2: f64,
    /// `trustworthy`.
    pub trustworthy: bool,
    /// `mean_x`.
    pub mean_x: Vec<f64>,
}

/// A C library model: header fields and receptive fields per output.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LwprCModel {
    /// Inputs.
    pub n_in: usize,
    /// Outputs.
    pub n_out: usize,
    /// Kernel.
    pub kernel: Kernel,
    /// Samples learned.
    pub n_data: u64,
    /// Flags.
    pub diag_only: bool,
    /// See `diag_only`.
    pub update_d: bool,
    /// See `diag_only`.
    pub meta: bool,
    /// Scalars of the same names.
    pub meta_rate: f64,
    /// See `meta_rate`.
    pub penalty: f64,
    /// `init_alpha`, `init_D` (`nIn×nIn`).
    pub init_alpha: Vec<f64>,
    /// See `init_alpha`.
    pub init_d: Vec<f64>,
    /// Normalisation.
    pub norm_in: Vec<f64>,
    /// See `norm_in`.
    pub norm_out: Vec<f64>,
    /// Scalars of the same names.
    pub w_gen: f64,
    /// See `w_gen`.
    pub w_prune: f64,
    /// See `w_gen`.
    pub init_lambda: f64,
    /// See `w_gen`.
    pub final_lambda: f64,
    /// See `w_gen`.
    pub tau_lambda: f64,
    /// See `w_gen`.
    pub init_s2: f64,
    /// See `w_gen`.
    pub add_threshold: f64,
    /// Receptive fields of each output.
    pub subs: Vec<Vec<LwprCRf>>,
}

/// A bounds-checked reader: every count is checked against the bytes left before anything
/// is allocated for it.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        if self.bytes.len() - self.pos < n {
            return Err(format(format!(
                "LWPR C binary: file ends inside {what} (byte {} of {})",
                self.pos,
                self.bytes.len()
            )));
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn tag(&mut self, tag: &[u8; 4]) -> Result<()> {
        let got = self.take(4, "a block tag")?;
        if got != tag {
            return Err(format(format!(
                "LWPR C binary: expected {:?} at byte {}, found {:?}",
                String::from_utf8_lossy(tag),
                self.pos - 4,
                String::from_utf8_lossy(got)
            )));
        }
        Ok(())
    }

    fn int(&mut self, what: &str) -> Result<i32> {
        let b = self.take(4, what)?;
        Ok(i32::from_ne_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn count(&mut self, what: &str) -> Result<usize> {
        let v = self.int(what)?;
        usize::try_from(v).map_err(|_| format(format!("LWPR C binary: {what} = {v} is negative")))
    }

    fn flag(&mut self, what: &str) -> Result<bool> {
        Ok(self.int(what)? != 0)
    }

    fn f64(&mut self, what: &str) -> Result<f64> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(f64::from_ne_bytes(a))
    }

    fn f64s(&mut self, n: usize, what: &str) -> Result<Vec<f64>> {
        let bytes = n
            .checked_mul(8)
            .ok_or_else(|| format(format!("LWPR C binary: {what} is impossibly long")))?;
        let b = self.take(bytes, what)?;
        Ok(b.chunks_exact(8)
            .map(|c| {
                let mut a = [0u8; 8];
                a.copy_from_slice(c);
                f64::from_ne_bytes(a)
            })
            .collect())
    }

    fn matrix(&mut self, rows: usize, cols: usize, what: &str) -> Result<Vec<f64>> {
        let n = rows
            .checked_mul(cols)
            .ok_or_else(|| format(format!("LWPR C binary: {what} is impossibly large")))?;
        self.f64s(n, what)
    }
}

impl LwprCModel {
    /// Parses a C library binary file (see the module docs for the layout).
    pub fn from_binary(bytes: &[u8]) -> Result<LwprCModel> {
        let mut rd = Reader { bytes, pos: 0 };
        rd.tag(LWPR_C_BINARY_MAGIC)?;
        let version = rd.int("the version")?;
        if version != VERSION {
            return Err(format(format!(
                "LWPR C binary: version {version} is not supported (expected {VERSION})"
            )));
        }
        let n_in = rd.count("nIn")?;
        let n_out = rd.count("nOut")?;
        if n_in == 0 || n_out == 0 {
            return Err(format(format!("LWPR C binary: nIn = {n_in}, nOut = {n_out}")));
        }
        let kernel = kernel_from_code(rd.int("the kernel")?)?;
        let name_len = rd.count("the name length")?;
        rd.take(name_len, "the name")?;
        let mut m = LwprCModel { n_in, n_out, kernel, ..Default::default() };
        m.n_data = rd.count("n_data")? as u64;
        rd.f64s(n_in, "mean_x")?;
        rd.f64s(n_in, "var_x")?;
        m.diag_only = rd.flag("diag_only")?;
        m.update_d = rd.flag("update_D")?;
        m.meta = rd.flag("meta")?;
        m.meta_rate = rd.f64("meta_rate")?;
        m.penalty = rd.f64("penalty")?;
        m.init_alpha = rd.matrix(n_in, n_in, "init_alpha")?;
        m.norm_in = rd.f64s(n_in, "norm_in")?;
        m.norm_out = rd.f64s(n_out, "norm_out")?;
        m.init_d = rd.matrix(n_in, n_in, "init_D")?;
        rd.matrix(n_in, n_in, "init_M")?;
        m.w_gen = rd.f64("w_gen")?;
        m.w_prune = rd.f64("w_prune")?;
        m.init_lambda = rd.f64("init_lambda")?;
        m.final_lambda = rd.f64("final_lambda")?;
        m.tau_lambda = rd.f64("tau_lambda")?;
        m.init_s2 = rd.f64("init_S2")?;
        m.add_threshold = rd.f64("add_threshold")?;
        for dim in 0..n_out {
            rd.tag(b"SUBM")?;
            let idx = rd.int("the SubModel index")?;
            if idx != dim as i32 {
                return Err(format(format!("LWPR C binary: SubModel {idx} where {dim} expected")));
            }
            let num_rfs = rd.count("numRFS")?;
            rd.int("n_pruned")?;
            // Each record takes at least its tag and nReg; pushing as they are read keeps
            // the allocation proportional to what was actually in the file.
            let mut rfs = Vec::new();
            for k in 0..num_rfs {
                rfs.push(read_rf(&mut rd, n_in, k)?);
            }
            m.subs.push(rfs);
        }
        rd.tag(b"RPWL")?;
        if rd.pos != bytes.len() {
            return Err(format(format!(
                "LWPR C binary: {} bytes after the trailer",
                bytes.len() - rd.pos
            )));
        }
        Ok(m)
    }
}

pub(crate) fn kernel_from_code(code: i32) -> Result<Kernel> {
    match code {
        0 => Ok(Kernel::Gaussian),
        1 => Ok(Kernel::BiSquare),
        k => Err(format(format!("LWPR C file: unknown kernel code {k}"))),
    }
}

fn read_rf(rd: &mut Reader<'_>, n: usize, k: usize) -> Result<LwprCRf> {
    rd.tag(b"[RF]")?;
    let n_reg = rd.count("nReg")?;
    if n_reg == 0 || n_reg > n {
        return Err(format(format!("LWPR C binary: field {k} has nReg = {n_reg} (nIn = {n})")));
    }
    let mut f = LwprCRf { n_reg, ..Default::default() };
    f.d = rd.matrix(n, n, "D")?;
    f.m = rd.matrix(n, n, "M")?;
    f.alpha = rd.matrix(n, n, "alpha")?;
    f.beta0 = rd.f64("beta0")?;
    f.beta = rd.f64s(n_reg, "beta")?;
    f.c = rd.f64s(n, "c")?;
    f.sxres_yres = rd.matrix(n, n_reg, "SXresYres")?;
    f.sss2 = rd.f64s(n_reg, "SSs2")?;
    f.ssyres = rd.f64s(n_reg, "SSYres")?;
    f.ssxres = rd.matrix(n, n_reg, "SSXres")?;
    f.u = rd.matrix(n, n_reg, "U")?;
    f.p = rd.matrix(n, n_reg, "P")?;
    f.big_h = rd.f64s(n_reg, "H")?;
    f.r = rd.f64s(n_reg, "r")?;
    f.meta_h = rd.matrix(n, n, "h")?;
    rd.matrix(n, n, "b")?;
    f.sum_w = rd.f64s(n_reg, "sum_w")?;
    f.sum_e_cv2 = rd.f64s(n_reg, "sum_e_cv2")?;
    f.sum_e2 = rd.f64("sum_e2")?;
    rd.f64("SSp")?;
    f.n_data = rd.f64s(n_reg, "n_data")?;
    f.trustworthy = rd.flag("trustworthy")?;
    f.lambda = rd.f64s(n_reg, "lambda")?;
    f.mean_x = rd.f64s(n, "mean_x")?;
    rd.f64s(n, "var_x")?;
    rd.f64("w")?;
    rd.f64s(n_reg, "s")?;
    Ok(f)
}

/// Tolerance of the checks that the file's redundant quantities (`D` vs `MᵀM`, `U` vs the
/// normalised `SXresYres`) agree; loose enough for the 6 digits of an XML file.
const REDUNDANCY_TOL: f64 = 1e-4;

fn params_of(c: &LwprCModel) -> Result<LwprParams> {
    let n = c.n_in;
    let diag: Vec<f64> = (0..n).map(|i| c.init_d[i + i * n]).collect();
    let init_d = if c.diag_only {
        if diag.iter().all(|d| *d == diag[0]) {
            InitD::Spherical(diag[0])
        } else {
            InitD::Diagonal(diag)
        }
    } else {
        // Column-major and row-major agree on a symmetric matrix; transposing keeps an
        // asymmetric one an error in `check`.
        InitD::Full((0..n * n).map(|k| c.init_d[(k % n) * n + k / n]).collect())
    };
    let mut p = LwprParams::new(n, c.n_out)
        .init_alpha(c.init_alpha[0])
        .penalty(c.penalty)
        .w_gen(c.w_gen)
        .w_prune(c.w_prune)
        .init_lambda(c.init_lambda)
        .final_lambda(c.final_lambda)
        .tau_lambda(c.tau_lambda)
        .init_s2(c.init_s2)
        .add_threshold(c.add_threshold)
        .meta(c.meta)
        .meta_rate(c.meta_rate)
        .diag_only(c.diag_only)
        .update_d(c.update_d)
        .kernel(c.kernel)
        .norm_in(c.norm_in.clone())
        .norm_out(c.norm_out.clone());
    p.init_d = init_d;
    Ok(p)
}

/// Entry `(i, j)` of a column-major `rows`-row matrix.
#[inline]
fn at(m: &[f64], rows: usize, i: usize, j: usize) -> f64 {
    m[i + j * rows]
}

/// The stored entries of `M` (our layout) from a C `nIn×nIn` matrix.
fn stored(c_mat: &[f64], n: usize, diag: bool) -> Vec<f64> {
    if diag {
        (0..n).map(|i| at(c_mat, n, i, i)).collect()
    } else {
        (0..n * n)
            .map(|k| {
                let (i, j) = (k / n, k % n);
                if j >= i { at(c_mat, n, i, j) } else { 0.0 }
            })
            .collect()
    }
}

fn field_of(rf: &LwprCRf, p: &LwprParams, what: &str) -> Result<Field> {
    let n = p.n_in;
    let r_n = rf.n_reg;
    let mut metric = Metric::scaled_identity(n, 1.0, p.diag_only)?;
    metric.m_mut().copy_from_slice(&stored(&rf.m, n, p.diag_only));
    metric.refresh_d();
    let d_file = stored(&rf.d, n, p.diag_only);
    for (k, (a, b)) in metric.d().iter().zip(&d_file).enumerate() {
        // Below the diagonal our stored D is the mirror of the upper triangle.
        if !p.diag_only && k % n < k / n {
            continue;
        }
        let diff = (a - b).abs();
        if diff.is_nan() || diff > REDUNDANCY_TOL * (1.0 + a.abs().max(b.abs())) {
            return Err(format(format!("{what}: D does not equal MᵀM (entry {k}: {b} vs {a})")));
        }
    }
    let mut f = Field::new(&rf.c, metric, r_n, p.init_alpha, p.meta, p.init_lambda, p.init_s2);
    f.alpha = stored(&rf.alpha, n, p.diag_only);
    if p.meta {
        f.meta_h = stored(&rf.meta_h, n, p.diag_only);
    }
    f.lambda = rf.lambda[0];
    f.w_sum = rf.sum_w[0];
    f.n_data = rf.n_data[0];
    f.x0 = rf.mean_x.clone();
    f.beta0 = rf.beta0;
    f.sum_e2 = rf.sum_e2;
    f.sum_e_cv2 = rf.sum_e_cv2[r_n - 1];
    f.trustworthy = rf.trustworthy;
    for r in 0..r_n {
        let col = |m: &[f64]| m[r * n..(r + 1) * n].to_vec();
        let mut pj = Projection::new(n, p.init_s2);
        pj.u = col(&rf.sxres_yres);
        pj.u_norm = pj.u.iter().map(|a| a * a).sum::<f64>().sqrt();
        if pj.u_norm > 0.0 {
            let u_file = col(&rf.u);
            let off =
                pj.u.iter()
                    .zip(&u_file)
                    .map(|(a, b)| (a / pj.u_norm - b).abs())
                    .fold(0.0, f64::max);
            if off.is_nan() || off > REDUNDANCY_TOL {
                return Err(format(format!(
                    "{what}: U column {r} is not the normalised SXresYres (off by {off})"
                )));
            }
        }
        pj.sz = col(&rf.ssxres);
        pj.p = col(&rf.p);
        pj.ss = rf.sss2[r];
        pj.sr = rf.ssyres[r];
        pj.beta = rf.beta[r];
        pj.sse = rf.sum_e_cv2[r];
        pj.w_sum = rf.sum_w[r];
        pj.n_data = rf.n_data[r];
        pj.stat_w = rf.sum_w[r];
        pj.e = rf.sum_e_cv2[r];
        pj.h = rf.big_h[r];
        pj.r = rf.r[r];
        f.proj[r] = pj;
    }
    Ok(f)
}

/// Checks the lengths a parser produced, so the mapping can index freely.
fn check_shapes(c: &LwprCModel) -> Result<()> {
    let (n, nn) = (c.n_in, c.n_in * c.n_in);
    let len = |what: &str, v: &[f64], want: usize| {
        if v.len() == want {
            Ok(())
        } else {
            Err(format(format!("LWPR C file: {what} has {} entries, expected {want}", v.len())))
        }
    };
    len("init_alpha", &c.init_alpha, nn)?;
    len("init_D", &c.init_d, nn)?;
    len("norm_in", &c.norm_in, n)?;
    len("norm_out", &c.norm_out, c.n_out)?;
    if c.subs.len() != c.n_out {
        return Err(format(format!(
            "LWPR C file: {} SubModels for nOut = {}",
            c.subs.len(),
            c.n_out
        )));
    }
    for (j, sub) in c.subs.iter().enumerate() {
        for (k, rf) in sub.iter().enumerate() {
            let r = rf.n_reg;
            if r == 0 || r > n {
                return Err(format(format!("LWPR C file: output {j} field {k}: nReg = {r}")));
            }
            let w = |s: &str| format!("output {j} field {k} {s}");
            for (name, v) in [("D", &rf.d), ("M", &rf.m), ("alpha", &rf.alpha), ("h", &rf.meta_h)] {
                len(&w(name), v, nn)?;
            }
            for (name, v) in
                [("SXresYres", &rf.sxres_yres), ("SSXres", &rf.ssxres), ("U", &rf.u), ("P", &rf.p)]
            {
                len(&w(name), v, n * r)?;
            }
            for (name, v) in [
                ("beta", &rf.beta),
                ("SSs2", &rf.sss2),
                ("SSYres", &rf.ssyres),
                ("H", &rf.big_h),
                ("r", &rf.r),
                ("sum_w", &rf.sum_w),
                ("sum_e_cv2", &rf.sum_e_cv2),
                ("n_data", &rf.n_data),
                ("lambda", &rf.lambda),
            ] {
                len(&w(name), v, r)?;
            }
            len(&w("c"), &rf.c, n)?;
            len(&w("mean_x"), &rf.mean_x, n)?;
        }
    }
    Ok(())
}

/// Builds and validates our model from a parsed C model.
pub(crate) fn import(c: &LwprCModel, file_len: usize) -> Result<ModelFile> {
    check_shapes(c)?;
    let params = params_of(c)?;
    check_dimensions(&params, file_len)?;
    let mut model: Lwpr = params.clone().build()?;
    model.n_updates = c.n_data;
    model.outputs = c
        .subs
        .iter()
        .enumerate()
        .map(|(j, sub)| {
            let fields = sub
                .iter()
                .enumerate()
                .map(|(k, rf)| field_of(rf, &params, &format!("output {j} field {k}")))
                .collect::<Result<Vec<_>>>()?;
            Ok(OutputModel::from_fields(params.n_in, fields))
        })
        .collect::<Result<Vec<_>>>()?;
    model.validate()?;
    Ok(ModelFile { meta: Meta::default_names(c.n_in, c.n_out), model: Model::Lwpr(model) })
}
