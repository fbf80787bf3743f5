//! The figures of `isam reproduce` drawn with plotters: line charts (linear or log scale), the
//! block sparsity patterns of R (Fig. 5), and covariance ellipses in the robot frame (Fig. 7), each
//! saved as PNG and SVG.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::HashSet;
use std::path::Path;

pub(super) const COLORS: [RGBColor; 7] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 0),
];

/// One curve of a line chart.
pub(super) struct Series {
    pub(super) label: String,
    pub(super) points: Vec<(f64, f64)>,
    /// Dots instead of a line.
    pub(super) dots: bool,
    /// Index into [`COLORS`].
    pub(super) color: usize,
}

/// What a figure shows.
pub(super) enum Figure {
    /// A chart of curves.
    Lines { title: String, x_desc: String, y_desc: String, series: Vec<Series>, log_y: bool, y_from_zero: bool, legend_right: bool },
    /// Fig. 7: landmarks and the trajectory in the robot frame, with sets of ellipses.
    Ellipses { title: String, trajectory: Vec<(f64, f64)>, landmarks: Vec<(f64, f64)>, sets: Vec<EllipseSet> },
    /// Side-by-side block sparsity patterns.
    Patterns(Vec<Pattern>),
}

/// A set of ellipses: label, colour index, line width, closed curves.
pub(super) type EllipseSet = (String, usize, u32, Vec<Vec<(f64, f64)>>);

/// A block sparsity pattern: title, number of block positions, occupied (row, col) blocks.
pub(super) type Pattern = (String, usize, Vec<(usize, usize)>);

/// The 3-sigma ellipse of a 2 x 2 covariance about `center`.
pub(super) fn ellipse(center: (f64, f64), cov: &nalgebra::Matrix2<f64>) -> Option<Vec<(f64, f64)>> {
    let eig = nalgebra::SymmetricEigen::new(*cov);
    if eig.eigenvalues.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return None;
    }
    let axes = eig.eigenvectors * nalgebra::Matrix2::from_diagonal(&eig.eigenvalues.map(|v| 3.0 * v.sqrt()));
    Some(
        (0..=64)
            .map(|i| {
                let t = i as f64 / 64.0 * std::f64::consts::TAU;
                let d = axes * nalgebra::Vector2::new(t.cos(), t.sin());
                (center.0 + d.x, center.1 + d.y)
            })
            .collect(),
    )
}

/// Write `figure` as `DIR/NAME.png` and `DIR/NAME.svg`; the two file names.
pub(super) fn save(out: &Path, name: &str, width: u32, height: u32, figure: &Figure) -> Result<[String; 2], String> {
    let png = format!("{name}.png");
    let svg = format!("{name}.svg");
    let fail = |file: &str, reason: String| format!("cannot write the figure {}: {reason}", out.join(file).display());
    crate::plot::register_font().map_err(|e| fail(&png, e))?;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, (width, height)).into_drawing_area();
        draw(&root, figure).and_then(|()| root.present()).map_err(|e| fail(&svg, crate::plot::reason(e)))?;
    }
    let mut pixels = vec![0u8; width as usize * height as usize * 3];
    {
        let backend = crate::glyphs::Glyphs::new(BitMapBackend::with_buffer(&mut pixels, (width, height)), crate::plot::FONT).map_err(|e| fail(&png, e))?;
        let root = backend.into_drawing_area();
        draw(&root, figure).and_then(|()| root.present()).map_err(|e| fail(&png, crate::plot::reason(e)))?;
    }
    let mut bytes = Vec::new();
    image::ImageEncoder::write_image(image::codecs::png::PngEncoder::new(&mut bytes), &pixels, width, height, image::ColorType::Rgb8)
        .map_err(|e| fail(&png, format!("the PNG encoding failed ({e})")))?;
    isam::files::write_atomically(&out.join(&png), &bytes).map_err(|e| fail(&png, e.to_string()))?;
    isam::files::write_atomically(&out.join(&svg), text.as_bytes()).map_err(|e| fail(&svg, e.to_string()))?;
    Ok([png, svg])
}

/// Draw the series of a chart (any coordinate kind).
macro_rules! draw_series {
    ($chart:expr, $series:expr, $right:expr) => {{
        for s in $series.iter() {
            let color = COLORS[s.color % COLORS.len()];
            if s.dots {
                $chart
                    .draw_series(s.points.iter().map(|&p| Circle::new(p, if s.points.len() > 3000 { 1 } else { 2 }, color.filled())))?
                    .label(s.label.clone())
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
            } else {
                $chart
                    .draw_series(LineSeries::new(s.points.iter().copied(), color.stroke_width(2)))?
                    .label(s.label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3)));
            }
        }
        $chart.configure_series_labels().position(if *$right { SeriesLabelPosition::UpperRight } else { SeriesLabelPosition::UpperLeft }).label_font(("sans-serif", 18)).background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
    }};
}

