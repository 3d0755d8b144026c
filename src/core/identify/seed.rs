//! The seed paper's estimator (Section 2, geometry.md "Identification"), kept as a faithful,
//! selectable baseline.
//!
//! For sample `i` the jig origin in `{B}` is
//! `x_i(Φ) = translation of t_base_flange(q_i; robot) · t_flange_sensor · t_sensor_jig_i`,
//! with `Φ` the chosen parameters (SCP numbers, optionally kinematic ones) and `t_sensor_jig_i`
//! the jig pose the sensor saw (from the five points). With the jig fixed, every `x_i` of one
//! placement must be the same point, so the estimator minimises
//!
//! `cost(Φ) = Σ_placements Σ_{i ≠ first} |x_i(Φ) − x_first(Φ)|²`  (mm²),
//!
//! the differences against the first sample of each placement (Eq. 2-3).
//!
//! # Signs
//! The OCR'd Eq. 2 reads `x_1 − x_i = (J_1 − J_i) ΔΦ`, which steps the wrong way. Linearising
//! `x_i(Φ + ΔΦ) ≈ x_i(Φ) + J_i ΔΦ` and asking the differences to vanish after the step gives
//! `(J_i − J_1) ΔΦ = x_1 − x_i`, i.e. `Δx = C ΔΦ` with `Δx_i = x_1 − x_i` and `C_i = J_i − J_1`.
//! The step is then the Gauss-Newton step `ΔΦ = (CᵀC + λI)⁻¹ Cᵀ Δx`, which is a descent
//! direction of the cost for any `λ ≥ 0` (tested).
//!
//! # Damping
//! `λ` is the seed's damping (its "weight value"). Any `λ > 0` leaves the fixed point unchanged
//! (`ΔΦ = 0` exactly where `CᵀΔx = 0`) and keeps directions the data cannot see (say a wrist
//! joint offset the SCP absorbs) at their starting values. On top of it, the seed's suggested
//! "switching technique": a step that would raise the cost is retried with `λ` ten times larger,
//! and `λ` relaxes back to the configured value after each accepted step. `λ = 0` is plain
//! Gauss-Newton and refuses singular normal equations.

use super::ParamId;
use crate::core::data::CalibrationData;
use crate::core::pose::{Iso3, PoseParams};
use crate::core::robot::{KinematicsError, RobotModel};
use nalgebra::{DMatrix, DVector, Matrix3xX, Vector3};
use serde::Serialize;

/// Settings of the seed estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedOptions {
    /// Damping `λ` added to the diagonal of `CᵀC`, whose entries are mm² per unit² (mm or rad):
    /// default `1e-6`, negligible against any direction the data determine (those entries are
    /// ~0.1 for a millimetre and ~1e3..1e5 for a radian on the seed's cell) and enough to keep
    /// unobservable directions from blowing up. `0` = undamped Gauss-Newton.
    pub lambda: f64,
    /// Upper bound on accepted steps. Default 100; on noise-free data the seed converges in a
    /// handful.
    pub max_iterations: usize,
    /// Stop when no component of the step exceeds this, in mm for lengths and radians for
    /// angles. Default `1e-10` (at a 1 m lever arm, 1e-10 rad moves a point by 1e-7 mm).
    pub step_tolerance: f64,
}

impl Default for SeedOptions {
    fn default() -> Self {
        SeedOptions {
            lambda: 1e-6,
            max_iterations: 100,
            step_tolerance: 1e-10,
        }
    }
}

/// Why the iteration stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SeedStop {
    /// The last step was below [`SeedOptions::step_tolerance`]: converged.
    StepBelowTolerance,
    /// [`SeedOptions::max_iterations`] accepted steps without converging.
    MaxIterations,
    /// No step, however damped, lowered the cost while the steps were still above the
    /// tolerance (`λ` reached its cap).
    NoDescent,
}

impl SeedStop {
    pub fn converged(self) -> bool {
        self == SeedStop::StepBelowTolerance
    }

    pub fn describe(self) -> &'static str {
        match self {
            SeedStop::StepBelowTolerance => "step below tolerance",
            SeedStop::MaxIterations => "iteration limit reached",
            SeedStop::NoDescent => "no step lowers the cost",
        }
    }
}

