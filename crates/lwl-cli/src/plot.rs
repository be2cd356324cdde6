//! `lwl plot`: learning curves and, for 2-D models, the learned surface with the receptive
//! fields drawn as their 0.1-activation ellipses (like Figure 4c/d of the Constructive
//! paper). PNG or SVG, chosen by the output's extension; the font is embedded, so no
//! system fonts are needed.

use crate::files;
use anyhow::{Context, Result, anyhow, bail};
use lwl::io::{Model, ModelFile};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Arguments of `lwl plot`.
#[derive(clap::Args, Debug, Clone)]
pub struct PlotArgs {
    #[command(subcommand)]
    pub what: PlotWhat,
}

/// What to plot.
#[derive(clap::Subcommand, Debug, Clone)]
pub enum PlotWhat {
    /// nMSE and number of fields over training, from `lwl eval --json` or experiment JSON.
    Curve(CurveArgs),
    /// A 2-D model's learned surface with its receptive fields.
    Fields(FieldsArgs),
}

/// Arguments of `lwl plot curve`.
#[derive(clap::Args, Debug, Clone)]
pub struct CurveArgs {
    /// JSON file (`-` or absent: standard input): one `lwl eval --json` report, an array of
    /// them, or an object whose `runs`/`results` member is such an array.
    pub input: Option<PathBuf>,
    /// Output image: `.png` or `.svg`.
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `lwl plot fields`.
#[derive(clap::Args, Debug, Clone)]
pub struct FieldsArgs {
    /// The model (2 inputs).
    pub model: PathBuf,
    /// Output to show, by name or 0-based index (default: the first).
    #[arg(long)]
    pub output: Option<String>,
    /// Grid points per axis of the surface.
    #[arg(long, default_value_t = 120)]
    pub grid: usize,
    /// Output image: `.png` or `.svg`.
    #[arg(long)]
    pub out: PathBuf,
}

/// One learning curve.
pub struct Series {
    pub label: String,
    /// `(presentations, nMSE, total fields)`.
    pub points: Vec<(f64, f64, f64)>,
}

fn series_of(v: &serde_json::Value, fallback: &str) -> Option<Series> {
    let curve = v.get("curve")?.as_array()?;
    let points: Vec<(f64, f64, f64)> = curve
        .iter()
        .filter_map(|p| {
            let x = p.get("presentations")?.as_f64()?;
            let y = p.get("nmse_mean").or_else(|| p.get("nmse"))?.as_f64()?;
            let f = p
                .get("n_rfs")
                .and_then(|r| r.as_array())
                .map(|a| a.iter().filter_map(|v| v.as_f64()).sum())
                .unwrap_or(f64::NAN);
            Some((x, y, f))
        })
        .collect();
    let text = |k: &str| v.get(k).and_then(|s| s.as_str()).map(str::to_owned);
    let label = match (text("algo"), text("dataset")) {
        (Some(a), Some(d)) => format!("{a} on {d}"),
        (Some(a), None) => a,
        _ => text("name").unwrap_or_else(|| fallback.to_owned()),
    };
    (!points.is_empty()).then_some(Series { label, points })
}

/// The learning curves in a JSON document.
pub fn parse_curves(v: &serde_json::Value) -> Result<Vec<Series>> {
    let list: Vec<&serde_json::Value> = match v {
        serde_json::Value::Array(a) => a.iter().collect(),
        serde_json::Value::Object(o) => match o.get("runs").or_else(|| o.get("results")) {
            Some(serde_json::Value::Array(a)) => a.iter().collect(),
            _ => vec![v],
        },
        _ => vec![],
    };
    let series: Vec<Series> = list
        .iter()
        .enumerate()
        .filter_map(|(i, v)| series_of(v, &format!("run {}", i + 1)))
        .collect();
    if series.is_empty() {
        bail!("no learning curve found (expected `curve`: [{{presentations, nmse_mean, n_rfs}}])");
    }
    Ok(series)
}

/// Makes the embedded DejaVu Sans the "sans-serif" font of every plot (no system fonts needed).
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The embedded DejaVu Sans is a valid font; failure would only mean text-less plots.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// Renders `draw` into a PNG or SVG file of the given size.
fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl Fn(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
    draw_svg: impl Fn(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    register_font();
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("png") => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            draw(&root)?;
            root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
        }
        Some("svg") => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            draw_svg(&root)?;
            root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
        }
        _ => bail!("{}: plots are written as .png or .svg", path.display()),
    }
}

