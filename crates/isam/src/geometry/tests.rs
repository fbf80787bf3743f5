//! Tests for the geometry module: group laws, chart round trips, exp/log, and every analytic
//! Jacobian checked against [`super::testing`] numerical Jacobians.

use super::testing::{
    assert_matrix_close, numerical_jacobian, numerical_jacobian_euclidean, numerical_jacobian_vec,
};
use super::*;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3, Vector6};
use std::f64::consts::PI;

const TOL: f64 = 1e-6;

/// Tiny deterministic LCG (no rand crate).
use crate::testing::Rng;

/// Uniform in [-a, a].
fn uni(rng: &mut Rng, a: f64) -> f64 {
    rng.uniform(-a, a)
}

fn v3(rng: &mut Rng, a: f64) -> Vector3<f64> {
    Vector3::new(uni(rng, a), uni(rng, a), uni(rng, a))
}

trait Random: LieGroup {
    fn random(rng: &mut Rng) -> Self;
}
impl Random for Rot2 {
    fn random(rng: &mut Rng) -> Self {
        Rot2::from_angle(uni(rng, 3.0))
    }
}
impl Random for Pose2 {
    fn random(rng: &mut Rng) -> Self {
        Pose2::new(uni(rng, 5.0), uni(rng, 5.0), uni(rng, 3.0))
    }
}
impl Random for Point2 {
    fn random(rng: &mut Rng) -> Self {
        Point2::new(uni(rng, 5.0), uni(rng, 5.0))
    }
}
impl Random for Rot3 {
    fn random(rng: &mut Rng) -> Self {
        Rot3::from_ypr(uni(rng, 3.0), uni(rng, 1.5), uni(rng, 3.0))
    }
}
impl Random for Pose3 {
    fn random(rng: &mut Rng) -> Self {
        Pose3::new(Rot3::random(rng), v3(rng, 5.0))
    }
}
impl Random for Point3 {
    fn random(rng: &mut Rng) -> Self {
        v3(rng, 5.0)
    }
}

fn close<G: LieGroup>(a: &G, b: &G, tol: f64) -> bool {
    a.local(b).iter().all(|x| x.abs() <= tol)
}

fn dm<R: nalgebra::Dim, C: nalgebra::Dim, S: nalgebra::RawStorage<f64, R, C>>(
    m: &nalgebra::Matrix<f64, R, C, S>,
) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |r, c| m[(r, c)])
}

