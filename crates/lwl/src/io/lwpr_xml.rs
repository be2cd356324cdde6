//! Import of the LWPR C library's XML files (`lwpr_write_xml`).
//!
//! The document is `<LWPR nIn=.. nOut=.. kernel=..>` holding typed leaves
//! (`<integer name=..>`, `<scalar name=..>`, `<vector name=.. length=..>`,
//! `<matrix name=.. rows=.. columns=..>`, whose text is whitespace-separated numbers, a
//! matrix row after row) and one `<SubModel out_dim=..>` per output holding
//! `<ReceptiveField nReg=..>` elements with the leaves of a receptive field (the names of
//! the binary file's fields, see [`super::lwpr_c`]). Unknown leaves are ignored, as the C
//! library does; missing model scalars take the C library's defaults; missing field arrays
//! are an error.
//!
//! The C library prints 6 significant digits (`%12.6f` or `%12.6e`, chosen by each array's
//! first entry), so an imported XML model predicts what the C library predicts from the same
//! file only to about that precision; use the binary file for exact import.
//!
//! The parser here understands exactly this subset of XML (plus the declaration, comments
//! and a DOCTYPE); it allocates in proportion to the text it has read.

use super::envelope::format;
use super::lwpr_c::{LwprCModel, LwprCRf};
use crate::error::Result;
use crate::kernel::Kernel;

#[derive(Debug)]
enum Event<'a> {
    Start { name: &'a str, attrs: Vec<(&'a str, &'a str)>, empty: bool },
    End(&'a str),
    Text(&'a str),
}

struct Lexer<'a> {
    s: &'a str,
    pos: usize,
}

fn err(what: impl Into<String>) -> crate::Error {
    format(format!("LWPR C XML: {}", what.into()))
}

impl<'a> Lexer<'a> {
    fn line(&self) -> usize {
        self.s[..self.pos].bytes().filter(|b| *b == b'\n').count() + 1
    }

    fn fail(&self, what: &str) -> crate::Error {
        err(format!("line {}: {what}", self.line()))
    }

    fn skip_past(&mut self, end: &str) -> Result<()> {
        match self.s[self.pos..].find(end) {
            Some(i) => {
                self.pos += i + end.len();
                Ok(())
            }
            None => Err(self.fail(&format!("unterminated markup (no {end:?})"))),
        }
    }

    fn next(&mut self) -> Result<Option<Event<'a>>> {
        loop {
            let rest = &self.s[self.pos..];
            if rest.is_empty() {
                return Ok(None);
            }
            if !rest.starts_with('<') {
                let end = rest.find('<').unwrap_or(rest.len());
                self.pos += end;
                return Ok(Some(Event::Text(&rest[..end])));
            }
            if rest.starts_with("<?") {
                self.skip_past("?>")?;
            } else if rest.starts_with("<!--") {
                self.skip_past("-->")?;
            } else if rest.starts_with("<!") {
                // DOCTYPE, possibly with an internal subset in brackets.
                match (rest.find('['), rest.find('>')) {
                    (Some(b), Some(g)) if b < g => self.skip_past("]>")?,
                    _ => self.skip_past(">")?,
                }
            } else if let Some(body) = rest.strip_prefix("</") {
                let end = body.find('>').ok_or_else(|| self.fail("unterminated end tag"))?;
                self.pos += 2 + end + 1;
                return Ok(Some(Event::End(body[..end].trim())));
            } else {
                return self.start_tag().map(Some);
            }
        }
    }

    /// The next event that is not blank text; the end of the file is an error here.
    fn element(&mut self) -> Result<Event<'a>> {
        loop {
            match self.next()? {
                None => return Err(err("unexpected end of file")),
                Some(ev) if skip_text(&ev) => continue,
                Some(ev) => return Ok(ev),
            }
        }
    }

    fn start_tag(&mut self) -> Result<Event<'a>> {
        let rest = &self.s[self.pos + 1..];
        let end = rest.find('>').ok_or_else(|| self.fail("unterminated start tag"))?;
        let mut inner = &rest[..end];
        self.pos += 1 + end + 1;
        let empty = inner.ends_with('/');
        if empty {
            inner = &inner[..inner.len() - 1];
        }
        let name_end = inner.find(|c: char| c.is_ascii_whitespace()).unwrap_or(inner.len());
        let name = &inner[..name_end];
        if name.is_empty() {
            return Err(self.fail("element without a name"));
        }
        let mut attrs = Vec::new();
        let mut a = inner[name_end..].trim_start();
        while !a.is_empty() {
            let eq = a.find('=').ok_or_else(|| self.fail("attribute without a value"))?;
            let key = a[..eq].trim();
            let v = a[eq + 1..].trim_start();
            let quote = v.chars().next().filter(|q| *q == '\'' || *q == '"');
            let quote = quote.ok_or_else(|| self.fail("attribute value is not quoted"))?;
            let close =
                v[1..].find(quote).ok_or_else(|| self.fail("unterminated attribute value"))?;
            attrs.push((key, &v[1..1 + close]));
            a = v[1 + close + 1..].trim_start();
        }
        Ok(Event::Start { name, attrs, empty })
    }
}