/// The outcome of [`identify`].
#[derive(Debug, Clone, PartialEq)]
pub struct SeedResult {
    /// Identified SCP (the starting value for components not in `params`).
    pub t_flange_sensor: PoseParams,
    /// Identified robot (nominal except for the kinematic parameters in `params`).
    pub robot: RobotModel,
    /// The parameters that were estimated, in the order given.
    pub params: Vec<ParamId>,
    /// Accepted steps.
    pub iterations: usize,
    /// Cost at the start, mm².
    pub initial_cost_mm2: f64,
    /// Cost at the end, mm² (sum of squared differences).
    pub final_cost_mm2: f64,
    /// Cost before the first step and after each accepted step, mm².
    pub cost_history_mm2: Vec<f64>,
    pub stop: SeedStop,
    /// Number of scalar equations (3 per difference).
    pub equations: usize,
}

impl SeedResult {
    pub fn converged(&self) -> bool {
        self.stop.converged()
    }
}

/// Inputs the seed estimator refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SeedError {
    #[error("seed estimator options: {0}")]
    BadOptions(&'static str),
    #[error("no parameters to identify")]
    NoParameters,
    #[error("parameter {0} is listed twice")]
    DuplicateParameter(ParamId),
    #[error("parameter {param} does not exist on a robot with {joints} joints")]
    UnknownParameter { param: ParamId, joints: usize },
    #[error("no samples")]
    NoSamples,
    #[error("{got} jig poses given for {expected} samples")]
    PoseCount { expected: usize, got: usize },
    #[error("sample {sample}: placement index {index} out of range ({count} placements)")]
    PlacementIndex {
        sample: String,
        index: usize,
        count: usize,
    },
    #[error(
        "placement {placement} has {count} usable sample(s); the seed's differencing needs at least 2"
    )]
    TooFewSamples { placement: String, count: usize },
    #[error("sample {sample}: {source}")]
    Kinematics {
        sample: String,
        source: KinematicsError,
    },
    #[error("{what} is not finite")]
    NotFinite { what: String },
    #[error(
        "the normal equations are singular (some parameter is not determined by the data); \
         use damping (lambda > 0) or identify fewer parameters"
    )]
    Singular,
}

/// A step that raises the cost by no more than this fraction counts as "not raising" it, so
/// rounding at the minimum does not read as a failed step.
const COST_SLACK: f64 = 1e-12;
/// `λ` is not raised beyond this multiple of the mean diagonal of `CᵀC`.
const LAMBDA_CAP: f64 = 1e12;

/// The jig origin in `{B}`: translation of `t_base_flange(q) · t_flange_sensor · t_sensor_jig`.
pub fn jig_origin_base(
    robot: &RobotModel,
    t_flange_sensor: &Iso3,
    q_rad: &[f64],
    t_sensor_jig: &Iso3,
) -> Result<Vector3<f64>, KinematicsError> {
    let t_base_flange = robot.t_base_flange(q_rad)?;
    Ok((t_base_flange * t_flange_sensor * t_sensor_jig)
        .translation
        .vector)
}

/// The current estimate.
#[derive(Clone)]
struct Estimate {
    robot: RobotModel,
    sensor: PoseParams,
}

impl Estimate {
    fn add(&self, params: &[ParamId], delta: &DVector<f64>) -> Estimate {
        let mut next = self.clone();
        for (p, d) in params.iter().zip(delta.iter()) {
            match *p {
                ParamId::Sensor(k) => next.sensor.0[k] += d,
                ParamId::Kin(k) => *next.robot.param_mut(k) += d,
            }
        }
        next
    }
}

/// The differencing structure: for each difference, (sample, first sample of its placement).
struct Problem<'a> {
    data: &'a CalibrationData,
    t_sensor_jig: &'a [Iso3],
    params: &'a [ParamId],
    pairs: Vec<(usize, usize)>,
}

