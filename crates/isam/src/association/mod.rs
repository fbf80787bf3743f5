//! Data association with unknown correspondences (paper V-A, V-E, VI-A): which landmark each of a
//! frame's measurements observes.
//!
//! For a measurement z with model h(x, l) and noise covariance Γ, the candidate landmarks l_j are
//! scored by the squared distance of the innovation e = h(x, l_j) − z:
//!
//! - **NN** ([`Mode::NearestNeighbour`]): d² = eᵀ Γ⁻¹ e, the Euclidean distance in the whitened
//!   measurement space, blind to the pose and landmark uncertainties;
//! - **ML** (maximum likelihood, [`Mode::MaximumLikelihood`]): d² = eᵀ Ξ⁻¹ e with the projected
//!   uncertainty Ξ = J Σ Jᵀ + Γ (eq. 12), J = [∂h/∂x, ∂h/∂l] and Σ the joint marginal of (x, l_j)
//!   (eq. 13). The pose block Σ_xx and the cross blocks Σ_jx come from the last block column of the
//!   covariance by back-substitution (eqs. 14-17: the new pose is last in R); the landmark blocks
//!   Σ_jj are the conservative estimates of eq. 18, fixed when the landmark was first seen.
//!   Only the candidates whose lower bound of d² ([`distance_lower_bound`], no cross block needed)
//!   is within the gates are scored, and the column is solved on their rows and the pose's only
//!   ([`crate::covariance::RestrictedColumn`]): the same decisions at a fraction of the
//!   back-substitution;
//! - **ML exact** ([`Mode::MaximumLikelihoodExact`]): Σ_jj, Σ_jx and Σ_xx exact, by the sparse
//!   recursion (eqs. 22-23) with one cache per frame;
//! - **ML full** ([`Mode::MaximumLikelihoodFull`]): the same entries from the full inverse of the
//!   information matrix (every block column of Σ), the baseline of Table I.
//!
//! A pair is admissible when d² is within the χ² gate of the measurement's dimension at the
//! configured confidence ([`gate`]). Each frame's measurements are then assigned to landmarks at
//! minimum total cost by the shortest-augmenting-path (Jonker-Volgenant) algorithm
//! ([`assignment`]), with two more columns per measurement: "new landmark" at the cost of the gate,
//! open only when every landmark is beyond the looser [`AssociationParams::new_landmark_gate`],
//! and "rejected" at twice that cost (the ambiguous measurements, and those the one-to-one
//! constraint leaves without a landmark). A measurement assigned to "new" starts a *tentative* landmark, kept outside the solver at its
//! back-projected position with the conservative covariance of eq. 18 (and no cross covariance):
//! a later sighting assigned to it confirms it, and the landmark enters the solver with both
//! measurements; a tentative landmark not confirmed within
//! [`AssociationParams::tentative_frames`] frames (or by the end of the run) is dropped and its
//! measurement counted as rejected: this is how spurious measurements are refused.
//!
//! Optionally ([`AssociationParams::joint_compatibility`], on by default) the frame's matches are
//! then tested jointly, after Neira and Tardós \[19\], and the match that breaks the joint χ² test
//! most is dropped until it holds.
//!
//! A frame is processed as the paper prescribes: the new pose and its odometry enter R first
//! ([`Isam::incorporate`]), so that the pose is last in the ordering and its block column is one
//! back-substitution away; then the frame's landmark measurements are decided and added, and the
//! caller's [`Isam::update`] completes the step.

pub mod assignment;
pub mod distance;
pub mod gate;

pub use distance::{distance, distance_lower_bound};

use crate::covariance::{conservative_landmark_covariance, BlockColumn, Covariances, RestrictedColumn};
use crate::error::{Error, Result};
use crate::factors::Factor;
use crate::key::Key;
use crate::registry;
use crate::solver::Isam;
use crate::values::Variable;
use nalgebra::{DMatrix, DVector};
use std::collections::HashMap;

/// How candidate landmarks are scored (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Mode {
    /// Nearest neighbour: the innovation whitened by the measurement noise only.
    #[serde(rename = "nn")]
    NearestNeighbour,
    /// Maximum likelihood with the last block column and conservative landmark covariances.
    #[serde(rename = "ml")]
    MaximumLikelihood,
    /// Maximum likelihood with exact marginals by the recursion of eqs. 22-23.
    #[serde(rename = "ml-exact")]
    MaximumLikelihoodExact,
    /// Maximum likelihood with the full inverse of the information matrix (the baseline).
    #[serde(rename = "ml-full")]
    MaximumLikelihoodFull,
}

impl Mode {
    /// Every mode, in the order of Table I.
    pub const ALL: [Mode; 4] = [Mode::NearestNeighbour, Mode::MaximumLikelihood, Mode::MaximumLikelihoodExact, Mode::MaximumLikelihoodFull];
    /// The name used by the CLI, the statistics and Python: "nn", "ml", "ml-exact", "ml-full".
    pub const fn name(self) -> &'static str {
        match self {
            Mode::NearestNeighbour => "nn",
            Mode::MaximumLikelihood => "ml",
            Mode::MaximumLikelihoodExact => "ml-exact",
            Mode::MaximumLikelihoodFull => "ml-full",
        }
    }
}

