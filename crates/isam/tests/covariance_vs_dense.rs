//! Marginal covariances (paper V-B to V-D) against dense oracles.
//!
//! Every queried block — the marginal of each variable, joint marginals of random sets with all
//! cross blocks, arbitrary entries, the last pose's block column (eqs. 14-17), the bottom-up sweep
//! of all marginals and the full-inversion baselines — must equal, to 1e-9 relative, both the dense
//! inverse of RᵀR and the dense inverse of AᵀA built independently from the factors
//! (`isam::factors::linearize` at `linearization_point()`, placed by the ordering). Random 2D / 3D
//! graphs with landmarks and loop closures are driven through `Isam` with frequent reorderings, and
//! a prefix of the bundled Manhattan dataset through `isam::runner::run_incremental`.
//! Conservative estimates (eq. 18) must equal the exact marginal at a landmark's first observation
//! and bound it from above (Σ̃ − Σ PSD) afterwards. A perturbed R must be caught.

mod support;

use isam::covariance::{self, conservative_landmark_covariance, CovarianceSelection, Covariances};
use isam::factors::{Bearing2, BetweenPose2, BetweenPose3, Factor, PosePoint2, PosePoint3, Prior, RangeBearing2};
use isam::geometry::{Point2, Point3, Pose2, Pose3, Rot3};
use isam::noise::Gaussian;
use isam::sparse::SqrtInformation;
use isam::{Isam, IsamParams, Key, Variable};
use nalgebra::DMatrix;
use support::*;

/// A simulated landmark measurement, before it becomes a factor.
#[derive(Clone, Debug)]
enum Measurement {
    PosePoint2(Point2),
    PosePoint3(Point3),
    RangeBearing2 { bearing: f64, range: f64 },
}

const TOL: f64 = 1e-9;

/// Dense references of Σ in position order.
struct Reference {
    /// (RᵀR)⁻¹.
    from_r: DMatrix<f64>,
    /// (AᵀA)⁻¹ with A linearized independently from the factors.
    from_a: DMatrix<f64>,
}

fn reference(isam: &Isam) -> Reference {
    let rd = isam.sqrt_information().to_dense();
    let from_r = dense_covariance(&(rd.transpose() * &rd)).expect("RᵀR is positive definite");
    let ne = independent_normal_equations(isam);
    let from_a = dense_covariance(&ne.ata).expect("AᵀA is positive definite");
    Reference { from_r, from_a }
}

fn range_of(r: &SqrtInformation, isam: &Isam, key: Key) -> (usize, usize) {
    let p = isam.ordering().position[isam.graph().index_of(key).unwrap()];
    (r.scalar_offset(p), r.block_dim(p))
}

fn max_abs(m: &DMatrix<f64>) -> f64 {
    m.iter().fold(0.0f64, |a, v| a.max(v.abs()))
}

/// Compare the block Σ_{a,b} against both references; the scale of a cross block is
/// sqrt(|Σ_aa| |Σ_bb|) (its Cauchy-Schwarz bound).
fn check_block(isam: &Isam, refs: &Reference, a: Key, b: Key, got: &DMatrix<f64>, what: &str) -> Result<(), String> {
    let r = isam.sqrt_information();
    let (oa, da) = range_of(r, isam, a);
    let (ob, db) = range_of(r, isam, b);
    if got.nrows() != da || got.ncols() != db {
        return Err(format!("{what} ({a},{b}): shape {}x{}, expected {da}x{db}", got.nrows(), got.ncols()));
    }
    for (name, s) in [("(RᵀR)⁻¹", &refs.from_r), ("(AᵀA)⁻¹", &refs.from_a)] {
        let want = s.view((oa, ob), (da, db)).into_owned();
        let scale = (max_abs(&s.view((oa, oa), (da, da)).into_owned()) * max_abs(&s.view((ob, ob), (db, db)).into_owned())).sqrt();
        let err = max_abs(&(got - &want));
        if !(err <= TOL * scale) {
            return Err(format!("{what} ({a},{b}) vs {name}: max error {err:e} > {TOL:e} x scale {scale:e}\ngot {got}\nwant {want}"));
        }
    }
    Ok(())
}

