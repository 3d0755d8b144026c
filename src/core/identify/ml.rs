//! Maximum-likelihood identification in the sensor's own measurements.
//!
//! # The problem
//! Unknowns ([`Unknown`]): the six SCP numbers (`t_flange_sensor`, absolute `trans-rz-ry-rx`),
//! the selected kinematic parameters, one jig pose per placement (a *local* perturbation
//! `t_base_jig = t_base_jig_start · T(δ)`, δ starting at 0, so no gimbal lock), and optionally
//! the jig's string geometry (offsets of its six drilled holes, with the gauge of `{J}` fixed,
//! see [`HoleCoord`]).
//!
//! Residuals: for every sample and every string, the measured `(y, z)` minus the predicted
//! crossing of the laser sheet with that string ([`CrossingModel`]), given all unknowns and the
//! joint readings.
//!
//! Weights: each sample's ten residuals have covariance `σ_s² I + σ_q² J_q J_qᵀ`, where
//! `J_q = ∂(y,z)/∂q` (all joints): encoder noise moves the predicted crossings through the
//! kinematics. Each block is whitened by the inverse of its Cholesky factor. The factor is
//! evaluated at the estimate of the previous outer pass (the start values for the first), and
//! the outer passes repeat until the estimate no longer moves, so at the end the weights belong
//! to the final estimate. The same outer loop carries the robust loss (iteratively reweighted
//! least squares, one weight per sample).
//!
//! Solver: the `levenberg-marquardt` crate (MINPACK's trust-region LM) with the analytic
//! Jacobian built from [`PoseParams::derivatives`], [`FlangeKinematics`] and [`CrossingModel`].
//!
//! Identifiability is decided from the whitened Jacobian at the start values before the solve
//! ([`super::observability`]); parameters the data cannot determine are held at nominal.
//!
//! The planner uses [`whitened_jacobian`] and [`super::observability::predicted_covariance`] to
//! predict the uncertainty of a set of poses without measurements.

mod start;

use super::observability::{
    self, ColumnInfo, Conditioning, Correlation, HeldReason, IdentifiabilityOptions,
    ObservabilityError,
};
use super::validation::{self, Outlier, OutlierOptions};
use super::ParamId;
use crate::core::data::CalibrationData;
use crate::core::jig::{FivePoints, Jig, StringId};
use crate::core::measurement::CrossingModel;
use crate::core::pose::{Iso3, Pose6, PoseParams};
use crate::core::robot::{FlangeKinematics, KinematicsError, RobotModel};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt, TerminationReason};
use nalgebra::{DMatrix, DVector, Dyn, OMatrix, SMatrix, SVector, Vector2, Vector3, U10};
use std::cell::RefCell;
use std::fmt;

pub use start::StartPoseError;

/// Ten measured coordinates per sample: `(y, z)` of the five strings, by [`StringId::index`].
pub const ROWS_PER_SAMPLE: usize = 10;

/// Caps that keep the dense solver within memory and time.
pub const MAX_SAMPLES: usize = 20_000;
pub const MAX_UNKNOWNS: usize = 400;
const MAX_JACOBIAN_ENTRIES: usize = 30_000_000;

/// How noisy the measurements are: the figures the weights are made of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// Sensor noise, mm per coordinate (standard deviation).
    pub sensor_sigma_mm: f64,
    /// Joint-reading noise, radians (standard deviation, every joint).
    pub joint_sigma_rad: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel {
            sensor_sigma_mm: 0.05,
            joint_sigma_rad: 0.002f64.to_radians(),
        }
    }
}

/// A loss that lets bad samples count less. `k` is in units of a sample's RMS whitened
/// residual (about 1 for a sample that fits the noise model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobustLoss {
    None,
    Huber { k: f64 },
    Cauchy { k: f64 },
}

impl RobustLoss {
    /// IRLS weight of a sample with RMS whitened residual `u`.
    pub fn weight(&self, u: f64) -> f64 {
        match *self {
            RobustLoss::None => 1.0,
            RobustLoss::Huber { k } => {
                if u <= k {
                    1.0
                } else {
                    k / u
                }
            }
            RobustLoss::Cauchy { k } => 1.0 / (1.0 + (u / k).powi(2)),
        }
    }
}

/// Everything the estimator can be told.
#[derive(Debug, Clone, PartialEq)]
pub struct MlOptions {
    pub noise: NoiseModel,
    pub robust: RobustLoss,
    /// The SCP components and kinematic parameters to identify (the SCP components not listed
    /// are held at nominal). Jig poses are always estimated.
    pub params: Vec<ParamId>,
    /// Also estimate the jig's string geometry (ten hole coordinates).
    pub estimate_jig_geometry: bool,
    /// LM patience: at most `max_iterations · (unknowns + 1)` evaluations per pass.
    pub max_iterations: usize,
    /// Relative tolerance of the LM (`ftol`, `xtol`).
    pub tolerance: f64,
    /// Largest number of outer passes (weights re-evaluated at the new estimate).
    pub max_passes: usize,
    pub identifiability: IdentifiabilityOptions,
    pub outliers: OutlierOptions,
}

impl Default for MlOptions {
    fn default() -> Self {
        MlOptions {
            noise: NoiseModel::default(),
            robust: RobustLoss::None,
            params: ParamId::SENSOR_ALL.to_vec(),
            estimate_jig_geometry: false,
            max_iterations: 100,
            tolerance: 1e-12,
            max_passes: 20,
            identifiability: IdentifiabilityOptions::default(),
            outliers: OutlierOptions::default(),
        }
    }
}

