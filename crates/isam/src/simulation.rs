//! Simulated 2D SLAM datasets with ground truth: the scenarios of the iSAM paper (Kaess,
//! Ranganathan, Dellaert, T-RO 2008) as iSAM text, for benchmarks and for data association.
//!
//! [`simulate`] turns [`SimulationParams`] into a [`Simulation`]: the dataset text (the iSAM text
//! format of [`crate::io::isam_text`], `ODOMETRY i j dx dy dθ` + 6 and `LANDMARK i l dx dy` + 3
//! square-root-information numbers, row first) and its [`Truth`] (true poses, true landmark
//! positions, and the true source of every `LANDMARK` line). The same parameters give the same
//! bytes: every draw comes from [`crate::testing::Rng`] seeded by [`SimulationParams::seed`].
//!
//! # Scenarios ([`Scenario`])
//!
//! - [`Scenario::Loop`] (Table I, paper V-E): a circle of radius 40 m traversed once, counter-clockwise
//!   from the origin, the last pose back on the first; 500 poses (0.50 m apart) and 240 landmarks by
//!   default.
//! - [`Scenario::Eight`] (Fig. 5, paper IV-A): an 8 of two circles of radius 20 m touching at the
//!   origin, traversed twice, ending on the start; 800 poses (0.63 m apart) and 200 landmarks by
//!   default.
//! - [`Scenario::Exploration`] (Fig. 4, paper III-A): a path that never returns, `y = 5 (1 − cos(2π x / 100))`
//!   with poses 1 m apart in x; 10 000 poses and one landmark per two poses by default.
//! - [`Scenario::Manhattan`] (paper V-B, like Olson's Manhattan world): a random walk on a 1 m grid
//!   with 90° turns inside a square of side ≈ 0.55 √N cells centred on the start, odometry between
//!   consecutive poses, and a loop closure (`ODOMETRY j i`, j older) to an earlier pose at the same
//!   cell with probability 0.9 whenever the walk revisits a cell: about 0.6 loop closures per pose,
//!   as in the bundled `manhattanOlson3500.txt` (2099 for 3500 poses). 3500 poses by default, no
//!   landmarks.
//!
//! Landmarks (all but Manhattan) lie along one traversal of the path, uniformly in arc length, at a
//! lateral distance between 1 m and 6 m on either side; a pose measures every landmark within the
//! sensor range (8 m, all around), in landmark-id order. Pose 0 is at the origin with heading 0
//! (where the readers put the gauge prior), so estimates and truth share a frame.
//!
//! # Noise model (defaults in [`SimulationParams::new`])
//!
//! - Odometry and loop closures: z = (t_rel + n_t, θ_rel + n_θ) with rel = x_i⁻¹ x_j the true
//!   relative pose (its translation in the frame of the older pose), n_t ~ N(0, σ_t² I₂) with
//!   σ_t = 0.05 m, n_θ ~ N(0, σ_θ²) with σ_θ = 0.02 rad; written with S = diag(1/σ_t, 1/σ_t, 1/σ_θ),
//!   exactly iSAM's error model, so the chi2 of the true solution has its expected value.
//! - Landmarks (Cartesian, in the frame of the pose): z = R_iᵀ(l − t_i) + n, n ~ N(0, σ_l² I₂) with
//!   σ_l = 0.1 m, S = diag(1/σ_l, 1/σ_l).
//! - Spurious measurements: each landmark measurement is replaced with probability
//!   [`SimulationParams::spurious`] (0.03 by default, the paper's 3%) by a point uniform in the
//!   sensor disc, written with a fresh landmark id (from the number of landmarks up, never used
//!   again) and marked spurious in the truth.
//!
//! Measurements are written with 6 decimals. Range-bearing measurements are not simulated: the iSAM
//! text format has no range-bearing record to read them back.

use crate::error::{Error, Result};
use crate::geometry::{Point2, Pose2};
use crate::key::Key;
use crate::testing::Rng;
use crate::values::Values;
use std::collections::HashMap;
use std::f64::consts::PI;
use std::fmt::Write;

/// The simulated environment and trajectory (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Scenario {
    /// One loop with landmarks (Table I).
    Loop,
    /// An 8-loop traversed twice, with landmarks (Fig. 5).
    Eight,
    /// A linear exploration task with landmarks (Fig. 4).
    Exploration,
    /// A Manhattan-world pose graph (odometry and loop closures, no landmarks).
    Manhattan,
}

