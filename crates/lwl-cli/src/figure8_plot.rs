//! The figure-8 plots: desired against actual hand paths (PD only, after 10 s, after the
//! whole learning phase) and the error curve.

use crate::figure8::Figure8Report;
use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

type Recording = Vec<([f64; 2], [f64; 2])>;

/// Writes the PNG.
pub fn draw_png(path: &Path, recs: &[Recording; 3], r: &Figure8Report) -> Result<()> {
    crate::plot::register_font();
    let root = BitMapBackend::new(path, (1400, 1000)).into_drawing_area();
    draw(&root, recs, r)?;
    root.present().map_err(|e| anyhow!("writing {}: {e}", path.display()))
}

/// Writes the SVG.
pub fn draw_svg(path: &Path, recs: &[Recording; 3], r: &Figure8Report) -> Result<()> {
    crate::plot::register_font();
    let root = SVGBackend::new(path, (1400, 1000)).into_drawing_area();
    draw(&root, recs, r)?;
    root.present().map_err(|e| anyhow!("writing {}: {e}", path.display()))
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    recs: &[Recording; 3],
    r: &Figure8Report,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("plotting: {e:?}");
    root.fill(&WHITE).map_err(err)?;
    let panels = root.split_evenly((2, 2));
    let titles = [
        "PD only (no feedforward)".to_string(),
        "after 10 s of learning".to_string(),
        format!("after {} s of learning", r.seconds),
    ];
    // One square frame for all three paths, holding every point drawn.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for (d, a) in recs.iter().flatten() {
        for i in 0..2 {
            lo[i] = lo[i].min(d[i]).min(a[i]);
            hi[i] = hi[i].max(d[i]).max(a[i]);
        }
    }
    let half = 0.5 * (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-3) * 1.05;
    let mid = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    let (xr, yr) = ((mid[0] - half)..(mid[0] + half), (mid[1] - half)..(mid[1] + half));
    for (k, rec) in recs.iter().enumerate() {
        let mut chart = ChartBuilder::on(&panels[k])
            .caption(&titles[k], ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(xr.clone(), yr.clone())
            .map_err(err)?;
        chart.configure_mesh().x_desc("x (m)").y_desc("y (m)").draw().map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                rec.iter().map(|(d, _)| (d[0], d[1])),
                BLUE.stroke_width(2),
            ))
            .map_err(err)?
            .label("desired")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
        chart
            .draw_series(LineSeries::new(
                rec.iter().map(|(_, a)| (a[0], a[1])),
                RED.stroke_width(2),
            ))
            .map_err(err)?
            .label("actual")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    let e = &r.error_per_second;
    let top = e.iter().copied().fold(r.rms_error_no_ff, f64::max) * 1.5;
    let bottom = e.iter().copied().fold(top, f64::min).max(1e-6) / 1.5;
    let mut chart = ChartBuilder::on(&panels[3])
        .caption("RMS joint error per second, upper 8 (log scale)", ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..e.len() as f64, (bottom..top.max(2.0 * bottom)).log_scale())
        .map_err(err)?;
    chart.configure_mesh().x_desc("seconds of learning").y_desc("rad").draw().map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            e.iter().enumerate().map(|(i, &v)| ((i + 1) as f64, v)),
            RED.stroke_width(2),
        ))
        .map_err(err)?
        .label("with learned feedforward")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart
        .draw_series(LineSeries::new(
            [(0.0, r.rms_error_no_ff), (e.len() as f64, r.rms_error_no_ff)],
            BLACK.stroke_width(1),
        ))
        .map_err(err)?
        .label("PD only")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    Ok(())
}
