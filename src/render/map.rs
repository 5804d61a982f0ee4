//! `map.png`: hillshaded DEM, terrain that breaks the flight altitude, checkpoints with their
//! camera-radius circles, the planned spline, the waypoint legs, home and any violation.

use std::path::Path;

use plotters::coord::ReverseCoordTranslate;
use plotters::prelude::*;

use super::{draw_atomic, RenderError};
use crate::terrain::Terrain;

/// What the map shows (all in the terrain's local metres).
pub struct MapInput<'a> {
    /// The ground.
    pub terrain: &'a dyn Terrain,
    /// Flight altitude / ceiling, metres AMSL.
    pub ceiling: f64,
    /// Clearance, metres.
    pub clearance: f64,
    /// Camera radius, metres.
    pub radius: f64,
    /// Checkpoints.
    pub checkpoints: &'a [[f64; 2]],
    /// The planned spline (closed; last point does not repeat the first).
    pub spline: &'a [[f64; 2]],
    /// The waypoint legs as flown, in order (home first), empty when there is no mission.
    pub legs: &'a [[f64; 2]],
    /// Home.
    pub home: Option<[f64; 2]>,
    /// Places to mark as violations.
    pub violations: &'a [[f64; 2]],
    /// Title line.
    pub title: String,
}

/// Colour of ground height `h` (0..1 normalised), shaded by `shade` (0..1).
fn tint(t: f64, shade: f64) -> RGBColor {
    // Green lowlands -> tan -> brown -> light grey peaks.
    let stops: [(f64, [f64; 3]); 5] = [
        (0.0, [70.0, 130.0, 70.0]),
        (0.35, [150.0, 170.0, 95.0]),
        (0.6, [190.0, 160.0, 110.0]),
        (0.85, [150.0, 115.0, 90.0]),
        (1.0, [235.0, 235.0, 235.0]),
    ];
    let t = t.clamp(0.0, 1.0);
    let mut c = stops[stops.len() - 1].1;
    for w in stops.windows(2) {
        if t <= w[1].0 {
            let u = (t - w[0].0) / (w[1].0 - w[0].0);
            c = [0, 1, 2].map(|i| w[0].1[i] + u * (w[1].1[i] - w[0].1[i]));
            break;
        }
    }
    let s = 0.35 + 0.65 * shade.clamp(0.0, 1.0);
    RGBColor(
        (c[0] * s).min(255.0) as u8,
        (c[1] * s).min(255.0) as u8,
        (c[2] * s).min(255.0) as u8,
    )
}

fn blend(a: RGBColor, b: RGBColor, w: f64) -> RGBColor {
    let m = |x: u8, y: u8| (x as f64 * (1.0 - w) + y as f64 * w).round() as u8;
    RGBColor(m(a.0, b.0), m(a.1, b.1), m(a.2, b.2))
}

/// The mark beside a legend entry.
#[derive(Debug, Clone, Copy)]
enum Mark {
    /// A filled swatch (terrain classes, no data).
    Swatch(RGBColor),
    /// A ring (checkpoint and its camera radius).
    Ring(RGBColor),
    /// A line of this width.
    Line(RGBColor, u32),
    /// A filled triangle (home).
    Triangle(RGBColor),
    /// A cross (violation).
    Cross(RGBColor),
    /// No mark (a note).
    Nothing,
}