impl Problem<'_> {
    /// Jig origins (and, on request, their Jacobians) for every sample.
    fn origins(&self, e: &Estimate, with_jacobian: bool) -> Result<Vec<Origin>, SeedError> {
        let t_flange_sensor = e.sensor.to_isometry();
        let n = self.params.len();
        self.data
            .samples
            .iter()
            .zip(self.t_sensor_jig)
            .map(|(s, t_sensor_jig)| {
                let kin_err = |source| SeedError::Kinematics {
                    sample: s.id.clone(),
                    source,
                };
                if !with_jacobian {
                    let x =
                        jig_origin_base(&e.robot, &t_flange_sensor, &s.joints_rad, t_sensor_jig)
                            .map_err(kin_err)?;
                    return Ok(Origin {
                        x,
                        jacobian: Matrix3xX::zeros(0),
                    });
                }
                let kin = e.robot.kinematics(&s.joints_rad).map_err(kin_err)?;
                let x = (kin.t_base_flange * t_flange_sensor * t_sensor_jig)
                    .translation
                    .vector;
                let d_sensor = e.sensor.derivatives(&kin.t_base_flange);
                let mut jacobian = Matrix3xX::zeros(n);
                for (c, p) in self.params.iter().enumerate() {
                    let d = match *p {
                        ParamId::Sensor(k) => d_sensor[k],
                        ParamId::Kin(k) => kin.derivative(k),
                    };
                    jacobian.set_column(c, &d.point_velocity(&x));
                }
                Ok(Origin { x, jacobian })
            })
            .collect()
    }

    /// The cost alone.
    fn cost(&self, e: &Estimate) -> Result<f64, SeedError> {
        let origins = self.origins(e, false)?;
        Ok(self
            .pairs
            .iter()
            .map(|&(i, first)| (origins[first].x - origins[i].x).norm_squared())
            .sum())
    }

    /// The cost and the normal equations `CᵀC`, `CᵀΔx`.
    fn linearise(&self, e: &Estimate) -> Result<Linearised, SeedError> {
        let origins = self.origins(e, true)?;
        let n = self.params.len();
        let mut lin = Linearised {
            cost: 0.0,
            ctc: DMatrix::zeros(n, n),
            ctdx: DVector::zeros(n),
        };
        for &(i, first) in &self.pairs {
            // Δx = x_first − x_i, C = J_i − J_first (see "Signs" above).
            let dx = origins[first].x - origins[i].x;
            let c = &origins[i].jacobian - &origins[first].jacobian;
            lin.cost += dx.norm_squared();
            lin.ctc += c.transpose() * &c;
            lin.ctdx += c.transpose() * dx;
        }
        Ok(lin)
    }
}

/// One sample's jig origin in `{B}` and its derivative with respect to the parameters.
struct Origin {
    x: Vector3<f64>,
    /// Column k: `∂x/∂params[k]` (mm per mm or per radian); empty when not requested.
    jacobian: Matrix3xX<f64>,
}

/// The problem linearised at one estimate.
struct Linearised {
    cost: f64,
    ctc: DMatrix<f64>,
    ctdx: DVector<f64>,
}

fn check_inputs(
    data: &CalibrationData,
    t_sensor_jig: &[Iso3],
    params: &[ParamId],
) -> Result<Vec<(usize, usize)>, SeedError> {
    if params.is_empty() {
        return Err(SeedError::NoParameters);
    }
    let joints = data.robot_nominal.joint_count();
    for (k, p) in params.iter().enumerate() {
        if params[..k].contains(p) {
            return Err(SeedError::DuplicateParameter(*p));
        }
        let exists = match p {
            ParamId::Sensor(i) => *i < 6,
            ParamId::Kin(kp) => kp.joint < joints,
        };
        if !exists {
            return Err(SeedError::UnknownParameter { param: *p, joints });
        }
    }
    if data.samples.is_empty() {
        return Err(SeedError::NoSamples);
    }
    if t_sensor_jig.len() != data.samples.len() {
        return Err(SeedError::PoseCount {
            expected: data.samples.len(),
            got: t_sensor_jig.len(),
        });
    }
    if !data.t_flange_sensor_nominal.0.iter().all(|v| v.is_finite()) {
        return Err(SeedError::NotFinite {
            what: "the nominal sensor pose".into(),
        });
    }
    for (j, dh) in data.robot_nominal.joints.iter().enumerate() {
        let v = [dh.theta_offset_rad, dh.d_mm, dh.a_mm, dh.alpha_rad];
        if !v.iter().all(|x| x.is_finite()) {
            return Err(SeedError::NotFinite {
                what: format!("the nominal robot's joint {}", j + 1),
            });
        }
    }
    let mut first_of = vec![None; data.placements.len()];
    let mut count = vec![0usize; data.placements.len()];
    let mut pairs = Vec::new();
    for (i, (s, pose)) in data.samples.iter().zip(t_sensor_jig).enumerate() {
        if s.placement >= data.placements.len() {
            return Err(SeedError::PlacementIndex {
                sample: s.id.clone(),
                index: s.placement,
                count: data.placements.len(),
            });
        }
        let pose_finite = pose.translation.vector.iter().all(|v| v.is_finite())
            && pose.rotation.coords.iter().all(|v| v.is_finite());
        if !pose_finite {
            return Err(SeedError::NotFinite {
                what: format!("sample {}: t_sensor_jig", s.id),
            });
        }
        if s.joints_rad.len() != joints {
            return Err(SeedError::Kinematics {
                sample: s.id.clone(),
                source: KinematicsError::JointCount {
                    expected: joints,
                    got: s.joints_rad.len(),
                },
            });
        }
        if let Some(j) = s.joints_rad.iter().position(|q| !q.is_finite()) {
            return Err(SeedError::Kinematics {
                sample: s.id.clone(),
                source: KinematicsError::NotFinite { joint: j + 1 },
            });
        }
        count[s.placement] += 1;
        match first_of[s.placement] {
            None => first_of[s.placement] = Some(i),
            Some(first) => pairs.push((i, first)),
        }
    }
    if let Some(p) = count.iter().position(|c| *c == 1) {
        return Err(SeedError::TooFewSamples {
            placement: data.placements[p].clone(),
            count: 1,
        });
    }
    Ok(pairs)
}

