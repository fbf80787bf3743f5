//! Dataset io: bundled datasets, format detection, malformed input, g2o round trip, TORO, g2o 3D.

use isam::factors::chi2;
use isam::geometry::{LieGroup, Pose2, Pose3, Rot3};
use isam::factors::{downcast, BetweenPose2, BetweenPose3, Factor, PosePoint2, Prior};
use isam::io::{self, Dataset, Entry, Format};
use isam::{Key, Values, Variable};
use std::path::Path;

macro_rules! dataset {
    ($name:literal) => {
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../datasets/", $name)
    };
}

fn count(d: &Dataset, kind: &str) -> usize {
    d.entries.iter().filter(|e| e.factor.name() == kind).count()
}

fn check_bundled(path: &str, poses: usize, landmarks: usize, kinds: &[(&str, usize)], dim: usize) -> Dataset {
    let d = io::read(Path::new(path), None).unwrap();
    assert_eq!(d.format, Format::Isam);
    assert_eq!(d.dimension, dim);
    assert_eq!(d.num_poses(), poses, "{path}");
    assert_eq!(d.num_landmarks(), landmarks, "{path}");
    for (kind, n) in kinds {
        assert_eq!(count(&d, kind), *n, "{path}: {kind}");
    }
    assert_eq!(count(&d, "Prior"), 1);
    assert_eq!(d.entries[0].line, 0);
    assert!(!d.reordered);
    assert!(d.vertices.is_empty());
    let steps = d.steps();
    assert_eq!(steps.len(), poses, "{path}: steps");
    assert_eq!(steps[0].start, 0);
    assert_eq!(steps.last().unwrap().end, d.entries.len());
    let values = d.initial_values().unwrap();
    assert_eq!(values.len(), poses + landmarks);
    for e in d.entries.iter().take(50) {
        let vars: Vec<&Variable> = e.keys().iter().map(|k| values.at(*k).unwrap()).collect();
        assert!(chi2(e.factor.as_ref(), &vars).unwrap().is_finite(), "line {}", e.line);
    }
    d
}

#[test]
fn manhattan_counts() {
    let d = check_bundled(dataset!("manhattanOlson3500.txt"), 3500, 0, &[("BetweenPose2", 5598)], 2);
    assert_eq!(d.name(), "manhattanOlson3500");
    assert_eq!(d.entries.len(), 5599);
}

#[test]
fn victoria_counts() {
    check_bundled(dataset!("victoriaPark.txt"), 6969, 151, &[("BetweenPose2", 6968), ("PosePoint2", 3640)], 2);
}

#[test]
fn city_trees_counts() {
    check_bundled(dataset!("cityTrees10000.txt"), 10000, 100, &[("BetweenPose2", 9999), ("PosePoint2", 4443)], 2);
}

#[test]
fn sphere_counts() {
    check_bundled(dataset!("sphere400.txt"), 400, 0, &[("BetweenPose3", 779)], 3);
    check_bundled(dataset!("sphere2500.txt"), 2500, 0, &[("BetweenPose3", 4949)], 3);
}

/// Dead reckoning gives zero odometry error, and the chi2 of every factor is finite.
#[test]
fn dead_reckoning_zero_odometry_error() {
    let d = io::read(Path::new(dataset!("sphere400.txt")), None).unwrap();
    let v = d.initial_values().unwrap();
    for e in &d.entries[..100] {
        let f = e.factor.clone();
        let vars: Vec<&Variable> = f.keys().iter().map(|k| v.get(*k).unwrap()).collect();
        let c = chi2(f.as_ref(), &vars).unwrap();
        let keys = f.keys();
        if keys.len() == 2 && keys[1].index() == keys[0].index() + 1 {
            assert!(c < 1e-18, "line {}: {c}", e.line);
        }
    }
}