/// Draw the legend entries (`&[(String, Mark)]`) on a chart, in order, at `$position` on a
/// `$background` box: each entry an empty series that carries only its label and mark, so that
/// whichever chart holds the legend (the map's own, or the column beside it) draws the same
/// entries. (A macro: each mark's closure has its own type, which a generic function over the
/// chart's lifetimes cannot box.)
macro_rules! draw_legend {
    ($chart:expr, $entries:expr, $position:expr, $background:expr) => {
        for (label, mark) in $entries.iter() {
            let s = $chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label(label.as_str());
            match *mark {
                Mark::Swatch(c) => {
                    s.legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 15, y + 5)], c.filled())
                    });
                }
                Mark::Ring(c) => {
                    s.legend(move |(x, y)| Circle::new((x + 7, y), 5, c.stroke_width(2)));
                }
                Mark::Line(c, w) => {
                    s.legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 15, y)], c.stroke_width(w))
                    });
                }
                Mark::Triangle(c) => {
                    s.legend(move |(x, y)| TriangleMarker::new((x + 7, y), 6, c.filled()));
                }
                Mark::Cross(c) => {
                    s.legend(move |(x, y)| Cross::new((x + 7, y), 6, c.stroke_width(3)));
                }
                Mark::Nothing => {}
            }
        }
        $chart
            .configure_series_labels()
            .position($position)
            .background_style($background)
            .border_style(BLACK)
            .label_font(LEGEND_FONT)
            .draw()?;
    };
}

/// Draw the map into `path` (PNG).
pub fn map_png(path: &Path, input: &MapInput) -> Result<(), RenderError> {
    draw_atomic(path, |tmp| {
        draw(tmp, input, &[], &Homes::default()).map_err(|e| e.to_string())
    })
}

/// The sorties the legend names one by one (the palette's length); the others are numbered on
/// the map only.
pub const LEGEND_SORTIES: usize = 12;

/// The colour of pixels with no height (voids, or outside the loaded DEM).
pub const NO_DATA: RGBColor = RGBColor(200, 200, 230);

/// Widen the view `[x0, x1]` so that the legend, `f` of the new width, sits beside the mission
/// rather than over it, inside the terrain's extent `[b0, b1]`: to the east (legend upper
/// right) when the east has room, else to the west (legend upper left) when the west has;
/// `None` when neither has (the legend then goes outside the plot, to its right, rather than
/// over a strip beyond the DEM that has no data to show).
pub fn widen_for_legend(
    view: [f64; 2],
    bounds: [f64; 2],
    f: f64,
) -> Option<(f64, f64, SeriesLabelPosition)> {
    let [x0, x1] = view;
    let extra = (x1 - x0) / (1.0 - f) - (x1 - x0);
    if x1 + extra <= bounds[1] {
        Some((x0, x1 + extra, SeriesLabelPosition::UpperRight))
    } else if x0 - extra >= bounds[0] {
        Some((x0 - extra, x1, SeriesLabelPosition::UpperLeft))
    } else {
        None
    }
}

/// Width in pixels of the legend's column beside the plot when it goes outside
/// ([`widen_for_legend`] `None`) at least: its box is about 270 px wide; wider when a label
/// needs it ([`legend_column_px`]).
const LEGEND_COLUMN_PX: f64 = 290.0;

/// The legend entry of the void / outside-the-DEM pixels.
const NO_DATA_LABEL: &str = "no elevation data (a void, or outside the loaded DEM)";

/// The legend's label font (`draw_legend!`).
const LEGEND_FONT: (&str, u32) = ("sans-serif", 13);

/// The column width that holds the widest of `labels` in the legend's font: the text, the
/// marker and the box's padding (measured: the marker and padding take 45 px), and never
/// below [`LEGEND_COLUMN_PX`]. A label the font cannot measure counts 7 px a character.
fn legend_column_px(labels: &[&str]) -> f64 {
    let font = LEGEND_FONT.into_font();
    let widest = labels
        .iter()
        .map(|l| {
            font.box_size(l)
                .map_or(7.0 * l.chars().count() as f64, |(w, _)| w as f64)
        })
        .fold(0.0, f64::max);
    (widest + 55.0).max(LEGEND_COLUMN_PX)
}