macro_rules! group_tests {
    ($modname:ident, $t:ty, $seed:expr) => {
        mod $modname {
            #[allow(unused_imports)]
            use super::*;
            #[allow(unused_imports)]
            use crate::geometry::PointOps;

            fn samples() -> Vec<$t> {
                let mut rng = Rng::new($seed);
                (0..8).map(|_| <$t as Random>::random(&mut rng)).collect()
            }

            #[test]
            fn identity_laws() {
                let e = <$t as LieGroup>::identity();
                for a in samples() {
                    assert!(close(&LieGroup::compose(&a, &e), &a, 1e-12));
                    assert!(close(&LieGroup::compose(&e, &a), &a, 1e-12));
                    assert!(a.local(&a).iter().all(|x| x.abs() < 1e-12));
                }
            }

            #[test]
            fn inverse_compose_is_identity() {
                let e = <$t as LieGroup>::identity();
                for a in samples() {
                    let ai = LieGroup::inverse(&a);
                    assert!(close(&LieGroup::compose(&a, &ai), &e, 1e-12));
                    assert!(close(&LieGroup::compose(&ai, &a), &e, 1e-12));
                    assert!(close(&LieGroup::between(&a, &a), &e, 1e-12));
                }
            }

            #[test]
            fn associativity_and_between() {
                let s = samples();
                for w in s.windows(3) {
                    let (a, b, c) = (&w[0], &w[1], &w[2]);
                    let l = LieGroup::compose(&LieGroup::compose(a, b), c);
                    let r = LieGroup::compose(a, &LieGroup::compose(b, c));
                    assert!(close(&l, &r, 1e-10));
                    let d = LieGroup::between(a, b);
                    assert!(close(&LieGroup::compose(&LieGroup::inverse(a), b), &d, 1e-10));
                    assert!(close(&LieGroup::compose(a, &d), b, 1e-10));
                }
            }

            #[test]
            fn retract_local_round_trip() {
                let s = samples();
                for w in s.windows(2) {
                    let (a, b) = (&w[0], &w[1]);
                    let d = a.local(b);
                    assert_eq!(d.len(), <$t as LieGroup>::DIM);
                    assert!(close(&a.retract(&d), b, 1e-10), "{:?} vs {:?}", a.retract(&d), b);
                    let small: Vec<f64> = (0..d.len()).map(|i| 0.1 * (i as f64 + 1.0) - 0.2).collect();
                    let back = a.local(&a.retract(&small));
                    for (x, y) in small.iter().zip(back.iter()) {
                        assert!((x - y).abs() < 1e-12);
                    }
                }
            }

            #[test]
            fn compose_inverse_between_jacobians() {
                let s = samples();
                for w in s.windows(2) {
                    let (a, b) = (w[0], w[1]);
                    let (c, ja, jb) = a.compose_jacobians(&b);
                    assert!(close(&c, &LieGroup::compose(&a, &b), 1e-12));
                    let na = numerical_jacobian(|x: &$t| LieGroup::compose(x, &b), &a);
                    let nb = numerical_jacobian(|x: &$t| LieGroup::compose(&a, x), &b);
                    assert_matrix_close(&ja, &na, TOL, "compose J_a");
                    assert_matrix_close(&jb, &nb, TOL, "compose J_b");

                    let (ai, ji) = a.inverse_jacobian();
                    assert!(close(&ai, &LieGroup::inverse(&a), 1e-12));
                    let ni = numerical_jacobian(|x: &$t| LieGroup::inverse(x), &a);
                    assert_matrix_close(&ji, &ni, TOL, "inverse J");

                    let (d, ja, jb) = a.between_jacobians(&b);
                    assert!(close(&d, &LieGroup::between(&a, &b), 1e-12));
                    let na = numerical_jacobian(|x: &$t| LieGroup::between(x, &b), &a);
                    let nb = numerical_jacobian(|x: &$t| LieGroup::between(&a, x), &b);
                    assert_matrix_close(&ja, &na, TOL, "between J_a");
                    assert_matrix_close(&jb, &nb, TOL, "between J_b");
                }
            }
        }
    };
}

group_tests!(rot2_group, Rot2, 1);
group_tests!(pose2_group, Pose2, 2);
group_tests!(point2_group, Point2, 3);
group_tests!(rot3_group, Rot3, 4);
group_tests!(pose3_group, Pose3, 5);
group_tests!(point3_group, Point3, 6);

fn dv2(p: Point2) -> DVector<f64> {
    DVector::from_column_slice(p.as_slice())
}
fn dv3(p: Point3) -> DVector<f64> {
    DVector::from_column_slice(p.as_slice())
}

#[test]
fn wrap_angle_cases() {
    assert_eq!(wrap_angle(PI), PI);
    assert_eq!(wrap_angle(-PI), PI);
    assert_eq!(wrap_angle(0.0), 0.0);
    assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
    assert!((wrap_angle(-3.0 * PI) - PI).abs() < 1e-12);
    assert!(wrap_angle(2.0 * PI).abs() < 1e-12);
    assert!((wrap_angle(PI + 1e-3) - (-PI + 1e-3)).abs() < 1e-12);
    let mut rng = Rng::new(42);
    for _ in 0..1000 {
        let a = uni(&mut rng, 100.0);
        let w = wrap_angle(a);
        assert!(w > -PI && w <= PI);
        assert!(((a - w) / (2.0 * PI) - ((a - w) / (2.0 * PI)).round()).abs() < 1e-9);
    }
    assert!(wrap_angle(f64::NAN).is_nan());
}