impl Scenario {
    /// All scenarios.
    pub const ALL: [Scenario; 4] = [Scenario::Loop, Scenario::Eight, Scenario::Exploration, Scenario::Manhattan];

    /// "loop", "eight", "exploration" or "manhattan".
    pub const fn name(self) -> &'static str {
        match self {
            Scenario::Loop => "loop",
            Scenario::Eight => "eight",
            Scenario::Exploration => "exploration",
            Scenario::Manhattan => "manhattan",
        }
    }

    /// Default number of poses: 500, 800, 10 000, 3500.
    pub const fn default_poses(self) -> usize {
        match self {
            Scenario::Loop => 500,
            Scenario::Eight => 800,
            Scenario::Exploration => 10_000,
            Scenario::Manhattan => 3500,
        }
    }

    /// Default number of landmarks for `poses` poses: 240 (loop), 200 (eight), poses / 2
    /// (exploration), 0 (manhattan).
    pub const fn default_landmarks(self, poses: usize) -> usize {
        match self {
            Scenario::Loop => 240,
            Scenario::Eight => 200,
            Scenario::Exploration => poses / 2,
            Scenario::Manhattan => 0,
        }
    }

    /// Whether the scenario has landmarks (all but Manhattan).
    pub const fn has_landmarks(self) -> bool {
        !matches!(self, Scenario::Manhattan)
    }
}

impl std::fmt::Display for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Scenario {
    type Err = Error;
    fn from_str(s: &str) -> Result<Scenario> {
        Scenario::ALL.into_iter().find(|c| c.name() == s).ok_or_else(|| Error::InvalidParameter {
            name: "scenario",
            message: format!("unknown scenario `{s}` (loop, eight, exploration, manhattan)"),
        })
    }
}

/// What to simulate. `None` fields take the scenario's default; set fields a scenario cannot use
/// (`landmarks` or `spurious` for Manhattan) are an error of [`simulate`].
#[derive(Clone, Debug, PartialEq)]
pub struct SimulationParams {
    /// The scenario.
    pub scenario: Scenario,
    /// Number of poses (at least 2); default [`Scenario::default_poses`].
    pub poses: Option<usize>,
    /// Number of true landmarks; default [`Scenario::default_landmarks`].
    pub landmarks: Option<usize>,
    /// Fraction in [0, 1) of the landmark measurements replaced by spurious ones; default 0.03
    /// (0 for Manhattan, which has none).
    pub spurious: Option<f64>,
    /// Seed of every random draw.
    pub seed: u64,
    /// Sensor range in meters (landmarks within it are measured): 8.
    pub sensor_range: f64,
    /// Standard deviation of odometry and loop-closure translations (m): 0.05.
    pub odometry_sigma_xy: f64,
    /// Standard deviation of odometry and loop-closure rotations (rad): 0.02.
    pub odometry_sigma_theta: f64,
    /// Standard deviation of each Cartesian landmark coordinate (m): 0.1.
    pub landmark_sigma: f64,
}

/// The default spurious fraction (the paper's 3%).
pub const DEFAULT_SPURIOUS: f64 = 0.03;

impl SimulationParams {
    /// The defaults of `scenario`, seed 0 (see the module docs).
    pub fn new(scenario: Scenario) -> SimulationParams {
        SimulationParams {
            scenario,
            poses: None,
            landmarks: None,
            spurious: None,
            seed: 0,
            sensor_range: 8.0,
            odometry_sigma_xy: 0.05,
            odometry_sigma_theta: 0.02,
            landmark_sigma: 0.1,
        }
    }

    /// The number of poses simulated.
    pub fn num_poses(&self) -> usize {
        self.poses.unwrap_or(self.scenario.default_poses())
    }

    /// The number of true landmarks simulated.
    pub fn num_landmarks(&self) -> usize {
        self.landmarks.unwrap_or(self.scenario.default_landmarks(self.num_poses()))
    }

    /// The spurious fraction used.
    pub fn spurious_fraction(&self) -> f64 {
        self.spurious.unwrap_or(if self.scenario.has_landmarks() { DEFAULT_SPURIOUS } else { 0.0 })
    }