fn attr<'a>(attrs: &[(&'a str, &'a str)], key: &str) -> Option<&'a str> {
    attrs.iter().find(|(k, _)| *k == key).map(|(_, v)| *v)
}

fn attr_usize(attrs: &[(&str, &str)], key: &str, element: &str) -> Result<usize> {
    let v = attr(attrs, key).ok_or_else(|| err(format!("<{element}> without {key}")))?;
    v.trim().parse().map_err(|_| err(format!("<{element}> {key}={v:?} is not a count")))
}

/// A typed leaf: its name and its numbers (matrices converted to column-major).
struct Leaf {
    kind: &'static str,
    name: String,
    values: Vec<f64>,
}

/// Reads the text of a leaf element up to its end tag.
fn leaf(
    lx: &mut Lexer<'_>,
    kind: &'static str,
    attrs: &[(&str, &str)],
    empty: bool,
) -> Result<Leaf> {
    let name = attr(attrs, "name").ok_or_else(|| err(format!("<{kind}> without a name")))?;
    let mut text = "";
    if !empty {
        loop {
            match lx.next()? {
                Some(Event::Text(t)) => text = t,
                Some(Event::End(e)) if e == kind => break,
                _ => return Err(lx.fail(&format!("<{kind} name={name:?}> is not closed properly"))),
            }
        }
    }
    let mut values = Vec::new();
    for tok in text.split_ascii_whitespace() {
        let v: f64 = tok
            .parse()
            .map_err(|_| lx.fail(&format!("{kind} {name:?}: {tok:?} is not a number")))?;
        values.push(v);
    }
    let (rows, cols) = match kind {
        "integer" | "scalar" => (1, 1),
        "vector" => (attr_usize(attrs, "length", kind)?, 1),
        _ => (attr_usize(attrs, "rows", kind)?, attr_usize(attrs, "columns", kind)?),
    };
    if rows.checked_mul(cols) != Some(values.len()) {
        return Err(lx.fail(&format!(
            "{kind} {name:?} declares {rows}x{cols} entries but holds {}",
            values.len()
        )));
    }
    if kind == "matrix" {
        let mut cm = vec![0.0; values.len()];
        for i in 0..rows {
            for j in 0..cols {
                cm[i + j * rows] = values[i * cols + j];
            }
        }
        values = cm;
    }
    Ok(Leaf { kind, name: name.to_owned(), values })
}

fn leaf_kind(name: &str) -> Option<&'static str> {
    ["integer", "scalar", "vector", "matrix"].into_iter().find(|k| *k == name)
}

impl Leaf {
    fn scalar(&self) -> Result<f64> {
        match self.values.as_slice() {
            [v] => Ok(*v),
            _ => Err(err(format!("{} {:?} must hold one number", self.kind, self.name))),
        }
    }

    fn int(&self) -> Result<i64> {
        let v = self.scalar()?;
        if v.fract() == 0.0 && v.abs() < 2f64.powi(53) {
            Ok(v as i64)
        } else {
            Err(err(format!("integer {:?} = {v} is not an integer", self.name)))
        }
    }
}