#[test]
fn rot2_basics() {
    let r = Rot2::from_angle(0.3);
    assert!((r.angle() - 0.3).abs() < 1e-15);
    assert!((Rot2::from_angle(-PI).angle() - PI).abs() < 1e-15);
    assert!((Rot2::exp(0.7).log() - 0.7).abs() < 1e-15);
    let m = r.matrix();
    assert!((m.transpose() * m - nalgebra::Matrix2::identity()).norm() < 1e-15);
    let c = Rot2::from_cos_sin(3.0, 4.0);
    assert!((c.cos() - 0.6).abs() < 1e-15 && (c.sin() - 0.8).abs() < 1e-15);
    // drift control
    let mut acc = Rot2::IDENTITY;
    let step = Rot2::from_angle(0.1234);
    for _ in 0..100_000 {
        acc = acc.compose(&step);
    }
    assert!((acc.cos().hypot(acc.sin()) - 1.0).abs() < 1e-13);
}

#[test]
fn rot2_rotate_jacobians() {
    let mut rng = Rng::new(7);
    for _ in 0..5 {
        let r = Rot2::random(&mut rng);
        let p = Point2::random(&mut rng);
        let (q, jr, jp) = r.rotate_jacobians(&p);
        assert!((q - r.matrix() * p).norm() < 1e-14);
        assert_matrix_close(&jr, &numerical_jacobian_vec(|x: &Rot2| dv2(x.rotate(&p)), &r), TOL, "rotate J_R");
        assert_matrix_close(&jp, &numerical_jacobian_vec(|x: &Point2| dv2(r.rotate(x)), &p), TOL, "rotate J_p");
        let (q, jr, jp) = r.unrotate_jacobians(&p);
        assert!((q - r.matrix().transpose() * p).norm() < 1e-14);
        assert_matrix_close(&jr, &numerical_jacobian_vec(|x: &Rot2| dv2(x.unrotate(&p)), &r), TOL, "unrotate J_R");
        assert_matrix_close(&jp, &numerical_jacobian_vec(|x: &Point2| dv2(r.unrotate(x)), &p), TOL, "unrotate J_p");
    }
}

#[test]
fn pose2_theta_pi_and_wraparound() {
    let p = Pose2::new(1.0, 2.0, PI);
    assert_eq!(p.theta(), PI);
    assert_eq!(Pose2::new(1.0, 2.0, -PI).theta(), PI);
    assert!((Pose2::new(0.0, 0.0, 3.0 * PI).theta() - PI).abs() < 1e-12);
    let a = Pose2::new(0.5, -1.0, PI - 1e-3);
    let b = Pose2::new(0.0, 0.0, 2e-3);
    let c = a.compose(&b);
    assert!((c.theta() - (-PI + 1e-3)).abs() < 1e-12, "{}", c.theta());
    let r = a.retract_vec(&Vector3::new(0.0, 0.0, 2e-3));
    assert!((r.theta() - (-PI + 1e-3)).abs() < 1e-12);
    let d = a.local_vec(&r);
    assert!((d.z - 2e-3).abs() < 1e-12 && d.x.abs() < 1e-15 && d.y.abs() < 1e-15);
    // local across the cut is small, not ~2π
    let l = Pose2::new(0.0, 0.0, PI - 1e-3).local_vec(&Pose2::new(0.0, 0.0, -PI + 1e-3));
    assert!((l.z - 2e-3).abs() < 1e-12);
    // Jacobians at theta = pi
    let (_, ja, jb) = p.between_jacobians(&a);
    assert_matrix_close(&ja, &numerical_jacobian(|x: &Pose2| x.between(&a), &p), TOL, "between J_a @pi");
    assert_matrix_close(&jb, &numerical_jacobian(|x: &Pose2| p.between(x), &a), TOL, "between J_b @pi");
    let (_, ja, jb) = p.compose_jacobians(&a);
    assert_matrix_close(&ja, &numerical_jacobian(|x: &Pose2| x.compose(&a), &p), TOL, "compose J_a @pi");
    assert_matrix_close(&jb, &numerical_jacobian(|x: &Pose2| p.compose(x), &a), TOL, "compose J_b @pi");
    // exp/log at theta = pi
    let xi = p.log();
    assert!((xi.z - PI).abs() < 1e-15);
    assert!(close(&Pose2::exp(&xi), &p, 1e-12));
}

