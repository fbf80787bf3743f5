//! `--plot`: the final map (trajectory as a line, landmarks as crosses; 3D datasets projected on x-y)
//! and, for incremental runs, the time per step with batch steps marked. PNG or SVG by extension.

use isam::solver::UpdateStats;
use isam::{Key, Values, Variable};
use nalgebra::DMatrix;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

type DrawResult = Result<(), Box<dyn std::error::Error>>;

/// Draw the map and (if given) the per-step timing side by side.
/// Draw to `path` (PNG, or SVG by extension), atomically: the picture is rendered beside it under a
/// hidden temporary name, then moved into place by `isam::files::write_atomically`.
pub fn draw(path: &Path, values: &Values, steps: Option<&[UpdateStats]>, covariances: &[(Key, DMatrix<f64>)]) -> DrawResult {
    let target = isam::files::write_target(path)?;
    let mut name = std::ffi::OsString::from(".");
    name.push(target.file_name().unwrap_or_default());
    name.push(format!(".render.{}", std::process::id()));
    let mut tmp = target.with_file_name(name);
    if let Some(ext) = target.extension() {
        tmp.set_extension(ext);
    }
    let drawn = draw_to(&tmp, values, steps, covariances).and_then(|()| Ok(std::fs::read(&tmp)?));
    let _ = std::fs::remove_file(&tmp);
    isam::files::write_atomically(path, &drawn?)?;
    Ok(())
}

fn draw_to(path: &Path, values: &Values, steps: Option<&[UpdateStats]>, covariances: &[(Key, DMatrix<f64>)]) -> DrawResult {
    let size = if steps.is_some() { (1600, 800) } else { (900, 800) };
    let svg = path.extension().and_then(|e| e.to_str()).map(|e| e.eq_ignore_ascii_case("svg")).unwrap_or(false);
    if svg {
        let root = SVGBackend::new(path, size).into_drawing_area();
        draw_on(&root, values, steps, covariances)?;
        root.present()?;
    } else {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        draw_on(&root, values, steps, covariances)?;
        root.present()?;
    }
    Ok(())
}

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    values: &Values,
    steps: Option<&[UpdateStats]>,
    covariances: &[(Key, DMatrix<f64>)],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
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
    // equal aspect
    let span = (x1 - x0).max(y1 - y0).max(1e-9) * 1.05;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let mut chart = ChartBuilder::on(&map_area)
        .caption("map", ("sans-serif", 24))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(cx - span / 2.0..cx + span / 2.0, cy - span / 2.0..cy + span / 2.0)?;
    chart.configure_mesh().disable_mesh().draw()?;
    chart
        .draw_series(LineSeries::new(poses.iter().map(|p| p.1), &BLUE))?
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
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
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