    /// Check the parameters: at least 2 poses, positive finite range and sigmas, spurious in
    /// [0, 1), no landmarks or spurious fraction for Manhattan.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &'static str, message: String| Err(Error::InvalidParameter { name, message });
        if !self.scenario.has_landmarks() {
            if self.landmarks.is_some() {
                return bad("landmarks", format!("the {} scenario is a pose graph without landmarks", self.scenario));
            }
            if self.spurious.is_some() {
                return bad("spurious", format!("the {} scenario has no landmark measurements to make spurious", self.scenario));
            }
        }
        if self.num_poses() < 2 {
            return bad("poses", format!("at least 2 poses are needed, got {}", self.num_poses()));
        }
        let s = self.spurious_fraction();
        if !(0.0..1.0).contains(&s) {
            return bad("spurious", format!("a fraction in [0, 1) is needed, got {s}"));
        }
        for (name, v) in [
            ("sensor_range", self.sensor_range),
            ("odometry_sigma_xy", self.odometry_sigma_xy),
            ("odometry_sigma_theta", self.odometry_sigma_theta),
            ("landmark_sigma", self.landmark_sigma),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, format!("a positive finite value is needed, got {v}"));
            }
        }
        Ok(())
    }
}

/// Where a landmark measurement of the dataset came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// The true landmark with this id (the id written in the dataset).
    Landmark(u64),
    /// A random measurement (its id in the dataset is a fresh one, used only there).
    Spurious,
}

/// The truth of one `LANDMARK` line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MeasurementTruth {
    /// 1-based line number of the `LANDMARK` record in the dataset text.
    pub line: usize,
    /// The measured landmark, or spurious.
    pub source: Source,
}

/// Ground truth of a simulated dataset, and its text format (`FILE.truth` of `isam simulate`):
///
/// ```text
/// # comment lines start with '#'
/// POSE i x y theta            true pose i (theta in radians, in (-π, π])
/// POINT j x y                 true position of landmark j (all true landmarks, seen or not)
/// MEASUREMENT line j          the LANDMARK record on 1-based line `line` of the dataset measures landmark j
/// MEASUREMENT line spurious   ... is a random measurement (its landmark id is used nowhere else)
/// ```
///
/// One `MEASUREMENT` line per `LANDMARK` record, in file order. Numbers are written in Rust's
/// shortest round-trip form, so [`Truth::parse`] gives back the exact values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Truth {
    /// True poses by id (0, 1, ...).
    pub poses: Vec<Pose2>,
    /// True landmark positions by id (0, 1, ...).
    pub points: Vec<Point2>,
    /// The source of every `LANDMARK` line, in file order.
    pub measurements: Vec<MeasurementTruth>,
}

impl Truth {
    /// The truth as text (the format above), starting with the comment `header` lines if any.
    pub fn to_text(&self, header: &str) -> String {
        let mut out = String::with_capacity(40 * (self.poses.len() + self.points.len() + self.measurements.len()));
        for line in header.lines() {
            let _ = writeln!(out, "# {line}");
        }
        for (i, p) in self.poses.iter().enumerate() {
            let _ = writeln!(out, "POSE {i} {} {} {}", p.x(), p.y(), p.theta());
        }
        for (j, l) in self.points.iter().enumerate() {
            let _ = writeln!(out, "POINT {j} {} {}", l.x, l.y);
        }
        for m in &self.measurements {
            match m.source {
                Source::Landmark(j) => writeln!(out, "MEASUREMENT {} {j}", m.line),
                Source::Spurious => writeln!(out, "MEASUREMENT {} spurious", m.line),
            }
            .unwrap_or(());
        }
        out
    }