/// Solves `(CᵀC + λI) ΔΦ = CᵀΔx`. `None` when the damped matrix is not positive definite in
/// floating point (the caller raises `λ`); `Err(Singular)` for undamped singular equations.
fn solve_step(
    ctc: &DMatrix<f64>,
    ctdx: &DVector<f64>,
    lambda: f64,
) -> Result<Option<DVector<f64>>, SeedError> {
    let n = ctc.nrows();
    if lambda == 0.0 {
        let eig = ctc.clone().symmetric_eigen();
        let max = eig.eigenvalues.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let min = eig.eigenvalues.iter().fold(f64::INFINITY, |m, v| m.min(*v));
        if !(max > 0.0 && min > 1e-12 * max) {
            return Err(SeedError::Singular);
        }
    }
    let damped = ctc + DMatrix::identity(n, n) * lambda;
    Ok(damped
        .cholesky()
        .map(|c| c.solve(ctdx))
        .filter(|s| s.iter().all(|v| v.is_finite())))
}

/// Runs the seed's estimator on `data` from its nominal robot and SCP, with one jig pose per
/// sample (`t_sensor_jig[i]` belongs to `data.samples[i]`), for the parameters `params`.
///
/// A placement with a single sample has nothing to difference against and is refused;
/// placements without samples are ignored. Not converging is reported in the result
/// ([`SeedResult::stop`]), not as an error.
pub fn identify(
    data: &CalibrationData,
    t_sensor_jig: &[Iso3],
    params: &[ParamId],
    options: &SeedOptions,
) -> Result<SeedResult, SeedError> {
    if !(options.lambda.is_finite() && options.lambda >= 0.0) {
        return Err(SeedError::BadOptions("lambda must be a finite number >= 0"));
    }
    if !(options.step_tolerance.is_finite() && options.step_tolerance >= 0.0) {
        return Err(SeedError::BadOptions(
            "step_tolerance must be a finite number >= 0",
        ));
    }
    let pairs = check_inputs(data, t_sensor_jig, params)?;
    let problem = Problem {
        data,
        t_sensor_jig,
        params,
        pairs,
    };
    let base_lambda = options.lambda;
    let mut estimate = Estimate {
        robot: data.robot_nominal.clone(),
        sensor: data.t_flange_sensor_nominal,
    };
    let mut lin = problem.linearise(&estimate)?;
    let initial_cost_mm2 = lin.cost;
    let mut history = vec![lin.cost];
    let mut lambda = base_lambda;
    let mut iterations = 0;
    let stop = 'steps: loop {
        if iterations >= options.max_iterations {
            break SeedStop::MaxIterations;
        }
        let scale = (lin.ctc.trace() / lin.ctc.nrows() as f64).max(f64::MIN_POSITIVE);
        loop {
            if let Some(step) = solve_step(&lin.ctc, &lin.ctdx, lambda)? {
                let largest = step.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                if largest < options.step_tolerance {
                    break 'steps SeedStop::StepBelowTolerance;
                }
                let candidate = estimate.add(params, &step);
                if problem.cost(&candidate)? <= lin.cost * (1.0 + COST_SLACK) {
                    estimate = candidate;
                    lin = problem.linearise(&estimate)?;
                    history.push(lin.cost);
                    iterations += 1;
                    lambda = (lambda / 10.0).max(base_lambda);
                    if lambda < 1e-9 * scale {
                        lambda = base_lambda;
                    }
                    break;
                }
            }
            // The step raised the cost (or the damped matrix was numerically indefinite):
            // damp harder, which shortens the step and turns it towards steepest descent.
            lambda = if lambda == 0.0 {
                1e-9 * scale
            } else {
                lambda * 10.0
            };
            if lambda > LAMBDA_CAP * scale {
                break 'steps SeedStop::NoDescent;
            }
        }
    };
    Ok(SeedResult {
        t_flange_sensor: estimate.sensor,
        robot: estimate.robot,
        params: params.to_vec(),
        iterations,
        initial_cost_mm2,
        final_cost_mm2: lin.cost,
        cost_history_mm2: history,
        stop,
        equations: 3 * problem.pairs.len(),
    })
}

#[cfg(test)]
mod tests;