#[test]
fn detection() {
    assert_eq!(io::detect_format("# c\n\nODOMETRY 0 1 1 0 0 1 0 0 1 0 1\n"), Some(Format::Isam));
    assert_eq!(io::detect_format("EDGE2 0 1 1 0 0 1 0 0 1 0 1\n"), Some(Format::Isam));
    assert_eq!(io::detect_format("EDGE3 0 1 1 0 0 0 0 0\n"), Some(Format::Isam));
    assert_eq!(io::detect_format("LANDMARK 0 1 1 0 1 0 1\n"), Some(Format::Isam));
    assert_eq!(io::detect_format("VERTEX_SE2 0 0 0 0\n"), Some(Format::G2o));
    assert_eq!(io::detect_format("EDGE_SE3:QUAT 0 1\n"), Some(Format::G2o));
    assert_eq!(io::detect_format("FIX 0\n"), Some(Format::G2o));
    assert_eq!(io::detect_format("VERTEX2 0 0 0 0\n"), Some(Format::Toro));
    assert_eq!(io::detect_format("EDGE2 0 1 1 0 0 1 0 1 1 0 0\nVERTEX2 0 0 0 0\n"), Some(Format::Toro));
    assert_eq!(io::detect_format("VERTEX3 0 0 0 0 0 0 0\n"), Some(Format::Toro));
    assert_eq!(io::detect_format("FOO 1 2\n"), None);
    assert_eq!(io::detect_format("\n# only a comment\n"), None);
}

fn err(text: &str) -> String {
    io::read_str(text, "", None).unwrap_err().to_string()
}

fn assert_has(message: &str, parts: &[&str]) {
    for p in parts {
        assert!(message.contains(p), "'{message}' should contain '{p}'");
    }
}

const ODO: &str = "ODOMETRY 0 1 1 0 0 10 0 0 10 0 10\n";