    /// Read the text format above. Ids must be consecutive from 0 in each of POSE and POINT.
    pub fn parse(text: &str) -> Result<Truth> {
        let mut truth = Truth::default();
        for (n, line) in text.lines().enumerate() {
            let err = |m: &str| Error::Parse { file: "<truth>".into(), line: n + 1, message: m.to_string() };
            let t: Vec<&str> = line.split_ascii_whitespace().collect();
            let Some(&name) = t.first() else { continue };
            if name.starts_with('#') {
                continue;
            }
            let num = |k: usize| -> Result<f64> {
                t.get(k).and_then(|s| s.parse::<f64>().ok()).ok_or_else(|| err("expected a number"))
            };
            let id = |k: usize| -> Result<u64> {
                t.get(k).and_then(|s| s.parse::<u64>().ok()).ok_or_else(|| err("expected an id"))
            };
            match (name, t.len()) {
                ("POSE", 5) => {
                    if id(1)? != truth.poses.len() as u64 {
                        return Err(err("POSE ids must be consecutive from 0"));
                    }
                    truth.poses.push(Pose2::new(num(2)?, num(3)?, num(4)?));
                }
                ("POINT", 4) => {
                    if id(1)? != truth.points.len() as u64 {
                        return Err(err("POINT ids must be consecutive from 0"));
                    }
                    truth.points.push(Point2::new(num(2)?, num(3)?));
                }
                ("MEASUREMENT", 3) => {
                    let line = id(1)? as usize;
                    let source = if t[2] == "spurious" { Source::Spurious } else { Source::Landmark(id(2)?) };
                    truth.measurements.push(MeasurementTruth { line, source });
                }
                _ => return Err(err("expected `POSE i x y theta`, `POINT j x y` or `MEASUREMENT line j|spurious`")),
            }
        }
        Ok(truth)
    }

    /// The true poses ([`Key::pose`]) and landmark positions ([`Key::landmark`]) as values, for
    /// [`crate::evaluation::trajectory_error`] and comparisons with an estimate.
    pub fn values(&self) -> Values {
        let mut values = Values::new();
        for (i, p) in self.poses.iter().enumerate() {
            let _ = values.insert(Key::pose(i as u64), *p);
        }
        for (j, l) in self.points.iter().enumerate() {
            let _ = values.insert(Key::landmark(j as u64), *l);
        }
        values
    }

    /// Number of spurious measurements.
    pub fn num_spurious(&self) -> usize {
        self.measurements.iter().filter(|m| m.source == Source::Spurious).count()
    }
}

/// A simulated dataset: the iSAM text and its ground truth.
#[derive(Clone, Debug)]
pub struct Simulation {
    /// The dataset as iSAM text (one `#` comment line with the parameters, then the records).
    pub text: String,
    /// The ground truth.
    pub truth: Truth,
    /// Number of loop closures (`ODOMETRY j i` with j < i − 1; Manhattan only).
    pub loop_closures: usize,
    /// The parameters, as one line (also the dataset's first comment line).
    pub description: String,
}

impl Simulation {
    /// The truth in its text format ([`Truth`]), headed by the parameters.
    pub fn truth_text(&self) -> String {
        self.truth.to_text(&format!("{}\nPOSE i x y theta | POINT j x y | MEASUREMENT line j | MEASUREMENT line spurious", self.description))
    }
}

