//! `--plot`: the final map (trajectory as a line, landmarks as crosses; 3D datasets projected on x-y)
//! and, for incremental runs, the time per step with batch steps marked. PNG or SVG by extension.

use isam::solver::UpdateStats;
use isam::{Key, Values, Variable};
use nalgebra::DMatrix;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters_backend::DrawingErrorKind;
use std::ops::Range;
use std::path::Path;

/// The labels' font: DejaVu Sans, bundled (see `fonts/DejaVuSans-LICENSE`), so that every
/// character renders the same on every machine.
pub(crate) static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");


/// A picture format by the extension of `path`: `Some(true)` for SVG, `Some(false)` for PNG,
/// `None` for anything else.
pub fn is_svg(path: &Path) -> Option<bool> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("svg") => Some(true),
        Some("png") => Some(false),
        _ => None,
    }
}

/// The refusal of a `--plot` path that is neither .png nor .svg (checked before the run).
pub fn check_extension(path: &Path) -> Result<(), String> {
    match is_svg(path) {
        Some(_) => Ok(()),
        None => Err(format!("--plot {}: a plot is written as PNG or SVG; give a path ending in .png or .svg", path.display())),
    }
}

/// Draw the map and (if given) the per-step timing side by side to `path` (PNG, or SVG by
/// extension), rendered in memory and then written atomically (`isam::files::write_atomically`).
/// An error is a sentence: "cannot write the plot PATH: reason".
pub fn draw(path: &Path, values: &Values, steps: Option<&[UpdateStats]>, covariances: &[(Key, DMatrix<f64>)]) -> Result<(), String> {
    draw_titled(path, "map", values, steps, covariances)
}

/// [`draw`] with the map's title.
pub fn draw_titled(path: &Path, title: &str, values: &Values, steps: Option<&[UpdateStats]>, covariances: &[(Key, DMatrix<f64>)]) -> Result<(), String> {
    let fail = |reason: String| format!("cannot write the plot {}: {reason}", path.display());
    let svg = is_svg(path).ok_or_else(|| fail("the file name must end in .png or .svg".into()))?;
    register_font().map_err(fail)?;
    let (width, height) = if steps.is_some() { (1600u32, 800u32) } else { (900u32, 800u32) };
    let bytes = if svg {
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, (width, height)).into_drawing_area();
            draw_on(&root, title, values, steps, covariances).and_then(|()| root.present()).map_err(|e| fail(reason(e)))?;
        }
        text.into_bytes()
    } else {
        let mut pixels = vec![0u8; width as usize * height as usize * 3];
        {
            let backend = crate::glyphs::Glyphs::new(BitMapBackend::with_buffer(&mut pixels, (width, height)), FONT).map_err(fail)?;
            let root = backend.into_drawing_area();
            draw_on(&root, title, values, steps, covariances).and_then(|()| root.present()).map_err(|e| fail(reason(e)))?;
        }
        let mut png = Vec::new();
        image::ImageEncoder::write_image(image::codecs::png::PngEncoder::new(&mut png), &pixels, width, height, image::ColorType::Rgb8)
            .map_err(|e| fail(format!("the PNG encoding failed ({e})")))?;
        png
    };
    isam::files::write_atomically(path, &bytes).map_err(|e| match e {
        isam::Error::Io { source, .. } => fail(source.to_string()),
        other => fail(other.to_string()),
    })
}

/// Register the bundled font as plotters' "sans-serif" (once).
pub(crate) fn register_font() -> Result<(), String> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err("the bundled font DejaVu Sans cannot be read".into())
    }
}

/// A plotters error as the reason of a sentence.
pub(crate) fn reason<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> String {
    match e {
        DrawingAreaErrorKind::BackendError(DrawingErrorKind::DrawingError(e)) => format!("drawing failed ({e})"),
        DrawingAreaErrorKind::BackendError(DrawingErrorKind::FontError(e)) => format!("the labels' font cannot be used ({e})"),
        DrawingAreaErrorKind::SharingError => "the drawing area was in use twice".into(),
        DrawingAreaErrorKind::LayoutError => "the picture is too small for its layout".into(),
    }
}