impl Decision {
    /// "landmark", "confirmed", "tentative" or "rejected".
    pub const fn name(self) -> &'static str {
        match self {
            Decision::Landmark(_) => "landmark",
            Decision::Confirmed(_) => "confirmed",
            Decision::Tentative(_) => "tentative",
            Decision::Rejected => "rejected",
        }
    }
    /// The landmark the measurement went to, if any.
    pub const fn landmark(self) -> Option<Key> {
        match self {
            Decision::Landmark(k) | Decision::Confirmed(k) | Decision::Tentative(k) => Some(k),
            Decision::Rejected => None,
        }
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Mode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Mode> {
        Mode::ALL.into_iter().find(|m| m.name() == s.to_ascii_lowercase()).ok_or_else(|| Error::InvalidParameter {
            name: "associate",
            message: format!("unknown association mode '{s}', expected nn, ml, ml-exact or ml-full"),
        })
    }
}

/// Parameters of [`Associator`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AssociationParams {
    /// How candidates are scored.
    pub mode: Mode,
    /// Confidence of the χ² gate, in (0, 1): a measurement is associated with a landmark only
    /// within it. Default 0.99.
    pub gate: f64,
    /// Confidence of the χ² level beyond which a measurement counts as a new landmark: it may
    /// start one only when every landmark is beyond this level. Between the two levels the
    /// measurement is ambiguous and rejected (neither associated nor a new landmark: a duplicate
    /// landmark would break later loop closures). In (gate, 1). Default 0.999999.
    pub new_landmark_gate: f64,
    /// Factor on the projected state uncertainty J Σ Jᵀ in Ξ (eq. 12), for a dataset whose noise
    /// model is too confident for its loop closures; 1 (the default) is the paper's Ξ.
    pub covariance_scale: f64,
    /// Test the frame's matches jointly (joint compatibility, after Neira and Tardós \[19\]): the
    /// stacked innovations of all matched measurements against their joint covariance, with the
    /// correlations through the shared pose. While the joint χ² test fails, the match whose
    /// removal lowers the joint distance most is dropped (that measurement is rejected). Catches a
    /// measurement that fits a wrong landmark on its own but implies a pose shift the frame's other
    /// matches contradict. Default true; not in NN mode.
    pub joint_compatibility: bool,
    /// Frames a tentative landmark waits for its confirming sighting before it is dropped (its
    /// measurement then counts as rejected). Default 30.
    pub tentative_frames: usize,
}

impl Default for AssociationParams {
    fn default() -> Self {
        AssociationParams { mode: Mode::MaximumLikelihood, gate: 0.99, new_landmark_gate: 0.99, covariance_scale: 1.0, joint_compatibility: true, tentative_frames: 30 }
    }
}

impl AssociationParams {
    /// The parameters of `mode` with the χ² gate at `gate` confidence (also the new-landmark level)
    /// and `covariance_scale`, the rest by default; validated. What the CLI's and Python's options
    /// set.
    pub fn with_gate(mode: Mode, gate: f64, covariance_scale: f64) -> Result<AssociationParams> {
        let p = AssociationParams { mode, gate, new_landmark_gate: gate, covariance_scale, ..AssociationParams::default() };
        p.validate()?;
        Ok(p)
    }
    /// Check the ranges.
    pub fn validate(&self) -> Result<()> {
        gate::chi_square_quantile(1, self.gate).map(|_| ())?;
        if !(self.new_landmark_gate >= self.gate && self.new_landmark_gate < 1.0) {
            return Err(Error::InvalidParameter {
                name: "new_landmark_gate",
                message: format!("must be in [gate, 1) = [{}, 1), got {}", self.gate, self.new_landmark_gate),
            });
        }
        if !(self.covariance_scale.is_finite() && self.covariance_scale > 0.0) {
            return Err(Error::InvalidParameter { name: "covariance_scale", message: format!("must be positive, got {}", self.covariance_scale) });
        }
        if self.tentative_frames == 0 {
            return Err(Error::InvalidParameter { name: "tentative_frames", message: "must be at least 1".into() });
        }
        Ok(())
    }
}

/// What became of one measurement of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision {
    /// Assigned to a confirmed landmark of the map (the key), its factor added to the solver.
    Landmark(Key),
    /// The second sighting of the tentative landmark it was assigned to (the key), which is now
    /// confirmed: a landmark of the map.
    Confirmed(Key),
    /// Started a tentative landmark (the key; in the solver with this one measurement, which
    /// determines it exactly and so moves no other variable).
    Tentative(Key),
    /// Rejected: within no landmark's gate, yet too close to one to be a new landmark, or left
    /// without a landmark by the one-to-one assignment.
    Rejected,
}

/// The decisions of one frame, one per measurement, in the order given.
#[derive(Clone, Debug, Default)]
pub struct FrameAssociation {
    /// One decision per measurement.
    pub decisions: Vec<Decision>,
    /// Tentative landmarks dropped in this frame (not confirmed within
    /// [`AssociationParams::tentative_frames`] frames): no longer candidates, their measurement
    /// rejected, and removed from the solver by [`Associator::finish`].
    pub dropped: Vec<Key>,
    /// Seconds spent deciding (covariances, costs, assignment), without adding the factors.
    pub seconds: f64,
}