/// Simulate a dataset (see the module docs). Errors: [`SimulationParams::validate`].
pub fn simulate(params: &SimulationParams) -> Result<Simulation> {
    params.validate()?;
    let description = format!(
        "isam simulate {} --poses {} --landmarks {} --spurious {} --seed {}; sensor range {} m; sigmas: odometry {} m {} rad, landmark {} m",
        params.scenario,
        params.num_poses(),
        params.num_landmarks(),
        params.spurious_fraction(),
        params.seed,
        params.sensor_range,
        params.odometry_sigma_xy,
        params.odometry_sigma_theta,
        params.landmark_sigma
    );
    // Independent streams, so that e.g. the spurious fraction does not change the trajectory.
    let mut master = Rng::new(params.seed);
    let mut world = Rng::new(master.next_u64());
    let mut motion = Rng::new(master.next_u64());
    let mut sensing = Rng::new(master.next_u64());

    let (poses, closures) = match params.scenario {
        Scenario::Manhattan => manhattan_walk(params.num_poses(), &mut world),
        s => (path_poses(s, params.num_poses()), Vec::new()),
    };
    let points = match params.scenario {
        Scenario::Manhattan => Vec::new(),
        s => place_landmarks(s, params.num_landmarks(), path_extent(s, params.num_poses()).0, &mut world),
    };

    let mut w = Writer { text: String::new(), line: 0 };
    w.push(&format!("# {description}"));
    let odometry_sqrt = format!(
        "{} 0 0 {} 0 {}",
        1.0 / params.odometry_sigma_xy,
        1.0 / params.odometry_sigma_xy,
        1.0 / params.odometry_sigma_theta
    );
    let landmark_sqrt = format!("{} 0 {}", 1.0 / params.landmark_sigma, 1.0 / params.landmark_sigma);
    let grid = Grid::new(&points, params.sensor_range);
    let range2 = params.sensor_range * params.sensor_range;
    let spurious = params.spurious_fraction();
    let mut next_spurious = points.len() as u64;
    let mut measurements = Vec::new();
    let mut closure_at = 0;
    let mut visible = Vec::new();
    for (i, pose) in poses.iter().enumerate() {
        if i > 0 {
            write_between(&mut w, i - 1, i, &poses[i - 1], pose, params, &mut motion, &odometry_sqrt);
            while closure_at < closures.len() && closures[closure_at].1 == i {
                let j = closures[closure_at].0;
                write_between(&mut w, j, i, &poses[j], pose, params, &mut motion, &odometry_sqrt);
                closure_at += 1;
            }
        }
        grid.within(&points, &pose.translation, range2, &mut visible);
        for &l in &visible {
            let (id, z, source) = if spurious > 0.0 && sensing.chance(spurious) {
                let r = params.sensor_range * sensing.unit().sqrt();
                let phi = sensing.uniform(-PI, PI);
                let id = next_spurious;
                next_spurious += 1;
                (id, Point2::new(r * phi.cos(), r * phi.sin()), Source::Spurious)
            } else {
                let q = pose.transform_to(&points[l]);
                let n = (sensing.normal(), sensing.normal());
                let z = Point2::new(q.x + params.landmark_sigma * n.0, q.y + params.landmark_sigma * n.1);
                (l as u64, z, Source::Landmark(l as u64))
            };
            w.push(&format!("LANDMARK {i} {id} {:.6} {:.6} {landmark_sqrt}", z.x, z.y));
            measurements.push(MeasurementTruth { line: w.line, source });
        }
    }
    Ok(Simulation { text: w.text, truth: Truth { poses, points, measurements }, loop_closures: closures.len(), description })
}

/// Dataset text with the current 1-based line number.
struct Writer {
    text: String,
    line: usize,
}

impl Writer {
    fn push(&mut self, record: &str) {
        self.text.push_str(record);
        self.text.push('\n');
        self.line += 1;
    }
}

/// `ODOMETRY i j` of the noisy relative pose x_i⁻¹ x_j.
#[allow(clippy::too_many_arguments)]
fn write_between(w: &mut Writer, i: usize, j: usize, a: &Pose2, b: &Pose2, params: &SimulationParams, rng: &mut Rng, sqrt: &str) {
    let rel = a.between(b);
    let dx = rel.x() + params.odometry_sigma_xy * rng.normal();
    let dy = rel.y() + params.odometry_sigma_xy * rng.normal();
    let dt = Pose2::new(0.0, 0.0, rel.theta() + params.odometry_sigma_theta * rng.normal()).theta();
    w.push(&format!("ODOMETRY {i} {j} {dx:.6} {dy:.6} {dt:.6} {sqrt}"));
}

/// Radius of the loop (m).
const LOOP_RADIUS: f64 = 40.0;
/// Radius of each circle of the 8 (m).
const EIGHT_RADIUS: f64 = 20.0;
/// Exploration: amplitude and wavelength of the meander, pose spacing in x (m).
const MEANDER_AMPLITUDE: f64 = 5.0;
const MEANDER_WAVELENGTH: f64 = 100.0;
const EXPLORATION_STEP: f64 = 1.0;
/// Landmarks lie between these lateral distances from the path (m).
const LANDMARK_MIN_OFFSET: f64 = 1.0;
const LANDMARK_MAX_OFFSET: f64 = 6.0;

/// Point of a circle of radius r through the origin, heading +x there, after arc length s; turning
/// left (`sign` 1, centre (0, r)) or right (`sign` −1, centre (0, −r)).
fn circle(r: f64, s: f64, sign: f64) -> (f64, f64, f64) {
    let a = s / r;
    (r * a.sin(), sign * r * (1.0 - a.cos()), sign * a)
}