fn e<E: std::fmt::Debug>(err: E) -> anyhow::Error {
    anyhow!("drawing failed: {err:?}")
}

/// Three significant digits, without an exponent where that reads better.
fn significant(v: f64) -> String {
    if v != 0.0 && !(1e-3..1e4).contains(&v.abs()) { format!("{v:.2e}") } else { format!("{v:.3}") }
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn draw_curves<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, series: &[Series]) -> Result<()> {
    root.fill(&WHITE).map_err(e)?;
    let x_max = series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).fold(1.0, f64::max);
    let ys = series.iter().flat_map(|s| s.points.iter().map(|p| p.1)).filter(|y| *y > 0.0);
    let (y_lo, y_hi) = ys.fold((f64::INFINITY, 0.0f64), |(a, b), y| (a.min(y), b.max(y)));
    let (y_lo, y_hi) = if y_hi > 0.0 { (y_lo / 1.5, y_hi * 1.5) } else { (1e-3, 1.0) };
    let f_max = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.2))
        .filter(|f| f.is_finite())
        .fold(1.0, f64::max);
    let mut chart = ChartBuilder::on(root)
        .caption(
            "Learning curve: nMSE (solid, left) and fields (dashed, right)",
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .right_y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, y_lo.log10()..y_hi.log10())
        .map_err(e)?
        .set_secondary_coord(0.0..x_max, 0.0..f_max * 1.1);
    chart
        .configure_mesh()
        .x_desc("training presentations")
        .y_desc("nMSE on the test set (log scale)")
        .y_labels(12)
        .y_label_formatter(&|v| significant(10f64.powf(*v)))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(e)?;
    chart
        .configure_secondary_axes()
        .y_label_formatter(&|v| format!("{v:.0}"))
        .y_desc("receptive fields (all outputs)")
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(e)?;
    for (k, s) in series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                s.points.iter().filter(|p| p.1 > 0.0).map(|p| (p.0, p.1.log10())),
                color.stroke_width(2),
            ))
            .map_err(e)?
            .label(s.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(
                s.points
                    .iter()
                    .filter(|p| p.1 > 0.0)
                    .map(|p| Circle::new((p.0, p.1.log10()), 3, color.filled())),
            )
            .map_err(e)?;
        let fields: Vec<(f64, f64)> =
            s.points.iter().filter(|p| p.2.is_finite()).map(|p| (p.0, p.2)).collect();
        chart
            .draw_secondary_series(DashedLineSeries::new(fields, 6, 4, color.stroke_width(1)))
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(e)?;
    Ok(())
}

/// Writes the learning-curve plot.
pub fn plot_curves(series: &[Series], out: &Path) -> Result<()> {
    render(out, (900, 560), |r| draw_curves(r, series), |r| draw_curves(r, series))
}

/// A field in data units: centre, `D` (2×2 row-major), trustworthy.
struct Ellipse {
    c: [f64; 2],
    d: [f64; 4],
    trustworthy: bool,
}

impl Ellipse {
    /// Points of `(x − c)ᵀD(x − c) = q`.
    fn outline(&self, q: f64) -> Vec<(f64, f64)> {
        (0..=72)
            .map(|k| {
                let t = k as f64 / 72.0 * std::f64::consts::TAU;
                let (v0, v1) = (t.cos(), t.sin());
                let dv =
                    self.d[0] * v0 * v0 + (self.d[1] + self.d[2]) * v0 * v1 + self.d[3] * v1 * v1;
                let r = (q / dv.max(1e-300)).sqrt();
                (self.c[0] + r * v0, self.c[1] + r * v1)
            })
            .collect()
    }
}

/// What the fields plot shows.
struct Surface {
    title: String,
    names: [String; 2],
    x: (f64, f64),
    y: (f64, f64),
    grid: usize,
    values: Vec<f64>,
    ellipses: Vec<Ellipse>,
    q: f64,
}