/// All checks of the covariance queries on the solver's current R.
fn check_covariances(isam: &Isam, cov_r: &SqrtInformation, rng: &mut Rng) -> Result<usize, String> {
    let refs = reference(isam);
    let graph = isam.graph();
    let keys: Vec<Key> = (0..cov_r.len()).map(|v| graph.key(v)).collect();
    let mut cov = Covariances::new(cov_r, isam.ordering(), graph.keys()).map_err(|e| e.to_string())?;
    let mut checked = 0usize;
    // Marginals of each variable, in a random order (the cache is shared between queries).
    let mut order = keys.clone();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i + 1));
    }
    for &k in &order {
        let m = cov.marginal(k).map_err(|e| e.to_string())?;
        check_block(isam, &refs, k, k, &m, "marginal")?;
        checked += 1;
    }
    // Joint marginals of random sets, cross blocks included, in the given key order.
    for _ in 0..4 {
        let size = 2 + rng.below(5.min(keys.len()));
        let mut set: Vec<Key> = Vec::new();
        while set.len() < size.min(keys.len()) {
            let k = keys[rng.below(keys.len())];
            if !set.contains(&k) {
                set.push(k);
            }
        }
        let recursive = cov.joint_marginal_recursive(&set).map_err(|e| e.to_string())?;
        let by_columns = cov.joint_marginal_by_columns(&set).map_err(|e| e.to_string())?;
        let mut off = vec![0usize];
        for &k in &set {
            off.push(off.last().unwrap() + graph.kind(graph.index_of(k).unwrap()).dim());
        }
        for (j, what) in [(recursive, "joint marginal (recursion)"), (by_columns, "joint marginal (columns)")] {
            for (x, &a) in set.iter().enumerate() {
                for (y, &b) in set.iter().enumerate() {
                    let blk = j.view((off[x], off[y]), (off[x + 1] - off[x], off[y + 1] - off[y])).into_owned();
                    check_block(isam, &refs, a, b, &blk, what)?;
                    checked += 1;
                }
            }
        }
    }
    // Arbitrary entries.
    let pairs: Vec<(Key, Key)> = (0..8).map(|_| (keys[rng.below(keys.len())], keys[rng.below(keys.len())])).collect();
    let blocks = cov.entries(&pairs).map_err(|e| e.to_string())?;
    for (&(a, b), blk) in pairs.iter().zip(&blocks) {
        check_block(isam, &refs, a, b, blk, "entry")?;
        checked += 1;
    }
    // The last pose's block column (eqs. 14-17), and columns of random variables.
    if let Some(last) = isam.last_pose_key() {
        let mut cols = vec![last];
        cols.push(keys[rng.below(keys.len())]);
        for c in cols {
            let column = cov.block_column(c).map_err(|e| e.to_string())?;
            for &j in &keys {
                let blk = cov.column_block(&column, j).map_err(|e| e.to_string())?;
                check_block(isam, &refs, j, c, &blk, "block column")?;
                checked += 1;
            }
        }
        // The same column restricted to random targets' ancestors (what association solves):
        // exact on the targets, against the dense reference.
        let pos = |k: Key| isam.ordering().position[graph.index_of(k).unwrap()];
        let targets: Vec<Key> = (0..1 + rng.below(3)).map(|_| keys[rng.below(keys.len())]).collect();
        let target_positions: Vec<usize> = targets.iter().map(|&k| pos(k)).collect();
        let restricted = covariance::RestrictedColumn::solve(cov_r, pos(last), &target_positions);
        if restricted.rows_solved() > cov_r.len() {
            return Err("restricted column: more rows than R".into());
        }
        for &j in targets.iter().chain([&last]) {
            let blk = restricted.block(cov_r, pos(j)).ok_or("restricted column: a target was not solved")?;
            check_block(isam, &refs, j, last, &blk, "restricted block column")?;
            checked += 1;
        }
        // Joint marginal of the last pose with every landmark, after priming with its column.
        let column = cov.block_column(last).map_err(|e| e.to_string())?;
        let mut fresh = Covariances::new(cov_r, isam.ordering(), graph.keys()).map_err(|e| e.to_string())?;
        fresh.insert_column(&column);
        let mut set = vec![last];
        set.extend(keys.iter().copied().filter(|k| k.is_landmark()));
        let j = fresh.joint_marginal_recursive(&set).map_err(|e| e.to_string())?;
        let auto = cov.joint_marginal(&set).map_err(|e| e.to_string())?;
        if max_abs(&(&auto - &j)) > TOL * max_abs(&j) {
            return Err("joint marginal: recursion and block columns disagree".into());
        }
        let mut off = vec![0usize];
        for &k in &set {
            off.push(off.last().unwrap() + graph.kind(graph.index_of(k).unwrap()).dim());
        }
        for (x, &a) in set.iter().enumerate() {
            for (y, &b) in set.iter().enumerate() {
                let blk = j.view((off[x], off[y]), (off[x + 1] - off[x], off[y + 1] - off[y])).into_owned();
                check_block(isam, &refs, a, b, &blk, "joint with landmarks (primed)")?;
                checked += 1;
            }
        }
    }
    // One bottom-up sweep over all rows, and the full-inversion baselines.
    let mut sweep = Covariances::new(cov_r, isam.ordering(), graph.keys()).map_err(|e| e.to_string())?;
    let all = sweep.all_marginals();
    let full = covariance::full_inversion_marginals(cov_r);
    let dense = covariance::dense_covariance(cov_r).map_err(|e| e.to_string())?;
    for p in 0..cov_r.len() {
        let k = sweep.key_at(p);
        check_block(isam, &refs, k, k, &all[p], "all_marginals sweep")?;
        check_block(isam, &refs, k, k, &full[p], "full inversion")?;
        let o = cov_r.scalar_offset(p);
        let d = cov_r.block_dim(p);
        check_block(isam, &refs, k, k, &dense.view((o, o), (d, d)).into_owned(), "dense baseline")?;
        checked += 3;
    }
    Ok(checked)
}