#[test]
fn pose2_point_jacobians() {
    let mut rng = Rng::new(11);
    for _ in 0..6 {
        let x = Pose2::random(&mut rng);
        let p = Point2::random(&mut rng);
        let (q, jt, jp) = x.transform_from_jacobians(&p);
        assert!((q - x.transform_from(&p)).norm() < 1e-14);
        assert!((x.transform_to(&q) - p).norm() < 1e-12);
        assert_matrix_close(&jt, &numerical_jacobian_vec(|y: &Pose2| dv2(y.transform_from(&p)), &x), TOL, "Pose2 transform_from J_T");
        assert_matrix_close(&jp, &numerical_jacobian_vec(|y: &Point2| dv2(x.transform_from(y)), &p), TOL, "Pose2 transform_from J_p");
        let (q, jt, jp) = x.transform_to_jacobians(&p);
        assert!((q - x.transform_to(&p)).norm() < 1e-14);
        assert_matrix_close(&jt, &numerical_jacobian_vec(|y: &Pose2| dv2(y.transform_to(&p)), &x), TOL, "Pose2 transform_to J_T");
        assert_matrix_close(&jp, &numerical_jacobian_vec(|y: &Point2| dv2(x.transform_to(y)), &p), TOL, "Pose2 transform_to J_p");

        let (b, r) = x.bearing_range_to(&p);
        let (b1, jbt, jbp) = x.bearing_to_jacobians(&p);
        let (r1, jrt, jrp) = x.range_to_jacobians(&p);
        let (b2, r2, jt, jp) = x.bearing_range_to_jacobians(&p);
        assert!(b == b1 && b == b2 && r == r1 && r == r2);
        let q = x.transform_to(&p);
        assert!((b - q.y.atan2(q.x)).abs() < 1e-15 && (r - q.norm()).abs() < 1e-15);
        // bearing is differentiated through its rotation (avoids the ±π cut)
        let nbt = numerical_jacobian(|y: &Pose2| Rot2::from_angle(y.bearing_range_to(&p).0), &x);
        let nbp = numerical_jacobian_vec(
            |y: &Point2| {
                let bb = x.bearing_range_to(y).0;
                DVector::from_element(1, wrap_angle(bb - b) + b)
            },
            &p,
        );
        assert_matrix_close(&jbt, &nbt, TOL, "bearing J_T");
        assert_matrix_close(&jbp, &nbp, TOL, "bearing J_p");
        let nrt = numerical_jacobian_vec(|y: &Pose2| DVector::from_element(1, y.bearing_range_to(&p).1), &x);
        let nrp = numerical_jacobian_vec(|y: &Point2| DVector::from_element(1, x.bearing_range_to(y).1), &p);
        assert_matrix_close(&jrt, &nrt, TOL, "range J_T");
        assert_matrix_close(&jrp, &nrp, TOL, "range J_p");
        assert_matrix_close(&jt.row(0), &jbt, 1e-15, "stacked bearing J_T");
        assert_matrix_close(&jt.row(1), &jrt, 1e-15, "stacked range J_T");
        assert_matrix_close(&jp.row(0), &jbp, 1e-15, "stacked bearing J_p");
        assert_matrix_close(&jp.row(1), &jrp, 1e-15, "stacked range J_p");
    }
}