/// Where sortie `legs`' number goes on the map: its point farthest from home `from` (the first
/// point when there is no home), so that sorties fanning out from one home are numbered at
/// their far ends, apart from each other; `None` for an empty sortie.
pub fn sortie_label_point(legs: &[[f64; 2]], from: Option<[f64; 2]>) -> Option<[f64; 2]> {
    let o = from.or_else(|| legs.first().copied())?;
    legs.iter().copied().max_by(|a, b| {
        let da = (a[0] - o[0]).powi(2) + (a[1] - o[1]).powi(2);
        let db = (b[0] - o[0]).powi(2) + (b[1] - o[1]).powi(2);
        da.total_cmp(&db)
    })
}

/// The colour of sortie `k` (0-based) on the map: a fixed palette, repeating after
/// [`LEGEND_SORTIES`].
pub fn sortie_colour(k: usize) -> RGBColor {
    const P: [(u8, u8, u8); LEGEND_SORTIES] = [
        (230, 25, 75),
        (0, 130, 200),
        (60, 180, 75),
        (245, 130, 48),
        (145, 30, 180),
        (0, 128, 128),
        (240, 50, 230),
        (128, 0, 0),
        (0, 0, 128),
        (128, 128, 0),
        (170, 110, 40),
        (0, 0, 0),
    ];
    let (r, g, b) = P[k % P.len()];
    RGBColor(r, g, b)
}

/// Draw the map of several sorties into `path` (PNG): the terrain, every checkpoint and home of
/// `input` (its `spline` and `legs` are drawn too when not empty), and the legs flown by each
/// sortie (home first and last) in its own colour ([`sortie_colour`]).
pub fn sorties_map_png(
    path: &Path,
    input: &MapInput,
    sorties: &[Vec<[f64; 2]>],
) -> Result<(), RenderError> {
    draw_atomic(path, |tmp| {
        draw(tmp, input, sorties, &Homes::default()).map_err(|e| e.to_string())
    })
}

/// Several launch points on a sorties map: each home marked and numbered (`H1`, `H2`, ...), and
/// each sortie's legend entry naming its home.
#[derive(Debug, Default, Clone, Copy)]
pub struct Homes<'a> {
    /// The homes (local metres), numbered from 1 in this order.
    pub homes: &'a [[f64; 2]],
    /// The home (0-based index into `homes`) of each sortie, in the sorties' order.
    pub sortie_home: &'a [usize],
}

/// [`sorties_map_png`] for sorties from several homes: every home of `homes` is marked with its
/// number, each sortie in its own colour, its legend entry naming its home (`input.home` is
/// not drawn).
pub fn sorties_homes_map_png(
    path: &Path,
    input: &MapInput,
    sorties: &[Vec<[f64; 2]>],
    homes: Homes,
) -> Result<(), RenderError> {
    draw_atomic(path, |tmp| {
        draw(tmp, input, sorties, &homes).map_err(|e| e.to_string())
    })
}