/// The six drilled holes of the jig: the ends of A, B and C (B' and C' share them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Hole {
    ABottom = 0,
    ATop = 1,
    BBottom = 2,
    BTop = 3,
    CBottom = 4,
    CTop = 5,
}

impl Hole {
    pub fn name(self) -> &'static str {
        match self {
            Hole::ABottom => "A_bottom",
            Hole::ATop => "A_top",
            Hole::BBottom => "B_bottom",
            Hole::BTop => "B_top",
            Hole::CBottom => "C_bottom",
            Hole::CTop => "C_top",
        }
    }

    /// The holes at the `from` and `to` ends of each string.
    fn ends(id: StringId) -> (Hole, Hole) {
        match id {
            StringId::A => (Hole::ABottom, Hole::ATop),
            StringId::Bp => (Hole::ATop, Hole::BBottom),
            StringId::B => (Hole::BBottom, Hole::BTop),
            StringId::Cp => (Hole::ABottom, Hole::CTop),
            StringId::C => (Hole::CBottom, Hole::CTop),
        }
    }

    fn position(self, jig: &Jig) -> Vector3<f64> {
        let s = |id: StringId| jig.string(id);
        match self {
            Hole::ABottom => s(StringId::A).from_jig.coords,
            Hole::ATop => s(StringId::A).to_jig.coords,
            Hole::BBottom => s(StringId::B).from_jig.coords,
            Hole::BTop => s(StringId::B).to_jig.coords,
            Hole::CBottom => s(StringId::C).from_jig.coords,
            Hole::CTop => s(StringId::C).to_jig.coords,
        }
    }
}

/// A direction in which a hole may move in `{J}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum HoleAxis {
    X,
    Y,
    Z,
    /// In the `y-z` plane, away from string A.
    Radial,
}

/// One free coordinate of the jig geometry. The frame `{J}` is defined by the jig itself
/// (origin at the bottom of A, `x_J` along A, B's bottom in a fixed direction from A), so six
/// of the eighteen hole coordinates are fixed: all of A's bottom, the `y`, `z` of A's top and
/// the tangential motion of B's bottom. Of the twelve others, sliding B's top or C's bottom
/// along its string changes nothing (no diagonal ends there), which leaves the ten of
/// [`HoleCoord::FREE`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct HoleCoord {
    pub hole: Hole,
    pub axis: HoleAxis,
}

impl HoleCoord {
    pub const FREE: [HoleCoord; 10] = {
        const fn c(hole: Hole, axis: HoleAxis) -> HoleCoord {
            HoleCoord { hole, axis }
        }
        use HoleAxis::*;
        [
            c(Hole::ATop, X),
            c(Hole::BBottom, X),
            c(Hole::BBottom, Radial),
            c(Hole::BTop, Y),
            c(Hole::BTop, Z),
            c(Hole::CBottom, Y),
            c(Hole::CBottom, Z),
            c(Hole::CTop, X),
            c(Hole::CTop, Y),
            c(Hole::CTop, Z),
        ]
    };

    /// The unit direction of this coordinate in `{J}` (the radial one from the given jig).
    fn direction(&self, jig: &Jig) -> Vector3<f64> {
        match self.axis {
            HoleAxis::X => Vector3::x(),
            HoleAxis::Y => Vector3::y(),
            HoleAxis::Z => Vector3::z(),
            HoleAxis::Radial => {
                let p = self.hole.position(jig);
                let yz = Vector3::new(0.0, p.y, p.z);
                if yz.norm() > 0.0 {
                    yz.normalize()
                } else {
                    Vector3::z()
                }
            }
        }
    }
}

impl fmt::Display for HoleCoord {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let axis = match self.axis {
            HoleAxis::X => "x",
            HoleAxis::Y => "y",
            HoleAxis::Z => "z",
            HoleAxis::Radial => "radial",
        };
        write!(f, "jig.{}.{axis}", self.hole.name())
    }
}

/// One unknown of the ML problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Unknown {
    /// An SCP component or a kinematic parameter.
    Param(ParamId),
    /// Component (`x y z rx ry rz`) of the local perturbation of one placement's jig pose.
    JigPose { placement: usize, component: usize },
    /// One coordinate of the jig geometry.
    JigHole(HoleCoord),
}

impl Unknown {
    pub fn is_angle(&self) -> bool {
        match self {
            Unknown::Param(p) => p.is_angle(),
            Unknown::JigPose { component, .. } => *component >= 3,
            Unknown::JigHole(_) => false,
        }
    }

    pub fn is_nuisance(&self) -> bool {
        matches!(self, Unknown::JigPose { .. })
    }

    /// The name reports use (`sensor.rz`, `d1`, `jig[A].x`, `jig.B_top.z`).
    pub fn name(&self, placements: &[String]) -> String {
        match self {
            Unknown::Param(p) => p.to_string(),
            Unknown::JigPose {
                placement,
                component,
            } => format!(
                "jig[{}].{}",
                placements
                    .get(*placement)
                    .map(String::as_str)
                    .unwrap_or("?"),
                Pose6::NAMES[*component]
            ),
            Unknown::JigHole(h) => h.to_string(),
        }
    }

    fn column_info(&self, placements: &[String]) -> ColumnInfo {
        ColumnInfo {
            name: self.name(placements),
            is_angle: self.is_angle(),
            nuisance: self.is_nuisance(),
        }
    }
}