fn drive_random(seed: u64, three_d: bool, poses: usize, reorder_every: usize) {
    let opts = GenOptions { poses, three_d, loop_probability: 0.3, ..GenOptions::default() };
    let problem = random_problem(seed, &opts);
    let mut isam = Isam::new(IsamParams { solve_every: 1, reorder_every, final_batch: true, keep_last_poses: 1, ..IsamParams::default() }).unwrap();
    let mut rng = Rng::new(seed ^ 0xC0FFEE);
    let mut batches = 0;
    for (i, step) in problem.steps.iter().enumerate() {
        let stats = feed(&mut isam, step).unwrap();
        batches += stats.batch as usize;
        if let Err(e) = check_covariances(&isam, isam.sqrt_information(), &mut rng) {
            panic!("seed {seed} (3d {three_d}) step {i} (batch {}): {e}", stats.batch);
        }
    }
    isam.finish().unwrap();
    check_covariances(&isam, isam.sqrt_information(), &mut rng).unwrap_or_else(|e| panic!("seed {seed} after finish: {e}"));
    if reorder_every > 0 && problem.steps.len() > reorder_every {
        assert!(batches > 0, "no reordering happened");
    }
}

#[test]
fn random_2d_graphs_match_dense_inverse() {
    for seed in 0..10u64 {
        drive_random(seed, false, 12 + (seed as usize * 7) % 25, 3);
    }
    drive_random(99, false, 30, 0); // Givens updates only: fill-in from loop closures
}

#[test]
fn random_3d_graphs_match_dense_inverse() {
    for seed in 0..6u64 {
        drive_random(100 + seed, true, 8 + (seed as usize * 5) % 14, 3);
    }
    drive_random(199, true, 15, 0);
}