#[test]
fn pose2_exp_log() {
    let mut rng = Rng::new(13);
    let mut xis: Vec<Vector3<f64>> = (0..6)
        .map(|_| Vector3::new(uni(&mut rng, 3.0), uni(&mut rng, 3.0), uni(&mut rng, 3.0)))
        .collect();
    xis.push(Vector3::new(1.0, -2.0, 0.0));
    xis.push(Vector3::new(1.0, -2.0, 1e-12));
    xis.push(Vector3::new(1.0, -2.0, 5e-3));
    xis.push(Vector3::new(0.3, 0.2, PI - 1e-6));
    for xi in xis {
        let t = Pose2::exp(&xi);
        assert!((t.log() - xi).norm() < 1e-12, "{:?} vs {:?}", t.log(), xi);
        // exp vs matrix exponential of the twist
        let mut h = Matrix3::zeros();
        h[(0, 1)] = -xi.z;
        h[(1, 0)] = xi.z;
        h[(0, 2)] = xi.x;
        h[(1, 2)] = xi.y;
        assert!((h.exp() - t.matrix()).norm() < 1e-10);
        let j = Pose2::exp_jacobian(&xi);
        let n = numerical_jacobian_euclidean(|v: &DVector<f64>| Pose2::exp(&Vector3::new(v[0], v[1], v[2])), &DVector::from_column_slice(xi.as_slice()));
        assert_matrix_close(&j, &n, TOL, "Pose2 exp_jacobian");
        let ji = Pose2::exp_jacobian_inverse(&xi);
        assert!((ji * j - Matrix3::identity()).norm() < 1e-10);
        let nl = numerical_jacobian_vec(|y: &Pose2| DVector::from_column_slice(y.log().as_slice()), &t);
        assert_matrix_close(&t.log_jacobian(), &nl, TOL, "Pose2 log_jacobian");
    }
}

#[test]
fn rot3_rotate_jacobians() {
    let mut rng = Rng::new(17);
    for _ in 0..6 {
        let r = Rot3::random(&mut rng);
        let p = v3(&mut rng, 4.0);
        let (q, jr, jp) = r.rotate_jacobians(&p);
        assert!((q - r.matrix() * p).norm() < 1e-14);
        assert_matrix_close(&jr, &numerical_jacobian_vec(|x: &Rot3| dv3(x.rotate(&p)), &r), TOL, "rotate J_R");
        assert_matrix_close(&jp, &numerical_jacobian_vec(|x: &Point3| dv3(r.rotate(x)), &p), TOL, "rotate J_p");
        let (q, jr, jp) = r.unrotate_jacobians(&p);
        assert!((r.rotate(&q) - p).norm() < 1e-13);
        assert_matrix_close(&jr, &numerical_jacobian_vec(|x: &Rot3| dv3(x.unrotate(&p)), &r), TOL, "unrotate J_R");
        assert_matrix_close(&jp, &numerical_jacobian_vec(|x: &Point3| dv3(r.unrotate(x)), &p), TOL, "unrotate J_p");
    }
}

fn rot3_test_vectors() -> Vec<Vector3<f64>> {
    let mut rng = Rng::new(19);
    let mut v: Vec<Vector3<f64>> = (0..6).map(|_| v3(&mut rng, 1.8)).collect();
    let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
    for s in [0.0, 1e-12, 1e-8, 1e-5, 1e-3, 0.1, 0.2499, 0.2501, 1.0, 3.0, PI - 1e-4, PI - 1e-7] {
        v.push(axis * s);
    }
    v
}