/// The value of every unknown, estimated or held.
#[derive(Debug, Clone, PartialEq)]
pub struct MlState {
    pub t_flange_sensor: PoseParams,
    pub robot: RobotModel,
    /// The jig as the dataset describes it; the geometry unknowns are offsets from it.
    pub jig_given: Jig,
    /// Offsets of the six holes from `jig_given`, `{J}`, mm, by [`Hole`] index.
    pub hole_offsets: [Vector3<f64>; 6],
    /// Each placement's starting jig pose in `{B}` (identity for a placement without samples).
    pub t_base_jig_start: Vec<Iso3>,
    /// Each placement's local perturbation from its start.
    pub jig_delta: Vec<PoseParams>,
}

impl MlState {
    /// A state at the given values, every jig perturbation 0.
    pub fn new(
        robot: RobotModel,
        t_flange_sensor: PoseParams,
        jig: Jig,
        t_base_jig: Vec<Iso3>,
    ) -> Self {
        let n = t_base_jig.len();
        MlState {
            t_flange_sensor,
            robot,
            jig_given: jig,
            hole_offsets: [Vector3::zeros(); 6],
            t_base_jig_start: t_base_jig,
            jig_delta: vec![PoseParams::default(); n],
        }
    }

    pub fn t_base_jig(&self, placement: usize) -> Iso3 {
        self.t_base_jig_start[placement] * self.jig_delta[placement].to_isometry()
    }

    /// The jig with the current geometry offsets applied.
    pub fn jig(&self) -> Jig {
        if self.hole_offsets.iter().all(|o| *o == Vector3::zeros()) {
            return self.jig_given.clone();
        }
        let mut jig = self.jig_given.clone();
        for id in StringId::ALL {
            let (from, to) = Hole::ends(id);
            let s = &mut jig.strings[id.index()];
            s.from_jig += self.hole_offsets[from as usize];
            s.to_jig += self.hole_offsets[to as usize];
        }
        jig
    }

    /// The current value of one unknown (mm, radians).
    pub fn get(&self, u: &Unknown) -> f64 {
        match u {
            Unknown::Param(ParamId::Sensor(i)) => self.t_flange_sensor.0[*i],
            Unknown::Param(ParamId::Kin(k)) => self.robot.param(*k),
            Unknown::JigPose {
                placement,
                component,
            } => self.jig_delta[*placement].0[*component],
            Unknown::JigHole(h) => {
                self.hole_offsets[h.hole as usize].dot(&h.direction(&self.jig_given))
            }
        }
    }

    pub fn set(&mut self, u: &Unknown, value: f64) {
        match u {
            Unknown::Param(ParamId::Sensor(i)) => self.t_flange_sensor.0[*i] = value,
            Unknown::Param(ParamId::Kin(k)) => *self.robot.param_mut(*k) = value,
            Unknown::JigPose {
                placement,
                component,
            } => self.jig_delta[*placement].0[*component] = value,
            Unknown::JigHole(h) => {
                // The free coordinates of one hole are orthogonal, so each sets its own part.
                let d = h.direction(&self.jig_given);
                let o = &mut self.hole_offsets[h.hole as usize];
                *o += d * (value - o.dot(&d));
            }
        }
    }
}

/// Why the estimator cannot run or did not finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MlError {
    #[error("the dataset has no samples")]
    NoSamples,
    #[error("sample {sample}: placement index {placement} does not exist")]
    BadPlacement { sample: String, placement: usize },
    #[error("sample {sample}: {source}")]
    Kinematics {
        sample: String,
        source: KinematicsError,
    },
    #[error("sample {sample}: a measured point is not a finite number")]
    PointNotFinite { sample: String },
    #[error(
        "sample {sample}: string {string} is parallel to the laser sheet at the current estimate"
    )]
    Parallel { sample: String, string: StringId },
    #[error("placement {placement}: no sample gives a jig pose to start from ({source})")]
    NoStart {
        placement: String,
        source: StartPoseError,
    },
    #[error("noise figures must be finite, the sensor's positive and the joints' non-negative")]
    BadNoise,
    #[error("parameter {0} does not exist on this robot")]
    BadParam(String),
    #[error(
        "the problem is too large for the dense solver ({rows} residuals x {columns} unknowns)"
    )]
    TooLarge { rows: usize, columns: usize },
    #[error("more than {MAX_SAMPLES} samples")]
    TooManySamples,
    #[error(transparent)]
    Observability(#[from] ObservabilityError),
    #[error("the solver stopped without converging: {0}")]
    NotConverged(String),
    #[error("the covariance cannot be computed: the estimated parameters are not independent")]
    SingularCovariance,
}

/// One held parameter and why.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldParam {
    pub unknown: Unknown,
    pub name: String,
    pub reason: HeldReason,
}

impl fmt::Display for HeldParam {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}, held at nominal", self.name, self.reason)
    }
}

/// One estimated parameter: nominal, estimate, standard deviation (core units, mm/radians).
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub unknown: Unknown,
    pub name: String,
    pub nominal: f64,
    pub value: f64,
    pub std: f64,
}

impl Estimate {
    /// `(nominal, value, std)` in edge units (mm, degrees).
    pub fn edge(&self) -> (f64, f64, f64) {
        if self.unknown.is_angle() {
            (
                self.nominal.to_degrees(),
                self.value.to_degrees(),
                self.std.to_degrees(),
            )
        } else {
            (self.nominal, self.value, self.std)
        }
    }
}

/// One sample's fit.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleResidual {
    pub sample: String,
    pub placement: usize,
    /// Measured minus predicted `(y, z)`, per string, mm.
    pub per_string_mm: [Vector2<f64>; 5],
    /// Squared norm of the whitened residual (configured noise, before robust weights).
    pub whitened_sq: f64,
    /// The robust weight (1 without a robust loss).
    pub weight: f64,
    /// Share of this sample's ten coordinates taken up by the fit (`trace` of its hat block).
    pub leverage: f64,
}