#[test]
fn malformed_inputs() {
    assert_has(&err(&format!("{ODO}EDGE2 1 2 1 0 0 1 0\n")), &["<input>: line 2:", "EDGE2 expects 11 numbers after the name, got 7"]);
    assert_has(&err(&format!("{ODO}EDGE2 1 2 1 zero 0 1 0 0 1 0 1\n")), &["line 2:", "field 4 'zero' is not a number"]);
    assert_has(&err(&format!("{ODO}{ODO}EDGE2 1 2 1 0 NaN 1 0 0 1 0 1\n")), &["line 3:", "field 5 is not finite"]);
    assert_has(&err(&format!("{ODO}EDGE2 1 2 1 0 inf 1 0 0 1 0 1\n")), &["line 2:", "not finite"]);
    assert_has(&err(&format!("{ODO}EDGE2 1 2 1 0 0 1 0 0 0 0 1\n")), &["line 2:", "diagonal", "positive"]);
    assert_has(&err(&format!("{ODO}EDGE2 1 2 1 0 0 -1 0 0 1 0 1\n")), &["line 2:", "diagonal"]);
    assert_has(&err(&format!("{ODO}FOO 1 2\n")), &["line 2:", "unknown record 'FOO'; expected one of", "ODOMETRY"]);
    assert_has(&err("FOO 1 2\n"), &["line 1:", "unknown record 'FOO'"]);
    assert_has(&err(""), &["no measurements in file"]);
    assert_has(&err("# nothing\n\n"), &["no measurements in file"]);
    assert_has(&err("VERTEX_SE2 0 0 0 0\n"), &["no measurements in file"]);
    assert_has(&err(&format!("{ODO}EDGE2 -1 2 1 0 0 1 0 0 1 0 1\n")), &["line 2:", "field 1 '-1' is not a valid id"]);
    assert_has(&err(&format!("{ODO}EDGE2 1 2.5 1 0 0 1 0 0 1 0 1\n")), &["line 2:", "field 2 '2.5' is not a valid id"]);
    assert_has(&err(&format!("{ODO}EDGE2 1 1 1 0 0 1 0 0 1 0 1\n")), &["line 2:", "to itself"]);
    assert_has(
        &err(&format!("{ODO}EDGE3 1 2 0 0 0 0 0 0\n")),
        &["line 2:", "EDGE3 is a 3D record", "cannot be mixed"],
    );
    // A line with a million numbers is rejected without storing them.
    let long = format!("{ODO}EDGE2 1 2{}\n", " 1".repeat(1_000_000));
    assert_has(&err(&long), &["line 2:", "EDGE2 expects 11 numbers after the name, got more than 11"]);
    // Replay failures.
    assert_has(
        &err(&format!("{ODO}EDGE2 5 6 1 0 0 1 0 0 1 0 1\n")),
        &["line 2:", "edge between two poses never seen before (5, 6)", "VERTEX lines"],
    );
    assert_has(&err(&format!("{ODO}LANDMARK 7 3 1 0 1 0 1\n")), &["line 2:", "landmark measurement from pose 7"]);
    // g2o: information not positive definite, zero quaternion, FIX of an unknown vertex.
    let g = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n";
    assert_has(&err(&format!("{g}EDGE_SE2 0 1 1 0 0 1 2 0 1 0 1\n")), &["line 3:", "not positive definite"]);
    assert_has(&err(&format!("{g}EDGE_SE2 0 1 1 0 0 0 0 0 0 0 0\n")), &["line 3:", "EDGE_SE2"]);
    assert_has(&err(&format!("{g}FIX 7\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n")), &["line 3:", "FIX", "vertex 7"]);
    let q = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 0\n";
    assert_has(&err(q), &["line 1:", "zero norm"]);
    assert_has(&err(&format!("{g}VERTEX_SE2 1 1 0 0\n")), &["line 3:", "vertex 1 is given twice"]);
    // Non-UTF-8 file.
    let dir = std::env::temp_dir().join(format!("isam_io_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.txt");
    let mut bytes = ODO.as_bytes().to_vec();
    bytes.extend_from_slice(b"EDGE2 1 2 \xff\xfe\n");
    std::fs::write(&bad, bytes).unwrap();
    let e = io::read(&bad, None).unwrap_err().to_string();
    assert_has(&e, &["bad.txt: line 2:", "UTF-8"]);
    let e = io::read(&dir.join("missing.txt"), None).unwrap_err();
    assert!(matches!(e, isam::Error::Io { .. }), "{e}");
}

/// The iSAM 2D noise conversion reproduces iSAM's chi2 exactly.
#[test]
fn isam_pose2_chi2_is_isams() {
    let d = io::read_str("EDGE2 0 1 1.0 0.5 2.0 3 0.5 0.2 4 0.7 9\n", "t", None).unwrap();
    let measured = downcast::<BetweenPose2>(d.entries[1].factor.as_ref()).unwrap().measured();
    let a = Pose2::new(0.3, -0.2, 0.4);
    let b = Pose2::new(1.1, 1.4, 2.9);
    let rel = a.between(&b);
    let e_isam = [rel.x() - measured.x(), rel.y() - measured.y(), isam::geometry::wrap_angle(rel.theta() - measured.theta())];
    let s = [[3.0, 0.5, 0.2], [0.0, 4.0, 0.7], [0.0, 0.0, 9.0]];
    let want: f64 = (0..3).map(|i| (0..3).map(|j| s[i][j] * e_isam[j]).sum::<f64>().powi(2)).sum();
    let f = d.entries[1].factor.clone();
    let got = chi2(f.as_ref(), &[&Variable::new(a), &Variable::new(b)]).unwrap();
    assert!((got - want).abs() < 1e-10 * want, "{got} vs {want}");
}

#[test]
fn isam_edge3_inverted_when_new_to_old() {
    let text = "EDGE3 1 0 1 2 3 0.1 0.2 0.3\nEDGE3 1 2 1 0 0 0 0 0\n";
    let d = io::read_str(text, "", None).unwrap();
    let measured = downcast::<BetweenPose3>(d.entries[1].factor.as_ref()).unwrap().measured();
    assert_eq!(d.entries[1].keys(), &[Key::pose(0), Key::pose(1)]);
    let z = Pose3::new(Rot3::from_ypr(0.3, 0.2, 0.1), nalgebra::Vector3::new(1.0, 2.0, 3.0));
    let back = measured.compose(&z);
    assert!(back.local(&Pose3::identity()).iter().all(|v| v.abs() < 1e-12));
}

fn rel_close(a: &[f64], b: &[f64], tol: f64) -> bool {
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol * scale)
}

