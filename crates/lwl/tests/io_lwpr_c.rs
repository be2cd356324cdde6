//! Import of the LWPR C library's binary and XML files. The fixtures are written here, by
//! hand, from the documented layout; the expected predictions are computed here from the
//! fixtures' own numbers with the reference library's prediction rule.

use lwl::io::{FileKind, Model, ModelFile};
use lwl::{Error, Lwpr};

/// A small deterministic generator (so the fixtures need no crate of the code under test).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

/// One receptive field in the C library's terms; matrices column-major (`m[i + j*rows]`).
#[derive(Clone)]
struct Rf {
    n_reg: usize,
    d: Vec<f64>,
    m: Vec<f64>,
    alpha: Vec<f64>,
    beta0: f64,
    beta: Vec<f64>,
    c: Vec<f64>,
    sxres_yres: Vec<f64>,
    sss2: Vec<f64>,
    ssyres: Vec<f64>,
    ssxres: Vec<f64>,
    u: Vec<f64>,
    p: Vec<f64>,
    big_h: Vec<f64>,
    r: Vec<f64>,
    h: Vec<f64>,
    b: Vec<f64>,
    sum_w: Vec<f64>,
    sum_e_cv2: Vec<f64>,
    sum_e2: f64,
    ssp: f64,
    n_data: Vec<f64>,
    trustworthy: bool,
    lambda: Vec<f64>,
    mean_x: Vec<f64>,
    var_x: Vec<f64>,
    w: f64,
    s: Vec<f64>,
}

struct CModel {
    n_in: usize,
    n_out: usize,
    diag_only: bool,
    norm_in: Vec<f64>,
    norm_out: Vec<f64>,
    subs: Vec<Vec<Rf>>,
}

fn random_rf(
    g: &mut Lcg,
    n: usize,
    n_reg: usize,
    diag: bool,
    trustworthy: bool,
    young_last: bool,
) -> Rf {
    // Upper-triangular M (diagonal when `diag`), D = MᵀM.
    let mut m = vec![0.0; n * n];
    for j in 0..n {
        for i in 0..=j {
            if i == j {
                m[i + j * n] = g.range(1.5, 4.0);
            } else if !diag {
                m[i + j * n] = g.range(-1.0, 1.0);
            }
        }
    }
    let mut d = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            d[i + j * n] = (0..n).map(|k| m[k + i * n] * m[k + j * n]).sum();
        }
    }
    let sxres_yres: Vec<f64> = (0..n * n_reg).map(|_| g.range(-2.0, 2.0)).collect();
    let mut u = sxres_yres.clone();
    for r in 0..n_reg {
        let col = &mut u[r * n..(r + 1) * n];
        let norm = col.iter().map(|v| v * v).sum::<f64>().sqrt();
        col.iter_mut().for_each(|v| *v /= norm);
    }
    let mut n_data: Vec<f64> = (0..n_reg).map(|r| 60.0 - 5.0 * r as f64).collect();
    if young_last {
        n_data[n_reg - 1] = 2.0 * n as f64 - 0.5; // not yet used for prediction
    }
    let alpha =
        (0..n * n).map(|k| if k % (n + 1) == 0 || !diag { 40.0 + k as f64 } else { 0.0 }).collect();
    Rf {
        n_reg,
        d,
        m,
        alpha,
        beta0: g.range(-1.0, 1.0),
        beta: (0..n_reg).map(|_| g.range(-1.5, 1.5)).collect(),
        c: (0..n).map(|_| g.range(-1.0, 1.0)).collect(),
        sxres_yres,
        sss2: (0..n_reg).map(|_| g.range(0.5, 3.0)).collect(),
        ssyres: (0..n_reg).map(|_| g.range(-1.0, 1.0)).collect(),
        ssxres: (0..n * n_reg).map(|_| g.range(-1.0, 1.0)).collect(),
        u,
        p: (0..n * n_reg).map(|_| g.range(-0.8, 0.8)).collect(),
        big_h: (0..n_reg).map(|_| g.range(-0.1, 0.1)).collect(),
        r: (0..n_reg).map(|_| g.range(0.0, 0.1)).collect(),
        h: vec![0.0; n * n],
        b: vec![3.9; n * n],
        sum_w: (0..n_reg).map(|r| 30.0 - r as f64).collect(),
        sum_e_cv2: (0..n_reg).map(|r| 0.5 / (1.0 + r as f64)).collect(),
        sum_e2: 0.2,
        ssp: 0.0,
        n_data,
        trustworthy,
        lambda: vec![0.9995; n_reg],
        mean_x: (0..n).map(|_| g.range(-1.0, 1.0)).collect(),
        var_x: vec![0.3; n],
        w: 0.0,
        s: vec![0.0; n_reg],
    }
}