impl SampleResidual {
    /// RMS of the ten coordinates, mm.
    pub fn rms_mm(&self) -> f64 {
        (self
            .per_string_mm
            .iter()
            .map(|v| v.norm_squared())
            .sum::<f64>()
            / ROWS_PER_SAMPLE as f64)
            .sqrt()
    }
}

/// How the solver went.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverReport {
    pub passes: usize,
    pub evaluations: usize,
    pub termination: String,
}

/// The outcome of [`solve`].
#[derive(Debug, Clone)]
pub struct MlSolution {
    pub placements: Vec<String>,
    /// The nominal values (start point with jig perturbations 0).
    pub start: MlState,
    /// The estimate.
    pub state: MlState,
    /// Estimated unknowns, in priority order (jig poses first), with their std.
    pub estimates: Vec<Estimate>,
    pub held: Vec<HeldParam>,
    /// Covariance of `estimates`, core units, scaled by `variance_factor`.
    pub covariance: DMatrix<f64>,
    /// A-posteriori variance of unit weight: weighted cost over degrees of freedom. Near 1
    /// when the noise figures are right.
    pub variance_factor: f64,
    pub degrees_of_freedom: usize,
    /// Conditioning of all candidate unknowns at the start, and of the estimated ones at the end.
    pub conditioning_before: Conditioning,
    pub conditioning_after: Conditioning,
    /// Correlations above the limit between identified (non-nuisance) parameters.
    pub correlations: Vec<Correlation>,
    pub residuals: Vec<SampleResidual>,
    pub outliers: Vec<Outlier>,
    pub solver: SolverReport,
}

impl MlSolution {
    /// The estimate of one unknown, if it was estimated.
    pub fn estimate(&self, u: &Unknown) -> Option<&Estimate> {
        self.estimates.iter().find(|e| e.unknown == *u)
    }

    /// Std of each SCP component in core units, `None` when held.
    pub fn sensor_std(&self) -> [Option<f64>; 6] {
        std::array::from_fn(|i| {
            self.estimate(&Unknown::Param(ParamId::Sensor(i)))
                .map(|e| e.std)
        })
    }

