//! Plots as SVG, drawn with `plotters` (its SVG backend writes text as SVG text, so no font
//! files are needed).

use std::path::Path;

use plotters::prelude::*;

use crate::DemoError;

fn plot_error(name: &Path, e: impl std::fmt::Display) -> DemoError {
    DemoError::Plot { path: name.to_path_buf(), message: e.to_string() }
}

/// A bar chart of `counts[i]` against `i` (leaves per depth, say), on a log axis when the
/// counts span more than two decades.
pub(crate) fn bars(path: &Path, title: &str, x_label: &str, y_label: &str, counts: &[usize]) -> Result<(), DemoError> {
    let root = SVGBackend::new(path, (640, 360)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let n = counts.len().max(1);
    let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.15;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d((0u32..n as u32).into_segmented(), (0.5f64..top.max(2.0)).log_scale())
        .map_err(|e| plot_error(path, e))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .y_label_formatter(&|v| format!("{v:.0}"))
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(|e| plot_error(path, e))?;
    chart
        .draw_series(counts.iter().enumerate().filter(|(_, &c)| c > 0).map(|(i, &c)| {
            let x0 = SegmentValue::Exact(i as u32);
            let x1 = SegmentValue::Exact(i as u32 + 1);
            Rectangle::new([(x0, 0.5), (x1, c as f64)], RGBColor(70, 110, 180).filled())
        }))
        .map_err(|e| plot_error(path, e))?;
    root.present().map_err(|e| plot_error(path, e))?;
    Ok(())
}

/// A line plot of one or more series of `(x, y)` points, each with a legend label.
pub(crate) fn lines(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(&str, Vec<(f64, f64)>)],
) -> Result<(), DemoError> {
    let root = SVGBackend::new(path, (640, 360)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let pts = series.iter().flat_map(|s| s.1.iter());
    let (mut x1, mut y1) = (1e-9f64, 1e-9f64);
    for &(x, y) in pts {
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(72)
        .build_cartesian_2d(0f64..x1, 0f64..y1 * 1.1)
        .map_err(|e| plot_error(path, e))?;
    let y_digits = if y1 >= 100.0 { 0 } else { 1 };
    chart
        .configure_mesh()
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.y_digits$}"))
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(|e| plot_error(path, e))?;
    let colours = [RGBColor(70, 110, 180), RGBColor(200, 80, 60), RGBColor(60, 150, 80)];
    for (k, (label, points)) in series.iter().enumerate() {
        let c = colours[k % colours.len()];
        chart
            .draw_series(LineSeries::new(points.iter().copied(), c.stroke_width(2)))
            .map_err(|e| plot_error(path, e))?
            .label(*label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    if series.len() > 1 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| plot_error(path, e))?;
    }
    root.present().map_err(|e| plot_error(path, e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn plots_are_svg_with_their_labels() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bars.svg");
        super::bars(&p, "leaves per depth", "depth", "leaves", &[0, 1, 4, 16, 64, 0]).unwrap();
        let s = std::fs::read_to_string(&p).unwrap();
        assert!(s.starts_with("<svg") && s.contains("leaves per depth") && s.contains("<rect"), "{s}");
        let p = dir.path().join("lines.svg");
        super::lines(&p, "growth", "strokes", "nodes", &[("a", vec![(0.0, 1.0), (1.0, 3.0)]), ("b", vec![(0.0, 2.0)])])
            .unwrap();
        let s = std::fs::read_to_string(&p).unwrap();
        assert!(s.contains("growth") && s.contains("<polyline"), "{s}");
    }
}
