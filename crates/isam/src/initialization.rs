//! Rotation-first initialization of pose graphs for batch solves (chordal relaxation).
//!
//! Dead reckoning compounds every orientation error into the positions that follow it; from such
//! a start Gauss-Newton and Levenberg-Marquardt often end in a poor local minimum. Rotations first
//! (Carlone et al., "Initialization techniques for 3D SLAM", ICRA 2015; for 2D, the LAGO idea of
//! Carlone et al. 2014) avoids most of it:
//! 1. **Rotations by chordal relaxation.** Each relative measurement z_ab = (R_ab, t_ab) between
//!    poses a and b asks R_b = R_a R_ab. Relaxing each R to an unconstrained matrix makes this
//!    linear: in 2D with r = (cos θ, sin θ), r_b - Rot(θ_ab) r_a = 0; in 3D, for each row k of the
//!    matrices, R_b\[k,:\]ᵀ - R_abᵀ R_a\[k,:\]ᵀ = 0 (9 unknowns per pose). The rows are weighted by the
//!    square root of the measurement's rotational information (its mean diagonal in 3D), the
//!    anchors (priors, or the first pose of each connected part) by a large weight, and the sparse
//!    least-squares problem is solved once (block Cholesky in block-COLAMD order). Each solution
//!    is projected back onto the rotations (atan2 in 2D; the nearest rotation in 3D).
//! 2. **Translations by one linear solve.** With the rotations fixed, the whitened residual of a
//!    between factor S [R_aᵀ(t_b - t_a) - t_ab; e_R] is linear in the translations: rows S_t R_aᵀ
//!    for t_b and -S_t R_aᵀ for t_a, right-hand side S_t t_ab - S_R e_R (S_t, S_R: the columns of
//!    the square-root information S for translation and rotation; e_R the rotation error left by
//!    step 1).
//! 3. **Landmarks from their first sighting** at the initialized poses ([`Factor::initial_value`]).
//!
//! Poses that no chain of between factors ties to an anchor keep their given value, as do
//! variables that are neither poses nor determined by a sighting.

use crate::error::{Error, Result};
use crate::factors::{downcast, BetweenPose2, BetweenPose3, Factor, Linearization, Prior};
use crate::geometry::{Point3, Pose2, Pose3, Rot3};
use crate::key::Key;
use crate::ordering::colamd;
use crate::solver::FactorGraph;
use crate::sparse::cholesky::{PlacedRows, Symbolic};
use crate::values::{Values, Variable, VariableKind};
use nalgebra::{DMatrix, Matrix3, Vector3};

/// Anchors weigh this much more than the strongest measurement.
const ANCHOR_WEIGHT: f64 = 1e3;

/// A relative pose measurement between two pose variables (by index).
struct Edge {
    a: usize,
    b: usize,
    /// The measured relative pose, as (rotation matrix, translation) with 2D embedded in 3D.
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
    /// Square-root information, tangent order (translation first, then rotation).
    sqrt_information: DMatrix<f64>,
}

/// The relative pose measurements and anchors of a graph, unwrapped from robust kernels.
struct PoseGraph {
    planar: bool,
    edges: Vec<Edge>,
    /// (pose index, value) of the priors on poses.
    priors: Vec<(usize, Variable)>,
}

fn unwrap(factor: &dyn Factor) -> &dyn Factor {
    match factor.inner() {
        Some(inner) => unwrap(inner),
        None => factor,
    }
}

fn embed2(p: &Pose2) -> (Matrix3<f64>, Vector3<f64>) {
    let (c, s) = (p.theta().cos(), p.theta().sin());
    (Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0), Vector3::new(p.x(), p.y(), 0.0))
}