/// Counters over the run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct AssociationStats {
    /// Measurements assigned to a landmark (confirming sightings included).
    pub associated: usize,
    /// Landmarks created (tentative landmarks confirmed).
    pub new_landmarks: usize,
    /// Measurements rejected: ambiguous ones, and the single sightings of tentative landmarks
    /// never confirmed.
    pub rejected: usize,
    /// Tentative landmarks waiting for their confirmation.
    pub tentative: usize,
}

/// A landmark created by association.
#[derive(Debug)]
struct Landmark {
    key: Key,
    /// Conservative covariance (eq. 18), from the first sighting or the last refresh; `None` in
    /// NN mode.
    covariance: Option<DMatrix<f64>>,
    confirmed: bool,
    /// The frame of the first sighting.
    frame: usize,
}

/// Online data association for an [`Isam`] solver (see the module docs).
#[derive(Debug)]
pub struct Associator {
    params: AssociationParams,
    /// Candidates: confirmed and tentative landmarks, in creation order.
    landmarks: Vec<Landmark>,
    /// Tentative landmarks dropped, to be removed from the solver at the end.
    dropped: Vec<Key>,
    next_landmark: u64,
    frame: usize,
    stats: AssociationStats,
    /// Character of the keys of created landmarks.
    key_character: u8,
    /// Whether ML candidates are pre-gated by [`distance_lower_bound`]: always, except in the
    /// test that checks that the pre-gate changes no decision (`runner::online`'s tests).
    pub(crate) pregate: bool,
    /// Candidate pairs (measurement's frame, landmark) considered and scored over the run: the
    /// pre-gate's effect, for that test.
    pub(crate) candidates_scored: (usize, usize),
}