fn fixture(n_in: usize, n_out: usize, diag_only: bool, seed: u64) -> CModel {
    let mut g = Lcg(seed);
    let subs = (0..n_out)
        .map(|j| {
            (0..5)
                .map(|k| {
                    let n_reg = 1 + (k + j) % n_in.min(3);
                    random_rf(&mut g, n_in, n_reg, diag_only, k != 3, k == 4 && n_reg > 1)
                })
                .collect()
        })
        .collect();
    CModel {
        n_in,
        n_out,
        diag_only,
        norm_in: (0..n_in).map(|i| 0.5 + i as f64).collect(),
        norm_out: (0..n_out).map(|j| 2.0 + j as f64).collect(),
        subs,
    }
}

// ---- the binary writer (native-endian ints and doubles, column-major matrices) ----

struct W(Vec<u8>);

impl W {
    fn tag(&mut self, t: &[u8]) {
        self.0.extend_from_slice(t);
    }
    fn int(&mut self, v: i32) {
        self.0.extend_from_slice(&v.to_ne_bytes());
    }
    fn dbl(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_ne_bytes());
    }
    fn vec(&mut self, v: &[f64]) {
        v.iter().for_each(|x| self.dbl(*x));
    }
}

fn write_binary(c: &CModel) -> Vec<u8> {
    let n = c.n_in;
    let eye =
        |s: f64| (0..n * n).map(|k| if k % (n + 1) == 0 { s } else { 0.0 }).collect::<Vec<_>>();
    let mut w = W(Vec::new());
    w.tag(b"LWPR");
    w.int(-1);
    w.int(n as i32);
    w.int(c.n_out as i32);
    w.int(0); // Gaussian
    w.int(4);
    w.tag(b"test");
    w.int(1234); // n_data
    w.vec(&vec![0.0; n]); // mean_x
    w.vec(&vec![1.0; n]); // var_x
    w.int(c.diag_only as i32);
    w.int(1); // update_D
    w.int(0); // meta
    w.dbl(250.0);
    w.dbl(1e-6);
    w.vec(&eye(50.0)); // init_alpha
    w.vec(&c.norm_in);
    w.vec(&c.norm_out);
    w.vec(&eye(25.0)); // init_D
    w.vec(&eye(5.0)); // init_M
    for v in [0.1, 1.0, 0.999, 0.99999, 0.9999, 1e-10, 0.5] {
        w.dbl(v);
    }
    for (dim, sub) in c.subs.iter().enumerate() {
        w.tag(b"SUBM");
        w.int(dim as i32);
        w.int(sub.len() as i32);
        w.int(0);
        for rf in sub {
            w.tag(b"[RF]");
            w.int(rf.n_reg as i32);
            w.vec(&rf.d);
            w.vec(&rf.m);
            w.vec(&rf.alpha);
            w.dbl(rf.beta0);
            w.vec(&rf.beta);
            w.vec(&rf.c);
            w.vec(&rf.sxres_yres);
            w.vec(&rf.sss2);
            w.vec(&rf.ssyres);
            w.vec(&rf.ssxres);
            w.vec(&rf.u);
            w.vec(&rf.p);
            w.vec(&rf.big_h);
            w.vec(&rf.r);
            w.vec(&rf.h);
            w.vec(&rf.b);
            w.vec(&rf.sum_w);
            w.vec(&rf.sum_e_cv2);
            w.dbl(rf.sum_e2);
            w.dbl(rf.ssp);
            w.vec(&rf.n_data);
            w.int(rf.trustworthy as i32);
            w.vec(&rf.lambda);
            w.vec(&rf.mean_x);
            w.vec(&rf.var_x);
            w.dbl(rf.w);
            w.vec(&rf.s);
        }
    }
    w.tag(b"RPWL");
    w.0
}

// ---- the XML writer (the C library's number format: 6 digits, %f or %e by the first entry) ----

