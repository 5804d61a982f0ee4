//! `profile.png`: flight altitude and terrain height along the flown path, with the clearance
//! band (terrain + clearance) the altitude must stay above.

use std::path::Path;

use plotters::prelude::*;

use super::{draw_atomic, RenderError};
use crate::terrain::Terrain;

/// The profile samples along the flown path.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Profile {
    /// Distance along the path, metres.
    pub along: Vec<f64>,
    /// Flight altitude, metres AMSL.
    pub altitude: Vec<f64>,
    /// Conservative ground height (max over the piece), metres AMSL; NaN without data.
    pub terrain: Vec<f64>,
    /// Distance along the path of each waypoint.
    pub waypoints: Vec<f64>,
}

/// Sample the airborne path `pts` (`(x, y, alt)` in local metres, AMSL) in pieces no longer
/// than the terrain's cell size; the terrain of a piece is its conservative maximum.
pub fn sample_profile(terrain: &dyn Terrain, pts: &[([f64; 2], f64)]) -> Profile {
    let mut p = Profile::default();
    let step = terrain.cell_size().max(1e-6);
    let mut s0 = 0.0;
    for (k, w) in pts.windows(2).enumerate() {
        let ((a, za), (b, zb)) = (w[0], w[1]);
        if k == 0 {
            p.waypoints.push(0.0);
        }
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let n = ((len / step).ceil() as usize).clamp(1, 20_000);
        for i in 0..n {
            let (t0, t1) = (i as f64 / n as f64, (i + 1) as f64 / n as f64);
            let q0 = [a[0] + t0 * (b[0] - a[0]), a[1] + t0 * (b[1] - a[1])];
            let q1 = [a[0] + t1 * (b[0] - a[0]), a[1] + t1 * (b[1] - a[1])];
            let tm = 0.5 * (t0 + t1);
            p.along.push(s0 + tm * len);
            p.altitude.push(za + tm * (zb - za));
            p.terrain
                .push(terrain.max_height_on_segment(q0, q1).unwrap_or(f64::NAN));
        }
        s0 += len;
        p.waypoints.push(s0);
    }
    p
}

/// Draw the profile into `path` (PNG).
pub fn profile_png(
    path: &Path,
    prof: &Profile,
    clearance: f64,
    ceiling: f64,
    title: &str,
) -> Result<(), RenderError> {
    draw_atomic(path, |tmp| {
        draw(tmp, prof, clearance, ceiling, title).map_err(|e| e.to_string())
    })
}

