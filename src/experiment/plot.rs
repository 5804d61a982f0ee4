//! Convergence plot like the paper's Figs. 9-14(a): mean best-so-far fitness of the best runs
//! against generations, one line per method.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{method_name, ExperimentError, MethodCurve};

/// Line colours per method (GA_1..GA_5), as distinct as the paper's.
fn colour(name: &str) -> RGBColor {
    match name {
        "ga1" => RGBColor(120, 120, 120),
        "ga2" => RGBColor(31, 119, 180),
        "ga3" => RGBColor(44, 160, 44),
        "ga4" => RGBColor(255, 127, 14),
        _ => RGBColor(214, 39, 40),
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    curves: &[MethodCurve],
    title: &str,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let g_max = curves
        .iter()
        .filter_map(|c| c.points.last().map(|p| p.0))
        .max()
        .unwrap_or(1)
        .max(1);
    let f_max = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.2))
        .filter(|f| f.is_finite())
        .fold(0.0_f64, f64::max);
    let f_top = if f_max > 0.0 { f_max * 1.08 } else { 1.0 };
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(78)
        .build_cartesian_2d(0..g_max, 0.0..f_top)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("generation")
        .y_desc("best fitness 1/f (mean of best runs)")
        .y_label_formatter(&|v| format!("{v:.2e}"))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(|e| e.to_string())?;
    for c in curves {
        let name = method_name(c.method);
        let col = colour(name);
        let label = format!("GA_{}", &name[2..]);
        chart
            .draw_series(LineSeries::new(
                c.points.iter().map(|p| (p.0, p.2)),
                ShapeStyle::from(&col).stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 22, y)],
                    ShapeStyle::from(&col).stroke_width(3),
                )
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}

/// Draw the convergence plot into `path` (`.png` or `.svg`, by extension), via a temporary file
/// and a rename.
pub fn write_plot(path: &Path, curves: &[MethodCurve], title: &str) -> Result<(), ExperimentError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let fail = |reason: String| ExperimentError::Output {
        path: path.to_path_buf(),
        reason,
    };
    // The one output writer's unique temporary sibling (extension kept last: the bitmap encoder
    // picks the format from it); dropped uncommitted, it is removed.
    let tmp = crate::output::TempFile::new(path).map_err(|e| fail(e.to_string()))?;
    let size = (1000, 640);
    let res = match ext.as_str() {
        "png" => {
            let root = BitMapBackend::new(tmp.path(), size).into_drawing_area();
            draw(&root, curves, title)
        }
        "svg" => {
            let root = SVGBackend::new(tmp.path(), size).into_drawing_area();
            draw(&root, curves, title)
        }
        other => Err(format!("unsupported plot format {other:?} (png or svg)")),
    };
    res.map_err(fail)?;
    tmp.commit().map_err(|e| fail(e.to_string()))
}