/// The candidate landmarks' marginals for one frame, by mode.
enum Marginals<'a> {
    None,
    /// The pose's block column (eqs. 14-17) of the solver's R, without a [`Covariances`] object
    /// (whose set-up is O(n) per frame), solved on the rows of the pose and the candidates that
    /// pass the lower-bound pre-gate ([`distance_lower_bound`]) only.
    Column { solver: &'a Isam, column: RestrictedColumn },
    Exact(Covariances<'a>),
    Full { covariances: Covariances<'a>, columns: HashMap<usize, BlockColumn> },
}

impl<'a> Marginals<'a> {
    /// Column mode: solve the pose's column again, on the rows of `landmarks` (and the pose's)
    /// as well. Other modes have every entry already.
    fn restrict(&mut self, pose: Key, landmarks: &[Key]) -> Result<()> {
        if let Marginals::Column { solver, column } = self {
            let targets: Vec<usize> = landmarks.iter().map(|&k| position(solver, k)).collect::<Result<_>>()?;
            *column = RestrictedColumn::solve(solver.sqrt_information(), position(solver, pose)?, &targets);
        }
        Ok(())
    }
    /// Whether candidates are pre-gated by [`distance_lower_bound`] (the column mode, whose
    /// cross blocks cost a back-substitution over the candidates' rows).
    fn pregates(&self) -> bool {
        matches!(self, Marginals::Column { .. })
    }
    /// Σ_ab between two landmarks (zero with conservative estimates: the ML mode has no such
    /// entries); `None` in NN mode.
    fn between(&mut self, a: Key, b: Key) -> Result<Option<DMatrix<f64>>> {
        Ok(match self {
            Marginals::None => None,
            Marginals::Column { solver, .. } => {
                let r = solver.sqrt_information();
                Some(DMatrix::zeros(r.block_dim(position(solver, a)?), r.block_dim(position(solver, b)?)))
            }
            Marginals::Exact(c) => Some(c.entry(a, b)?),
            Marginals::Full { covariances, columns } => {
                let (pa, pb) = (covariances.position(a)?, covariances.position(b)?);
                Some(columns[&pb].block(covariances.sqrt_information(), pa))
            }
        })
    }
    /// Σ_xx of the pose.
    fn pose(&mut self, pose: Key) -> Result<Option<DMatrix<f64>>> {
        Ok(match self {
            Marginals::None => None,
            Marginals::Column { solver, column } => Some(column_block(solver, column, pose)?),
            Marginals::Exact(c) => Some(c.marginal(pose)?),
            Marginals::Full { covariances, columns } => {
                let p = covariances.position(pose)?;
                Some(columns[&p].block(covariances.sqrt_information(), p))
            }
        })
    }
    /// (Σ_ll, Σ_lx) of a landmark; the conservative Σ_ll is given for the ML mode.
    fn landmark(&mut self, pose: Key, landmark: Key, conservative: Option<&DMatrix<f64>>) -> Result<Option<(DMatrix<f64>, DMatrix<f64>)>> {
        Ok(match self {
            Marginals::None => None,
            Marginals::Column { solver, column } => {
                let cross = column_block(solver, column, landmark)?;
                let own = conservative.cloned().ok_or_else(|| Error::InvalidInput(format!("landmark {landmark} has no conservative covariance")))?;
                Some((own, cross))
            }
            Marginals::Exact(c) => Some((c.marginal(landmark)?, c.entry(landmark, pose)?)),
            Marginals::Full { covariances, columns } => {
                let (pl, pp) = (covariances.position(landmark)?, covariances.position(pose)?);
                let r = covariances.sqrt_information();
                Some((columns[&pl].block(r, pl), columns[&pp].block(r, pl)))
            }
        })
    }
}

impl Associator {
    /// An associator with no landmarks yet; created landmarks get keys `l0, l1, ...`.
    pub fn new(params: AssociationParams) -> Result<Associator> {
        params.validate()?;
        Ok(Associator {
            params,
            landmarks: Vec::new(),
            dropped: Vec::new(),
            next_landmark: 0,
            frame: 0,
            stats: AssociationStats::default(),
            key_character: b'l',
            pregate: true,
            candidates_scored: (0, 0),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &AssociationParams {
        &self.params
    }

    /// Counters so far.
    pub fn stats(&self) -> AssociationStats {
        AssociationStats { tentative: self.landmarks.iter().filter(|l| !l.confirmed).count(), ..self.stats }
    }

    /// The confirmed landmarks (the map), in creation order.
    pub fn landmarks(&self) -> impl Iterator<Item = Key> + '_ {
        self.landmarks.iter().filter(|l| l.confirmed).map(|l| l.key)
    }

    /// Associate one frame: `measurements` are factors on (the frame's pose, any placeholder key
    /// for the landmark) of a kind the registry can save (the built-in landmark factors, or a
    /// registered user kind) with a back-projection ([`Factor::back_projection`]); `pose` must be
    /// in the solver and in R ([`Isam::incorporate`]). Adds the decided factors (and tentative
    /// landmarks) to `solver`; the caller's next [`Isam::update`] puts them into R.
    pub fn associate(&mut self, solver: &mut Isam, pose: Key, measurements: &[Box<dyn Factor>]) -> Result<FrameAssociation> {
        let start = std::time::Instant::now();
        self.frame += 1;
        let mut out = FrameAssociation::default();
        // tentative landmarks that waited too long stop being candidates
        let (frame, limit) = (self.frame, self.params.tentative_frames);
        let expired: Vec<usize> =
            (0..self.landmarks.len()).filter(|&i| !self.landmarks[i].confirmed && frame - self.landmarks[i].frame > limit).collect();
        for i in expired.into_iter().rev() {
            let l = self.landmarks.remove(i);
            self.stats.rejected += 1;
            self.dropped.push(l.key);
            out.dropped.push(l.key);
        }
        if measurements.is_empty() {
            out.seconds = start.elapsed().as_secs_f64();
            return Ok(out);
        }
        for m in measurements {
            if m.keys().first() != Some(&pose) || m.keys().len() != 2 {
                return Err(Error::InvalidInput(format!(
                    "association: a measurement of frame {pose} must be a factor on ({pose}, landmark), got {} on {:?}",
                    m.name(),
                    m.keys()
                )));
            }
        }
        let x = solver.estimate_of(pose)?;
        let (assignment, pose_covariance) = {
            let mut marginals = self.marginals(solver, pose)?;
            let pose_covariance = marginals.pose(pose)?;
            let values: Vec<Variable> = self.landmarks.iter().map(|l| solver.estimate_of(l.key)).collect::<Result<_>>()?;
            let kinds: Vec<_> = measurements.iter().map(|m| candidate_kind(m.as_ref(), &x)).collect::<Result<_>>()?;
            let mut thresholds = Vec::with_capacity(measurements.len());
            for m in measurements {
                thresholds.push((gate::chi_square_quantile(m.dim(), self.params.gate)?, gate::chi_square_quantile(m.dim(), self.params.new_landmark_gate)?));
            }
            // (pre-gate) a candidate whose lower bound is beyond both levels for every measurement
            // cannot be matched and cannot stop a new landmark: its cross block is not needed
            let mut scored = vec![true; values.len()];
            if let (true, true, Some(sxx)) = (self.pregate, marginals.pregates(), pose_covariance.as_ref()) {
                let mut jacobians = [Vec::new(), Vec::new()];
                for (j, (l, value)) in self.landmarks.iter().zip(&values).enumerate() {
                    let Some(sll) = l.covariance.as_ref() else { continue };
                    let mut needed = false;
                    for (i, m) in measurements.iter().enumerate() {
                        if value.kind() == kinds[i] && distance::lower_bound_with(m.as_ref(), &x, value, sxx, sll, self.params.covariance_scale, &mut jacobians)?
                                <= thresholds[i].0.max(thresholds[i].1) {
                            needed = true;
                            break;
                        }
                    }
                    scored[j] = needed;
                }
                let keys: Vec<Key> = self.landmarks.iter().zip(&scored).filter(|p| *p.1).map(|p| p.0.key).collect();
                marginals.restrict(pose, &keys)?;
            }
            if !self.pregate {
                let keys: Vec<Key> = self.landmarks.iter().map(|l| l.key).collect();
                marginals.restrict(pose, &keys)?;
            }
            self.candidates_scored.0 += scored.len();
            self.candidates_scored.1 += scored.iter().filter(|&&s| s).count();
            let mut candidates: Vec<(Variable, Option<(DMatrix<f64>, DMatrix<f64>)>)> = Vec::with_capacity(self.landmarks.len());
            for ((l, value), &score) in self.landmarks.iter().zip(values).zip(&scored) {
                let joint = if score { marginals.landmark(pose, l.key, l.covariance.as_ref())? } else { None };
                candidates.push((value, joint));
            }
            // columns: the candidates, then per measurement "new landmark", then "rejected"
            let (k, c) = (measurements.len(), candidates.len());
            let cols = c + 2 * k;
            let mut cost = vec![f64::INFINITY; k * cols];
            for (i, m) in measurements.iter().enumerate() {
                let (threshold, new_threshold) = thresholds[i];
                let kind = kinds[i];
                let mut nearest = f64::INFINITY;
                for (j, (value, joint)) in candidates.iter().enumerate() {
                    if value.kind() != kind || !scored[j] {
                        continue;
                    }
                    let d2 = distance(m.as_ref(), &x, value, pose_covariance.as_ref(), joint.as_ref(), self.params.covariance_scale)?;
                    nearest = nearest.min(d2);
                    if d2 <= threshold {
                        cost[i * cols + j] = d2;
                    }
                }
                if nearest > new_threshold {
                    cost[i * cols + c + i] = threshold;
                }
                cost[i * cols + c + k + i] = 2.0 * threshold;
            }
            let mut assignment = assignment::assign(&cost, k, cols)?.0;
            if self.params.joint_compatibility {
                let ctx = JointContext { measurements, x: &x, pose_covariance: pose_covariance.as_ref(), candidates: &candidates, scale: self.params.covariance_scale };
                let keys: Vec<Key> = self.landmarks.iter().map(|l| l.key).collect();
                prune_jointly(&ctx, &mut marginals, &keys, &mut assignment, c, self.params.gate)?;
            }
            (assignment, pose_covariance)
        };
        out.seconds = start.elapsed().as_secs_f64();
        // apply the decisions
        let n = self.landmarks.len();
        for (i, &j) in assignment.iter().enumerate() {
            let m = measurements[i].as_ref();
            let decision = if j < n {
                let landmark = &mut self.landmarks[j];
                solver.add_factor(rekey(m, pose, landmark.key)?)?;
                self.stats.associated += 1;
                if landmark.confirmed {
                    Decision::Landmark(landmark.key)
                } else {
                    landmark.confirmed = true;
                    self.stats.new_landmarks += 1;
                    Decision::Confirmed(landmark.key)
                }
            } else if j < n + measurements.len() {
                let value = m
                    .back_projection(&x)
                    .ok_or_else(|| Error::InvalidInput(format!("association: a {} measurement has no back-projection to start a landmark", m.name())))??
                    .landmark;
                let covariance = match &pose_covariance {
                    Some(pc) => Some(conservative_landmark_covariance(pc, &x, m)?),
                    None => None,
                };
                let key = Key::symbol(self.key_character, self.next_landmark);
                self.next_landmark += 1;
                solver.add_variable(key, value)?;
                solver.add_factor(rekey(m, pose, key)?)?;
                self.landmarks.push(Landmark { key, covariance, confirmed: false, frame: self.frame });
                Decision::Tentative(key)
            } else {
                self.stats.rejected += 1;
                Decision::Rejected
            };
            out.decisions.push(decision);
        }
        Ok(out)
    }

    /// End of the run: every tentative landmark still unconfirmed is dropped (its measurement
    /// rejected), and every dropped one is queued for removal from `solver`
    /// ([`Isam::remove_variable`]: the next update or batch step, normally the final one, takes
    /// them out). Returns the keys removed.
    pub fn finish(&mut self, solver: &mut Isam) -> Result<Vec<Key>> {
        let unconfirmed: Vec<Key> = self.landmarks.iter().filter(|l| !l.confirmed).map(|l| l.key).collect();
        self.landmarks.retain(|l| l.confirmed);
        self.stats.rejected += unconfirmed.len();
        self.dropped.extend(unconfirmed);
        let dropped = std::mem::take(&mut self.dropped);
        for &key in &dropped {
            solver.remove_variable(key)?;
        }
        Ok(dropped)
    }

    /// Replace the landmarks' conservative covariances by their exact marginals (paper V-E: "exact
    /// values can be calculated when time permits in order to update the conservative
    /// estimates"). Needed after a relinearization (batch step), which changes the tangent spaces
    /// the stored estimates live in; the runner calls it after every batch step. No-op in NN mode.
    pub fn refresh(&mut self, solver: &Isam) -> Result<()> {
        if self.params.mode != Mode::MaximumLikelihood || self.landmarks.is_empty() {
            return Ok(());
        }
        let mut covariances = Covariances::of(solver)?;
        for l in &mut self.landmarks {
            l.covariance = Some(covariances.marginal(l.key)?);
        }
        Ok(())
    }

    fn marginals<'a>(&self, solver: &'a Isam, pose: Key) -> Result<Marginals<'a>> {
        Ok(match self.params.mode {
            Mode::NearestNeighbour => Marginals::None,
            Mode::MaximumLikelihood => {
                // (Covariances::of checks the pivots; R after a successful update has none zero)
                // the pose's rows only: the candidates' rows are added by `Marginals::restrict`
                let column = RestrictedColumn::solve(solver.sqrt_information(), position(solver, pose)?, &[]);
                Marginals::Column { solver, column }
            }
            Mode::MaximumLikelihoodExact => Marginals::Exact(Covariances::of(solver)?),
            Mode::MaximumLikelihoodFull => {
                let covariances = Covariances::of(solver)?;
                let r = covariances.sqrt_information();
                // the full inverse: every block column of Σ (all n² entries)
                let columns = (0..r.len()).map(|p| (p, BlockColumn::solve(r, p))).collect();
                Marginals::Full { covariances, columns }
            }
        })
    }
}

/// The fraction of measurements whose landmark agrees with a reference labelling (a file's ids, or
/// a simulator's truth) under the best one-to-one relabelling of ours to the reference's: `pairs`
/// holds per measurement (reference landmark, ours or `None` when rejected). The relabelling is
/// itself an assignment problem (maximum matched counts, [`assignment::assign`]). 1 for no
/// measurements.
pub fn agreement(pairs: &[(Key, Option<Key>)]) -> f64 {
    relabelling(pairs).1
}

/// Our landmarks and the reference's in `pairs` (reference, ours), each sorted and distinct.
fn landmark_sets(pairs: &[(Key, Option<Key>)]) -> (Vec<Key>, Vec<Key>) {
    let mut ours: Vec<Key> = pairs.iter().filter_map(|p| p.1).collect();
    ours.sort_unstable();
    ours.dedup();
    let mut reference: Vec<Key> = pairs.iter().map(|p| p.0).collect();
    reference.sort_unstable();
    reference.dedup();
    (ours, reference)
}

/// The best one-to-one relabelling of `pairs`' landmarks (ours → reference) and the agreement it
/// gives (see [`agreement`]).
pub fn relabelling(pairs: &[(Key, Option<Key>)]) -> (HashMap<Key, Key>, f64) {
    if pairs.is_empty() {
        return (HashMap::new(), 1.0);
    }
    let (ours, reference) = landmark_sets(pairs);
    // counts[i][j]: measurements of reference landmark j that we gave to our landmark i. The
    // assignment runs with the smaller side as rows (O(rows² cols)); a pair of zero count is a
    // non-match, so no dummy columns are needed.
    let mut counts = vec![0.0; ours.len() * reference.len()];
    for &(r, o) in pairs {
        if let Some(o) = o {
            if let (Ok(i), Ok(j)) = (ours.binary_search(&o), reference.binary_search(&r)) {
                counts[i * reference.len() + j] -= 1.0;
            }
        }
    }
    let ours_are_rows = ours.len() <= reference.len();
    let (rows, cols) = if ours_are_rows { (ours.len(), reference.len()) } else { (reference.len(), ours.len()) };
    let cost: Vec<f64> = if ours_are_rows {
        counts
    } else {
        (0..rows).flat_map(|j| (0..cols).map(move |i| (i, j))).map(|(i, j)| counts[i * reference.len() + j]).collect()
    };
    let (columns, total) = assignment::assign(&cost, rows, cols).unwrap_or_else(|_| (Vec::new(), 0.0));
    let mut map = HashMap::new();
    for (row, &col) in columns.iter().enumerate() {
        let (i, j) = if ours_are_rows { (row, col) } else { (col, row) };
        if cost[row * cols + col] < 0.0 {
            map.insert(ours[i], reference[j]);
        }
    }
    (map, -total / pairs.len() as f64)
}

/// Association decisions scored against a known truth (a simulator's, [`crate::simulation`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Accuracy {
    /// Measurements of true landmarks associated with the landmark that, under the best
    /// one-to-one relabelling of ours to the true ones, is theirs.
    pub correct: usize,
    /// Measurements of true landmarks associated with another landmark.
    pub wrong: usize,
    /// Measurements of true landmarks rejected.
    pub missed: usize,
    /// Spurious measurements rejected.
    pub spurious_rejected: usize,
    /// Spurious measurements associated with a landmark.
    pub spurious_accepted: usize,
    /// Landmarks created.
    pub landmarks_created: usize,
    /// True landmarks measured.
    pub true_landmarks: usize,
}

/// Score `pairs`: per measurement, its true landmark (`None` for a spurious one) and ours
/// (`None`: rejected).
pub fn accuracy(pairs: &[(Option<Key>, Option<Key>)]) -> Accuracy {
    let real: Vec<(Key, Option<Key>)> = pairs.iter().filter_map(|&(t, o)| t.map(|t| (t, o))).collect();
    let (map, _) = relabelling(&real);
    let mut a = Accuracy::default();
    for &(t, o) in pairs {
        match (t, o) {
            (Some(t), Some(o)) if map.get(&o) == Some(&t) => a.correct += 1,
            (Some(_), Some(_)) => a.wrong += 1,
            (Some(_), None) => a.missed += 1,
            (None, None) => a.spurious_rejected += 1,
            (None, Some(_)) => a.spurious_accepted += 1,
        }
    }
    let mut ours: Vec<Key> = pairs.iter().filter_map(|p| p.1).collect();
    ours.sort_unstable();
    ours.dedup();
    a.landmarks_created = ours.len();
    let mut truth: Vec<Key> = real.iter().map(|p| p.0).collect();
    truth.sort_unstable();
    truth.dedup();
    a.true_landmarks = truth.len();
    a
}

/// Σ_{key,p} from a restricted column: an error if `key`'s row was not solved.
fn column_block(solver: &Isam, column: &RestrictedColumn, key: Key) -> Result<DMatrix<f64>> {
    column.block(solver.sqrt_information(), position(solver, key)?).ok_or_else(|| Error::key(key, "is not among the rows of the restricted block column"))
}

/// The position in R of `key`.
fn position(solver: &Isam, key: Key) -> Result<usize> {
    let v = solver.graph().index_of(key).ok_or_else(|| Error::key(key, "is not a variable"))?;
    solver.ordering().position.get(v).copied().filter(|&p| p < solver.sqrt_information().len()).ok_or_else(|| Error::key(key, "is not in R"))
}

/// What the joint test needs of a frame.
struct JointContext<'a> {
    measurements: &'a [Box<dyn Factor>],
    x: &'a Variable,
    pose_covariance: Option<&'a DMatrix<f64>>,
    candidates: &'a [(Variable, Option<(DMatrix<f64>, DMatrix<f64>)>)],
    scale: f64,
}