/// The same kind and measurement (to rounding), compared through the saved form of the registry.
fn same_measurement(a: &dyn Factor, b: &dyn Factor) -> bool {
    let (sa, sb) = (isam::registry::save_factor(a).unwrap(), isam::registry::save_factor(b).unwrap());
    let coords = |f: &isam::registry::SavedFactor| f.value.as_ref().map(|v| v.coords.clone()).unwrap_or_default();
    sa.kind == sb.kind && rel_close(&sa.measurement, &sb.measurement, 1e-12) && rel_close(&coords(&sa), &coords(&sb), 1e-12)
}

fn round_trip(path: &str) {
    let d = io::read(Path::new(path), None).unwrap();
    let values = d.initial_values().unwrap();
    let mut buf = Vec::new();
    io::write_g2o_to(&mut buf, &d.factors(), &values).unwrap();
    let text = String::from_utf8(buf).unwrap();
    let back = io::read_str(&text, "back.g2o", None).unwrap();
    assert_eq!(back.format, Format::G2o);
    assert_eq!(back.entries.len(), d.entries.len());
    assert_eq!(back.num_poses(), d.num_poses());
    assert_eq!(back.num_landmarks(), d.num_landmarks());
    assert_eq!(back.vertices.len(), values.len());
    assert!(!back.reordered);
    for (a, b) in d.entries.iter().zip(&back.entries) {
        assert_eq!(a.factor.name(), b.factor.name());
        let sa = a.factor.noise().sqrt_information_row_major();
        let sb = b.factor.noise().sqrt_information_row_major();
        assert!(rel_close(sa, sb, 1e-12), "line {}: {sa:?} vs {sb:?}", a.line);
        assert!(same_measurement(a.factor.as_ref(), b.factor.as_ref()), "line {}", a.line);
    }
    // chi2 at the initial values agrees (keys of landmarks are offset in the g2o file).
    let back_values = back.initial_values().unwrap();
    let total = |ds: &Dataset, v: &Values| -> f64 {
        ds.entries
            .iter()
            .map(|e| {
                let f = e.factor.clone();
                let vars: Vec<&Variable> = f.keys().iter().map(|k| v.get(*k).unwrap()).collect();
                chi2(f.as_ref(), &vars).unwrap()
            })
            .sum()
    };
    let (c1, c2) = (total(&d, &values), total(&back, &back_values));
    assert!((c1 - c2).abs() <= 1e-9 * c1.max(1.0), "{c1} vs {c2}");
}

#[test]
fn g2o_round_trip_manhattan() {
    round_trip(dataset!("manhattanOlson3500.txt"));
}

#[test]
fn g2o_round_trip_victoria_and_sphere() {
    round_trip(dataset!("victoriaPark.txt"));
    round_trip(dataset!("sphere400.txt"));
}

