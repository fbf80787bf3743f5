//! Trajectory writers: TUM (`index x y z qx qy qz qw`) and KITTI (the 3x4 matrix [R|t], row-major,
//! 12 numbers per line).
//!
//! One line per pose variable (keys `x<id>`), in id order; landmarks and other variables are skipped.
//! The TUM timestamp column is the pose id. Planar poses are written as poses in space with z = 0 and
//! a rotation about z by θ (quaternion (0, 0, sin θ/2, cos θ/2)). Numbers use Rust's shortest
//! round-trip formatting.

use super::writers::{io_error, Num};
use crate::error::Result;
use crate::geometry::{Point3, Pose3, Rot3};
use crate::key::Key;
use crate::values::Values;
use std::io::Write;
use std::path::Path;

/// The poses of `values` in id order, as poses in space.
fn poses(values: &Values) -> Vec<(u64, Pose3)> {
    let mut keys: Vec<Key> = values.keys().iter().copied().filter(|k| k.is_pose()).collect();
    keys.sort_by_key(|k| k.index());
    keys.into_iter()
        .filter_map(|k| {
            let v = values.get(k)?;
            let pose = match (v.as_pose2(), v.as_pose3()) {
                (Some(p), _) => Pose3::new(Rot3::rz(p.theta()), Point3::new(p.x(), p.y(), 0.0)),
                (_, Some(p)) => *p,
                _ => return None,
            };
            Some((k.index(), pose))
        })
        .collect()
}

/// Write the poses of `values` as a TUM trajectory file.
pub fn write_tum(path: &Path, values: &Values) -> Result<()> {
    let mut text = Vec::new();
    tum(&mut text, values, path)?;
    crate::files::write_atomically(path, &text)
}

/// Write the poses of `values` as a TUM trajectory to any writer.
pub fn write_tum_to<W: Write>(writer: &mut W, values: &Values) -> Result<()> {
    tum(writer, values, Path::new("<output>"))
}

fn tum<W: Write>(w: &mut W, values: &Values, path: &Path) -> Result<()> {
    let io = io_error(path);
    for (id, p) in poses(values) {
        let q = p.rotation.quaternion();
        let t = p.translation;
        writeln!(w, "{id} {} {} {} {} {} {} {}", Num(t.x), Num(t.y), Num(t.z), Num(q[0]), Num(q[1]), Num(q[2]), Num(q[3]))
            .map_err(&io)?;
    }
    Ok(())
}

/// Write the poses of `values` as a KITTI trajectory file.
pub fn write_kitti(path: &Path, values: &Values) -> Result<()> {
    let mut text = Vec::new();
    kitti(&mut text, values, path)?;
    crate::files::write_atomically(path, &text)
}

/// Write the poses of `values` as a KITTI trajectory to any writer.
pub fn write_kitti_to<W: Write>(writer: &mut W, values: &Values) -> Result<()> {
    kitti(writer, values, Path::new("<output>"))
}

fn kitti<W: Write>(w: &mut W, values: &Values, path: &Path) -> Result<()> {
    let io = io_error(path);
    for (_, p) in poses(values) {
        let r = p.rotation.matrix();
        let t = p.translation;
        let mut parts = Vec::with_capacity(12);
        for i in 0..3 {
            for j in 0..3 {
                parts.push(Num(r[(i, j)]).to_string());
            }
            parts.push(Num(t[i]).to_string());
        }
        writeln!(w, "{}", parts.join(" ")).map_err(&io)?;
    }
    Ok(())
}