#[test]
fn a_perturbed_r_is_caught() {
    let problem = random_problem(5, &GenOptions { poses: 15, ..GenOptions::default() });
    let mut isam = Isam::new(IsamParams { solve_every: 1, reorder_every: 3, final_batch: true, keep_last_poses: 1, ..IsamParams::default() }).unwrap();
    for step in &problem.steps {
        feed(&mut isam, step).unwrap();
    }
    let mut rng = Rng::new(1);
    assert!(check_covariances(&isam, isam.sqrt_information(), &mut rng).is_ok());
    // Perturb one off-diagonal entry of R (relative 1e-6) and one diagonal entry separately.
    let r = isam.sqrt_information();
    let dims: Vec<usize> = (0..r.len()).map(|p| r.block_dim(p)).collect();
    // the first off-diagonal block: row k, positions k and right
    let block = r.blocks().find(|b| b.col_position() != b.row_position()).unwrap();
    let (k, right) = (block.row_position(), block.col_position());
    // its first entry in the first scalar row of block row k, then the row's first diagonal entry
    for col in [r.scalar_offset(right), r.scalar_offset(k)] {
        let mut dense = r.to_dense();
        let v = &mut dense[(r.scalar_offset(k), col)];
        *v += 1e-6 * v.abs().max(1.0);
        let perturbed = SqrtInformation::from_dense(&dense, &r.rhs_dense(), &dims).unwrap();
        let res = check_covariances(&isam, &perturbed, &mut rng);
        assert!(res.is_err(), "a perturbed R (column {col} of row {k}) went unnoticed");
    }
}