impl PoseGraph {
    fn of(graph: &FactorGraph) -> Result<PoseGraph> {
        let pose2 = VariableKind::of::<Pose2>();
        let pose3 = VariableKind::of::<Pose3>();
        let kinds: Vec<VariableKind> = (0..graph.num_variables()).map(|v| graph.kind(v)).collect();
        let planar = kinds.contains(&pose2);
        if planar && kinds.contains(&pose3) {
            return Err(Error::InvalidInput("chordal initialization needs poses of one kind, 2D or 3D, not both".into()));
        }
        let mut edges = Vec::new();
        let mut priors = Vec::new();
        for f in 0..graph.num_factors() {
            let factor = unwrap(graph.factor(f));
            let vars = graph.factor_variables(f);
            let sqrt_information = factor.noise().sqrt_information();
            if let Some(between) = downcast::<BetweenPose2>(factor) {
                let (rotation, translation) = embed2(between.measured());
                edges.push(Edge { a: vars[0], b: vars[1], rotation, translation, sqrt_information });
            } else if let Some(between) = downcast::<BetweenPose3>(factor) {
                let m = between.measured();
                edges.push(Edge { a: vars[0], b: vars[1], rotation: m.rotation.matrix(), translation: m.translation, sqrt_information });
            } else if let Some(prior) = downcast::<Prior>(factor) {
                if prior.value().is::<Pose2>() || prior.value().is::<Pose3>() {
                    priors.push((vars[0], prior.value().clone()));
                }
            }
        }
        Ok(PoseGraph { planar, edges, priors })
    }

    /// Scalar rows of the translation block and of the rotation block of the tangent.
    fn split(&self) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        if self.planar {
            (0..2, 2..3)
        } else {
            (0..3, 3..6)
        }
    }
}

/// A sparse linear least-squares problem over variables of one dimension, solved by block Cholesky.
struct LeastSquares {
    dim: usize,
    variables: usize,
    positions: Vec<Vec<usize>>,
    rows: Vec<Linearization>,
}

impl LeastSquares {
    fn new(variables: usize, dim: usize) -> LeastSquares {
        LeastSquares { dim, variables, positions: Vec::new(), rows: Vec::new() }
    }

    /// Rows Σ_k blocks[k] x_{vars[k]} = rhs (blocks row-major, `rhs.len()` rows).
    fn add(&mut self, vars: Vec<usize>, blocks: Vec<Vec<f64>>, rhs: Vec<f64>) {
        self.rows.push(Linearization { rows: rhs.len(), blocks, rhs });
        self.positions.push(vars);
    }

    /// The solution by variable, or the variable that is not determined.
    fn solve(mut self) -> std::result::Result<Vec<Vec<f64>>, usize> {
        let ordering = colamd(self.variables, self.positions.iter().map(|p| p.as_slice()), &[]).map_err(|_| 0usize)?;
        for (p, lin) in self.positions.iter_mut().zip(self.rows.iter_mut()) {
            // positions in the elimination order; the factorization wants them ascending
            let mut order: Vec<usize> = (0..p.len()).collect();
            order.sort_by_key(|&k| ordering.position[p[k]]);
            *p = order.iter().map(|&k| ordering.position[p[k]]).collect();
            lin.blocks = order.iter().map(|&k| std::mem::take(&mut lin.blocks[k])).collect();
        }
        let dims = vec![self.dim; self.variables];
        let symbolic = Symbolic::new(&dims, self.positions.iter().map(|p| p.as_slice()));
        let placed: Vec<PlacedRows<'_>> =
            self.positions.iter().zip(&self.rows).map(|(p, l)| PlacedRows { positions: p, linearization: l }).collect();
        let r = symbolic.factor(&placed, None).map_err(|p| ordering.order[p.position])?;
        let mut x = vec![0.0; r.dim()];
        r.back_substitute(&mut x).map_err(|p| ordering.order[p.position])?;
        Ok((0..self.variables).map(|v| {
            let o = r.scalar_offset(ordering.position[v]);
            x[o..o + self.dim].to_vec()
        }).collect())
    }
}

fn identity(n: usize, scale: f64) -> Vec<f64> {
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = scale;
    }
    m
}

/// Connected parts of the variables under the edges: a representative per variable index.
fn components(graph: &FactorGraph, edges: &[Edge]) -> Vec<usize> {
    let mut parent: Vec<usize> = (0..graph.num_variables()).collect();
    fn find(parent: &mut [usize], mut v: usize) -> usize {
        while parent[v] != v {
            parent[v] = parent[parent[v]];
            v = parent[v];
        }
        v
    }
    for e in edges {
        let (ra, rb) = (find(&mut parent, e.a), find(&mut parent, e.b));
        if ra != rb {
            parent[ra.max(rb)] = ra.min(rb);
        }
    }
    (0..parent.len()).map(|v| find(&mut parent, v)).collect()
}

