//! Faulty records read leniently on request (issue 12, item 8): `io::BadRecords` error (the
//! default: refused with file and line), skip (dropped, counted) and repair (the nearest
//! positive-definite information matrix, counted); the repair checked against independent tests of
//! "positive definite" (Cholesky) and "nearest" (random feasible competitors, a closed form).

use isam::io::{self, Action, BadRecords, Fault};
use isam::noise::{nearest_positive_definite, REPAIR_EIGENVALUE_FLOOR};
use isam::testing::Rng;
use isam::Error;
use nalgebra::DMatrix;

const IDENTITY_INFO: &str = "100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400";
/// The public office dataset's fault: 10 on the diagonal and 84 022 beside it.
const NOT_PD_INFO: &str = "10 84022 0 0 0 0 10 0 0 0 0 100 0 0 0 400 0 0 400 0 400";

/// A 3D g2o file whose line 6 has a non-positive-definite EDGE_SE3:QUAT information matrix.
fn g2o_3d_not_pd() -> String {
    format!(
        "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n\
         VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\n\
         VERTEX_SE3:QUAT 2 2 0 0 0 0 0 1\n\
         EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 {IDENTITY_INFO}\n\
         EDGE_SE3:QUAT 1 2 1 0 0 0 0 0 1 {IDENTITY_INFO}\n\
         EDGE_SE3:QUAT 0 2 2 0 0 0 0 0 1 {NOT_PD_INFO}\n"
    )
}

fn frobenius(a: &DMatrix<f64>) -> f64 {
    a.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// Positive definite by an independent test: a plain Cholesky of `m` succeeds.
fn cholesky_ok(m: &DMatrix<f64>) -> bool {
    m.clone().cholesky().is_some()
}

fn random_symmetric(rng: &mut Rng, n: usize, scale: f64) -> DMatrix<f64> {
    let mut a = DMatrix::zeros(n, n);
    for i in 0..n {
        for j in i..n {
            let v = rng.uniform(-scale, scale);
            a[(i, j)] = v;
            a[(j, i)] = v;
        }
    }
    a
}

#[test]
fn the_office_matrix_is_repaired_to_the_closed_form() {
    // [[10, 84022], [84022, 10]]: eigenvectors (1, ±1)/√2, eigenvalues 84032 and -84012; the
    // nearest matrix with eigenvalues ≥ ε = 1e-6·84032 keeps the first and raises the second to ε.
    let a = DMatrix::from_row_slice(2, 2, &[10.0, 84022.0, 84022.0, 10.0]);
    let r = nearest_positive_definite(&a).unwrap();
    let eps = REPAIR_EIGENVALUE_FLOOR * 84032.0;
    let (d, o) = ((84032.0 + eps) / 2.0, (84032.0 - eps) / 2.0);
    for (got, want) in [(r[(0, 0)], d), (r[(1, 1)], d), (r[(0, 1)], o), (r[(1, 0)], o)] {
        assert!((got - want).abs() < 1e-9 * 84032.0, "{got} vs {want}");
    }
    assert!(cholesky_ok(&r));
}

#[test]
fn the_repair_is_positive_definite_and_nearest_against_random_competitors() {
    let mut rng = Rng::new(2026);
    let mut competitors = 0usize;
    for case in 0..40 {
        let n = 2 + case % 5;
        let a = random_symmetric(&mut rng, n, 10.0);
        let lambda_max = a.clone().symmetric_eigen().eigenvalues.max();
        if lambda_max <= 0.0 {
            assert!(nearest_positive_definite(&a).is_err());
            continue;
        }
        let r = nearest_positive_definite(&a).unwrap();
        let eps = REPAIR_EIGENVALUE_FLOOR * lambda_max;
        assert_eq!(r, r.transpose(), "not symmetric");
        // eigenvalues ≥ ε (up to rounding), tested by Cholesky of r - 0.999ε I
        assert!(cholesky_ok(&(&r - DMatrix::identity(n, n) * (0.999 * eps))), "case {case}: not above the floor");
        let best = frobenius(&(&a - &r));
        // competitors: feasible matrices (B - εI positive definite by Cholesky), near r and far from
        // it; none is nearer to a
        for k in 0..300 {
            let t = if k % 2 == 0 { 1e-3 } else { 1.0 };
            let b = &r + random_symmetric(&mut rng, n, t);
            if !cholesky_ok(&(&b - DMatrix::identity(n, n) * eps)) {
                continue;
            }
            competitors += 1;
            let d = frobenius(&(&a - &b));
            assert!(d >= best - 1e-9 * (1.0 + best), "case {case}: a feasible matrix at {d} beats the repair at {best}");
        }
        // a positive-definite matrix above the floor is its own repair
        let pd = &a * a.transpose() + DMatrix::identity(n, n);
        let same = nearest_positive_definite(&pd).unwrap();
        assert!(frobenius(&(&same - &pd)) < 1e-10 * frobenius(&pd), "case {case}: a PD matrix was changed");
    }
    assert!(competitors > 2000, "only {competitors} feasible competitors");
    // nothing to keep: no positive eigenvalue
    let e = nearest_positive_definite(&DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, 0.0])).unwrap_err();
    assert!(e.to_string().contains("no positive eigenvalue"), "{e}");
}