/// A truncated copy of the Manhattan dataset (poses < `poses`), written to a temporary file.
fn manhattan_prefix(poses: usize) -> isam::io::Dataset {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../datasets/manhattanOlson3500.txt");
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() > 2 {
            let (a, b) = (f[1].parse::<usize>().unwrap_or(usize::MAX), f[2].parse::<usize>().unwrap_or(usize::MAX));
            if a < poses && b < poses {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    let dir = std::env::temp_dir().join(format!("isam_cov_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join(format!("manhattan{poses}.txt"));
    std::fs::write(&file, out).unwrap();
    isam::io::read(&file, None).unwrap()
}

#[test]
fn manhattan_prefix_matches_dense_inverse() {
    let dataset = manhattan_prefix(300);
    for params in [
        IsamParams { reorder_every: 3, final_batch: false, ..IsamParams::default() },
        IsamParams { reorder_every: 100, final_batch: false, ..IsamParams::default() },
        IsamParams::default(),
    ] {
        let run = isam::runner::run_incremental(&dataset, &params, |_, _| {}).unwrap();
        assert_eq!(run.solver.graph().num_variables(), 300);
        let mut rng = Rng::new(3);
        let n = check_covariances(&run.solver, run.solver.sqrt_information(), &mut rng)
            .unwrap_or_else(|e| panic!("manhattan prefix, reorder_every {}: {e}", params.reorder_every));
        assert!(n > 900);
        // The last pose is last in the ordering after a batch step: eq. 17 applies directly.
        if params.final_batch {
            let (key, col) = isam::covariance::Covariances::last_pose_column(&run.solver).unwrap();
            assert_eq!(key, Key::pose(299));
            assert_eq!(col.position(), run.solver.sqrt_information().len() - 1);
        }
    }
}

#[test]
fn write_covariances_format() {
    let dataset = manhattan_prefix(40);
    let run = isam::runner::run_incremental(&dataset, &IsamParams::default(), |_, _| {}).unwrap();
    let isam = &run.solver;
    let dir = std::env::temp_dir().join(format!("isam_cov_out_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let all = dir.join("all.txt");
    covariance::write_covariances(&all, isam, CovarianceSelection::All).unwrap();
    let text = std::fs::read_to_string(&all).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 40);
    for (v, line) in lines.iter().enumerate() {
        let f: Vec<f64> = line.split(' ').map(|x| x.parse().unwrap()).collect();
        assert_eq!(f.len(), 10);
        assert_eq!(f[0] as usize, v);
        let m = isam::covariance::Covariances::of(isam).and_then(|mut c| c.marginal(Key::pose(v as u64))).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                assert_eq!(f[1 + 3 * i + j], m[(i, j)], "x{v} ({i},{j})");
            }
        }
    }
    let last = dir.join("last.txt");
    covariance::write_covariances(&last, isam, CovarianceSelection::Last).unwrap();
    let text = std::fs::read_to_string(&last).unwrap();
    assert_eq!(text.lines().count(), 1);
    assert!(text.starts_with("39 "));
    let none = dir.join("none.txt");
    covariance::write_covariances(&none, isam, CovarianceSelection::None).unwrap();
    assert!(!none.exists());
}

// ---- conservative estimates (eq. 18) ----

#[derive(Clone, Copy)]
enum Kind {
    Cartesian2,
    RangeBearing,
    Cartesian3,
}

struct FirstSeen {
    landmark: Key,
    conservative: DMatrix<f64>,
}

fn pose_value(isam: &Isam, key: Key) -> Variable {
    isam.linearization_point().at(key).unwrap().clone()
}

fn min_eigenvalue(m: &DMatrix<f64>) -> f64 {
    let s = (m + m.transpose()) * 0.5;
    s.symmetric_eigen().eigenvalues.iter().fold(f64::INFINITY, |a, &v| a.min(v))
}

/// A landmark SLAM run where each new landmark is initialized by back-projecting its first
/// measurement from the observing (new) pose's linearization point. Returns the number of checks.
fn conservative_run(seed: u64, three_d: bool, reorder_every: usize) -> usize {
    let mut rng = Rng::new(seed);
    let mut isam = Isam::new(IsamParams { solve_every: 1, reorder_every, final_batch: false, keep_last_poses: 1, ..IsamParams::default() }).unwrap();
    let mut landmarks: Vec<(Key, Vec<f64>)> = Vec::new(); // key and true position
    let mut seen: Vec<FirstSeen> = Vec::new();
    let mut truth2 = Pose2::new(0.0, 0.0, 0.3);
    let mut truth3 = Pose3::new(Rot3::from_ypr(0.3, 0.1, -0.1), Point3::new(0.0, 0.0, 0.0));
    let mut checks = 0;
    for i in 0..25u64 {
        let key = Key::pose(i);
        let s = 0.05;
        let mut batch_step = false;
        let pose_init: Variable = {
            // Odometry.
            if three_d {
                let step = Pose3::new(Rot3::from_ypr(rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)), Point3::new(1.0, rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1)));
                let new_truth = truth3.compose(&step);
                let init = if i == 0 {
                    isam.add_variable(key, new_truth).unwrap();
                    isam.add_factor(Box::new(Prior::new(key, new_truth, Gaussian::isotropic(6, 0.01).unwrap()).unwrap())).unwrap();
                    Variable::new(new_truth)
                } else {
                    let prev = isam.estimate_of(Key::pose(i - 1)).unwrap();
                    let init = prev.as_pose3().unwrap().compose(&step);
                    isam.add_variable(key, init).unwrap();
                    let noise = Gaussian::from_sigmas(&[s, s, s, s * 0.5, s * 0.5, s * 0.5]).unwrap();
                    isam.add_factor(Box::new(BetweenPose3::new(Key::pose(i - 1), key, step, noise).unwrap())).unwrap();
                    if i > 4 && rng.chance(0.3) {
                        let j = rng.below(i as usize - 2) as u64;
                        let noise = Gaussian::from_sigmas(&[s, s, s, s * 0.5, s * 0.5, s * 0.5]).unwrap();
                        let jt = pose_value(&isam, Key::pose(j));
                        isam.add_factor(Box::new(BetweenPose3::new(Key::pose(j), key, jt.as_pose3().unwrap().between(&init), noise).unwrap())).unwrap();
                    }
                    Variable::new(init)
                };
                truth3 = new_truth;
                init
            } else {
                let step = Pose2::new(1.0, rng.uniform(-0.2, 0.2), rng.uniform(-0.5, 0.5));
                let new_truth = truth2.compose(&step);
                let init = if i == 0 {
                    isam.add_variable(key, new_truth).unwrap();
                    isam.add_factor(Box::new(Prior::new(key, new_truth, Gaussian::isotropic(3, 0.01).unwrap()).unwrap())).unwrap();
                    Variable::new(new_truth)
                } else {
                    let prev = isam.estimate_of(Key::pose(i - 1)).unwrap();
                    let init = prev.as_pose2().unwrap().compose(&step);
                    isam.add_variable(key, init).unwrap();
                    let noise = Gaussian::from_sigmas(&[s, s, s * 0.5]).unwrap();
                    isam.add_factor(Box::new(BetweenPose2::new(Key::pose(i - 1), key, step, noise).unwrap())).unwrap();
                    Variable::new(init)
                };
                truth2 = new_truth;
                init
            }
        };
        // Landmark observations: existing ones nearby, and maybe new ones.
        let mut new_here: Vec<(Key, Measurement, Gaussian)> = Vec::new();
        let observe = |rng: &mut Rng, lm: &[f64], kind: Kind| -> (Measurement, Gaussian) {
            match kind {
                Kind::Cartesian3 => {
                    let q = truth3.transform_to(&Point3::new(lm[0], lm[1], lm[2]));
                    let z = Point3::new(q.x + rng.normal() * s, q.y + rng.normal() * s, q.z + rng.normal() * s);
                    (Measurement::PosePoint3(z), Gaussian::from_sigmas(&[s, s * 1.5, s * 0.7]).unwrap())
                }
                Kind::Cartesian2 => {
                    let q = truth2.transform_to(&Point2::new(lm[0], lm[1]));
                    let z = Point2::new(q.x + rng.normal() * s, q.y + rng.normal() * s);
                    let cov = DMatrix::from_row_slice(2, 2, &[s * s, 0.3 * s * s, 0.3 * s * s, 2.0 * s * s]);
                    (Measurement::PosePoint2(z), Gaussian::from_covariance(&cov).unwrap())
                }
                Kind::RangeBearing => {
                    let q = truth2.transform_to(&Point2::new(lm[0], lm[1]));
                    let (b, r) = (q.y.atan2(q.x) + rng.normal() * 0.01, q.norm() + rng.normal() * s);
                    (Measurement::RangeBearing2 { bearing: b, range: r }, Gaussian::from_sigmas(&[0.01, s]).unwrap())
                }
            }
        };
        let to_factor = |pose: Key, lk: Key, m: &Measurement, n: &Gaussian| -> Box<dyn Factor> {
            match m {
                Measurement::PosePoint2(z) => Box::new(PosePoint2::new(pose, lk, *z, n.clone()).unwrap()),
                Measurement::PosePoint3(z) => Box::new(PosePoint3::new(pose, lk, *z, n.clone()).unwrap()),
                Measurement::RangeBearing2 { bearing, range } => Box::new(RangeBearing2::new(pose, lk, *bearing, *range, n.clone()).unwrap()),
            }
        };
        let kind_for = |rng: &mut Rng| if three_d { Kind::Cartesian3 } else if rng.chance(0.5) { Kind::Cartesian2 } else { Kind::RangeBearing };
        let position = |three: bool| -> Vec<f64> {
            if three { vec![truth3.translation.x, truth3.translation.y, truth3.translation.z] } else { vec![truth2.translation.x, truth2.translation.y] }
        };
        let here = position(three_d);
        for (lk, lm) in landmarks.clone() {
            let dist: f64 = lm.iter().zip(&here).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
            if dist < 4.0 && rng.chance(0.7) {
                let kind = kind_for(&mut rng);
                let (m, n) = observe(&mut rng, &lm, kind);
                isam.add_factor(to_factor(key, lk, &m, &n)).unwrap();
            }
        }
        let new_count = if rng.chance(0.6) { 1 + rng.below(2) } else { 0 };
        for _ in 0..new_count {
            let lk = Key::landmark(landmarks.len() as u64);
            let lm: Vec<f64> = here.iter().enumerate().map(|(c, v)| v + if c == 0 { rng.uniform(0.5, 2.5) } else { rng.uniform(-2.0, 2.0) }).collect();
            let kind = kind_for(&mut rng);
            let (m, n) = observe(&mut rng, &lm, kind);
            // Initialize by back-projection from the new pose's linearization point.
            let init: Variable = match (pose_init.as_pose2(), pose_init.as_pose3(), &m) {
                (Some(x), _, Measurement::PosePoint2(z)) => Variable::new(x.transform_from(z)),
                (Some(x), _, Measurement::RangeBearing2 { bearing, range }) => Variable::new(x.transform_from(&Point2::new(range * bearing.cos(), range * bearing.sin()))),
                (_, Some(x), Measurement::PosePoint3(z)) => Variable::new(x.transform_from(z)),
                _ => unreachable!(),
            };
            isam.add_variable(lk, init).unwrap();
            isam.add_factor(to_factor(key, lk, &m, &n)).unwrap();
            landmarks.push((lk, lm));
            new_here.push((lk, m, n));
        }
        let stats = isam.update().unwrap();
        batch_step |= stats.batch;
        let mut cov = isam::covariance::Covariances::of(&isam).unwrap();
        // First observation: Σ̃ from the current exact pose marginal equals the exact landmark
        // marginal (the new factor adds no information on the pose), on steps that kept x⁰.
        let pose_cov = cov.marginal(key).unwrap();
        let scale_of = |m: &DMatrix<f64>| max_abs(m).max(1e-300);
        for (lk, m, n) in new_here {
            let conservative = conservative_landmark_covariance(&pose_cov, &pose_value(&isam, key), to_factor(key, lk, &m, &n).as_ref()).unwrap();
            let exact = cov.marginal(lk).unwrap();
            let diff = &conservative - &exact;
            let scale = scale_of(&exact);
            if !batch_step {
                assert!(max_abs(&diff) <= 1e-9 * scale, "seed {seed} step {i} {lk}: conservative {conservative} != exact {exact} at first observation");
                assert!(min_eigenvalue(&diff) >= -1e-9 * scale);
                checks += 1;
            }
            seen.push(FirstSeen { landmark: lk, conservative });
        }
        // Later: the first-observation estimates stay conservative (fixed linearization only:
        // relinearization moves the Jacobians, and with them Σ).
        if reorder_every == 0 {
            for f in &seen {
                let exact = cov.marginal(f.landmark).unwrap();
                let diff = &f.conservative - &exact;
                let ev = min_eigenvalue(&diff);
                assert!(ev >= -1e-9 * scale_of(&exact), "seed {seed} step {i} {}: Σ̃ − Σ has eigenvalue {ev:e}", f.landmark);
                checks += 1;
            }
        }
    }
    checks
}

#[test]
fn conservative_estimates_bound_the_exact_ones() {
    let mut checks = 0;
    for seed in 0..4 {
        checks += conservative_run(seed, false, 0);
        checks += conservative_run(seed + 10, true, 0);
        checks += conservative_run(seed + 20, false, 3);
        checks += conservative_run(seed + 30, true, 3);
    }
    assert!(checks > 300, "only {checks} checks");
}

#[test]
fn conservative_rejects_bearing_only_and_bad_shapes() {
    let pose = Variable::new(Pose2::new(0.0, 0.0, 0.0));
    let n1 = Gaussian::isotropic(1, 0.1).unwrap();
    let (x0, l0) = (Key::pose(0), Key::landmark(0));
    let bearing = Bearing2::new(x0, l0, 0.1, n1).unwrap();
    assert!(conservative_landmark_covariance(&DMatrix::identity(3, 3), &pose, &bearing).is_err());
    let n2 = Gaussian::isotropic(2, 0.1).unwrap();
    let cartesian = PosePoint2::new(x0, l0, Point2::new(1.0, 0.0), n2).unwrap();
    assert!(conservative_landmark_covariance(&DMatrix::identity(6, 6), &pose, &cartesian).is_err());
    // Numerical Jacobian of the back-projection against the analytic one, via a zero pose
    // covariance except one tangent direction at a time.
    let x = Pose2::new(0.3, -0.2, 0.7);
    let z = Point2::new(1.5, -0.4);
    for c in 0..3 {
        let mut pc = DMatrix::zeros(3, 3);
        pc[(c, c)] = 1.0;
        let tiny = Gaussian::isotropic(2, 1e-12).unwrap();
        let factor = PosePoint2::new(Key::pose(0), Key::landmark(0), z, tiny).unwrap();
        let s = conservative_landmark_covariance(&pc, &Variable::new(x), &factor).unwrap();
        let h = 1e-6;
        let mut d = [0.0; 3];
        d[c] = h;
        let lp = isam::geometry::LieGroup::retract(&x, &d).transform_from(&z);
        d[c] = -h;
        let lm = isam::geometry::LieGroup::retract(&x, &d).transform_from(&z);
        let j = (lp - lm) / (2.0 * h);
        let want = j * j.transpose();
        for a in 0..2 {
            for b in 0..2 {
                assert!((s[(a, b)] - want[(a, b)]).abs() < 1e-6, "direction {c}: {s} vs {want}");
            }
        }
    }
}