fn draw(
    path: &Path,
    m: &MapInput,
    sorties: &[Vec<[f64; 2]>],
    homes: &Homes,
) -> Result<(), Box<dyn std::error::Error>> {
    // View: the terrain bounds, shrunk to the mission's surroundings when the DEM is much bigger.
    let b = m.terrain.bounds();
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for p in m
        .spline
        .iter()
        .chain(m.legs)
        .chain(sorties.iter().flatten())
        .chain(m.checkpoints)
        .chain(m.home.iter())
        .chain(homes.homes)
    {
        xs.push(p[0]);
        ys.push(p[1]);
    }
    let (mut x0, mut x1, mut y0, mut y1) = (b.x_min, b.x_max, b.y_min, b.y_max);
    if !xs.is_empty() {
        let pad =
            0.15 * (xs.iter().cloned().fold(f64::MIN, f64::max)
                - xs.iter().cloned().fold(f64::MAX, f64::min))
            .max(
                ys.iter().cloned().fold(f64::MIN, f64::max)
                    - ys.iter().cloned().fold(f64::MAX, f64::min),
            ) + 2.0 * m.radius;
        x0 = x0.max(xs.iter().cloned().fold(f64::MAX, f64::min) - pad);
        x1 = x1.min(xs.iter().cloned().fold(f64::MIN, f64::max) + pad);
        y0 = y0.max(ys.iter().cloned().fold(f64::MAX, f64::min) - pad);
        y1 = y1.min(ys.iter().cloned().fold(f64::MIN, f64::max) + pad);
        if x1 <= x0 || y1 <= y0 {
            (x0, x1, y0, y1) = (b.x_min, b.x_max, b.y_min, b.y_max);
        }
    }
    // Equal scale in x and y: fix the plot width, derive the height.
    let plot_w = 900.0;
    let dims = |x0: f64, x1: f64, y0: f64, y1: f64| {
        let aspect = ((y1 - y0) / (x1 - x0)).clamp(0.25, 4.0);
        (plot_w * aspect).clamp(300.0, 1400.0)
    };
    let mut plot_h = dims(x0, x1, y0, y1);
    // The legend in the corner where it hides the fewest drawn points (its box is about
    // 270 px wide and 19 px per entry high); when every corner has some, the view is widened
    // to the east by the legend's width so it sits beside the mission, hiding nothing.
    // (One entry more than needed for the sorties past the twelfth and for the no-data pixels,
    // which are known only once the raster is drawn.)
    let entries = 6
        + sorties.len().min(LEGEND_SORTIES)
        + usize::from(sorties.len() > LEGEND_SORTIES)
        + usize::from(!homes.homes.is_empty())
        + 1;
    let legend_frac = |plot_h: f64| {
        (
            (270.0 / plot_w).min(0.9),
            ((entries as f64 * 19.0 + 16.0) / plot_h).min(0.9),
        )
    };
    let mut lines: Vec<&[[f64; 2]]> = vec![m.spline, m.legs];
    lines.extend(sorties.iter().map(|s| s.as_slice()));
    let mut marks: Vec<[f64; 2]> = m.checkpoints.to_vec();
    marks.extend(m.home);
    marks.extend_from_slice(homes.homes);
    let (mut corner, hidden) =
        emptiest_corner_count(&lines, &marks, [x0, x1, y0, y1], legend_frac(plot_h));
    // Extra image width on the right for a legend outside the plot.
    let mut column = 0.0;
    // The legend's longest labels, made here once: the column's width is measured on them.
    let units = m.terrain.units();
    let above_label = format!("terrain above the flight altitude {:.0} {units}", m.ceiling);
    let radius_label = format!("checkpoint, camera radius {:.0} {units}", m.radius);
    let repeat_label = format!(
        "sorties {}-{}: colours repeat, see the numbers",
        LEGEND_SORTIES + 1,
        sorties.len()
    );
    if hidden > 0 {
        let f = legend_frac(plot_h).0;
        match widen_for_legend([x0, x1], [b.x_min, b.x_max], f) {
            Some((wx0, wx1, side)) => {
                (x0, x1, corner) = (wx0, wx1, side);
                plot_h = dims(x0, x1, y0, y1);
            }
            None => {
                // The widest labels known before drawing (the no-data entry appears only
                // when the raster has such pixels; it is counted anyway).
                column =
                    legend_column_px(&[NO_DATA_LABEL, &above_label, &radius_label, &repeat_label])
            }
        }
    }
    let (w, h) = ((plot_w + 140.0 + column) as u32, (plot_h + 120.0) as u32);

    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE)?;
    // The map on the left part; the legend's column (when outside) on the right.
    let (map_part, column_part) = root.split_horizontally(w - column as u32);
    let mut legend: Vec<(String, Mark)> = Vec::new();
    let mut chart = ChartBuilder::on(&map_part)
        .caption(&m.title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .x_desc(format!("east ({units})"))
        .y_desc(format!("north ({units})"))
        .draw()?;

    // Hillshade raster, one height query per pixel.
    let (pxr, pyr) = chart.plotting_area().get_pixel_range();
    let (pw, ph) = (
        (pxr.end - pxr.start).max(1) as usize,
        (pyr.end - pyr.start).max(1) as usize,
    );
    let spec = chart.as_coord_spec().clone();
    let mut hs = vec![f64::NAN; pw * ph];
    let mut no_data = false;
    for j in 0..ph {
        for i in 0..pw {
            if let Some((x, y)) =
                spec.reverse_translate((pxr.start + i as i32, pyr.start + j as i32))
            {
                if let Some(v) = m.terrain.height(x, y) {
                    hs[j * pw + i] = v;
                }
            }
        }
    }
    let (lo, hi) = hs
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let span = (hi - lo).max(1e-9);
    let px_size = (x1 - x0) / pw as f64;
    let py_size = (y1 - y0) / ph as f64;
    // Light from the north-west, 45 degrees up.
    let (az, el) = (315f64.to_radians(), 45f64.to_radians());
    let light = [az.sin() * el.cos(), az.cos() * el.cos(), el.sin()];
    let break_ceiling = m.ceiling - m.clearance;
    for j in 0..ph {
        for i in 0..pw {
            let v = hs[j * pw + i];
            let px = (pxr.start + i as i32, pyr.start + j as i32);
            if !v.is_finite() {
                no_data = true;
                root.draw_pixel(px, &NO_DATA)?;
                continue;
            }
            let at = |ii: usize, jj: usize| {
                let u = hs[jj.min(ph - 1) * pw + ii.min(pw - 1)];
                if u.is_finite() {
                    u
                } else {
                    v
                }
            };
            let dzdx = (at(i + 1, j) - at(i.saturating_sub(1), j)) / (2.0 * px_size);
            // Pixel rows grow southwards.
            let dzdy = (at(i, j.saturating_sub(1)) - at(i, j + 1)) / (2.0 * py_size);
            let nrm = [-dzdx, -dzdy, 1.0];
            let len = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + 1.0).sqrt();
            let shade = (nrm[0] * light[0] + nrm[1] * light[1] + nrm[2] * light[2]) / len;
            let mut c = tint((v - lo) / span, shade);
            if v > m.ceiling {
                c = blend(c, RGBColor(200, 0, 0), 0.6);
            } else if v > break_ceiling {
                c = blend(c, RGBColor(255, 140, 0), 0.5);
            }
            root.draw_pixel(px, &c)?;
        }
    }

    // Legend entries for the terrain shading.
    if no_data {
        legend.push((NO_DATA_LABEL.into(), Mark::Swatch(NO_DATA)));
    }
    legend.push((above_label, Mark::Swatch(RGBColor(200, 40, 30))));
    legend.push((
        format!(
            "terrain within the clearance {:.0} {units} of it",
            m.clearance
        ),
        Mark::Swatch(RGBColor(240, 140, 40)),
    ));

    // Checkpoint circles (camera radius).
    let cp_col = RGBColor(0, 90, 200);
    for (k, c) in m.checkpoints.iter().enumerate() {
        let ring: Vec<(f64, f64)> = (0..=64)
            .map(|i| {
                let a = i as f64 / 64.0 * std::f64::consts::TAU;
                (c[0] + m.radius * a.cos(), c[1] + m.radius * a.sin())
            })
            .collect();
        chart.draw_series(std::iter::once(PathElement::new(
            ring,
            cp_col.stroke_width(2),
        )))?;
        if k == 0 {
            legend.push((radius_label.clone(), Mark::Ring(cp_col)));
        }
        chart.draw_series(std::iter::once(Cross::new(
            (c[0], c[1]),
            4,
            cp_col.stroke_width(2),
        )))?;
        if m.checkpoints.len() > 100 {
            // Numbers would cover the map.
            continue;
        }
        chart.draw_series(std::iter::once(Text::new(
            format!("{}", k + 1),
            (c[0] + m.radius * 0.75, c[1] + m.radius * 0.75),
            ("sans-serif", 14).into_font().color(&cp_col),
        )))?;
    }

    // The spline.
    if !m.spline.is_empty() {
        let sp: Vec<(f64, f64)> = m
            .spline
            .iter()
            .chain(m.spline.first())
            .map(|p| (p[0], p[1]))
            .collect();
        chart.draw_series(LineSeries::new(sp, RGBColor(0, 170, 255).stroke_width(2)))?;
        legend.push((
            "planned spline".into(),
            Mark::Line(RGBColor(0, 170, 255), 2),
        ));
    }

    // The legs as flown, with their waypoints.
    if !m.legs.is_empty() {
        let lg: Vec<(f64, f64)> = m.legs.iter().map(|p| (p[0], p[1])).collect();
        chart.draw_series(LineSeries::new(lg.clone(), BLACK.stroke_width(1)))?;
        legend.push((
            "waypoints and the straight legs flown".into(),
            Mark::Line(BLACK, 1),
        ));
        chart.draw_series(lg.iter().map(|&p| Circle::new(p, 3, BLACK.filled())))?;
    }
    // Each sortie in its own colour (the legend names the first twelve; the palette repeats
    // after them, so every sortie also carries its number on the map).
    for (k, legs) in sorties.iter().enumerate() {
        let col = sortie_colour(k);
        let lg: Vec<(f64, f64)> = legs.iter().map(|p| (p[0], p[1])).collect();
        chart.draw_series(LineSeries::new(lg.clone(), col.stroke_width(2)))?;
        if k < LEGEND_SORTIES {
            let label = match homes.sortie_home.get(k) {
                Some(h) => format!("sortie {} (home {})", k + 1, h + 1),
                None => format!("sortie {}", k + 1),
            };
            legend.push((label, Mark::Line(col, 2)));
        }
        chart.draw_series(lg.iter().map(|&p| Circle::new(p, 2, col.filled())))?;
    }
    if sorties.len() > LEGEND_SORTIES {
        legend.push((repeat_label, Mark::Nothing));
    }
    if sorties.len() > 1 {
        let from = m.home.or_else(|| homes.homes.first().copied());
        for (k, legs) in sorties.iter().enumerate() {
            let Some(p) = sortie_label_point(legs, from) else {
                continue;
            };
            let col = sortie_colour(k);
            let text = format!("{}", k + 1);
            let half = 4 + 4 * text.len() as i32;
            chart.draw_series(std::iter::once(
                EmptyElement::at((p[0], p[1]))
                    + Rectangle::new([(-half, -9), (half, 9)], WHITE.mix(0.85).filled())
                    + Rectangle::new([(-half, -9), (half, 9)], col.stroke_width(2))
                    + Text::new(
                        text,
                        (-half + 4, -7),
                        ("sans-serif", 14).into_font().color(&col),
                    ),
            ))?;
        }
    }
    if let Some(h) = m.home {
        chart.draw_series(std::iter::once(TriangleMarker::new(
            (h[0], h[1]),
            9,
            MAGENTA.filled(),
        )))?;
        legend.push(("home".into(), Mark::Triangle(MAGENTA)));
    }
    if !homes.homes.is_empty() {
        chart.draw_series(
            homes
                .homes
                .iter()
                .map(|h| TriangleMarker::new((h[0], h[1]), 9, MAGENTA.filled())),
        )?;
        legend.push((
            format!("homes H1..H{}", homes.homes.len()),
            Mark::Triangle(MAGENTA),
        ));
        for (i, h) in homes.homes.iter().enumerate() {
            chart.draw_series(std::iter::once(Text::new(
                format!("H{}", i + 1),
                (h[0] + 0.012 * (x1 - x0), h[1] - 0.012 * (y1 - y0)),
                ("sans-serif", 16).into_font().color(&MAGENTA),
            )))?;
        }
    }
    if !m.violations.is_empty() {
        let red = RGBColor(230, 0, 0);
        chart.draw_series(
            m.violations
                .iter()
                .map(|p| Cross::new((p[0], p[1]), 12, red.stroke_width(4))),
        )?;
        legend.push(("clearance violation".into(), Mark::Cross(red)));
    }

    // The scale bar in the lower corner the legend does not take.

    // Scale bar: a round length near a fifth of the width, bottom-left (bottom-right when
    // the legend is there, or when that is the emptiest corner and the legend is outside).
    let target = (x1 - x0) / 5.0;
    let mag = 10f64.powf(target.log10().floor());
    let bar = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|f| f * mag)
        .filter(|l| *l <= target)
        .fold(mag, f64::max);
    // With the legend outside the plot, `corner` is only the emptiest corner: the bar goes
    // there when that is a lower one.
    let bar_right = if column > 0.0 {
        matches!(corner, SeriesLabelPosition::LowerRight)
    } else {
        matches!(corner, SeriesLabelPosition::LowerLeft)
    };
    let bx = if bar_right {
        x1 - 0.04 * (x1 - x0) - bar
    } else {
        x0 + 0.04 * (x1 - x0)
    };
    let by = y0 + 0.05 * (y1 - y0);
    chart.draw_series(std::iter::once(Rectangle::new(
        [(bx, by), (bx + bar, by + 0.008 * (y1 - y0))],
        BLACK.filled(),
    )))?;
    chart.draw_series(std::iter::once(Text::new(
        format!("{bar:.0} {units}"),
        (bx, by + 0.035 * (y1 - y0)),
        ("sans-serif", 15).into_font(),
    )))?;

    if column > 0.0 {
        // Outside: a chart of its own on the column, its top level with the map's.
        let top = chart.plotting_area().get_pixel_range().1.start.max(0) as u32;
        let mut side = ChartBuilder::on(&column_part)
            .margin_top(top)
            .margin_right(10)
            .build_cartesian_2d(0f64..1f64, 0f64..1f64)?;
        draw_legend!(side, legend, SeriesLabelPosition::UpperLeft, WHITE);
    } else {
        draw_legend!(chart, legend, corner, WHITE.mix(0.85));
    }
    root.present()?;
    Ok(())
}