fn model_leaf(m: &mut LwprCModel, l: Leaf) -> Result<()> {
    match l.name.as_str() {
        "n_data" => m.n_data = u64::try_from(l.int()?).map_err(|_| err("n_data is negative"))?,
        "diag_only" => m.diag_only = l.int()? != 0,
        "update_D" => m.update_d = l.int()? != 0,
        "meta" => m.meta = l.int()? != 0,
        "meta_rate" => m.meta_rate = l.scalar()?,
        "penalty" => m.penalty = l.scalar()?,
        "w_gen" => m.w_gen = l.scalar()?,
        "w_prune" => m.w_prune = l.scalar()?,
        "init_lambda" => m.init_lambda = l.scalar()?,
        "final_lambda" => m.final_lambda = l.scalar()?,
        "tau_lambda" => m.tau_lambda = l.scalar()?,
        "init_S2" => m.init_s2 = l.scalar()?,
        "add_threshold" => m.add_threshold = l.scalar()?,
        "init_alpha" => m.init_alpha = l.values,
        "init_D" => m.init_d = l.values,
        "norm_in" => m.norm_in = l.values,
        "norm_out" => m.norm_out = l.values,
        _ => {} // mean_x, var_x, init_M and unknown leaves carry nothing we use
    }
    Ok(())
}

fn rf_leaf(f: &mut LwprCRf, l: Leaf) -> Result<()> {
    match l.name.as_str() {
        "D" => f.d = l.values,
        "M" => f.m = l.values,
        "alpha" => f.alpha = l.values,
        "h" => f.meta_h = l.values,
        "beta0" => f.beta0 = l.scalar()?,
        "beta" => f.beta = l.values,
        "c" => f.c = l.values,
        "SXresYres" => f.sxres_yres = l.values,
        "SSs2" => f.sss2 = l.values,
        "SSYres" => f.ssyres = l.values,
        "SSXres" => f.ssxres = l.values,
        "U" => f.u = l.values,
        "P" => f.p = l.values,
        "H" => f.big_h = l.values,
        "r" => f.r = l.values,
        "sum_w" => f.sum_w = l.values,
        "sum_e_cv2" => f.sum_e_cv2 = l.values,
        "sum_e2" => f.sum_e2 = l.scalar()?,
        "n_data" => f.n_data = l.values,
        "trustworthy" => f.trustworthy = l.int()? != 0,
        "lambda" => f.lambda = l.values,
        "mean_x" => f.mean_x = l.values,
        _ => {} // b, SSp, var_x, w, s and unknown leaves
    }
    Ok(())
}

/// The C library's defaults, for model scalars a file leaves out.
fn defaults(n_in: usize, n_out: usize, kernel: Kernel) -> LwprCModel {
    let mut eye = vec![0.0; n_in * n_in];
    for i in 0..n_in {
        eye[i + i * n_in] = 1.0;
    }
    LwprCModel {
        n_in,
        n_out,
        kernel,
        n_data: 0,
        diag_only: true,
        update_d: true,
        meta: false,
        meta_rate: 250.0,
        penalty: 1e-6,
        init_alpha: eye.iter().map(|v| v * 50.0).collect(),
        init_d: eye.iter().map(|v| v * 25.0).collect(),
        norm_in: vec![1.0; n_in],
        norm_out: vec![1.0; n_out],
        w_gen: 0.1,
        w_prune: 1.0,
        init_lambda: 0.999,
        final_lambda: 0.99999,
        tau_lambda: 0.9999,
        init_s2: 1e-10,
        add_threshold: 0.5,
        subs: (0..n_out).map(|_| Vec::new()).collect(),
    }
}

fn skip_text(ev: &Event<'_>) -> bool {
    matches!(ev, Event::Text(t) if t.trim().is_empty())
}

