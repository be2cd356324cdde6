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
    let root = BitMapBackend::new(path, (1400, 1000)).into_drawing_area();
    draw(&root, recs, r)?;
    root.present().map_err(|e| anyhow!("writing {}: {e}", path.display()))
}

/// Writes the SVG.
pub fn draw_svg(path: &Path, recs: &[Recording; 3], r: &Figure8Report) -> Result<()> {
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
    for (k, rec) in recs.iter().enumerate() {
        let mut chart = ChartBuilder::on(&panels[k])
            .caption(&titles[k], ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(0.15f64..0.55, 0.25f64..0.65)
            .map_err(err)?;
        chart.configure_mesh().x_desc("x (m)").y_desc("y (m)").draw().map_err(err)?;
        chart
            .draw_series(LineSeries::new(rec.iter().map(|(d, _)| (d[0], d[1])), BLUE.stroke_width(2)))
            .map_err(err)?
            .label("desired")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
        chart
            .draw_series(LineSeries::new(rec.iter().map(|(_, a)| (a[0], a[1])), RED.stroke_width(2)))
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
    let top = e.iter().copied().fold(r.rms_error_no_ff, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(&panels[3])
        .caption("RMS joint error per second, upper 8", ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..e.len() as f64, 0f64..top.max(1e-6))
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