#[test]
fn g2o_write_to_file_and_trajectories() {
    let d = io::read(Path::new(dataset!("sphere400.txt")), None).unwrap();
    let v = d.initial_values().unwrap();
    let dir = std::env::temp_dir().join(format!("isam_io_write_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let g = dir.join("sphere.g2o");
    io::write_g2o(&g, &d.factors(), &v).unwrap();
    let back = io::read(&g, None).unwrap();
    assert_eq!(back.entries.len(), d.entries.len());
    io::write_tum(&dir.join("t.tum"), &v).unwrap();
    io::write_kitti(&dir.join("t.kitti"), &v).unwrap();
    let tum = std::fs::read_to_string(dir.join("t.tum")).unwrap();
    let kitti = std::fs::read_to_string(dir.join("t.kitti")).unwrap();
    assert_eq!(tum.lines().count(), 400);
    assert_eq!(kitti.lines().count(), 400);
    assert!(tum.lines().all(|l| l.split_whitespace().count() == 8));
    assert!(kitti.lines().all(|l| l.split_whitespace().count() == 12));
    assert!(kitti.lines().next().unwrap().starts_with("1.0 0.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 0.0 1.0 0.0"));
    // 2D TUM: z = 0, quaternion about z.
    let mut v2 = Values::new();
    v2.insert(Key::pose(3), Pose2::new(1.0, 2.0, std::f64::consts::PI)).unwrap();
    v2.insert(Key::landmark(0), nalgebra::Vector2::new(1.0, 1.0)).unwrap();
    let mut out = Vec::new();
    io::write_tum_to(&mut out, &v2).unwrap();
    let line = String::from_utf8(out).unwrap();
    let f: Vec<f64> = line.split_whitespace().map(|t| t.parse().unwrap()).collect();
    assert_eq!(f.len(), 8);
    assert_eq!(&f[..4], &[3.0, 1.0, 2.0, 0.0]);
    assert!((f[6].abs() - 1.0).abs() < 1e-12 && f[7].abs() < 1e-12);
}

/// Edges new->old and all odometry first: replayed in sorted order.
#[test]
fn g2o_reorders_loop_closures() {
    let text = "\
VERTEX_SE2 0 0 0 0
VERTEX_SE2 1 1 0 0
VERTEX_SE2 2 2 0 0
VERTEX_SE2 3 3 0 0
EDGE_SE2 1 0 -1 0 0 1 0 0 1 0 1
EDGE_SE2 2 1 -1 0 0 1 0 0 1 0 1
EDGE_SE2 3 2 -1 0 0 1 0 0 1 0 1
EDGE_SE2 2 0 -2 0 0 1 0 0 1 0 1
EDGE_SE2 3 1 -2 0 0 1 0 0 1 0 1
";
    let d = io::read_str(text, "loops.g2o", None).unwrap();
    assert!(d.reordered);
    let lines: Vec<usize> = d.entries.iter().map(|e| e.line).collect();
    assert_eq!(lines, vec![0, 5, 6, 8, 7, 9]);
    assert!(downcast::<Prior>(d.entries[0].factor.as_ref()).is_some());
    assert_eq!(d.entries[0].keys(), &[Key::pose(1)]); // first pose mentioned in replay order
    assert_eq!(d.steps().len(), 4);
    let v = d.initial_values().unwrap();
    assert_eq!(v.len(), 4);
    assert_eq!(d.name(), "loops");
}

#[test]
fn g2o_fix_is_a_stiff_prior() {
    let text = "VERTEX_SE2 0 1 2 0.5\nVERTEX_SE2 1 1 0 0\nFIX 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n";
    let d = io::read_str(text, "", None).unwrap();
    assert_eq!(d.entries.len(), 2);
    let prior = downcast::<Prior>(d.entries[0].factor.as_ref()).unwrap();
    assert_eq!(d.entries[0].line, 3);
    assert_eq!(prior.keys(), &[Key::pose(0)]);
    assert_eq!(prior.value().coordinates(), vec![1.0, 2.0, 0.5]);
    assert_eq!(prior.noise().sqrt_information_row_major()[0], 1e6);
}

#[test]
fn g2o_landmarks_2d() {
    let text = "VERTEX_SE2 0 0 0 0\nVERTEX_XY 5 3 4\nEDGE_SE2_XY 0 5 3 4 2 0 2\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2_XY 1 6 1 1 2 0 2\n";
    let d = io::read_str(text, "", None).unwrap();
    assert_eq!(d.num_poses(), 2);
    assert_eq!(d.num_landmarks(), 2);
    let v = d.initial_values().unwrap();
    assert_eq!(v.get(Key::landmark(6)).unwrap().coordinates(), vec![2.0, 1.0]);
    assert_eq!(d.steps().len(), 2);
}

#[test]
fn toro_sample() {
    let text = "\
VERTEX2 0 0 0 0
VERTEX2 1 1 0 0.1
VERTEX2 2 2 0.1 0.2
EDGE2 0 1 1 0 0.1 100 1 200 300 2 3
EDGE2 1 2 1 0.1 0.1 100 0 100 1000 0 0
EDGE2 2 0 -2 -0.1 -0.2 10 0 10 10 0 0
";
    let d = io::read_str(text, "", None).unwrap();
    assert_eq!(d.format, Format::Toro);
    assert_eq!(d.vertices.len(), 3);
    assert_eq!(d.entries.len(), 4);
    let info = d.entries[1].factor.noise().information();
    let want = [[100.0, 1.0, 2.0], [1.0, 200.0, 3.0], [2.0, 3.0, 300.0]];
    for i in 0..3 {
        for j in 0..3 {
            assert!((info[(i, j)] - want[i][j]).abs() < 1e-9, "({i},{j}) {}", info[(i, j)]);
        }
    }
    let t3 = "VERTEX3 0 0 0 0 0 0 0\nEDGE3 0 1 1 0 0 0 0 0.5 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 4 0 0 4 0 4\n";
    let d = io::read_str(t3, "", Some(Format::Toro)).unwrap();
    assert_eq!(d.dimension, 3);
    assert_eq!(d.entries.len(), 2);
}

#[test]
fn g2o_3d_unnormalized_quaternion() {
    let s = 2.0f64; // quaternions scaled by 2: must be normalized on read
    let text = format!(
        "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 {s}\nVERTEX_SE3:QUAT 1 1 0 0 0 0 {} {}\nEDGE_SE3:QUAT 0 1 1 0 0 0 0 {} {} {}\n",
        s * 0.25f64.sin(),
        s * 0.25f64.cos(),
        s * 0.25f64.sin(),
        s * 0.25f64.cos(),
        "1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 4 0 0 4 0 4"
    );
    let d = io::read_str(&text, "", None).unwrap();
    assert_eq!(d.format, Format::G2o);
    assert_eq!(d.dimension, 3);
    let f = downcast::<BetweenPose3>(d.entries[1].factor.as_ref()).unwrap();
    let (measured, noise) = (f.measured(), f.noise());
    let (yaw, _, _) = measured.rotation.ypr();
    assert!((yaw - 0.5).abs() < 1e-12);
    // information 4 on q_xyz = 1 on the rotation vector (q ≈ ω/2)
    let info = noise.information();
    assert!((info[(3, 3)] - 1.0).abs() < 1e-12 && (info[(0, 0)] - 1.0).abs() < 1e-12);
    let v1 = d.vertices.get(Key::pose(1)).unwrap().as_pose3().unwrap();
    assert!((v1.rotation.matrix().determinant() - 1.0).abs() < 1e-12);
    // zero odometry error at the vertices
    let f = d.entries[1].factor.clone();
    let c = chi2(f.as_ref(), &[d.vertices.get(Key::pose(0)).unwrap(), d.vertices.get(Key::pose(1)).unwrap()]).unwrap();
    assert!(c < 1e-20);
}

#[test]
fn initialize_rules() {
    let z = Pose2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2);
    let entry = |f: Box<dyn Factor>| Entry { line: 1, factor: f };
    let m = entry(Box::new(BetweenPose2::new(Key::pose(0), Key::pose(1), z, isam::noise::Gaussian::unit(3)).unwrap()));
    let a = Pose2::new(1.0, 1.0, std::f64::consts::PI);
    let known_a = |k: Key| if k == Key::pose(0) { Some(Variable::new(a)) } else { None };
    let (k, v) = m.initialize(&known_a).unwrap();
    assert_eq!(k, Key::pose(1));
    let b = *v.as_pose2().unwrap();
    assert!(a.between(&b).local(&z).iter().all(|x| x.abs() < 1e-12));
    let known_b = |k: Key| if k == Key::pose(1) { Some(Variable::new(b)) } else { None };
    let (k, v) = m.initialize(&known_b).unwrap();
    assert_eq!(k, Key::pose(0));
    assert!(v.as_pose2().unwrap().local(&a).iter().all(|x| x.abs() < 1e-12));
    assert!(m.initialize(&|_| None).is_none());
    assert!(m.initialize(&|k| Some(Variable::new(Pose2::new(k.index() as f64, 0.0, 0.0)))).is_none());
    let l = entry(Box::new(
        PosePoint2::new(Key::pose(0), Key::landmark(0), nalgebra::Vector2::new(2.0, 0.0), isam::noise::Gaussian::unit(2)).unwrap(),
    ));
    let (_, p) = l.initialize(&known_a).unwrap();
    let p = p.as_point2().unwrap();
    assert!((p.x + 1.0).abs() < 1e-12 && (p.y - 1.0).abs() < 1e-12);
    assert_eq!(l.factor.name(), "PosePoint2");
    assert_eq!(l.keys(), &[Key::pose(0), Key::landmark(0)]);
}

/// iSAM EDGE3: our chi2 with the carried noise agrees with iSAM's (Euler-angle error, file
/// sqrt-information in iSAM's error order) to second order near the measurement.
#[test]
fn isam_edge3_chi2_matches_isam_near_measurement() {
    let s_upper: [f64; 21] = [
        10.0, 0.5, 0.2, 0.1, 0.3, 0.4, 9.0, 0.6, 0.2, 0.1, 0.3, 8.0, 0.4, 0.5, 0.6, 20.0, 1.0, 2.0, 15.0, 1.5, 25.0,
    ];
    let nums: Vec<String> = s_upper.iter().map(|v| v.to_string()).collect();
    let text = format!("EDGE3 0 1 0.8 -0.3 0.2 0.4 -0.6 0.9 {}\n", nums.join(" "));
    let d = io::read_str(&text, "", None).unwrap();
    let z = *downcast::<BetweenPose3>(d.entries[1].factor.as_ref()).unwrap().measured();
    let s = isam::noise::unpack_upper(6, &s_upper, false).unwrap();
    let mut m = s.clone();
    let rot = [[s[(5, 5)], s[(4, 5)], s[(3, 5)]], [0.0, s[(4, 4)], s[(3, 4)]], [0.0, 0.0, s[(3, 3)]]];
    for i in 0..3 {
        for j in 0..3 {
            m[(3 + i, 3 + j)] = rot[i][j];
        }
    }
    let f = d.entries[1].factor.clone();
    let a = Pose3::new(Rot3::from_ypr(0.2, 0.1, -0.3), nalgebra::Vector3::new(1.0, 2.0, 3.0));
    for (k, delta) in [[1e-3, -2e-3, 1e-3, 2e-3, -1e-3, 1.5e-3], [-2e-3, 1e-3, 0.0, -1e-3, 2e-3, 1e-3]].iter().enumerate() {
        let b = a.compose(&z).retract(delta);
        let rel = a.between(&b);
        let (y, p, r) = rel.rotation.ypr();
        let (yz, pz, rz) = z.rotation.ypr();
        let t = rel.translation - z.translation;
        let e = nalgebra::DVector::from_vec(vec![t.x, t.y, t.z, y - yz, p - pz, r - rz]);
        let want = (&m * e).norm_squared();
        let got = chi2(f.as_ref(), &[&Variable::new(a), &Variable::new(b)]).unwrap();
        assert!((got - want).abs() < 3e-3 * want, "case {k}: ours {got} vs iSAM {want}");
    }
}
