//! The plot kit: the font compiled into the binary, panels of lines over time, and figures
//! written to PNG.

use crate::io::{persist, temp_path};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

pub const FONT: &str = "sans-serif";

/// Registers the font compiled into the binary (DejaVu Sans, from the `dejavu` crate)
/// with plotters' ab_glyph text renderer: no system fonts are needed.
pub fn register_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err("cannot load the plot font (DejaVu Sans compiled into stance)".into())
    }
}

pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Padding of a y axis over data in [lo, hi]. A constant series (a locked coordinate) gets
/// a readable range instead of one so narrow that every tick shows the same rounded value.
pub fn axis_padding(lo: f64, hi: f64) -> f64 {
    if hi - lo <= 1e-9 * (1.0 + hi.abs()) {
        0.5f64.max(0.05 * hi.abs())
    } else {
        ((hi - lo) * 0.08).max(1e-3)
    }
}

/// One panel: lines over time (ms) with a caption, axis labels and a legend.
pub fn panel(
    area: &Area<'_>,
    caption: &str,
    y_desc: &str,
    t_ms: &[f64],
    lines: &[(String, RGBColor, Vec<f64>)],
    hline: Option<(f64, &str)>,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<_>| format!("cannot draw '{caption}': {e}");
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (_, _, v) in lines {
        for &x in v.iter().filter(|x| x.is_finite()) {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    if let Some((y, _)) = hline {
        lo = lo.min(y);
        hi = hi.max(y);
    }
    if !lo.is_finite() {
        (lo, hi) = (-1.0, 1.0);
    }
    let pad = axis_padding(lo, hi);
    let span = hi - lo + 2.0 * pad;
    let (t0, t1) = (
        t_ms.first().copied().unwrap_or(0.0),
        t_ms.last().copied().unwrap_or(1.0).max(1.0),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(8)
        .x_label_area_size(38)
        .y_label_area_size(62)
        .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| {
            if span >= 20.0 {
                format!("{y:.0}")
            } else {
                format!("{y:.1}")
            }
        })
        .x_desc("time after heel strike (ms)")
        .y_desc(y_desc)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    if lo - pad < 0.0 && hi + pad > 0.0 {
        chart
            .draw_series(LineSeries::new(
                [(t0, 0.0), (t1, 0.0)],
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
    }
    if let Some((y, label)) = hline {
        chart
            .draw_series(LineSeries::new(
                [(t0, y), (t1, y)],
                RGBColor(150, 150, 150).stroke_width(1),
            ))
            .map_err(err)?
            .label(label.to_string())
            .legend(|(x, y)| {
                PathElement::new(
                    [(x, y), (x + 18, y)],
                    RGBColor(150, 150, 150).stroke_width(1),
                )
            });
    }
    for (name, color, v) in lines {
        let color = *color;
        chart
            .draw_series(LineSeries::new(
                t_ms.iter().copied().zip(v.iter().copied()),
                color.stroke_width(2),
            ))
            .map_err(err)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2)));
    }
    if lines.len() > 1 || hline.is_some() {
        chart
            .configure_series_labels()
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

pub const COLORS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
];

/// Draws a figure into the PNG file `tmp`, calling `draw` on its root area below the title.
pub fn draw_png(
    tmp: &Path,
    size: (u32, u32),
    title: &str,
    draw: impl FnOnce(&Area<'_>) -> Result<(), String>,
) -> Result<(), String> {
    register_font()?;
    let root = BitMapBackend::new(tmp, size).into_drawing_area();
    let fail = |e: DrawingAreaErrorKind<_>| format!("{}: cannot draw: {e}", tmp.display());
    root.fill(&WHITE).map_err(fail)?;
    let body = root.titled(title, (FONT, 22)).map_err(fail)?;
    draw(&body)?;
    root.present().map_err(fail)
}

/// Draws a figure into `path` whole or not at all: into a temporary file, then renamed.
pub fn figure(
    path: &Path,
    size: (u32, u32),
    title: &str,
    draw: impl FnOnce(&Area<'_>) -> Result<(), String>,
) -> Result<(), String> {
    let tmp = temp_path(path);
    if let Err(e) = draw_png(&tmp, size, title, draw) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    persist(&tmp, path).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::axis_padding;

    /// Regression: the locked subtalar's constant 2.98 deg was drawn on a 0.002 deg axis
    /// whose one-decimal tick labels all read "3.0".
    #[test]
    fn constant_series_gets_a_readable_axis() {
        let pad = axis_padding(2.976, 2.976);
        let ticks: Vec<String> = (0..=4)
            .map(|k| format!("{:.1}", 2.976 - pad + k as f64 * pad / 2.0))
            .collect();
        let mut distinct = ticks.clone();
        distinct.dedup();
        assert_eq!(distinct.len(), ticks.len(), "{ticks:?}");
        // Varying data keep their tight 8 % margin.
        assert!((axis_padding(-20.0, 40.0) - 4.8).abs() < 1e-12);
    }
}