#[test]
fn rot3_exp_log_and_jacobians() {
    for w in rot3_test_vectors() {
        let r = Rot3::exp(&w);
        let m = r.matrix();
        assert!((m.transpose() * m - Matrix3::identity()).norm() < 1e-14);
        assert!((skew(&w).exp() - m).norm() < 1e-13);
        let l = r.log();
        assert!((l - w).norm() <= 1e-12 * w.norm().max(1.0), "log {:?} vs {:?}", l, w);
        if w.norm() < 1e-5 && w.norm() > 0.0 {
            assert!((l - w).norm() <= 1e-9 * w.norm());
        }
        let jr = Rot3::right_jacobian(&w);
        let n = numerical_jacobian_euclidean(|v: &DVector<f64>| Rot3::exp(&Vector3::new(v[0], v[1], v[2])), &DVector::from_column_slice(w.as_slice()));
        assert_matrix_close(&jr, &n, TOL, "Rot3 right_jacobian");
        assert!((Rot3::right_jacobian_inverse(&w) * jr - Matrix3::identity()).norm() < 1e-9);
        if w.norm() < 3.0 {
            let nl = numerical_jacobian_vec(|y: &Rot3| dv3(y.log()), &r);
            assert_matrix_close(&Rot3::right_jacobian_inverse(&w), &nl, 1e-5, "Rot3 log jacobian");
        }
        assert!((Rot3::left_jacobian(&w) - r.matrix() * jr).norm() < 1e-12);
    }
}

#[test]
fn rot3_log_near_pi() {
    let mut rng = Rng::new(23);
    for k in 0..20 {
        let axis = v3(&mut rng, 1.0).normalize();
        let ang = match k % 4 {
            0 => PI,
            1 => PI - 1e-9,
            2 => PI - 1e-6,
            _ => PI - 1e-3,
        };
        let r = Rot3::exp(&(axis * ang));
        let l = r.log();
        assert!((l.norm() - ang).abs() < 1e-9, "angle {} vs {}", l.norm(), ang);
        assert!(close(&Rot3::exp(&l), &r, 1e-12));
        assert!((Rot3::exp(&l).matrix() - r.matrix()).norm() < 1e-12);
    }
    for m in [
        Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0),
        Matrix3::new(-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0),
        Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0),
    ] {
        let r = Rot3::from_matrix(m);
        let l = r.log();
        assert!((l.norm() - PI).abs() < 1e-15);
        assert!((Rot3::exp(&l).matrix() - m).norm() < 1e-14);
    }
}

#[test]
fn rot3_near_identity() {
    assert_eq!(Rot3::IDENTITY.log(), Vector3::zeros());
    for s in [1e-15, 1e-10, 1e-7, 1e-4] {
        let w = Vector3::new(1.0, -2.0, 0.5) * s;
        let l = Rot3::exp(&w).log();
        assert!((l - w).norm() <= 1e-10 * w.norm(), "{s}: {:?} vs {:?}", l, w);
    }
}

#[test]
fn rot3_ypr_round_trip() {
    let mut rng = Rng::new(29);
    for _ in 0..50 {
        let (y, p, r) = (uni(&mut rng, 3.1), uni(&mut rng, 1.5), uni(&mut rng, 3.1));
        let rot = Rot3::from_ypr(y, p, r);
        let expect = Rot3::rz(y).matrix() * Rot3::ry(p).matrix() * Rot3::rx(r).matrix();
        assert!((rot.matrix() - expect).norm() < 1e-14);
        let (y2, p2, r2) = rot.ypr();
        assert!((y - y2).abs() < 1e-12 && (p - p2).abs() < 1e-12 && (r - r2).abs() < 1e-12);
    }
}

#[test]
fn rot3_quaternion_round_trip() {
    let mut rng = Rng::new(31);
    for _ in 0..50 {
        let q = [uni(&mut rng, 1.0), uni(&mut rng, 1.0), uni(&mut rng, 1.0), uni(&mut rng, 1.0)];
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        let s = if q[3] < 0.0 { -1.0 / n } else { 1.0 / n };
        let r = Rot3::from_quaternion(q[0], q[1], q[2], q[3]).expect("valid quaternion");
        let back = r.quaternion();
        for i in 0..4 {
            assert!((back[i] - q[i] * s).abs() < 1e-12);
        }
        assert!(back[3] >= 0.0);
        // agreement with nalgebra
        let uq = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
        assert!((uq.to_rotation_matrix().matrix() - r.matrix()).norm() < 1e-12);
        let r2 = Rot3::from_quaternion(back[0], back[1], back[2], back[3]).expect("valid");
        assert!((r2.matrix() - r.matrix()).norm() < 1e-14);
    }
    // rotations by ~π (qw ≈ 0)
    let r = Rot3::from_quaternion(0.0, 0.0, 1.0, 0.0).expect("valid");
    assert!((r.matrix() - Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0)).norm() < 1e-15);
    assert_eq!(r.quaternion(), [0.0, 0.0, 1.0, 0.0]);
    assert!(Rot3::from_quaternion(0.0, 0.0, 0.0, 0.0).is_none());
    assert!(Rot3::from_quaternion(f64::NAN, 0.0, 0.0, 1.0).is_none());
    assert!(Rot3::from_quaternion(f64::INFINITY, 0.0, 0.0, 1.0).is_none());
    assert!(Rot3::from_quaternion(1e-300, 0.0, 0.0, 1e-300).is_some());
}