/// Parses a C library XML file.
pub(crate) fn parse(bytes: &[u8]) -> Result<LwprCModel> {
    let s = std::str::from_utf8(bytes).map_err(|_| err("file is not text (UTF-8/ASCII)"))?;
    let mut lx = Lexer { s, pos: 0 };
    // <LWPR ...>
    let (n_in, n_out, kernel) = match lx.element()? {
        Event::Start { name: "LWPR", attrs, empty: false } => {
            let n_in = attr_usize(&attrs, "nIn", "LWPR")?;
            let n_out = attr_usize(&attrs, "nOut", "LWPR")?;
            let kernel = match attr(&attrs, "kernel") {
                None | Some("Gaussian") => Kernel::Gaussian,
                Some("BiSquare") | Some("Bisquare") => Kernel::BiSquare,
                Some(k) => return Err(err(format!("unknown kernel {k:?}"))),
            };
            (n_in, n_out, kernel)
        }
        _ => return Err(lx.fail("the document element must be <LWPR nIn=.. nOut=..>")),
    };
    if n_in == 0 || n_out == 0 {
        return Err(err(format!("nIn = {n_in}, nOut = {n_out}")));
    }
    // Each output needs text of its own, and the default matrices are nIn×nIn: bound both
    // by the file before allocating.
    let square = n_in.checked_mul(n_in).and_then(|v| v.checked_mul(16));
    if n_out > bytes.len() || square.is_none_or(|b| b > super::lwpr_state::budget(bytes.len())) {
        return Err(err(format!("nIn = {n_in}, nOut = {n_out}: larger than the file justifies")));
    }
    let mut m = defaults(n_in, n_out, kernel);
    let mut seen_sub = vec![false; n_out];
    loop {
        match lx.element()? {
            Event::End("LWPR") => break,
            Event::Start { name: "SubModel", attrs, empty } => {
                let dim = attr_usize(&attrs, "out_dim", "SubModel")?;
                if dim >= n_out || seen_sub[dim] {
                    return Err(lx.fail(&format!("SubModel out_dim={dim} is invalid or repeated")));
                }
                seen_sub[dim] = true;
                if !empty {
                    m.subs[dim] = sub_model(&mut lx)?;
                }
            }
            Event::Start { name, attrs, empty } => match leaf_kind(name) {
                Some(kind) => model_leaf(&mut m, leaf(&mut lx, kind, &attrs, empty)?)?,
                None => return Err(lx.fail(&format!("unexpected <{name}> in <LWPR>"))),
            },
            _ => return Err(lx.fail("unexpected content in <LWPR>")),
        }
    }
    if let Some(j) = seen_sub.iter().position(|s| !s) {
        return Err(err(format!("no SubModel for output {j}")));
    }
    while let Some(ev) = lx.next()? {
        if !skip_text(&ev) {
            return Err(lx.fail("content after </LWPR>"));
        }
    }
    Ok(m)
}

fn sub_model(lx: &mut Lexer<'_>) -> Result<Vec<LwprCRf>> {
    let mut rfs = Vec::new();
    loop {
        match lx.element()? {
            Event::End("SubModel") => return Ok(rfs),
            Event::Start { name: "ReceptiveField", attrs, empty } => {
                let n_reg = attr_usize(&attrs, "nReg", "ReceptiveField")?;
                let mut f = LwprCRf { n_reg, ..Default::default() };
                if !empty {
                    loop {
                        match lx.element()? {
                            Event::End("ReceptiveField") => break,
                            Event::Start { name, attrs, empty } => match leaf_kind(name) {
                                Some(kind) => rf_leaf(&mut f, leaf(lx, kind, &attrs, empty)?)?,
                                None => {
                                    return Err(lx.fail(&format!(
                                        "unexpected <{name}> in <ReceptiveField>"
                                    )));
                                }
                            },
                            _ => return Err(lx.fail("unexpected content in <ReceptiveField>")),
                        }
                    }
                }
                if f.meta_h.is_empty() {
                    f.meta_h = vec![0.0; f.d.len()];
                }
                rfs.push(f);
            }
            Event::Start { name, attrs, empty } => match leaf_kind(name) {
                Some(kind) => {
                    leaf(lx, kind, &attrs, empty)?; // n_pruned
                }
                None => return Err(lx.fail(&format!("unexpected <{name}> in <SubModel>"))),
            },
            _ => return Err(lx.fail("unexpected content in <SubModel>")),
        }
    }
}