/// The path of a landmark scenario at parameter s: (x, y, heading). s is arc length for the loop
/// and the 8 (periodic), x for the exploration.
fn path_at(scenario: Scenario, s: f64) -> (f64, f64, f64) {
    match scenario {
        Scenario::Loop => circle(LOOP_RADIUS, s, 1.0),
        Scenario::Eight => {
            let c = 2.0 * PI * EIGHT_RADIUS;
            let s = s.rem_euclid(2.0 * c);
            if s < c {
                circle(EIGHT_RADIUS, s, 1.0)
            } else {
                circle(EIGHT_RADIUS, s - c, -1.0)
            }
        }
        Scenario::Exploration | Scenario::Manhattan => {
            let k = 2.0 * PI / MEANDER_WAVELENGTH;
            let y = MEANDER_AMPLITUDE * (1.0 - (k * s).cos());
            let slope = MEANDER_AMPLITUDE * k * (k * s).sin();
            (s, y, slope.atan())
        }
    }
}

/// The parameter range of one traversal of the path by `n` poses: (length of one traversal, the
/// parameter step between poses).
fn path_extent(scenario: Scenario, n: usize) -> (f64, f64) {
    match scenario {
        Scenario::Loop => {
            let c = 2.0 * PI * LOOP_RADIUS;
            (c, c / (n - 1) as f64)
        }
        Scenario::Eight => {
            let c = 4.0 * PI * EIGHT_RADIUS;
            (c, 2.0 * c / (n - 1) as f64)
        }
        Scenario::Exploration | Scenario::Manhattan => (EXPLORATION_STEP * (n - 1) as f64, EXPLORATION_STEP),
    }
}

fn path_poses(scenario: Scenario, n: usize) -> Vec<Pose2> {
    let (_, step) = path_extent(scenario, n);
    (0..n)
        .map(|k| {
            let (x, y, t) = path_at(scenario, k as f64 * step);
            // the closing pose of a loop exactly on the start (no rounding residue)
            if k == n - 1 && scenario != Scenario::Exploration {
                Pose2::IDENTITY
            } else {
                Pose2::new(x, y, t)
            }
        })
        .collect()
}

/// `count` landmarks along one traversal (parameter in [0, `length`)) of the path.
fn place_landmarks(scenario: Scenario, count: usize, length: f64, rng: &mut Rng) -> Vec<Point2> {
    (0..count)
        .map(|_| {
            let s = rng.uniform(0.0, length);
            let d = rng.uniform(LANDMARK_MIN_OFFSET, LANDMARK_MAX_OFFSET) * if rng.chance(0.5) { 1.0 } else { -1.0 };
            let (x, y, t) = path_at(scenario, s);
            Point2::new(x - d * t.sin(), y + d * t.cos())
        })
        .collect()
}

/// A uniform grid of landmark ids with cells the size of the sensor range.
struct Grid {
    cell: f64,
    cells: HashMap<(i64, i64), Vec<usize>>,
}

impl Grid {
    fn new(points: &[Point2], cell: f64) -> Grid {
        let mut cells: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (i, p) in points.iter().enumerate() {
            cells.entry(Self::index(p, cell)).or_default().push(i);
        }
        Grid { cell, cells }
    }
    fn index(p: &Point2, cell: f64) -> (i64, i64) {
        ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64)
    }
    /// The ids of the points within sqrt(range2) of `at`, ascending, into `out`.
    fn within(&self, points: &[Point2], at: &Point2, range2: f64, out: &mut Vec<usize>) {
        out.clear();
        let (cx, cy) = Self::index(at, self.cell);
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(ids) = self.cells.get(&(cx + dx, cy + dy)) {
                    out.extend(ids.iter().copied().filter(|&i| (points[i] - at).norm_squared() <= range2));
                }
            }
        }
        out.sort_unstable();
    }
}

/// Manhattan: probability of going straight, turning left, right (the rest: turning around).
const WALK_STRAIGHT: f64 = 0.8;
const WALK_LEFT: f64 = 0.09;
const WALK_RIGHT: f64 = 0.09;
/// Manhattan: side of the square world in cells per √(poses), and the probability of a loop
/// closure on revisiting a cell.
const WORLD_SIDE_PER_SQRT_POSE: f64 = 0.55;
const CLOSURE_PROBABILITY: f64 = 0.9;