/// The joint squared distance of the matches `pairs` (measurement, candidate): the stacked
/// innovations against J Σ Jᵀ + Γ over the pose and the matched landmarks. `None` when the joint
/// covariance is not positive definite (the test is then skipped).
fn joint_distance(ctx: &JointContext<'_>, marginals: &mut Marginals<'_>, keys: &[Key], pairs: &[(usize, usize)]) -> Result<Option<f64>> {
    let Some(sxx) = ctx.pose_covariance else { return Ok(None) };
    let dx = ctx.x.dim();
    // columns: pose, then each matched landmark
    let dims: Vec<usize> = pairs.iter().map(|&(_, j)| ctx.candidates[j].0.dim()).collect();
    let mut offsets = vec![dx];
    for d in &dims {
        offsets.push(offsets.last().copied().unwrap_or(dx) + d);
    }
    let n = *offsets.last().unwrap_or(&dx);
    let mut sigma = DMatrix::zeros(n, n);
    sigma.view_mut((0, 0), (dx, dx)).copy_from(sxx);
    for (a, &(_, ja)) in pairs.iter().enumerate() {
        let Some((sll, slx)) = &ctx.candidates[ja].1 else { return Ok(None) };
        let oa = offsets[a];
        sigma.view_mut((oa, oa), (dims[a], dims[a])).copy_from(sll);
        sigma.view_mut((oa, 0), (dims[a], dx)).copy_from(slx);
        sigma.view_mut((0, oa), (dx, dims[a])).copy_from(&slx.transpose());
        for (b, &(_, jb)) in pairs.iter().enumerate().skip(a + 1) {
            let Some(sab) = marginals.between(keys[ja], keys[jb])? else { return Ok(None) };
            let ob = offsets[b];
            sigma.view_mut((oa, ob), (dims[a], dims[b])).copy_from(&sab);
            sigma.view_mut((ob, oa), (dims[b], dims[a])).copy_from(&sab.transpose());
        }
    }
    let rows: usize = pairs.iter().map(|&(i, _)| ctx.measurements[i].dim()).sum();
    let (mut jac, mut e, mut gamma) = (DMatrix::zeros(rows, n), DVector::zeros(rows), DMatrix::zeros(rows, rows));
    let mut r0 = 0;
    for (a, &(i, j)) in pairs.iter().enumerate() {
        let m = ctx.measurements[i].as_ref();
        let (rows_i, dl) = (m.dim(), dims[a]);
        let mut blocks = vec![vec![0.0; rows_i * dx], vec![0.0; rows_i * dl]];
        let err = m.error(&[ctx.x, &ctx.candidates[j].0], Some(&mut blocks))?;
        jac.view_mut((r0, 0), (rows_i, dx)).copy_from(&DMatrix::from_row_slice(rows_i, dx, &blocks[0]));
        jac.view_mut((r0, offsets[a]), (rows_i, dl)).copy_from(&DMatrix::from_row_slice(rows_i, dl, &blocks[1]));
        e.rows_mut(r0, rows_i).copy_from(&DVector::from_vec(err));
        gamma.view_mut((r0, r0), (rows_i, rows_i)).copy_from(&m.noise().covariance());
        r0 += rows_i;
    }
    let xi = &jac * sigma * jac.transpose() * ctx.scale + gamma;
    Ok(nalgebra::Cholesky::new(xi).map(|c| e.dot(&c.solve(&e))))
}