    /// Expected (RMS) error of the sensor frame's origin on the flange, mm:
    /// `sqrt(σx² + σy² + σz²)`, held components counting 0.
    pub fn sensor_origin_error_mm(&self) -> f64 {
        self.sensor_std()[..3]
            .iter()
            .map(|s| s.unwrap_or(0.0).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// RMS of all residuals, mm.
    pub fn rms_mm(&self) -> f64 {
        let n = self.residuals.len().max(1) as f64;
        (self
            .residuals
            .iter()
            .map(|r| r.rms_mm().powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
    }
}

/// Predicted crossings of one sample and their derivatives.
struct SampleEval {
    predicted: SVector<f64, ROWS_PER_SAMPLE>,
    /// `∂ predicted / ∂ column`, for the requested columns.
    d_columns: Option<OMatrix<f64, U10, Dyn>>,
    /// `∂ predicted / ∂ q_j`, every joint.
    d_joints: Option<OMatrix<f64, U10, Dyn>>,
}

#[derive(Debug, Clone)]
enum EvalError {
    Kinematics(KinematicsError),
    Parallel(StringId),
}

/// The crossings of one sample at `state`. `columns` asks for those derivatives,
/// `joints` for the derivatives with respect to the joint readings.
fn eval_sample(
    state: &MlState,
    jig: &Jig,
    placement: usize,
    q: &[f64],
    columns: Option<&[Unknown]>,
    joints: bool,
) -> Result<SampleEval, EvalError> {
    let need_kin = joints
        || columns.is_some_and(|c| {
            c.iter()
                .any(|u| matches!(u, Unknown::Param(ParamId::Kin(_))))
        });
    let kin: Option<FlangeKinematics> = if need_kin {
        Some(state.robot.kinematics(q).map_err(EvalError::Kinematics)?)
    } else {
        None
    };
    let t_base_flange = match &kin {
        Some(k) => k.t_base_flange,
        None => state
            .robot
            .t_base_flange(q)
            .map_err(EvalError::Kinematics)?,
    };
    let t_base_sensor = t_base_flange * state.t_flange_sensor.to_isometry();
    let t_base_jig = state.t_base_jig(placement);
    let d_sensor = state.t_flange_sensor.derivatives(&t_base_flange);
    let d_jig = state.jig_delta[placement].derivatives(&state.t_base_jig_start[placement]);
    let r_base_jig = t_base_jig.rotation.to_rotation_matrix();
    let mut predicted = SVector::<f64, ROWS_PER_SAMPLE>::zeros();
    let mut d_columns = columns.map(|c| OMatrix::<f64, U10, Dyn>::zeros(c.len()));
    let nj = state.robot.joint_count();
    let mut d_joints = joints.then(|| OMatrix::<f64, U10, Dyn>::zeros(nj));
    for id in StringId::ALL {
        let cm = CrossingModel::new(jig, id, &t_base_sensor, &t_base_jig)
            .ok_or(EvalError::Parallel(id))?;
        let row = 2 * id.index();
        predicted.fixed_rows_mut::<2>(row).copy_from(&cm.yz());
        if let (Some(cols), Some(d)) = (columns, d_columns.as_mut()) {
            let mut ends = None;
            for (c, u) in cols.iter().enumerate() {
                let dyz = match u {
                    Unknown::Param(ParamId::Sensor(i)) => cm.d_yz_sensor(&d_sensor[*i]),
                    Unknown::Param(ParamId::Kin(k)) => cm
                        .d_yz_sensor(&kin.as_ref().map(|k2| k2.derivative(*k)).unwrap_or_default()),
                    Unknown::JigPose {
                        placement: p,
                        component,
                    } if *p == placement => cm.d_yz_jig(&d_jig[*component]),
                    Unknown::JigPose { .. } => Vector2::zeros(),
                    Unknown::JigHole(h) => {
                        let (d_from, d_to) =
                            *ends.get_or_insert_with(|| cm.d_yz_d_ends_jig(&r_base_jig));
                        let (from, to) = Hole::ends(id);
                        let dir = h.direction(&state.jig_given);
                        let mut v = Vector2::zeros();
                        if from == h.hole {
                            v += d_from * dir;
                        }
                        if to == h.hole {
                            v += d_to * dir;
                        }
                        v
                    }
                };
                d.fixed_view_mut::<2, 1>(row, c).copy_from(&dyz);
            }
        }
        if let (Some(k), Some(d)) = (&kin, d_joints.as_mut()) {
            for j in 0..nj {
                let dyz = cm.d_yz_sensor(&k.d_joint(j));
                d.fixed_view_mut::<2, 1>(row, j).copy_from(&dyz);
            }
        }
    }
    Ok(SampleEval {
        predicted,
        d_columns,
        d_joints,
    })
}

fn measured(points: &FivePoints) -> SVector<f64, ROWS_PER_SAMPLE> {
    SVector::from_fn(|r, _| points[r / 2][r % 2])
}

/// Inverse Cholesky factor of one sample's covariance `σ_s² I + σ_q² J_q J_qᵀ`.
fn whitener(d_joints: &OMatrix<f64, U10, Dyn>, noise: &NoiseModel) -> Whitener {
    let s2 = noise.sensor_sigma_mm.powi(2);
    let q2 = noise.joint_sigma_rad.powi(2);
    let cov = SMatrix::<f64, 10, 10>::identity() * s2 + d_joints * d_joints.transpose() * q2;
    match cov.cholesky() {
        Some(c) => {
            let l = c.l();
            l.solve_lower_triangular(&SMatrix::<f64, 10, 10>::identity())
                .unwrap_or_else(|| SMatrix::identity() / noise.sensor_sigma_mm)
        }
        // Positive definite by construction (s2 > 0); keep a defined value anyway.
        None => SMatrix::identity() / noise.sensor_sigma_mm,
    }
}

/// The inverse Cholesky factor of one sample's covariance (rows: whitened coordinates).
type Whitener = SMatrix<f64, ROWS_PER_SAMPLE, ROWS_PER_SAMPLE>;

/// What one LM pass sees: the data, which unknowns move, and the weights of this pass.
struct Problem<'a> {
    data: &'a CalibrationData,
    columns: &'a [Unknown],
    whiteners: &'a [Whitener],
    sqrt_weights: &'a [f64],
}

impl Problem<'_> {
    fn rows(&self) -> usize {
        self.data.samples.len() * ROWS_PER_SAMPLE
    }

    /// Whitened, weighted residuals and (optionally) their Jacobian.
    fn evaluate(
        &self,
        state: &MlState,
        jacobian: bool,
    ) -> Result<(DVector<f64>, Option<DMatrix<f64>>), MlError> {
        let jig = state.jig();
        let mut r = DVector::zeros(self.rows());
        let mut jac = jacobian.then(|| DMatrix::zeros(self.rows(), self.columns.len()));
        for (i, s) in self.data.samples.iter().enumerate() {
            let cols = jacobian.then_some(self.columns);
            let e = eval_sample(state, &jig, s.placement, &s.joints_rad, cols, false)
                .map_err(|e| eval_error(&s.id, e))?;
            let w = self.whiteners[i] * self.sqrt_weights[i];
            let row = i * ROWS_PER_SAMPLE;
            r.rows_mut(row, ROWS_PER_SAMPLE)
                .copy_from(&(w * (measured(&s.points) - e.predicted)));
            if let (Some(jac), Some(d)) = (jac.as_mut(), e.d_columns) {
                jac.rows_mut(row, ROWS_PER_SAMPLE).copy_from(&(-(w * d)));
            }
        }
        Ok((r, jac))
    }
}

fn eval_error(sample: &str, e: EvalError) -> MlError {
    match e {
        EvalError::Kinematics(source) => MlError::Kinematics {
            sample: sample.to_string(),
            source,
        },
        EvalError::Parallel(string) => MlError::Parallel {
            sample: sample.to_string(),
            string,
        },
    }
}

/// The adapter to the LM crate. A failed evaluation is kept to be reported by name.
struct LmProblem<'a> {
    problem: &'a Problem<'a>,
    state: MlState,
    error: RefCell<Option<MlError>>,
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for LmProblem<'_> {
    type ResidualStorage = nalgebra::VecStorage<f64, Dyn, nalgebra::U1>;
    type JacobianStorage = nalgebra::VecStorage<f64, Dyn, Dyn>;
    type ParameterStorage = nalgebra::VecStorage<f64, Dyn, nalgebra::U1>;

    fn set_params(&mut self, x: &DVector<f64>) {
        for (u, v) in self.problem.columns.iter().zip(x.iter()) {
            self.state.set(u, *v);
        }
    }

    fn params(&self) -> DVector<f64> {
        DVector::from_iterator(
            self.problem.columns.len(),
            self.problem.columns.iter().map(|u| self.state.get(u)),
        )
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        match self.problem.evaluate(&self.state, false) {
            Ok((r, _)) => Some(r),
            Err(e) => {
                *self.error.borrow_mut() = Some(e);
                None
            }
        }
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        match self.problem.evaluate(&self.state, true) {
            Ok((_, j)) => j,
            Err(e) => {
                *self.error.borrow_mut() = Some(e);
                None
            }
        }
    }
}

fn validate(data: &CalibrationData, opts: &MlOptions) -> Result<(), MlError> {
    if data.samples.is_empty() {
        return Err(MlError::NoSamples);
    }
    if data.samples.len() > MAX_SAMPLES {
        return Err(MlError::TooManySamples);
    }
    let n = opts.noise;
    if !(n.sensor_sigma_mm.is_finite()
        && n.sensor_sigma_mm > 0.0
        && n.joint_sigma_rad.is_finite()
        && n.joint_sigma_rad >= 0.0)
    {
        return Err(MlError::BadNoise);
    }
    for p in &opts.params {
        let ok = match p {
            ParamId::Sensor(i) => *i < 6,
            ParamId::Kin(k) => k.joint < data.robot_nominal.joint_count(),
        };
        if !ok {
            return Err(MlError::BadParam(format!("{p:?}")));
        }
    }
    for s in &data.samples {
        if s.placement >= data.placements.len() {
            return Err(MlError::BadPlacement {
                sample: s.id.clone(),
                placement: s.placement,
            });
        }
        if s.points
            .iter()
            .any(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(MlError::PointNotFinite {
                sample: s.id.clone(),
            });
        }
        data.robot_nominal
            .t_base_flange(&s.joints_rad)
            .map_err(|source| MlError::Kinematics {
                sample: s.id.clone(),
                source,
            })?;
    }
    Ok(())
}

/// `t_sensor_jig` of one sample from its five points.
///
/// The one place the estimator turns five points into a pose (see [`start`]): to be switched
/// to `core::five_point::jig_pose_from_five_points` when it lands.
pub(crate) fn t_sensor_jig_of(jig: &Jig, points: &FivePoints) -> Result<Iso3, StartPoseError> {
    start::t_sensor_jig_from_five_points(jig, points)
}

/// The start values: nominal robot and SCP; each placement's jig pose from the five-point pose
/// of its first sample that gives one.
pub fn start_state(data: &CalibrationData) -> Result<MlState, MlError> {
    let t_flange_sensor = data.t_flange_sensor_nominal.to_isometry();
    let mut t_base_jig = Vec::with_capacity(data.placements.len());
    for (p, name) in data.placements.iter().enumerate() {
        let mut last_error = None;
        let mut found = None;
        for s in data.samples_of(p) {
            match t_sensor_jig_of(&data.jig, &s.points) {
                Ok(t_sensor_jig) => {
                    let t_base_flange =
                        data.robot_nominal
                            .t_base_flange(&s.joints_rad)
                            .map_err(|source| MlError::Kinematics {
                                sample: s.id.clone(),
                                source,
                            })?;
                    found = Some(t_base_flange * t_flange_sensor * t_sensor_jig);
                    break;
                }
                Err(e) => last_error = Some(e),
            }
        }
        match (found, last_error) {
            (Some(t), _) => t_base_jig.push(t),
            (None, Some(source)) => {
                return Err(MlError::NoStart {
                    placement: name.clone(),
                    source,
                })
            }
            // No samples: the placement takes no part.
            (None, None) => t_base_jig.push(Iso3::identity()),
        }
    }
    Ok(MlState::new(
        data.robot_nominal.clone(),
        data.t_flange_sensor_nominal,
        data.jig.clone(),
        t_base_jig,
    ))
}

/// Every candidate unknown in priority order: jig poses (placements with samples), the
/// selected SCP components, the selected kinematic parameters, the jig geometry.
fn candidates(data: &CalibrationData, opts: &MlOptions) -> Vec<Unknown> {
    let mut out = Vec::new();
    for p in 0..data.placements.len() {
        if data.samples_of(p).next().is_some() {
            out.extend((0..6).map(|component| Unknown::JigPose {
                placement: p,
                component,
            }));
        }
    }
    for i in 0..6 {
        if opts.params.contains(&ParamId::Sensor(i)) {
            out.push(Unknown::Param(ParamId::Sensor(i)));
        }
    }
    for p in &opts.params {
        let u = Unknown::Param(*p);
        if matches!(p, ParamId::Kin(_)) && !out.contains(&u) {
            out.push(u);
        }
    }
    if opts.estimate_jig_geometry {
        out.extend(HoleCoord::FREE.iter().map(|h| Unknown::JigHole(*h)));
    }
    out
}

/// Whitened rows for a set of joint configurations, without measurements.
#[derive(Debug, Clone)]
pub struct WhitenedJacobian {
    /// `ROWS_PER_SAMPLE` rows per configuration, one column per unknown.
    pub matrix: DMatrix<f64>,
    pub unknowns: Vec<Unknown>,
    pub columns: Vec<ColumnInfo>,
}

/// The whitened Jacobian of the ML model for configurations `(placement, joint readings)`
/// at `state` (the jig perturbation of each placement is the local one at its current value),
/// with respect to `unknowns`, weighted by `noise`. This is what the pose planner needs: feed
/// it to [`observability::predicted_covariance`] to predict the std of the SCP.
pub fn whitened_jacobian(
    state: &MlState,
    configs: &[(usize, Vec<f64>)],
    unknowns: &[Unknown],
    noise: &NoiseModel,
    placements: &[String],
) -> Result<WhitenedJacobian, MlError> {
    let rows = configs
        .len()
        .checked_mul(ROWS_PER_SAMPLE)
        .ok_or(MlError::TooManySamples)?;
    check_size(rows, unknowns.len())?;
    let jig = state.jig();
    let mut matrix = DMatrix::zeros(rows, unknowns.len());
    for (i, (placement, q)) in configs.iter().enumerate() {
        let name = || format!("configuration {}", i + 1);
        if *placement >= state.t_base_jig_start.len() {
            return Err(MlError::BadPlacement {
                sample: name(),
                placement: *placement,
            });
        }
        let e = eval_sample(state, &jig, *placement, q, Some(unknowns), true)
            .map_err(|e| eval_error(&name(), e))?;
        let (Some(d), Some(dq)) = (e.d_columns, e.d_joints) else {
            unreachable!("both derivatives were requested");
        };
        let w = whitener(&dq, noise);
        matrix
            .rows_mut(i * ROWS_PER_SAMPLE, ROWS_PER_SAMPLE)
            .copy_from(&(w * d));
    }
    Ok(WhitenedJacobian {
        matrix,
        unknowns: unknowns.to_vec(),
        columns: unknowns.iter().map(|u| u.column_info(placements)).collect(),
    })
}

fn check_size(rows: usize, columns: usize) -> Result<(), MlError> {
    if columns > MAX_UNKNOWNS || rows.saturating_mul(columns) > MAX_JACOBIAN_ENTRIES {
        return Err(MlError::TooLarge { rows, columns });
    }
    Ok(())
}

/// Per-sample whiteners and whitened (unweighted) residuals at `state`.
fn whiteners_at(
    data: &CalibrationData,
    state: &MlState,
    noise: &NoiseModel,
) -> Result<(Vec<Whitener>, Vec<SVector<f64, 10>>), MlError> {
    let jig = state.jig();
    let mut ws = Vec::with_capacity(data.samples.len());
    let mut rs = Vec::with_capacity(data.samples.len());
    for s in &data.samples {
        let e = eval_sample(state, &jig, s.placement, &s.joints_rad, None, true)
            .map_err(|e| eval_error(&s.id, e))?;
        let dq = e
            .d_joints
            .unwrap_or_else(|| OMatrix::<f64, U10, Dyn>::zeros(0));
        let w = whitener(&dq, noise);
        rs.push(w * (measured(&s.points) - e.predicted));
        ws.push(w);
    }
    Ok((ws, rs))
}

fn robust_weights(loss: &RobustLoss, whitened: &[SVector<f64, 10>]) -> Vec<f64> {
    whitened
        .iter()
        .map(|r| loss.weight((r.norm_squared() / ROWS_PER_SAMPLE as f64).sqrt()))
        .collect()
}

/// Largest change between two states over `columns`, 1 mm ~ 1 mrad.
fn change(a: &MlState, b: &MlState, columns: &[Unknown]) -> f64 {
    columns
        .iter()
        .map(|u| {
            let d = (a.get(u) - b.get(u)).abs();
            if u.is_angle() {
                d * 1e3
            } else {
                d
            }
        })
        .fold(0.0, f64::max)
}

/// The outcome of [`fit`]: the estimate with the whiteners and weights that belong to it.
pub(crate) struct Fit {
    pub state: MlState,
    pub whiteners: Vec<Whitener>,
    pub weights: Vec<f64>,
    pub report: SolverReport,
}

/// Runs the outer passes of LM from `state` over `columns`.
pub(crate) fn fit(
    data: &CalibrationData,
    mut state: MlState,
    columns: &[Unknown],
    opts: &MlOptions,
) -> Result<Fit, MlError> {
    let (mut whiteners, whitened) = whiteners_at(data, &state, &opts.noise)?;
    let mut weights = robust_weights(&opts.robust, &whitened);
    let mut evaluations = 0;
    let mut termination = String::from("nothing to estimate");
    let mut passes = 0;
    if columns.is_empty() {
        return Ok(Fit {
            state,
            whiteners,
            weights,
            report: SolverReport {
                passes,
                evaluations,
                termination,
            },
        });
    }
    let lm = LevenbergMarquardt::new()
        .with_ftol(opts.tolerance)
        .with_xtol(opts.tolerance)
        .with_gtol(opts.tolerance)
        .with_patience(opts.max_iterations.max(1));
    for pass in 0..opts.max_passes.max(1) {
        passes = pass + 1;
        let sqrt_weights: Vec<f64> = weights.iter().map(|w| w.sqrt()).collect();
        let problem = Problem {
            data,
            columns,
            whiteners: &whiteners,
            sqrt_weights: &sqrt_weights,
        };
        let before = state.clone();
        let (done, report) = lm.minimize(LmProblem {
            problem: &problem,
            state,
            error: RefCell::new(None),
        });
        evaluations += report.number_of_evaluations;
        if let Some(e) = done.error.into_inner() {
            return Err(e);
        }
        match &report.termination {
            t if t.was_successful() => {}
            TerminationReason::NoImprovementPossible(_) => {}
            t => return Err(MlError::NotConverged(format!("{t:?}"))),
        }
        termination = format!("{:?}", report.termination);
        state = done.state;
        let (w, whitened) = whiteners_at(data, &state, &opts.noise)?;
        whiteners = w;
        let new_weights = robust_weights(&opts.robust, &whitened);
        let weight_change = new_weights
            .iter()
            .zip(&weights)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        weights = new_weights;
        if change(&before, &state, columns) < 1e-7 && weight_change < 1e-6 {
            break;
        }
    }
    Ok(Fit {
        state,
        whiteners,
        weights,
        report: SolverReport {
            passes,
            evaluations,
            termination,
        },
    })
}

/// Measured minus predicted `(y, z)` per string for every sample at `state`, mm.
pub fn sample_residuals_mm(
    data: &CalibrationData,
    state: &MlState,
) -> Result<Vec<[Vector2<f64>; 5]>, MlError> {
    let jig = state.jig();
    data.samples
        .iter()
        .map(|s| {
            let e = eval_sample(state, &jig, s.placement, &s.joints_rad, None, false)
                .map_err(|e| eval_error(&s.id, e))?;
            let raw = measured(&s.points) - e.predicted;
            Ok(std::array::from_fn(|k| {
                Vector2::new(raw[2 * k], raw[2 * k + 1])
            }))
        })
        .collect()
}

/// The maximum-likelihood identification of `data`.
pub fn solve(data: &CalibrationData, opts: &MlOptions) -> Result<MlSolution, MlError> {
    validate(data, opts)?;
    let start = start_state(data)?;
    let candidates = candidates(data, opts);
    let rows = data.samples.len() * ROWS_PER_SAMPLE;
    check_size(rows, candidates.len())?;
    let placements = &data.placements;
    let infos: Vec<ColumnInfo> = candidates
        .iter()
        .map(|u| u.column_info(placements))
        .collect();

    // Identifiability at the start values, configured noise, no robust weights.
    let (whiteners0, _) = whiteners_at(data, &start, &opts.noise)?;
    let ones = vec![1.0; data.samples.len()];
    let j0 = Problem {
        data,
        columns: &candidates,
        whiteners: &whiteners0,
        sqrt_weights: &ones,
    }
    .evaluate(&start, true)?
    .1
    .unwrap_or_else(|| DMatrix::zeros(rows, 0));
    let conditioning_before = observability::conditioning(&j0);
    let selection = observability::select_identifiable(&j0, &infos, &opts.identifiability)?;
    let columns: Vec<Unknown> = selection.estimated.iter().map(|&k| candidates[k]).collect();
    let mut held: Vec<HeldParam> = Vec::new();
    for i in 0..6 {
        if !opts.params.contains(&ParamId::Sensor(i)) {
            let unknown = Unknown::Param(ParamId::Sensor(i));
            held.push(HeldParam {
                unknown,
                name: unknown.name(placements),
                reason: HeldReason::NotSelected,
            });
        }
    }
    for (k, reason) in &selection.held {
        held.push(HeldParam {
            unknown: candidates[*k],
            name: infos[*k].name.clone(),
            reason: reason.clone(),
        });
    }

    let Fit {
        state,
        whiteners,
        weights,
        report: solver,
    } = fit(data, start.clone(), &columns, opts)?;

    // Uncertainty at the solution.
    let sqrt_weights: Vec<f64> = weights.iter().map(|w| w.sqrt()).collect();
    let problem = Problem {
        data,
        columns: &columns,
        whiteners: &whiteners,
        sqrt_weights: &sqrt_weights,
    };
    let (r, j) = problem.evaluate(&state, true)?;
    let j = j.unwrap_or_else(|| DMatrix::zeros(rows, 0));
    let conditioning_after = observability::conditioning(&j);
    let degrees_of_freedom = rows.saturating_sub(columns.len());
    let variance_factor = if degrees_of_freedom > 0 {
        r.norm_squared() / degrees_of_freedom as f64
    } else {
        f64::NAN
    };
    let unscaled = if columns.is_empty() {
        DMatrix::zeros(0, 0)
    } else {
        observability::covariance(&j, 1.0).ok_or(MlError::SingularCovariance)?
    };
    let covariance = &unscaled
        * if variance_factor.is_finite() {
            variance_factor
        } else {
            1.0
        };
    let estimates: Vec<Estimate> = columns
        .iter()
        .enumerate()
        .map(|(i, u)| Estimate {
            unknown: *u,
            name: u.name(placements),
            nominal: start.get(u),
            value: state.get(u),
            std: covariance[(i, i)].max(0.0).sqrt(),
        })
        .collect();
    let names: Vec<String> = estimates.iter().map(|e| e.name.clone()).collect();
    let keep: Vec<bool> = columns.iter().map(|u| !u.is_nuisance()).collect();
    let correlations = observability::correlations(
        &covariance,
        &names,
        &keep,
        opts.identifiability.correlation_limit,
    );

    // Per-sample residuals, whitened norms and leverages.
    let jig = state.jig();
    let mut residuals = Vec::with_capacity(data.samples.len());
    for (i, s) in data.samples.iter().enumerate() {
        let e = eval_sample(&state, &jig, s.placement, &s.joints_rad, None, false)
            .map_err(|e| eval_error(&s.id, e))?;
        let raw = measured(&s.points) - e.predicted;
        let block = j.rows(i * ROWS_PER_SAMPLE, ROWS_PER_SAMPLE);
        let leverage = (block * &unscaled * block.transpose()).trace();
        residuals.push(SampleResidual {
            sample: s.id.clone(),
            placement: s.placement,
            per_string_mm: std::array::from_fn(|k| Vector2::new(raw[2 * k], raw[2 * k + 1])),
            whitened_sq: (whiteners[i] * raw).norm_squared(),
            weight: weights[i],
            leverage,
        });
    }
    let outliers = validation::find_outliers(&residuals, &opts.outliers);

    Ok(MlSolution {
        placements: placements.clone(),
        start,
        state,
        estimates,
        held,
        covariance,
        variance_factor,
        degrees_of_freedom,
        conditioning_before,
        conditioning_after,
        correlations,
        residuals,
        outliers,
        solver,
    })
}

#[cfg(test)]
mod tests;