/// The Manhattan random walk: true poses and loop closures (older j, newer i), sorted by i.
fn manhattan_walk(n: usize, rng: &mut Rng) -> (Vec<Pose2>, Vec<(usize, usize)>) {
    const DIRS: [(i64, i64); 4] = [(1, 0), (0, 1), (-1, 0), (0, -1)];
    let half = ((WORLD_SIDE_PER_SQRT_POSE * (n as f64).sqrt()) / 2.0).ceil().max(2.0) as i64;
    let mut poses = Vec::with_capacity(n);
    let mut closures = Vec::new();
    let mut visits: HashMap<(i64, i64), Vec<usize>> = HashMap::with_capacity(n);
    let (mut cell, mut heading) = ((0i64, 0i64), 0usize);
    poses.push(Pose2::IDENTITY);
    visits.insert(cell, vec![0]);
    for i in 1..n {
        let u = rng.unit();
        let turn = if u < WALK_STRAIGHT {
            0
        } else if u < WALK_STRAIGHT + WALK_LEFT {
            1
        } else if u < WALK_STRAIGHT + WALK_LEFT + WALK_RIGHT {
            3
        } else {
            2
        };
        let inside = |h: usize| {
            let (dx, dy) = DIRS[h];
            (cell.0 + dx).abs() <= half && (cell.1 + dy).abs() <= half
        };
        let mut h = (heading + turn) % 4;
        if !inside(h) {
            // at the border: turn left or right (at random), else around
            let (a, b) = if rng.chance(0.5) { (1, 3) } else { (3, 1) };
            h = [(heading + a) % 4, (heading + b) % 4, (heading + 2) % 4, heading]
                .into_iter()
                .find(|&h| inside(h))
                .unwrap_or((heading + 2) % 4);
        }
        heading = h;
        cell = (cell.0 + DIRS[h].0, cell.1 + DIRS[h].1);
        poses.push(Pose2::new(cell.0 as f64, cell.1 as f64, h as f64 * 0.5 * PI));
        let earlier = visits.entry(cell).or_default();
        if !earlier.is_empty() && rng.chance(CLOSURE_PROBABILITY) {
            closures.push((earlier[rng.below(earlier.len())], i));
        }
        earlier.push(i);
    }
    (poses, closures)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truth_text_round_trips() {
        let mut p = SimulationParams::new(Scenario::Loop);
        p.poses = Some(50);
        p.landmarks = Some(20);
        p.spurious = Some(0.2);
        let sim = simulate(&p).unwrap();
        let back = Truth::parse(&sim.truth_text()).unwrap();
        assert_eq!(back.points, sim.truth.points);
        assert_eq!(back.measurements, sim.truth.measurements);
        assert_eq!(back.poses.len(), sim.truth.poses.len());
        for (a, b) in back.poses.iter().zip(&sim.truth.poses) {
            assert!(a.local_vec(b).norm() < 1e-12);
        }
        assert!(sim.truth.num_spurious() > 0);
    }

    #[test]
    fn manhattan_rejects_landmark_arguments() {
        let mut p = SimulationParams::new(Scenario::Manhattan);
        p.landmarks = Some(10);
        assert!(matches!(simulate(&p), Err(Error::InvalidParameter { name: "landmarks", .. })));
        let mut p = SimulationParams::new(Scenario::Manhattan);
        p.spurious = Some(0.1);
        assert!(matches!(simulate(&p), Err(Error::InvalidParameter { name: "spurious", .. })));
        let mut p = SimulationParams::new(Scenario::Loop);
        p.spurious = Some(1.0);
        assert!(simulate(&p).is_err());
        p.spurious = None;
        p.poses = Some(1);
        assert!(simulate(&p).is_err());
    }

    #[test]
    fn paths_start_at_the_origin_and_loops_close() {
        for s in [Scenario::Loop, Scenario::Eight] {
            let poses = path_poses(s, 100);
            assert_eq!(poses[0], Pose2::IDENTITY);
            assert_eq!(poses[99], Pose2::IDENTITY);
            let step = (poses[1].translation - poses[0].translation).norm();
            // consecutive poses evenly spaced along the path, the closing step included
            let last = (poses[99].translation - poses[98].translation).norm();
            assert!((step - last).abs() < 1e-6 * step, "{s}: {step} vs {last}");
        }
        let ex = path_poses(Scenario::Exploration, 10);
        assert_eq!(ex[0], Pose2::IDENTITY);
    }
}