/// Drop matches (to "rejected") until the frame's matched measurements are jointly compatible
/// at `gate` confidence (see [`AssociationParams::joint_compatibility`]). Columns below
/// `candidates` in `assignment` are matches; the rejected column of measurement i is
/// `candidates + measurements + i`.
fn prune_jointly(
    ctx: &JointContext<'_>,
    marginals: &mut Marginals<'_>,
    keys: &[Key],
    assignment: &mut [usize],
    candidates: usize,
    gate: f64,
) -> Result<()> {
    loop {
        let pairs: Vec<(usize, usize)> = assignment.iter().enumerate().filter(|&(_, &j)| j < candidates).map(|(i, &j)| (i, j)).collect();
        if pairs.len() < 2 {
            return Ok(());
        }
        let rows: usize = pairs.iter().map(|&(i, _)| ctx.measurements[i].dim()).sum();
        let Some(d2) = joint_distance(ctx, marginals, keys, &pairs)? else { return Ok(()) };
        if d2 <= gate::chi_square_quantile(rows, gate)? {
            return Ok(());
        }
        // drop the match whose removal leaves the smallest joint distance (relative to its gate)
        let mut best: Option<(f64, usize)> = None;
        for drop in 0..pairs.len() {
            let rest: Vec<(usize, usize)> = pairs.iter().enumerate().filter(|&(q, _)| q != drop).map(|(_, &p)| p).collect();
            let rest_rows: usize = rest.iter().map(|&(i, _)| ctx.measurements[i].dim()).sum();
            let Some(d) = joint_distance(ctx, marginals, keys, &rest)? else { continue };
            let ratio = d / gate::chi_square_quantile(rest_rows, gate)?;
            if best.is_none_or(|(b, _)| ratio < b) {
                best = Some((ratio, drop));
            }
        }
        let Some((_, drop)) = best else { return Ok(()) };
        let i = pairs[drop].0;
        assignment[i] = candidates + ctx.measurements.len() + i;
    }
}