/// The corner of the view `[x0, x1, y0, y1]` whose box of `frac` (width, height fractions of
/// the view) holds the fewest drawn points: the polylines `lines` (densified to about 1/100 of
/// the view, so a long leg across a corner counts) and the markers `marks`; ties go in the
/// order upper right, upper left, lower right, lower left.
pub fn emptiest_corner(
    lines: &[&[[f64; 2]]],
    marks: &[[f64; 2]],
    view: [f64; 4],
    frac: (f64, f64),
) -> SeriesLabelPosition {
    emptiest_corner_count(lines, marks, view, frac).0
}

/// [`emptiest_corner`] and how many drawn points its box holds.
pub fn emptiest_corner_count(
    lines: &[&[[f64; 2]]],
    marks: &[[f64; 2]],
    view: [f64; 4],
    frac: (f64, f64),
) -> (SeriesLabelPosition, usize) {
    let [x0, x1, y0, y1] = view;
    let (bw, bh) = (frac.0 * (x1 - x0), frac.1 * (y1 - y0));
    let step = 0.01 * (x1 - x0).max(y1 - y0).max(1e-9);
    let mut dense: Vec<[f64; 2]> = marks.to_vec();
    for line in lines {
        for w in line.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            let k = ((len / step).ceil() as usize).clamp(1, 200);
            for i in 0..k {
                let t = i as f64 / k as f64;
                dense.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
            }
        }
        dense.extend(line.last());
    }
    let count = |xa: f64, xb: f64, ya: f64, yb: f64| {
        dense
            .iter()
            .filter(|p| p[0] >= xa && p[0] <= xb && p[1] >= ya && p[1] <= yb)
            .count()
    };
    let corners = [
        (
            SeriesLabelPosition::UpperRight,
            count(x1 - bw, x1, y1 - bh, y1),
        ),
        (
            SeriesLabelPosition::UpperLeft,
            count(x0, x0 + bw, y1 - bh, y1),
        ),
        (
            SeriesLabelPosition::LowerRight,
            count(x1 - bw, x1, y0, y0 + bh),
        ),
        (
            SeriesLabelPosition::LowerLeft,
            count(x0, x0 + bw, y0, y0 + bh),
        ),
    ];
    corners
        .into_iter()
        .enumerate()
        .min_by_key(|(i, (_, c))| (*c, *i))
        .map(|(_, pc)| pc)
        .unwrap_or((SeriesLabelPosition::UpperRight, 0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn name(p: SeriesLabelPosition) -> &'static str {
        match p {
            SeriesLabelPosition::UpperRight => "upper right",
            SeriesLabelPosition::UpperLeft => "upper left",
            SeriesLabelPosition::LowerRight => "lower right",
            SeriesLabelPosition::LowerLeft => "lower left",
            _ => "other",
        }
    }

    #[test]
    fn the_view_widens_for_the_legend_inside_the_dem_where_it_can() {
        let w = |v, b| widen_for_legend(v, b, 0.25).map(|(a, b, c)| (a, b, name(c)));
        // Room to the east: east, legend upper right.
        assert_eq!(
            w([0.0, 75.0], [-100.0, 200.0]),
            Some((0.0, 100.0, "upper right"))
        );
        // The view already at the DEM's east edge (the no-data strip of the 1,000-point map):
        // west, legend upper left, nothing outside the DEM.
        assert_eq!(
            w([0.0, 75.0], [-100.0, 75.0]),
            Some((-25.0, 75.0, "upper left"))
        );
        // No room either side (the bundled tile's whole-DEM view): no widening, the legend
        // goes outside the plot instead of over a no-data strip.
        assert_eq!(w([0.0, 75.0], [-5.0, 85.0]), None);
        assert_eq!(w([0.0, 75.0], [-15.0, 80.0]), None);
    }

    #[test]
    fn sortie_numbers_go_at_the_far_end_from_home() {
        let legs = [[0.0, 0.0], [5.0, 1.0], [9.0, 9.0], [1.0, 4.0], [0.0, 0.0]];
        assert_eq!(
            sortie_label_point(&legs, Some([0.0, 0.0])),
            Some([9.0, 9.0])
        );
        assert_eq!(
            sortie_label_point(&legs, Some([9.0, 9.0])),
            Some([0.0, 0.0])
        );
        assert_eq!(sortie_label_point(&legs, None), Some([9.0, 9.0]));
        assert_eq!(sortie_label_point(&[], Some([0.0, 0.0])), None);
    }

    #[test]
    fn legend_goes_to_the_emptiest_corner() {
        let view = [0.0, 100.0, 0.0, 100.0];
        // A path along the top edge: the upper corners are taken; lower right is empty.
        let f = (0.3, 0.3);
        let top: &[[f64; 2]] = &[[0.0, 95.0], [100.0, 95.0]];
        assert_eq!(name(emptiest_corner(&[top], &[], view, f)), "lower right");
        // A path along the right edge: upper left.
        let right: &[[f64; 2]] = &[[95.0, 0.0], [95.0, 100.0]];
        assert_eq!(name(emptiest_corner(&[right], &[], view, f)), "upper left");
        // Nothing drawn: the usual upper right.
        assert_eq!(name(emptiest_corner(&[], &[], view, f)), "upper right");
        // One long leg through the upper-right box with no vertex inside it still counts.
        let diag: &[[f64; 2]] = &[[50.0, 99.0], [99.0, 50.0]];
        assert_ne!(name(emptiest_corner(&[diag], &[], view, f)), "upper right");
        // Checkpoint markers count too (two in each corner but the lower left).
        let marks = [
            [90.0, 90.0],
            [91.0, 91.0],
            [10.0, 90.0],
            [11.0, 91.0],
            [90.0, 10.0],
            [91.0, 11.0],
        ];
        assert_eq!(name(emptiest_corner(&[], &marks, view, f)), "lower left");
    }
}