#[test]
fn rot3_orthonormal_after_many_compositions() {
    let step = Rot3::from_ypr(0.1, -0.2, 0.3);
    let mut r = Rot3::IDENTITY;
    for _ in 0..100_000 {
        r = r.compose(&step);
    }
    let m = r.matrix();
    assert!((m.transpose() * m - Matrix3::identity()).norm() < 1e-12);
    assert!((m.determinant() - 1.0).abs() < 1e-12);
    let mut p = Pose3::IDENTITY;
    let ps = Pose3::new(step, Vector3::new(0.1, 0.0, 0.0));
    for _ in 0..100_000 {
        p = p.compose(&ps);
    }
    let m = p.rotation.matrix();
    assert!((m.transpose() * m - Matrix3::identity()).norm() < 1e-12);
}

#[test]
fn rot3_from_matrix_projects() {
    let r = Rot3::from_ypr(0.4, 0.3, -1.2);
    let mut m = r.matrix();
    m[(0, 1)] += 1e-4;
    m[(2, 2)] -= 2e-4;
    let p = Rot3::from_matrix(m);
    let pm = p.matrix();
    assert!((pm.transpose() * pm - Matrix3::identity()).norm() < 1e-14);
    assert!((pm - r.matrix()).norm() < 1e-3);
    assert!((Rot3::from_matrix(r.matrix()).matrix() - r.matrix()).norm() < 1e-14);
    // reflection / singular input still yields a proper rotation
    let s = Rot3::from_matrix(Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0)).matrix();
    assert!((s.determinant() - 1.0).abs() < 1e-14);
    let s = Rot3::from_matrix(Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)).matrix();
    assert!((s.determinant() - 1.0).abs() < 1e-14);
}

#[test]
fn pose3_point_jacobians() {
    let mut rng = Rng::new(37);
    for _ in 0..6 {
        let x = Pose3::random(&mut rng);
        let p = v3(&mut rng, 4.0);
        let (q, jt, jp) = x.transform_from_jacobians(&p);
        assert!((q - x.transform_from(&p)).norm() < 1e-14);
        assert!((x.transform_to(&q) - p).norm() < 1e-12);
        assert_matrix_close(&jt, &numerical_jacobian_vec(|y: &Pose3| dv3(y.transform_from(&p)), &x), TOL, "Pose3 transform_from J_T");
        assert_matrix_close(&jp, &numerical_jacobian_vec(|y: &Point3| dv3(x.transform_from(y)), &p), TOL, "Pose3 transform_from J_p");
        let (q, jt, jp) = x.transform_to_jacobians(&p);
        assert!((q - x.transform_to(&p)).norm() < 1e-14);
        assert_matrix_close(&jt, &numerical_jacobian_vec(|y: &Pose3| dv3(y.transform_to(&p)), &x), TOL, "Pose3 transform_to J_T");
        assert_matrix_close(&jp, &numerical_jacobian_vec(|y: &Point3| dv3(x.transform_to(y)), &p), TOL, "Pose3 transform_to J_p");
        // homogeneous matrix consistency
        let h = x.matrix() * nalgebra::Vector4::new(p.x, p.y, p.z, 1.0);
        assert!((h.xyz() - x.transform_from(&p)).norm() < 1e-13);
        // adjoint: T Exp(ξ) T⁻¹ = Exp(Ad ξ)
        let xi = Vector6::new(0.1, -0.2, 0.3, 0.05, 0.02, -0.04);
        let lhs = x.compose(&Pose3::exp(&xi)).compose(&x.inverse());
        let rhs = Pose3::exp(&(x.adjoint() * xi));
        assert!(close(&lhs, &rhs, 1e-12));
    }
}