fn num(v: f64, sci: bool) -> String {
    if sci { format!(" {v:12.6e}") } else { format!(" {v:12.6}") }
}

fn sci_for(v: &[f64]) -> bool {
    let a = v.first().copied().unwrap_or(0.0).abs();
    a != 0.0 && !(0.01..1000.0).contains(&a)
}

fn xml_vec(out: &mut String, name: &str, v: &[f64]) {
    let sci = sci_for(v);
    out.push_str(&format!("<vector name='{name}' length='{}'>\n", v.len()));
    for x in v {
        out.push_str(&num(*x, sci));
        out.push('\n');
    }
    out.push_str("</vector>\n");
}

fn xml_mat(out: &mut String, name: &str, m: &[f64], rows: usize, cols: usize) {
    let sci = sci_for(m);
    out.push_str(&format!("<matrix name='{name}' rows='{rows}' columns='{cols}'>\n"));
    for i in 0..rows {
        for j in 0..cols {
            out.push_str(&num(m[i + j * rows], sci));
        }
        out.push('\n');
    }
    out.push_str("</matrix>\n");
}

fn xml_scalar(out: &mut String, name: &str, v: f64) {
    out.push_str(&format!("<scalar name='{name}'>{}</scalar>\n", num(v, sci_for(&[v]))));
}

fn write_xml(c: &CModel) -> String {
    let n = c.n_in;
    let eye =
        |s: f64| (0..n * n).map(|k| if k % (n + 1) == 0 { s } else { 0.0 }).collect::<Vec<_>>();
    let mut o = String::from("<?xml version='1.0' encoding='US-ASCII' ?>\n");
    o.push_str(&format!("<LWPR nIn='{n}' nOut='{}' kernel='Gaussian'>\n", c.n_out));
    o.push_str("<integer name='n_data'> 1234 </integer>\n");
    o.push_str(&format!("<integer name='diag_only'> {} </integer>\n", c.diag_only as i32));
    o.push_str("<!-- a comment the reader must skip -->\n");
    xml_scalar(&mut o, "penalty", 1e-6);
    xml_mat(&mut o, "init_alpha", &eye(50.0), n, n);
    xml_vec(&mut o, "norm_in", &c.norm_in);
    xml_vec(&mut o, "norm_out", &c.norm_out);
    xml_mat(&mut o, "init_D", &eye(25.0), n, n);
    xml_scalar(&mut o, "w_gen", 0.1);
    for (dim, sub) in c.subs.iter().enumerate() {
        o.push_str(&format!("<SubModel out_dim='{dim}' numRFS='{}'>\n", sub.len()));
        o.push_str("<integer name='n_pruned'> 0 </integer>\n");
        for rf in sub {
            let r = rf.n_reg;
            o.push_str(&format!("<ReceptiveField nReg='{r}'>\n"));
            xml_mat(&mut o, "D", &rf.d, n, n);
            xml_mat(&mut o, "M", &rf.m, n, n);
            xml_mat(&mut o, "alpha", &rf.alpha, n, n);
            xml_scalar(&mut o, "beta0", rf.beta0);
            xml_vec(&mut o, "beta", &rf.beta);
            xml_vec(&mut o, "c", &rf.c);
            xml_mat(&mut o, "SXresYres", &rf.sxres_yres, n, r);
            xml_vec(&mut o, "SSs2", &rf.sss2);
            xml_vec(&mut o, "SSYres", &rf.ssyres);
            xml_mat(&mut o, "SSXres", &rf.ssxres, n, r);
            xml_mat(&mut o, "U", &rf.u, n, r);
            xml_mat(&mut o, "P", &rf.p, n, r);
            xml_vec(&mut o, "H", &rf.big_h);
            xml_vec(&mut o, "r", &rf.r);
            xml_vec(&mut o, "sum_w", &rf.sum_w);
            xml_vec(&mut o, "sum_e_cv2", &rf.sum_e_cv2);
            xml_scalar(&mut o, "sum_e2", rf.sum_e2);
            xml_vec(&mut o, "n_data", &rf.n_data);
            o.push_str(&format!(
                "<integer name='trustworthy'> {} </integer>\n",
                rf.trustworthy as i32
            ));
            xml_vec(&mut o, "lambda", &rf.lambda);
            xml_vec(&mut o, "mean_x", &rf.mean_x);
            o.push_str("</ReceptiveField>\n");
        }
        o.push_str("</SubModel>\n");
    }
    o.push_str("</LWPR>\n");
    o
}