/// Ranges around the box `x`, `y` (5% margin) with one metre the same length on both axes of a
/// plotting area of `width` x `height` pixels: the range that would be drawn denser is widened
/// about its centre.
pub fn equal_aspect(x: Range<f64>, y: Range<f64>, width: u32, height: u32) -> (Range<f64>, Range<f64>) {
    let (w, h) = (f64::from(width.max(1)), f64::from(height.max(1)));
    let per_pixel = ((x.end - x.start) / w).max((y.end - y.start) / h).max(1e-9) * 1.05;
    let (cx, cy) = ((x.start + x.end) / 2.0, (y.start + y.end) / 2.0);
    let (hx, hy) = (per_pixel * w / 2.0, per_pixel * h / 2.0);
    (cx - hx..cx + hx, cy - hy..cy + hy)
}

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    values: &Values,
    steps: Option<&[UpdateStats]>,
    covariances: &[(Key, DMatrix<f64>)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (map_area, time_area) = match steps {
        Some(_) => {
            let (a, b) = root.split_horizontally(800);
            (a, Some(b))
        }
        None => (root.clone(), None),
    };
    let mut poses: Vec<(u64, (f64, f64))> = Vec::new();
    let mut landmarks: Vec<(f64, f64)> = Vec::new();
    for (key, value) in values.iter() {
        // the first two plain coordinates: x, y of every built-in kind (user kinds are not drawn)
        let Some(xy) = planar_position(value) else { continue };
        if key.is_pose() {
            poses.push((key.index(), xy));
        } else {
            landmarks.push(xy);
        }
    }
    poses.sort_by_key(|p| p.0);
    let all: Vec<(f64, f64)> = poses.iter().map(|p| p.1).chain(landmarks.iter().copied()).collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in &all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if all.is_empty() {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }
    if x1 - x0 < 1e-6 && y1 - y0 < 1e-6 {
        // a single point: a metre around it
        (x0, x1, y0, y1) = (x0 - 0.5, x1 + 0.5, y0 - 0.5, y1 + 0.5);
    }
    // equal axis scales: a first build (which draws nothing) gives the plotting area's pixel size,
    // the ranges are widened to it, and the chart is built again with them
    let map_area = map_area.titled(title, ("sans-serif", 24))?;
    let builder = || {
        let mut b = ChartBuilder::on(&map_area);
        b.margin(10).x_label_area_size(50).y_label_area_size(70);
        b
    };
    let (pw, ph) = builder().build_cartesian_2d(0.0..1.0, 0.0..1.0)?.plotting_area().dim_in_pixel();
    let (xr, yr) = equal_aspect(x0..x1, y0..y1, pw, ph);
    let mut chart = builder().build_cartesian_2d(xr, yr)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()?;
    // Consecutive poses closer than two pixels are merged: the bitmap backend draws nothing for a
    // segment shorter than a pixel, and a dense trajectory (Victoria Park) would come out dotted.
    let mut last: Option<(i32, i32)> = None;
    let mut thinned: Vec<(f64, f64)> = Vec::with_capacity(poses.len());
    for &(_, point) in &poses {
        let at = chart.backend_coord(&point);
        if last.map_or(true, |l: (i32, i32)| (l.0 - at.0).abs().max((l.1 - at.1).abs()) >= 2) {
            thinned.push(point);
            last = Some(at);
        }
    }
    if let (Some(&(_, end)), Some(&kept)) = (poses.last(), thinned.last()) {
        if kept != end {
            thinned.push(end);
        }
    }
    chart
        .draw_series(LineSeries::new(thinned, &BLUE))?
        .label(format!("trajectory ({} poses)", poses.len()))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    if !landmarks.is_empty() {
        chart
            .draw_series(landmarks.iter().map(|&p| Cross::new(p, 3, RED.stroke_width(1))))?
            .label(format!("landmarks ({})", landmarks.len()))
            .legend(|(x, y)| Cross::new((x + 10, y), 3, RED));
    }
    // 3-sigma ellipses of the x-y marginals (world frame: the tangent block is in the body frame).
    let stride = (covariances.len() / 300).max(1);
    let mut drawn = 0usize;
    for (i, (key, cov)) in covariances.iter().enumerate() {
        if key.is_pose() && i % stride != 0 && i + 1 != covariances.len() {
            continue;
        }
        if let Some(points) = ellipse(values.get(*key), cov) {
            chart.draw_series(std::iter::once(PathElement::new(points, GREEN.mix(0.8))))?;
            drawn += 1;
        }
    }
    if drawn > 0 {
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
            .label("3-sigma marginal covariance")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
    }
    chart.configure_series_labels().label_font(("sans-serif", 16)).background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    if let (Some(area), Some(steps)) = (time_area, steps) {
        let tmax = steps.iter().map(|s| s.seconds_total).fold(1e-9, f64::max) * 1.1;
        let mut chart = ChartBuilder::on(&area)
            .caption("time per step", ("sans-serif", 24))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(0usize..steps.len().max(1), (1e-7f64..tmax).log_scale())?;
        chart.configure_mesh().x_desc("step").y_desc("seconds").y_label_formatter(&|v| format!("{v:.0e}")).draw()?;
        chart
            .draw_series(steps.iter().filter(|s| !s.batch).map(|s| Circle::new((s.step, s.seconds_total.max(1e-7)), 1, BLUE.filled())))?
            .label("incremental step")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, BLUE.filled()));
        chart
            .draw_series(steps.iter().filter(|s| s.batch).map(|s| Circle::new((s.step, s.seconds_total.max(1e-7)), 3, RED.filled())))?
            .label("batch step (reorder + relinearize)")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, RED.filled()));
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    }
    Ok(())
}