#[test]
fn pose3_exp_log_and_jacobians() {
    let mut rng = Rng::new(41);
    let mut xis: Vec<Vector6<f64>> = Vec::new();
    for w in rot3_test_vectors() {
        let v = v3(&mut rng, 3.0);
        xis.push(Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z));
    }
    for xi in xis {
        let t = Pose3::exp(&xi);
        assert!((t.log() - xi).norm() < 1e-9 * xi.norm().max(1.0), "{:?} vs {:?}", t.log(), xi);
        // against the matrix exponential of the twist
        let mut h = nalgebra::Matrix4::zeros();
        h.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&Vector3::new(xi[3], xi[4], xi[5])));
        h[(0, 3)] = xi[0];
        h[(1, 3)] = xi[1];
        h[(2, 3)] = xi[2];
        assert!((h.exp() - t.matrix()).norm() < 1e-10);
        let j = Pose3::exp_jacobian(&xi);
        let n = numerical_jacobian_euclidean(
            |v: &DVector<f64>| Pose3::exp(&Vector6::from_column_slice(v.as_slice())),
            &DVector::from_column_slice(xi.as_slice()),
        );
        assert_matrix_close(&j, &n, TOL, "Pose3 exp_jacobian");
        let ji = Pose3::exp_jacobian_inverse(&xi);
        assert!((ji * j - nalgebra::Matrix6::identity()).norm() < 1e-9);
        let w = Vector3::new(xi[3], xi[4], xi[5]);
        if w.norm() < 3.0 {
            let nl = numerical_jacobian_vec(|y: &Pose3| DVector::from_column_slice(y.log().as_slice()), &t);
            assert_matrix_close(&t.log_jacobian(), &nl, 1e-5, "Pose3 log_jacobian");
        }
    }
}

#[test]
fn chart_agrees_with_exp_to_first_order() {
    let mut rng = Rng::new(43);
    let x = Pose3::random(&mut rng);
    let d = Vector6::new(1.0, -2.0, 0.5, 0.3, -0.1, 0.2) * 1e-5;
    let a = x.retract_vec(&d);
    let b = x.compose(&Pose3::exp(&d));
    assert!(a.local_vec(&b).norm() < 1e-9);
    let x2 = Pose2::random(&mut rng);
    let d2 = Vector3::new(1.0, -2.0, 0.5) * 1e-5;
    assert!(x2.retract_vec(&d2).local_vec(&x2.compose(&Pose2::exp(&d2))).norm() < 1e-9);
}

#[test]
fn typed_and_slice_apis_agree() {
    let mut rng = Rng::new(47);
    let a = Pose3::random(&mut rng);
    let b = Pose3::random(&mut rng);
    let d = a.local_vec(&b);
    assert_eq!(LieGroup::local(&a, &b), d.as_slice().to_vec());
    assert_eq!(LieGroup::retract(&a, d.as_slice()), a.retract_vec(&d));
    let p = Point2::new(1.0, 2.0);
    assert_eq!(<Point2 as LieGroup>::identity(), Point2::zeros());
    assert_eq!(p.retract_vec(&Point2::new(1.0, 1.0)), Point2::new(2.0, 3.0));
    assert_eq!(Point3::expmap(&Point3::new(1.0, 2.0, 3.0)).logmap(), Point3::new(1.0, 2.0, 3.0));
    let _ = dm(&nalgebra::Matrix2::<f64>::identity());
}
