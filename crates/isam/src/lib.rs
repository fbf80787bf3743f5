//! # isam: incremental smoothing and mapping
//!
//! An implementation of iSAM (M. Kaess, A. Ranganathan, F. Dellaert, "iSAM: Incremental Smoothing and
//! Mapping", IEEE Trans. Robotics 2008). The SLAM problem is the nonlinear least-squares problem
//! (paper eq. 5)
//!
//! ```text
//! X*, L* = argmin Σ_i ||f_i(x_{i-1}, u_i) - x_i||²_Λi + Σ_k ||h_k(x_ik, l_jk) - z_k||²_Γk
//! ```
//!
//! linearized into min ||Aθ - b||² (eq. 6) and solved through the square-root information matrix R
//! of A = Q[R; 0] (eqs. 7-9). iSAM keeps R current by Givens rotations as measurements arrive
//! (paper III) and periodically reorders and relinearizes (paper IV).
//!
//! Modules:
//! - [`geometry`]: Rot2, Pose2, Point2, Rot3, Pose3, Point3 with analytic Jacobians.
//! - [`noise`]: Gaussian noise as upper-triangular square-root information.
//! - [`factors`]: the [`factors::Factor`] trait and the built-in measurement models.
//! - [`values`]: the [`Manifold`] trait of variable types, variables and their values; [`key`]:
//!   variable keys.
//! - [`registry`]: the kinds of variables and factors by name, with their (de)serialization.
//! - [`sparse`]: block-row R and d, Givens updates, batch Cholesky, triangular solves.
//! - [`ordering`]: block COLAMD.
//! - [`solver`]: batch Gauss-Newton / Levenberg-Marquardt / dog leg, and the incremental [`Isam`].
//! - [`io`]: iSAM text, g2o and TORO readers; g2o, graph-file, TUM and KITTI writers.
//! - [`covariance`]: marginal covariances from R (paper V); [`runner`]: whole datasets as the CLI
//!   runs them; [`evaluation`]: trajectory errors against ground truth.
//! - [`association`]: data association with unknown correspondences (NN, ML with JVC assignment).
//! - [`simulation`]: simulated datasets with ground truth (the paper's loop, 8-loop, exploration
//!   and Manhattan world).
//! - [`files`]: atomic writes that never replace an input or a non-regular file.
//! - [`testing`]: the seeded generator of randomized tests.
//!
//! ```
//! use isam::{factors::{BetweenPose2, Prior}, geometry::Pose2, noise::Gaussian, Isam, IsamParams, Key};
//! let mut solver = Isam::new(IsamParams::default()).unwrap();
//! let noise = Gaussian::from_sigmas(&[0.1, 0.1, 0.05]).unwrap();
//! solver.add_variable(Key::pose(0), Pose2::new(0.0, 0.0, 0.0)).unwrap();
//! solver.add_factor(Box::new(Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), Gaussian::isotropic(3, 0.01).unwrap()).unwrap())).unwrap();
//! solver.update().unwrap();
//! solver.add_variable(Key::pose(1), Pose2::new(0.9, 0.1, 0.0)).unwrap();
//! solver.add_factor(Box::new(BetweenPose2::new(Key::pose(0), Key::pose(1), Pose2::new(1.0, 0.0, 0.0), noise).unwrap())).unwrap();
//! let stats = solver.update().unwrap();
//! assert!(stats.givens_rotations > 0);
//! let x1 = solver.estimate_of(Key::pose(1)).unwrap();
//! assert!((x1.as_pose2().unwrap().x() - 1.0).abs() < 1e-9);
//! ```

#![warn(missing_docs)]

pub mod error;
pub mod evaluation;
pub mod factors;
pub mod files;
pub mod geometry;
pub mod initialization;
pub mod io;
pub mod key;
pub mod noise;
pub mod ordering;
pub mod registry;
pub mod solver;
pub mod testing;
pub mod sparse;
pub mod runner;
pub mod simulation;
pub mod values;
pub mod covariance;
pub mod association;

pub use error::{Error, Result};
pub use key::Key;
pub use solver::{BatchParams, BatchResult, FactorId, Factorization, Isam, IsamParams, Method, UpdateStats};
pub use values::{Manifold, Values, Variable, VariableKind};