/// The reference library's prediction: normalised weighted mean over trustworthy fields
/// activated above 0.001 of `β0 + Σ β_r s_r`, `s_r = u_rᵀ z`, `z ← z − s_r p_r`,
/// `z = x/norm_in − mean_x`; the newest projection is skipped while its count is at most
/// `2·nIn`.
fn reference_predict(c: &CModel, x: &[f64]) -> Vec<f64> {
    let n = c.n_in;
    let xn: Vec<f64> = x.iter().zip(&c.norm_in).map(|(a, s)| a / s).collect();
    c.subs
        .iter()
        .enumerate()
        .map(|(j, sub)| {
            let (mut sw, mut swy) = (0.0, 0.0);
            for rf in sub {
                let dx: Vec<f64> = (0..n).map(|i| xn[i] - rf.c[i]).collect();
                let mut q = 0.0;
                for a in 0..n {
                    for b in 0..n {
                        q += dx[a] * rf.d[a + b * n] * dx[b];
                    }
                }
                let w = (-0.5 * q).exp();
                if !(w > 0.001 && rf.trustworthy) {
                    continue;
                }
                let mut z: Vec<f64> = (0..n).map(|i| xn[i] - rf.mean_x[i]).collect();
                let mut used = rf.n_reg;
                if rf.n_data[used - 1] <= 2.0 * n as f64 {
                    used -= 1;
                }
                let mut y = rf.beta0;
                for r in 0..used {
                    let s: f64 = (0..n).map(|i| rf.u[i + r * n] * z[i]).sum();
                    y += rf.beta[r] * s;
                    for i in 0..n {
                        z[i] -= s * rf.p[i + r * n];
                    }
                }
                sw += w;
                swy += w * y;
            }
            (if sw > 0.0 { swy / sw } else { 0.0 }) * c.norm_out[j]
        })
        .collect()
}

fn query_points(c: &CModel, count: usize) -> Vec<Vec<f64>> {
    let mut g = Lcg(99);
    // Near the field centres (in raw input units), so that many fields are active.
    (0..count)
        .map(|k| {
            let rf = &c.subs[k % c.n_out][k % 5];
            (0..c.n_in).map(|i| (rf.c[i] + g.range(-0.3, 0.3)) * c.norm_in[i]).collect()
        })
        .collect()
}

fn lwpr(f: &ModelFile) -> &Lwpr {
    match &f.model {
        Model::Lwpr(m) => m,
        _ => unreachable!(),
    }
}

fn check_predictions(c: &CModel, model: &Lwpr, tol: f64) -> f64 {
    let mut worst = 0.0f64;
    let mut active = 0;
    for x in query_points(c, 200) {
        let want = reference_predict(c, &x);
        let mut got = vec![0.0; c.n_out];
        model.predict(&x, &mut got).unwrap();
        for (a, b) in got.iter().zip(&want) {
            worst = worst.max((a - b).abs() / (1.0 + b.abs()));
            active += (*b != 0.0) as usize;
        }
    }
    assert!(active > 100, "too few queries hit a field: {active}");
    assert!(worst <= tol, "import predicts off by {worst:e} (tolerance {tol:e})");
    worst
}

#[test]
fn binary_import_predicts_what_the_reference_predicts() {
    for (n_in, n_out, diag) in [(2, 1, true), (3, 2, false), (4, 2, true)] {
        let c = fixture(n_in, n_out, diag, 7 + n_in as u64);
        let bytes = write_binary(&c);
        let (file, kind) = ModelFile::from_bytes(&bytes).unwrap();
        assert_eq!(kind, FileKind::LwprCBinary);
        assert_eq!(file.meta.input_names, (1..=n_in).map(|i| format!("x{i}")).collect::<Vec<_>>());
        assert_eq!(file.meta.output_names[0], "y1");
        let m = lwpr(&file);
        assert_eq!(m.n_fields(), vec![5; n_out]);
        assert_eq!(m.n_updates(), 1234);
        assert_eq!(m.params().diag_only, diag);
        check_predictions(&c, m, 1e-12);
    }
}