#[test]
fn a_non_positive_definite_edge_is_refused_skipped_or_repaired() {
    let text = g2o_3d_not_pd();
    // default: refused with the file and the line
    let e = io::read_str(&text, "office.g2o", None).unwrap_err();
    match &e {
        Error::Parse { file, line, message } => {
            assert_eq!((file.to_str(), *line), (Some("office.g2o"), 6), "{e}");
            assert!(message.contains("not positive definite"), "{e}");
        }
        other => panic!("{other}"),
    }
    let strict = io::read_str(&text.replace(NOT_PD_INFO, IDENTITY_INFO), "office.g2o", None).unwrap();
    // skip: one record fewer, counted
    let skipped = io::read_str_with(&text, "office.g2o", None, BadRecords::Skip).unwrap();
    assert_eq!(skipped.entries.len(), strict.entries.len() - 1);
    assert_eq!((skipped.bad_records.skipped(), skipped.bad_records.repaired()), (1, 0));
    let g = skipped.bad_records.groups();
    assert_eq!(g.len(), 1);
    assert_eq!((g[0].fault, g[0].action, g[0].count, g[0].first_lines.clone()), (Fault::NotPositiveDefinite, Action::Skipped, 1, vec![6]));
    // repair: the record kept with the nearest positive-definite information (g2o's order; our
    // noise holds D Ω D with D = diag(I, ½I))
    let repaired = io::read_str_with(&text, "office.g2o", None, BadRecords::Repair).unwrap();
    assert_eq!(repaired.entries.len(), strict.entries.len());
    assert_eq!((repaired.bad_records.skipped(), repaired.bad_records.repaired()), (0, 1));
    assert_eq!(repaired.bad_records.records[0].line, 6);
    let entry = repaired.entries.iter().find(|e| e.line == 6).unwrap();
    let ours = entry.factor.noise().information();
    let d = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 1.0, 1.0, 2.0, 2.0, 2.0]));
    let file_order = &d * ours * &d;
    let upper: Vec<f64> = NOT_PD_INFO.split(' ').map(|t| t.parse().unwrap()).collect();
    let omega = isam::noise::unpack_upper(6, &upper, true).unwrap();
    let want = nearest_positive_definite(&omega).unwrap();
    assert!(frobenius(&(&file_order - &want)) < 1e-9 * frobenius(&want), "{file_order} vs {want}");
    assert!(cholesky_ok(&file_order));
    // and both lenient datasets solve
    for d in [&skipped, &repaired] {
        isam::runner::run_incremental(d, &isam::IsamParams::default(), |_, _| {}).unwrap();
    }
}