/// The x-y position of a variable of a built-in kind (poses and points), `None` for other kinds.
fn planar_position(value: &Variable) -> Option<(f64, f64)> {
    let built_in = value.as_pose2().is_some() || value.as_pose3().is_some() || value.as_point2().is_some() || value.as_point3().is_some();
    let c = value.coordinates();
    (built_in && c.len() >= 2).then(|| (c[0], c[1]))
}

/// The 3-sigma ellipse of a variable's x-y marginal, rotated into the world frame for poses (their
/// tangent translation is in the body frame).
fn ellipse(value: Option<&Variable>, cov: &DMatrix<f64>) -> Option<Vec<(f64, f64)>> {
    let value = value?;
    let center = planar_position(value)?;
    let rotation = if let Some(p) = value.as_pose2() {
        p.rotation.matrix()
    } else if let Some(p) = value.as_pose3() {
        p.rotation.matrix().fixed_view::<2, 2>(0, 0).into_owned()
    } else {
        nalgebra::Matrix2::identity()
    };
    if cov.nrows() < 2 {
        return None;
    }
    let c = nalgebra::Matrix2::new(cov[(0, 0)], cov[(0, 1)], cov[(1, 0)], cov[(1, 1)]);
    let world = rotation * c * rotation.transpose();
    let eig = nalgebra::SymmetricEigen::new(world);
    if eig.eigenvalues.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return None;
    }
    let axes = eig.eigenvectors * nalgebra::Matrix2::from_diagonal(&eig.eigenvalues.map(|v| 3.0 * v.sqrt()));
    Some(
        (0..=48)
            .map(|i| {
                let t = i as f64 / 48.0 * std::f64::consts::TAU;
                let d = axes * nalgebra::Vector2::new(t.cos(), t.sin());
                (center.0 + d.x, center.1 + d.y)
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_aspect_gives_one_scale_on_both_axes() {
        for (x, y, w, h) in [(-47.0..43.0, -65.0..30.0, 740, 700), (0.0..20.0, 0.0..5.0, 740, 700), (0.0..1.0, 0.0..100.0, 1500, 300)] {
            let (xr, yr) = equal_aspect(x.clone(), y.clone(), w, h);
            let (sx, sy) = ((xr.end - xr.start) / w as f64, (yr.end - yr.start) / h as f64);
            assert!((sx - sy).abs() < 1e-12 * sx, "{sx} vs {sy} m per pixel");
            assert!(xr.start <= x.start && xr.end >= x.end && yr.start <= y.start && yr.end >= y.end, "the data must fit");
        }
    }

    #[test]
    fn other_extensions_are_refused_with_a_sentence() {
        assert_eq!(is_svg(Path::new("a.SVG")), Some(true));
        assert_eq!(is_svg(Path::new("a.png")), Some(false));
        for p in ["a.pdf", "a", "a.jpg"] {
            let e = check_extension(Path::new(p)).unwrap_err();
            assert!(e.contains(".png or .svg") && e.starts_with("--plot "), "{e}");
        }
    }
}