#[test]
fn xml_import_predicts_to_six_digits() {
    for (n_in, n_out, diag) in [(2, 1, true), (3, 2, false)] {
        let c = fixture(n_in, n_out, diag, 7 + n_in as u64);
        let xml = write_xml(&c);
        let (file, kind) = ModelFile::from_bytes(xml.as_bytes()).unwrap();
        assert_eq!(kind, FileKind::LwprCXml);
        let worst = check_predictions(&c, lwpr(&file), 1e-4);
        // Not exact: the file holds 6 digits.
        assert!(worst > 1e-12, "XML cannot be exact, got {worst:e}");
    }
}

#[test]
fn imported_models_go_on_learning_and_round_trip() {
    let c = fixture(3, 2, false, 11);
    let (mut file, _) = ModelFile::from_bytes(&write_binary(&c)).unwrap();
    let before = file.clone();
    let l = file.model.learner_mut();
    let mut g = Lcg(5);
    for _ in 0..500 {
        let x: Vec<f64> = (0..3).map(|i| g.range(-1.0, 1.0) * c.norm_in[i]).collect();
        let y = [x[0] * x[1], x[2].sin()];
        l.learn(&x, &y).unwrap();
    }
    assert_ne!(file, before);
    // The learned state is consistent (it survives our own loader's full validation).
    let bytes = file.to_bytes(lwl::io::Encoding::Binary).unwrap();
    assert_eq!(ModelFile::from_bytes(&bytes).unwrap().0, file);
}

fn format_reason(bytes: &[u8]) -> String {
    match ModelFile::from_bytes(bytes) {
        Err(Error::Format { reason }) => reason,
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted a damaged file"),
    }
}

#[test]
fn damaged_c_files_are_errors_not_panics() {
    let c = fixture(2, 1, true, 3);
    let good = write_binary(&c);
    for len in 0..good.len() {
        assert!(ModelFile::from_bytes(&good[..len]).is_err(), "truncated to {len} accepted");
    }
    let mut b = good.clone();
    b[4..8].copy_from_slice(&(-2i32).to_ne_bytes());
    assert!(format_reason(&b).contains("version"));
    // D inconsistent with M.
    let mut c2 = fixture(2, 1, true, 3);
    c2.subs[0][0].d[0] *= 1.5;
    assert!(format_reason(&write_binary(&c2)).contains("MᵀM"));
    // U not the normalised SXresYres.
    let mut c3 = fixture(2, 1, true, 3);
    c3.subs[0][1].u[0] += 0.5;
    assert!(format_reason(&write_binary(&c3)).contains("normalised"));
    // nReg beyond nIn.
    let mut c4 = fixture(2, 1, true, 3);
    let rf = &mut c4.subs[0][0];
    rf.n_reg = 3;
    assert!(ModelFile::from_bytes(&write_binary(&c4)).is_err());
    // Every single-byte change: no panic.
    for i in 0..good.len() {
        let mut b = good.clone();
        b[i] ^= 0x5a;
        let _ = ModelFile::from_bytes(&b);
    }
    let xml = write_xml(&c);
    for len in (0..xml.len()).step_by(7) {
        assert!(ModelFile::from_bytes(&xml.as_bytes()[..len]).is_err(), "XML cut at {len}");
    }
    for i in (0..xml.len()).step_by(3) {
        let mut b = xml.clone().into_bytes();
        b[i] ^= 0x21;
        let _ = ModelFile::from_bytes(&b);
    }
    let bad = xml.replacen("length='2'", "length='3'", 1);
    assert!(format_reason(bad.as_bytes()).contains("declares"));
}

/// Writes the seed corpus of the `load_lwpr_c` fuzz target (`cargo test -- --ignored`).
#[test]
#[ignore]
fn write_fuzz_corpus() {
    let dir =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/load_lwpr_c");
    std::fs::create_dir_all(&dir).unwrap();
    let c = fixture(2, 1, false, 3);
    // The target prefixes the magic itself, chosen by the parity of the first byte.
    let mut b = vec![0u8];
    b.extend_from_slice(&write_binary(&c)[4..]);
    std::fs::write(dir.join("seed-binary"), b).unwrap();
    let mut x = vec![1u8];
    x.extend_from_slice(
        write_xml(&c)
            .strip_prefix("<?xml version='1.0' encoding='US-ASCII' ?>\n<LWPR ")
            .unwrap()
            .as_bytes(),
    );
    std::fs::write(dir.join("seed-xml"), x).unwrap();
}