/// Viridis-like colour of `t ∈ [0, 1]`.
fn colour(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 5] =
        [(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)];
    let t = t.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn draw_surface<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, s: &Surface) -> Result<()> {
    root.fill(&WHITE).map_err(e)?;
    let (w, _) = root.dim_in_pixel();
    let (main, bar) = root.split_horizontally(w.saturating_sub(110));
    let mut chart = ChartBuilder::on(&main)
        .caption(&s.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(s.x.0..s.x.1, s.y.0..s.y.1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(s.names[0].as_str())
        .y_desc(s.names[1].as_str())
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(e)?;
    let (lo, hi) = s
        .values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    let span = if hi > lo { hi - lo } else { 1.0 };
    let g = s.grid;
    let (dx, dy) = ((s.x.1 - s.x.0) / g as f64, (s.y.1 - s.y.0) / g as f64);
    chart
        .draw_series((0..g * g).map(|k| {
            let (i, j) = (k % g, k / g);
            let (x0, y0) = (s.x.0 + i as f64 * dx, s.y.0 + j as f64 * dy);
            Rectangle::new(
                [(x0, y0), (x0 + dx, y0 + dy)],
                colour((s.values[k] - lo) / span).filled(),
            )
        }))
        .map_err(e)?;
    for el in &s.ellipses {
        let style = if el.trustworthy {
            WHITE.stroke_width(1)
        } else {
            RGBColor(255, 120, 120).stroke_width(1)
        };
        chart.draw_series(std::iter::once(PathElement::new(el.outline(s.q), style))).map_err(e)?;
        chart
            .draw_series(std::iter::once(Cross::new((el.c[0], el.c[1]), 3, WHITE.stroke_width(1))))
            .map_err(e)?;
    }
    // Colour bar.
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(50)
        .margin_bottom(57)
        .margin_right(10)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..1.0, lo..lo + span)
        .map_err(e)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_label_formatter(&|v| format!("{v:.2}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    let steps = 100;
    cb.draw_series((0..steps).map(|k| {
        let a = lo + span * k as f64 / steps as f64;
        let b = lo + span * (k + 1) as f64 / steps as f64;
        Rectangle::new([(0.0, a), (1.0, b)], colour(k as f64 / (steps - 1) as f64).filled())
    }))
    .map_err(e)?;
    Ok(())
}

/// A receptive field to draw: centre and metric (normalised input units), trustworthy.
type FieldShape = (Vec<f64>, lwl::Metric, bool);

/// Writes the fields plot of output `j` of a 2-D model (LWPR or RFWR).
pub fn plot_fields(file: &ModelFile, j: usize, grid: usize, out: &Path) -> Result<()> {
    // Each field as (centre, D, trustworthy) in normalised input units, for the learners
    // that have receptive fields.
    let (n_in, n_out, norm_in, kernel, fields): (
        usize,
        usize,
        Vec<f64>,
        lwl::Kernel,
        Vec<FieldShape>,
    ) = match &file.model {
        Model::Lwpr(m) => {
            let p = m.params();
            let f = m
                .fields(j)
                .map(|f| (f.center().to_vec(), f.metric().clone(), f.trustworthy()))
                .collect();
            (p.n_in, p.n_out, p.norm_in.clone(), p.kernel, f)
        }
        Model::Rfwr(m) => {
            let p = m.params();
            // RFWR predicts with fields that have seen 2(n+1) effective samples.
            let trust = 2.0 * (p.n_in + 1) as f64;
            let f = m
                .fields()
                .iter()
                .map(|f| (f.c.clone(), f.metric.clone(), f.n_data >= trust))
                .collect();
            (p.n_in, p.n_out, p.norm_in.clone(), p.kernel, f)
        }
        other => bail!(
            "fields plots need a model with receptive fields (lwpr, rfwr), this is {}",
            other.algorithm()
        ),
    };
    if n_in != 2 {
        bail!("fields plots need a model with 2 inputs, this one has {n_in}");
    }
    // RFWR accepts a single divisor for every input.
    let s: Vec<f64> =
        (0..n_in).map(|i| norm_in.get(i).or(norm_in.first()).copied().unwrap_or(1.0)).collect();
    let q = kernel.q_limit(0.1);
    let ellipses: Vec<Ellipse> = fields
        .iter()
        .map(|(c, mt, trustworthy)| {
            let d = |a: usize, b: usize| mt.d_at(a, b) / (s[a] * s[b]);
            Ellipse {
                c: [c[0] * s[0], c[1] * s[1]],
                d: [d(0, 0), d(0, 1), d(1, 0), d(1, 1)],
                trustworthy: *trustworthy,
            }
        })
        .collect();
    if ellipses.is_empty() {
        bail!("output {j} has no receptive fields to draw");
    }
    let (mut x, mut y) = ((f64::INFINITY, f64::NEG_INFINITY), (f64::INFINITY, f64::NEG_INFINITY));
    for el in &ellipses {
        for (a, b) in el.outline(q) {
            x = (x.0.min(a), x.1.max(a));
            y = (y.0.min(b), y.1.max(b));
        }
    }
    let pad = |r: (f64, f64)| {
        let w = (r.1 - r.0).max(1e-9) * 0.03;
        (r.0 - w, r.1 + w)
    };
    let (x, y) = (pad(x), pad(y));
    let grid = grid.clamp(10, 400);
    let mut values = vec![0.0; grid * grid];
    let mut yv = vec![0.0; n_out];
    let model = file.model.learner();
    for k in 0..grid * grid {
        let (i, jj) = (k % grid, k / grid);
        let px = x.0 + (i as f64 + 0.5) * (x.1 - x.0) / grid as f64;
        let py = y.0 + (jj as f64 + 0.5) * (y.1 - y.0) / grid as f64;
        model.predict(&[px, py], &mut yv)?;
        values[k] = yv[j];
    }
    let out_name = &file.meta.output_names[j];
    let surface = Surface {
        title: format!(
            "{out_name}: learned surface, {} fields (0.1-activation ellipses)",
            ellipses.len()
        ),
        names: [file.meta.input_names[0].clone(), file.meta.input_names[1].clone()],
        x,
        y,
        grid,
        values,
        ellipses,
        q,
    };
    render(out, (860, 760), |r| draw_surface(r, &surface), |r| draw_surface(r, &surface))
}

/// `lwl plot`.
pub fn run(args: &PlotArgs) -> Result<()> {
    match &args.what {
        PlotWhat::Curve(a) => {
            let mut text = String::new();
            match a.input.as_deref() {
                None => std::io::stdin().read_to_string(&mut text).map(|_| ())?,
                Some(p) if p == Path::new("-") => {
                    std::io::stdin().read_to_string(&mut text).map(|_| ())?
                }
                Some(p) => {
                    text = std::fs::read_to_string(p)
                        .with_context(|| format!("cannot read {}", p.display()))?
                }
            }
            let v: serde_json::Value = serde_json::from_str(&text).context("input is not JSON")?;
            plot_curves(&parse_curves(&v)?, &a.out)?;
            eprintln!("wrote {}", a.out.display());
        }
        PlotWhat::Fields(a) => {
            let (file, _) = files::load_model(&a.model)?;
            let names = &file.meta.output_names;
            let j =
                match &a.output {
                    None => 0,
                    Some(o) => match names.iter().position(|n| n == o) {
                        Some(j) => j,
                        None => o.parse::<usize>().ok().filter(|j| *j < names.len()).with_context(
                            || format!("no output {o:?} (outputs: {})", names.join(",")),
                        )?,
                    },
                };
            plot_fields(&file, j, a.grid, &a.out)?;
            eprintln!("wrote {}", a.out.display());
        }
    }
    Ok(())
}

/// What `lwl demo` leaves behind: the model, its report and both plots, in `dir`.
pub fn write_demo_outputs(dir: &Path, report: &crate::eval::Report, model: Model) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let json = serde_json::to_value(report)?;
    std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(&json)?)?;
    let file = ModelFile { meta: lwl::io::Meta::default_names(2, 1), model };
    files::save_model(&dir.join("model.lwl"), &file)?;
    plot_curves(&parse_curves(&json)?, &dir.join("curve.png"))?;
    plot_fields(&file, 0, 120, &dir.join("fields.png"))?;
    println!("Wrote {}/{{report.json, model.lwl, curve.png, fields.png}}", dir.display());
    Ok(())
}