/// The kind of landmark a measurement observes (that of its back-projection).
fn candidate_kind(m: &dyn Factor, pose: &Variable) -> Result<crate::values::VariableKind> {
    let projection = m
        .back_projection(pose)
        .ok_or_else(|| Error::InvalidInput(format!("association: a {} measurement has no back-projection", m.name())))??;
    Ok(projection.landmark.kind())
}

/// `factor` with its keys replaced by (pose, landmark), through the kind registry.
fn rekey(factor: &dyn Factor, pose: Key, landmark: Key) -> Result<Box<dyn Factor>> {
    let mut saved = registry::save_factor(factor)?;
    saved.keys = vec![pose.0, landmark.0];
    registry::load_factor(&saved)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agreement_is_invariant_to_relabelling_and_counts_rejections() {
        let (a, b, c) = (Key::landmark(1), Key::landmark(2), Key::landmark(3));
        let (x, y) = (Key::symbol(b'm', 7), Key::symbol(b'm', 9));
        // ours x = their a (3 times), y = their b (1 of 2), one rejected
        let pairs = [(a, Some(x)), (a, Some(x)), (a, Some(x)), (b, Some(y)), (b, Some(x)), (c, None)];
        assert!((agreement(&pairs) - 4.0 / 6.0).abs() < 1e-12);
        let (map, _) = relabelling(&pairs);
        assert_eq!(map[&x], a);
        assert_eq!(map[&y], b);
        assert_eq!(agreement(&[]), 1.0);
        assert_eq!(agreement(&[(a, None)]), 0.0);
    }

    /// The most measurements any one-to-one relabelling of `ours` to `reference` agrees on.
    fn brute_force_agreement(pairs: &[(Key, Option<Key>)], ours: &[Key], reference: &[Key], used: &mut Vec<bool>, map: &mut Vec<Option<Key>>) -> usize {
        if map.len() == ours.len() {
            return pairs.iter().filter(|&&(r, o)| o.is_some_and(|o| map[ours.iter().position(|&k| k == o).unwrap()] == Some(r))).count();
        }
        map.push(None);
        let mut best = brute_force_agreement(pairs, ours, reference, used, map);
        for j in 0..reference.len() {
            if !used[j] {
                used[j] = true;
                *map.last_mut().unwrap() = Some(reference[j]);
                best = best.max(brute_force_agreement(pairs, ours, reference, used, map));
                used[j] = false;
            }
        }
        map.pop();
        best
    }

    #[test]
    fn agreement_matches_brute_force_on_random_labellings() {
        let mut rng = crate::testing::Rng::new(21);
        for trial in 0..300 {
            let (n_ours, n_ref) = (1 + rng.below(5), 1 + rng.below(5));
            let pairs: Vec<(Key, Option<Key>)> = (0..1 + rng.below(14))
                .map(|_| (Key::landmark(rng.below(n_ref) as u64), if rng.chance(0.15) { None } else { Some(Key::symbol(b'm', rng.below(n_ours) as u64)) }))
                .collect();
            let (ours, reference) = landmark_sets(&pairs);
            let best = brute_force_agreement(&pairs, &ours, &reference, &mut vec![false; reference.len()], &mut Vec::new());
            let (map, got) = relabelling(&pairs);
            assert!((got - best as f64 / pairs.len() as f64).abs() < 1e-12, "trial {trial}: {got} vs brute force {best} of {}", pairs.len());
            // the map is one-to-one and scores what it claims
            let mut targets: Vec<Key> = map.values().copied().collect();
            targets.sort_unstable();
            targets.dedup();
            assert_eq!(targets.len(), map.len());
            assert_eq!(pairs.iter().filter(|&&(r, o)| o.and_then(|o| map.get(&o)) == Some(&r)).count(), best);
        }
    }

    #[test]
    fn mode_names_round_trip() {
        for m in Mode::ALL {
            assert_eq!(m.name().parse::<Mode>().unwrap(), m);
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{}\"", m.name()));
        }
        assert!("xx".parse::<Mode>().unwrap_err().to_string().contains("ml-exact"));
    }
}