/// The rotation (as a 3x3 matrix) and translation of a pose value.
fn parts(value: &Variable) -> (Matrix3<f64>, Vector3<f64>) {
    if let Some(p) = value.get::<Pose2>() {
        embed2(p)
    } else if let Some(p) = value.get::<Pose3>() {
        (p.rotation.matrix(), p.translation)
    } else {
        (Matrix3::identity(), Vector3::zeros())
    }
}

/// Initial values for a batch solve of `graph` by chordal relaxation (module documentation), from
/// `initial` (a value for every variable: kept where the relaxation does not reach).
pub fn chordal(graph: &FactorGraph, initial: &Values) -> Result<Values> {
    let values = graph.values_from(initial)?;
    let pg = PoseGraph::of(graph)?;
    let n = graph.num_variables();
    let pose2 = VariableKind::of::<Pose2>();
    let pose3 = VariableKind::of::<Pose3>();
    let poses: Vec<usize> = (0..n).filter(|&v| graph.kind(v) == pose2 || graph.kind(v) == pose3).collect();
    if poses.is_empty() || pg.edges.is_empty() {
        return Ok(initial.clone());
    }
    // Pose variables renumbered 0..poses.len() for the linear problems.
    let mut index = vec![usize::MAX; n];
    for (i, &v) in poses.iter().enumerate() {
        index[v] = i;
    }
    let part = components(graph, &pg.edges);
    // Anchors: the priors, and the first pose of each part without one.
    let mut anchors: Vec<(usize, Variable)> = pg.priors.clone();
    let mut anchored: std::collections::HashSet<usize> = anchors.iter().map(|(v, _)| part[*v]).collect();
    for &v in &poses {
        let touched = pg.edges.iter().any(|e| e.a == v || e.b == v);
        if touched && anchored.insert(part[v]) {
            anchors.push((v, values[v].clone()));
        }
    }
    let in_problem: Vec<bool> = (0..n).map(|v| index[v] != usize::MAX && anchored.contains(&part[v])).collect();
    let (t_rows, r_rows) = pg.split();
    let strongest = pg
        .edges
        .iter()
        .map(|e| e.sqrt_information.iter().fold(0.0f64, |a, v| a.max(v.abs())))
        .fold(0.0f64, f64::max)
        .max(1.0);
    let anchor_weight = ANCHOR_WEIGHT * strongest;

    // 1. Rotations.
    let rotation_dim = if pg.planar { 2 } else { 9 };
    let mut rotations = LeastSquares::new(poses.len(), rotation_dim);
    for e in &pg.edges {
        if !in_problem[e.a] {
            continue;
        }
        let information = e.sqrt_information.transpose() * &e.sqrt_information;
        let rot = information.view((r_rows.start, r_rows.start), (r_rows.len(), r_rows.len()));
        let weight = (rot.diagonal().sum() / r_rows.len() as f64).max(0.0).sqrt();
        let z = e.rotation;
        let block_a: Vec<f64> = if pg.planar {
            vec![-weight * z[(0, 0)], -weight * z[(0, 1)], -weight * z[(1, 0)], -weight * z[(1, 1)]]
        } else {
            // -w blockdiag(Zᵀ, Zᵀ, Zᵀ)
            let mut m = vec![0.0; 81];
            for k in 0..3 {
                for i in 0..3 {
                    for j in 0..3 {
                        m[(3 * k + i) * 9 + 3 * k + j] = -weight * z[(j, i)];
                    }
                }
            }
            m
        };
        rotations.add(vec![index[e.a], index[e.b]], vec![block_a, identity(rotation_dim, weight)], vec![0.0; rotation_dim]);
    }
    for (v, value) in &anchors {
        let (m, _) = parts(value);
        let target: Vec<f64> = if pg.planar { vec![m[(0, 0)], m[(1, 0)]] } else { (0..9).map(|i| m[(i / 3, i % 3)]).collect() };
        rotations.add(vec![index[*v]], vec![identity(rotation_dim, anchor_weight)], target.iter().map(|t| anchor_weight * t).collect());
    }
    let not_determined = |i: usize| Error::UnderConstrained {
        variables: vec![graph.key(poses[i])],
        detail: "the chordal relaxation does not determine this pose (no chain of between factors to an anchor)".into(),
    };
    let relaxed = rotations.solve().map_err(not_determined)?;
    let mut rotation_of: Vec<Matrix3<f64>> = poses
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            if !in_problem[v] {
                return parts(&values[v]).0;
            }
            let x = &relaxed[i];
            if pg.planar {
                let theta = x[1].atan2(x[0]);
                embed2(&Pose2::new(0.0, 0.0, theta)).0
            } else {
                Rot3::from_matrix(Matrix3::from_row_slice(x)).matrix()
            }
        })
        .collect();

    if pg.planar {
        // The planar rotations once more by the exact linear problem of the angles (LAGO): with
        // each measurement's multiple of 2π fixed by the relaxed solution, the weighted
        // least-squares angles solve Σ w²(θ_b - θ_a - θ_ab - 2πk_ab)².
        let angle = |m: &Matrix3<f64>| m[(1, 0)].atan2(m[(0, 0)]);
        let mut angles = LeastSquares::new(poses.len(), 1);
        for e in &pg.edges {
            if !in_problem[e.a] {
                continue;
            }
            let information = e.sqrt_information.transpose() * &e.sqrt_information;
            let weight = information[(2, 2)].max(0.0).sqrt();
            let z = angle(&e.rotation);
            let (ta, tb) = (angle(&rotation_of[index[e.a]]), angle(&rotation_of[index[e.b]]));
            let k = ((tb - ta - z) / std::f64::consts::TAU).round();
            angles.add(vec![index[e.a], index[e.b]], vec![vec![-weight], vec![weight]], vec![weight * (z + std::f64::consts::TAU * k)]);
        }
        for (v, value) in &anchors {
            let (m, _) = parts(value);
            // the anchor's own angle, in the branch of the relaxed solution
            let relaxed_angle = angle(&rotation_of[index[*v]]);
            let a = angle(&m);
            let a = a + std::f64::consts::TAU * ((relaxed_angle - a) / std::f64::consts::TAU).round();
            angles.add(vec![index[*v]], vec![vec![anchor_weight]], vec![anchor_weight * a]);
        }
        let solved = angles.solve().map_err(not_determined)?;
        for (i, &v) in poses.iter().enumerate() {
            if in_problem[v] {
                rotation_of[i] = embed2(&Pose2::new(0.0, 0.0, solved[i][0])).0;
            }
        }
    }

    // 2. Translations.
    let t_dim = t_rows.len();
    let mut translations = LeastSquares::new(poses.len(), t_dim);
    for e in &pg.edges {
        if !in_problem[e.a] {
            continue;
        }
        let (ra, rb) = (rotation_of[index[e.a]], rotation_of[index[e.b]]);
        // rotation error left by step 1: log(R_abᵀ R_aᵀ R_b)
        let rel = e.rotation.transpose() * ra.transpose() * rb;
        let e_rot: Vec<f64> = if pg.planar {
            vec![rel[(1, 0)].atan2(rel[(0, 0)])]
        } else {
            let w = Rot3::from_matrix_unchecked(rel).log();
            vec![w.x, w.y, w.z]
        };
        let s = &e.sqrt_information;
        let m = s.nrows();
        let s_t = s.columns(t_rows.start, t_dim);
        let rat = ra.transpose();
        let rat = rat.view((0, 0), (t_dim, t_dim));
        let jb = s_t * rat;
        let z_t = e.translation.rows(0, t_dim);
        let mut rhs = s_t * z_t;
        for (k, &er) in e_rot.iter().enumerate() {
            rhs -= s.column(r_rows.start + k) * er;
        }
        let row_major = |mat: &DMatrix<f64>, sign: f64| -> Vec<f64> {
            (0..m).flat_map(|i| (0..t_dim).map(move |j| (i, j))).map(|(i, j)| sign * mat[(i, j)]).collect()
        };
        translations.add(vec![index[e.a], index[e.b]], vec![row_major(&jb, -1.0), row_major(&jb, 1.0)], rhs.iter().copied().collect());
    }
    for (v, value) in &anchors {
        let (_, t) = parts(value);
        translations.add(vec![index[*v]], vec![identity(t_dim, anchor_weight)], (0..t_dim).map(|i| anchor_weight * t[i]).collect());
    }
    let solved = translations.solve().map_err(not_determined)?;

    let mut out = values.clone();
    for (i, &v) in poses.iter().enumerate() {
        if !in_problem[v] {
            continue;
        }
        let (r, t) = (rotation_of[i], &solved[i]);
        out[v] = if pg.planar {
            Variable::new(Pose2::new(t[0], t[1], r[(1, 0)].atan2(r[(0, 0)])))
        } else {
            Variable::new(Pose3::new(Rot3::from_matrix_unchecked(r), Point3::new(t[0], t[1], t[2])))
        };
    }

    // 3. Landmarks (and any other variable a measurement determines) from their first sighting.
    let mut known: Vec<bool> = (0..n).map(|v| in_problem[v]).collect();
    for f in 0..graph.num_factors() {
        let vars = graph.factor_variables(f);
        let factor = graph.factor(f);
        for &v in vars {
            if known[v] || index[v] != usize::MAX {
                continue;
            }
            let lookup = |k: Key| graph.index_of(k).filter(|&u| known[u]).map(|u| out[u].clone());
            if let Some(value) = factor.initial_value(graph.key(v), &lookup) {
                if value.is_finite() && value.kind() == graph.kind(v) {
                    out[v] = value;
                    known[v] = true;
                }
            }
        }
    }
    Ok(graph.values_to(&out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{BetweenPose2, BetweenPose3, PosePoint2, Prior};
    use crate::geometry::{Point2, Pose3};
    use crate::noise::Gaussian;
    use crate::testing::Rng;

    /// A noise-free square loop of poses (and a landmark seen from pose 0), initialized far off.
    fn planar_loop(n: u64) -> (FactorGraph, Values, Vec<Pose2>) {
        let mut g = FactorGraph::new();
        let mut truth = Vec::new();
        let mut initial = Values::new();
        let mut rng = Rng::new(7);
        for i in 0..n {
            let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            truth.push(Pose2::new(10.0 * a.cos(), 10.0 * a.sin(), a + std::f64::consts::FRAC_PI_2));
            g.add_variable(Key::pose(i), VariableKind::of::<Pose2>()).unwrap();
            // a terrible start: orientations off by up to ±3 rad
            initial.insert(Key::pose(i), Pose2::new(rng.uniform(-50.0, 50.0), rng.uniform(-50.0, 50.0), rng.uniform(-3.0, 3.0))).unwrap();
        }
        g.add_variable(Key::landmark(0), VariableKind::of::<Point2>()).unwrap();
        initial.insert(Key::landmark(0), Point2::new(100.0, -100.0)).unwrap();
        let noise = Gaussian::from_sigmas(&[0.1, 0.1, 0.05]).unwrap();
        g.add_factor(Box::new(Prior::new(Key::pose(0), truth[0], Gaussian::isotropic(3, 0.01).unwrap()).unwrap())).unwrap();
        for i in 0..n {
            let j = (i + 1) % n;
            let z = truth[i as usize].between(&truth[j as usize]);
            g.add_factor(Box::new(BetweenPose2::new(Key::pose(i), Key::pose(j), z, noise.clone()).unwrap())).unwrap();
        }
        let seen = truth[0].transform_to(&Point2::new(1.0, 2.0));
        g.add_factor(Box::new(PosePoint2::new(Key::pose(0), Key::landmark(0), seen, Gaussian::isotropic(2, 0.1).unwrap()).unwrap())).unwrap();
        (g, initial, truth)
    }

    #[test]
    fn a_noise_free_planar_loop_is_recovered_exactly_from_a_random_start() {
        let (g, initial, truth) = planar_loop(24);
        let out = chordal(&g, &initial).unwrap();
        for (i, t) in truth.iter().enumerate() {
            let p = out.typed::<Pose2>(Key::pose(i as u64)).unwrap();
            let d = t.between(p);
            assert!(d.x().abs() < 1e-6 && d.y().abs() < 1e-6 && d.theta().abs() < 1e-8, "pose {i}: {p:?} vs {t:?}");
        }
        let l = out.typed::<Point2>(Key::landmark(0)).unwrap();
        assert!((l - Point2::new(1.0, 2.0)).norm() < 1e-6, "landmark from its first sighting: {l:?}");
    }

    #[test]
    fn a_noise_free_3d_chain_with_a_loop_is_recovered() {
        let mut g = FactorGraph::new();
        let mut rng = Rng::new(3);
        let mut truth = vec![Pose3::exp(&nalgebra::Vector6::new(1.0, 2.0, 3.0, 0.1, 0.2, 0.3))];
        for i in 1..12 {
            let step = Pose3::exp(&nalgebra::Vector6::new(1.0, 0.2, 0.1, rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.8, 0.8)));
            let next = truth[i - 1].compose(&step);
            truth.push(next);
        }
        let mut initial = Values::new();
        for (i, _) in truth.iter().enumerate() {
            g.add_variable(Key::pose(i as u64), VariableKind::of::<Pose3>()).unwrap();
            initial.insert(Key::pose(i as u64), Pose3::exp(&nalgebra::Vector6::new(0.0, 0.0, 0.0, 2.0, -1.0, 0.5 * i as f64))).unwrap();
        }
        let noise = Gaussian::from_sigmas(&[0.1, 0.1, 0.1, 0.02, 0.02, 0.02]).unwrap();
        g.add_factor(Box::new(Prior::new(Key::pose(0), truth[0].clone(), Gaussian::isotropic(6, 0.01).unwrap()).unwrap())).unwrap();
        let mut pairs: Vec<(usize, usize)> = (1..truth.len()).map(|i| (i - 1, i)).collect();
        pairs.push((0, 11));
        pairs.push((3, 9));
        for (a, b) in pairs {
            let z = truth[a].between(&truth[b]);
            g.add_factor(Box::new(BetweenPose3::new(Key::pose(a as u64), Key::pose(b as u64), z, noise.clone()).unwrap())).unwrap();
        }
        let out = chordal(&g, &initial).unwrap();
        for (i, t) in truth.iter().enumerate() {
            let p = out.typed::<Pose3>(Key::pose(i as u64)).unwrap();
            let d = t.between(p).log();
            assert!(d.norm() < 1e-6, "pose {i}: error {d:?}");
        }
    }

    #[test]
    fn a_part_with_no_anchor_is_anchored_at_its_first_pose_and_mixed_kinds_are_refused() {
        let (mut g, initial, _) = planar_loop(6);
        // a second, separate pair of poses
        let mut initial = initial;
        for i in 100..102 {
            g.add_variable(Key::pose(i), VariableKind::of::<Pose2>()).unwrap();
            initial.insert(Key::pose(i), Pose2::new(5.0, 5.0, 1.0)).unwrap();
        }
        let z = Pose2::new(1.0, 0.0, 0.5);
        g.add_factor(Box::new(BetweenPose2::new(Key::pose(100), Key::pose(101), z, Gaussian::isotropic(3, 0.1).unwrap()).unwrap())).unwrap();
        let out = chordal(&g, &initial).unwrap();
        let (a, b) = (out.typed::<Pose2>(Key::pose(100)).unwrap(), out.typed::<Pose2>(Key::pose(101)).unwrap());
        assert!((a.x() - 5.0).abs() < 1e-9 && (a.theta() - 1.0).abs() < 1e-9, "anchored at its own value: {a:?}");
        let d = a.between(b);
        assert!((d.x() - 1.0).abs() < 1e-6 && (d.theta() - 0.5).abs() < 1e-9, "{d:?}");

        g.add_variable(Key::pose(200), VariableKind::of::<Pose3>()).unwrap();
        initial.insert(Key::pose(200), Pose3::exp(&nalgebra::Vector6::zeros())).unwrap();
        let e = chordal(&g, &initial).unwrap_err();
        assert!(e.to_string().contains("2D or 3D"), "{e}");
    }
}