fn draw(
    path: &Path,
    p: &Profile,
    sd: f64,
    ceiling: f64,
    title: &str,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, (1400, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let km = |s: f64| s / 1000.0;
    let x_max = km(p.along.last().copied().unwrap_or(1.0)).max(1e-3);
    let finite = |v: &f64| v.is_finite();
    let lo = p
        .terrain
        .iter()
        .filter(|v| finite(v))
        .fold(f64::MAX, |a, &b| a.min(b))
        .min(p.altitude.iter().fold(f64::MAX, |a, &b| a.min(b)));
    let hi = p
        .terrain
        .iter()
        .filter(|v| finite(v))
        .map(|v| v + sd)
        .chain(p.altitude.iter().copied())
        .chain(std::iter::once(ceiling))
        .fold(f64::MIN, f64::max);
    let (lo, hi) = if lo < hi {
        (lo, hi)
    } else {
        (lo - 1.0, lo + 1.0)
    };
    let pad = 0.08 * (hi - lo);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .margin_right(280)
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(0.0..x_max, (lo - pad)..(hi + pad))?;
    chart
        .configure_mesh()
        .x_desc("distance along the flown path (km)")
        .y_desc("metres AMSL")
        .y_label_formatter(&|v| format!("{v:.0}"))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;

    let base = lo - pad;
    let pts = |ys: &[f64], off: f64| -> Vec<(f64, f64)> {
        p.along
            .iter()
            .zip(ys)
            .filter(|(_, y)| y.is_finite())
            .map(|(&x, &y)| (km(x), y + off))
            .collect()
    };
    let ground = RGBColor(140, 110, 80);
    chart
        .draw_series(
            AreaSeries::new(pts(&p.terrain, 0.0), base, ground.mix(0.6)).border_style(ground),
        )?
        .label("terrain (highest ground of each piece)")
        .legend(move |(x, y)| {
            Rectangle::new([(x, y - 5), (x + 15, y + 5)], ground.mix(0.6).filled())
        });
    // The clearance band between terrain and terrain + Sd.
    let band = RGBColor(255, 150, 0);
    let top = pts(&p.terrain, sd);
    let bottom = pts(&p.terrain, 0.0);
    let poly: Vec<(f64, f64)> = top
        .iter()
        .copied()
        .chain(bottom.iter().rev().copied())
        .collect();
    if poly.len() >= 3 {
        chart
            .draw_series(std::iter::once(Polygon::new(poly, band.mix(0.35))))?
            .label(format!("clearance band ({sd:.0} m above terrain)"))
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 15, y + 5)], band.mix(0.35).filled())
            });
    }
    chart
        .draw_series(LineSeries::new(
            [(0.0, ceiling), (x_max, ceiling)],
            RGBColor(120, 120, 120).stroke_width(1),
        ))?
        .label(format!("flight altitude / ceiling {ceiling:.0} m"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], RGBColor(120, 120, 120)));
    let flight = RGBColor(0, 80, 220);
    chart
        .draw_series(LineSeries::new(
            pts(&p.altitude, 0.0),
            flight.stroke_width(2),
        ))?
        .label("flight altitude as flown")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], flight.stroke_width(2)));
    // Waypoint ticks on the flight line.
    let alt_at = |s: f64| -> f64 {
        match p.along.iter().position(|&a| a >= s) {
            Some(i) => p.altitude[i],
            None => p.altitude.last().copied().unwrap_or(ceiling),
        }
    };
    chart.draw_series(
        p.waypoints
            .iter()
            .map(|&s| Circle::new((km(s), alt_at(s)), 3, flight.filled())),
    )?;
    // Pieces below the band.
    let low: Vec<(f64, f64)> = p
        .along
        .iter()
        .zip(&p.altitude)
        .zip(&p.terrain)
        .filter(|((_, &z), &t)| t.is_finite() && z < t + sd - crate::mission::check::TOLERANCE_M)
        .map(|((&s, &z), _)| (km(s), z))
        .collect();
    if !low.is_empty() {
        let red = RGBColor(230, 0, 0);
        chart
            .draw_series(low.iter().map(|&q| Cross::new(q, 6, red.stroke_width(3))))?
            .label("below the clearance")
            .legend(move |(x, y)| Cross::new((x + 7, y), 5, red.stroke_width(2)));
    }
    // Legend in the right margin (outside the plot, so it hides nothing).
    let (px, _) = chart.plotting_area().get_pixel_range();
    let x0 = px.end + 20;
    let font = ("sans-serif", 14).into_font();
    let mut entries: Vec<(String, RGBColor, u8)> = vec![
        ("terrain (highest ground".into(), ground, 0),
        ("  of each piece)".into(), WHITE, 3),
        (format!("clearance band ({sd:.0} m)"), band, 1),
        (
            format!("ceiling {ceiling:.0} m"),
            RGBColor(120, 120, 120),
            2,
        ),
        ("flight altitude as flown".into(), flight, 4),
    ];
    if !low.is_empty() {
        entries.push(("below the clearance".into(), RGBColor(230, 0, 0), 5));
    }
    for (i, (label, col, kind)) in entries.iter().enumerate() {
        let y = 60 + 24 * i as i32;
        match kind {
            0 => root.draw(&Rectangle::new(
                [(x0, y - 6), (x0 + 18, y + 6)],
                col.mix(0.6).filled(),
            ))?,
            1 => root.draw(&Rectangle::new(
                [(x0, y - 6), (x0 + 18, y + 6)],
                col.mix(0.35).filled(),
            ))?,
            2 => root.draw(&PathElement::new(
                vec![(x0, y), (x0 + 18, y)],
                col.stroke_width(1),
            ))?,
            4 => root.draw(&PathElement::new(
                vec![(x0, y), (x0 + 18, y)],
                col.stroke_width(3),
            ))?,
            5 => root.draw(&Cross::new((x0 + 9, y), 5, col.stroke_width(2)))?,
            _ => {}
        }
        root.draw(&Text::new(label.clone(), (x0 + 26, y - 7), font.clone()))?;
    }
    root.present()?;
    Ok(())
}