#[test]
fn duplicate_vertices_and_self_edges_are_refused_or_skipped_in_every_format() {
    let cases: &[(&str, &str, usize, Fault)] = &[
        (
            "g2o duplicate vertex",
            "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_SE2 1 5 5 5\nEDGE_SE2 0 1 1 0 0 100 0 0 100 0 400\n",
            3,
            Fault::DuplicateVertex,
        ),
        (
            "g2o self edge",
            "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 100 0 0 100 0 400\nEDGE_SE2 1 1 0 0 0 100 0 0 100 0 400\n",
            4,
            Fault::SelfEdge,
        ),
        (
            "TORO duplicate vertex",
            "VERTEX2 0 0 0 0\nVERTEX2 0 3 3 3\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 100 0 100 400 0 0\n",
            2,
            Fault::DuplicateVertex,
        ),
        ("TORO self edge", "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 0 1 0 0 100 0 100 400 0 0\nEDGE2 0 1 1 0 0 100 0 100 400 0 0\n", 3, Fault::SelfEdge),
        ("iSAM self edge", "ODOMETRY 0 1 1 0 0 10 0 0 10 0 20\nEDGE2 1 1 0 0 0 10 0 0 10 0 20\nODOMETRY 1 2 1 0 0 10 0 0 10 0 20\n", 2, Fault::SelfEdge),
        (
            "iSAM non-positive square-root diagonal",
            "ODOMETRY 0 1 1 0 0 10 0 0 10 0 20\nEDGE2 0 1 1 0 0 0 0 0 10 0 20\nODOMETRY 1 2 1 0 0 10 0 0 10 0 20\n",
            2,
            Fault::NotPositiveDefinite,
        ),
        (
            "g2o non-finite information",
            "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 100 0 0 100 0 400\nEDGE_SE2 0 1 1 0 0 nan 0 0 100 0 400\n",
            4,
            Fault::NonFiniteInformation,
        ),
    ];
    for &(what, text, line, fault) in cases {
        let e = io::read_str(text, "f.txt", None).unwrap_err();
        assert!(matches!(e, Error::Parse { line: l, .. } if l == line), "{what}: {e}");
        for policy in [BadRecords::Skip, BadRecords::Repair] {
            let d = io::read_str_with(text, "f.txt", None, policy).unwrap_or_else(|e| panic!("{what} {policy}: {e}"));
            let repaired = policy == BadRecords::Repair && fault == Fault::NotPositiveDefinite;
            let g = d.bad_records.groups();
            let action = if repaired { Action::Repaired } else { Action::Skipped };
            assert_eq!(g.len(), 1, "{what} {policy}");
            assert_eq!((g[0].fault, g[0].action, g[0].count, g[0].first_lines.clone()), (fault, action, 1, vec![line]), "{what} {policy}");
            assert!(!d.entries.iter().any(|e| e.line == line) || repaired, "{what} {policy}: the record was kept");
            isam::runner::run_incremental(&d, &isam::IsamParams::default(), |_, _| {}).unwrap_or_else(|e| panic!("{what} {policy}: {e}"));
        }
    }
    // the first value of a duplicate vertex is kept
    let d = io::read_str_with(cases[0].1, "f.g2o", None, BadRecords::Skip).unwrap();
    assert_eq!(d.vertices.get(isam::Key::pose(1)).unwrap().coordinates(), vec![1.0, 0.0, 0.0]);
    // a negative square-root diagonal is only a sign: the repair keeps Ω = SᵀS
    let text = "ODOMETRY 0 1 1 0 0 -10 1 0 10 0 20\nODOMETRY 1 2 1 0 0 10 0 0 10 0 20\n";
    let d = io::read_str_with(text, "f.txt", None, BadRecords::Repair).unwrap();
    assert_eq!(d.bad_records.repaired(), 1);
    // (θ_z = 0, so the noise is S itself up to the sign: its trace is ||S||²_F)
    let noise = d.entries.iter().find(|e| e.line == 1).unwrap().factor.noise().information();
    let trace = noise.trace();
    assert!((trace - (100.0 + 1.0 + 100.0 + 400.0)).abs() < 1e-9 * trace, "trace {trace}");
    // many faults of one kind: one group, its count and first lines
    let mut many = String::from("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 100 0 0 100 0 400\n");
    for _ in 0..8 {
        many.push_str("EDGE_SE2 1 1 0 0 0 100 0 0 100 0 400\n");
    }
    let d = io::read_str_with(&many, "f.g2o", None, BadRecords::Skip).unwrap();
    let g = d.bad_records.groups();
    assert_eq!((g.len(), g[0].count, g[0].first_lines.clone()), (1, 8, vec![4, 5, 6, 7, 8]));
    assert_eq!("repair".parse::<BadRecords>().unwrap(), BadRecords::Repair);
    assert!("lenient".parse::<BadRecords>().is_err());
}