pub(super) fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, figure: &Figure) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    match figure {
        Figure::Lines { title, x_desc, y_desc, series, log_y, y_from_zero, legend_right } => {
            let all = series.iter().flat_map(|s| s.points.iter());
            let (mut x1, mut y0, mut y1) = (1.0f64, f64::MAX, f64::MIN);
            for &(x, y) in all {
                x1 = x1.max(x);
                if y.is_finite() && (!log_y || y > 0.0) {
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
            }
            if y0 > y1 {
                (y0, y1) = (1.0, 10.0);
            }
            let mut builder = ChartBuilder::on(root);
            builder.caption(title, ("sans-serif", 24)).margin(15).x_label_area_size(50).y_label_area_size(80);
            if *log_y {
                let mut chart = builder.build_cartesian_2d(0.0..x1, (y0 / 1.5..y1 * 3.0).log_scale())?;
                chart
                    .configure_mesh()
                    .x_desc(x_desc.as_str())
                    .y_desc(y_desc.as_str())
                    .label_style(("sans-serif", 16))
                    .axis_desc_style(("sans-serif", 18))
                    .x_label_formatter(&|v| format!("{v:.0}"))
                    .y_label_formatter(&|v| format!("{v}"))
                    .draw()?;
                draw_series!(chart, series, legend_right);
            } else {
                let lo = if *y_from_zero { 0.0 } else { y0 };
                let mut chart = builder.build_cartesian_2d(0.0..x1, lo..(y1 * 1.25).max(lo + 1.0))?;
                chart
                    .configure_mesh()
                    .x_desc(x_desc.as_str())
                    .y_desc(y_desc.as_str())
                    .label_style(("sans-serif", 16))
                    .axis_desc_style(("sans-serif", 18))
                    .x_label_formatter(&|v| format!("{v:.0}"))
                    .y_label_formatter(&|v| if v.abs() >= 10.0 || *v == 0.0 { format!("{v:.0}") } else { format!("{v:.1}") })
                    .draw()?;
                draw_series!(chart, series, legend_right);
            }
        }
        Figure::Ellipses { title, trajectory, landmarks, sets } => {
            let area = root.titled(title, ("sans-serif", 24))?;
            let (mut x0, mut x1, mut y0, mut y1) = (-1.0f64, 1.0f64, -1.0f64, 1.0f64);
            for &(x, y) in trajectory.iter().chain(landmarks.iter()).chain(sets.iter().flat_map(|s| s.3.iter().flatten())) {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
            let builder = || {
                let mut b = ChartBuilder::on(&area);
                b.margin(15).x_label_area_size(50).y_label_area_size(70);
                b
            };
            let (pw, ph) = builder().build_cartesian_2d(0.0..1.0, 0.0..1.0)?.plotting_area().dim_in_pixel();
            let (xr, yr) = crate::plot::equal_aspect(x0..x1, y0..y1, pw, ph);
            let mut chart = builder().build_cartesian_2d(xr, yr)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc("forward, robot frame (m)")
                .y_desc("left, robot frame (m)")
                .label_style(("sans-serif", 16))
                .axis_desc_style(("sans-serif", 18))
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_label_formatter(&|v| format!("{v:.0}"))
                .draw()?;
            let red = COLORS[1];
            chart
                .draw_series(LineSeries::new(trajectory.iter().copied(), red.stroke_width(2)))?
                .label("trajectory")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], red.stroke_width(3)));
            chart
                .draw_series(std::iter::once(Rectangle::new([(-0.6, -0.35), (0.6, 0.35)], red.stroke_width(2))))?
                .label("robot (current pose)")
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], red.stroke_width(2)));
            let green = COLORS[2];
            chart
                .draw_series(landmarks.iter().map(|&p| Cross::new(p, 3, green.stroke_width(1))))?
                .label("landmarks")
                .legend(move |(x, y)| Cross::new((x + 10, y), 4, green.stroke_width(2)));
            for (label, color, width, curves) in sets {
                let (color, width) = (COLORS[*color % COLORS.len()], *width);
                for c in curves {
                    chart.draw_series(std::iter::once(PathElement::new(c.clone(), color.stroke_width(width))))?;
                }
                chart
                    .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
                    .label(label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(width.max(2))));
            }
            chart.configure_series_labels().position(SeriesLabelPosition::LowerRight).label_font(("sans-serif", 17)).background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
        }
        Figure::Patterns(panels) => {
            let areas = root.split_evenly((1, panels.len().max(1)));
            for (area, (title, n, blocks)) in areas.iter().zip(panels) {
                let n = (*n).max(1);
                let grid = n.min(350);
                let cell = n as f64 / grid as f64;
                let mut occupied: HashSet<(usize, usize)> = HashSet::new();
                for &(r, c) in blocks {
                    occupied.insert((r * grid / n, c * grid / n));
                }
                let mut chart = ChartBuilder::on(area)
                    .caption(title, ("sans-serif", 22))
                    .margin(15)
                    .x_label_area_size(45)
                    .y_label_area_size(65)
                    .build_cartesian_2d(0.0..n as f64, n as f64..0.0)?;
                chart
                    .configure_mesh()
                    .disable_mesh()
                    .x_desc("block column (variable position)")
                    .y_desc("block row")
                    .label_style(("sans-serif", 15))
                    .axis_desc_style(("sans-serif", 17))
                    .x_label_formatter(&|v| format!("{v:.0}"))
                    .y_label_formatter(&|v| format!("{v:.0}"))
                    .draw()?;
                // one rectangle per run of occupied cells in a row (keeps the SVG small)
                let mut cells: Vec<(usize, usize)> = occupied.into_iter().collect();
                cells.sort_unstable();
                let mut runs: Vec<(usize, usize, usize)> = Vec::new();
                for (r, c) in cells {
                    match runs.last_mut() {
                        Some(last) if last.0 == r && last.2 == c => last.2 = c + 1,
                        _ => runs.push((r, c, c + 1)),
                    }
                }
                chart.draw_series(runs.iter().map(|&(r, c0, c1)| {
                    let (x0, x1, y) = (c0 as f64 * cell, c1 as f64 * cell, r as f64 * cell);
                    Rectangle::new([(x0, y), (x1, y + cell)], BLACK.filled())
                }))?;
            }
        }
    }
    Ok(())
}

