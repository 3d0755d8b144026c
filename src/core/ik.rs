//! Numerical inverse kinematics of a serial chain: the joint readings that put a tool frame
//! (here the sensor) at a wanted pose in the base, found by the core's damped least-squares
//! kernel ([`super::lsq`]) from a start configuration (the taught pose), then checked against
//! the joint limits.
//!
//! Residual: the tool origin's position error (mm) and the rotation error (rotation vector,
//! radians, times a lever arm so both are in mm). Its Jacobian comes from the chain's spatial
//! derivatives ([`crate::core::robot::FlangeKinematics::d_joint`]).

use super::lsq::{self, Damping, LsqProblem, LsqSettings, NormalEquations};
use super::pose::Iso3;
use super::robot::{KinematicsError, RobotModel};
use nalgebra::{DMatrix, DVector, Dyn, Vector3};

/// Tolerances of a solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSettings {
    /// mm per radian that makes rotation errors commensurable with position errors.
    pub lever_arm_mm: f64,
    /// Largest accepted position error, mm, and rotation error, radians.
    pub max_position_error_mm: f64,
    pub max_rotation_error_rad: f64,
    pub max_iterations: usize,
}

impl Default for IkSettings {
    fn default() -> Self {
        IkSettings {
            lever_arm_mm: 200.0,
            max_position_error_mm: 1e-6,
            max_rotation_error_rad: 1e-8,
            max_iterations: 200,
        }
    }
}

/// Why no joint readings were found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    #[error("the pose is not reached: {position_mm:.3} mm and {rotation_deg:.4} degrees off")]
    NotReached { position_mm: f64, rotation_deg: f64 },
    #[error("joint {joint} would be at {value_deg:.2} degrees, outside its limits")]
    OutsideLimits { joint: usize, value_deg: f64 },
    #[error("joint limits must have one finite (min <= max) pair per joint")]
    BadLimits,
}

struct IkProblem<'a> {
    robot: &'a RobotModel,
    t_flange_tool: &'a Iso3,
    target: &'a Iso3,
    lever: f64,
}

impl IkProblem<'_> {
    /// `(position error, rotation error)` of the tool at `q` (base frame).
    fn error(&self, q: &[f64]) -> Option<(Vector3<f64>, Vector3<f64>, Iso3)> {
        let t = self.robot.t_base_flange(q).ok()? * self.t_flange_tool;
        let dp = t.translation.vector - self.target.translation.vector;
        let dr = (t.rotation * self.target.rotation.inverse()).scaled_axis();
        Some((dp, dr, t))
    }

    fn cost_of(&self, dp: &Vector3<f64>, dr: &Vector3<f64>) -> f64 {
        dp.norm_squared() + (dr * self.lever).norm_squared()
    }
}

impl LsqProblem<Dyn> for IkProblem<'_> {
    type Point = Vec<f64>;
    type Error = KinematicsError;

    fn linearize(&mut self, q: &Vec<f64>) -> Result<NormalEquations<Dyn>, KinematicsError> {
        let k = self.robot.kinematics(q)?;
        let t = k.t_base_flange * self.t_flange_tool;
        let origin = t.translation.vector;
        let n = q.len();
        let mut j = DMatrix::zeros(6, n);
        for i in 0..n {
            let d = k.d_joint(i);
            let v = d.point_velocity(&origin);
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, i)
                .copy_from(&(d.omega * self.lever));
        }
        let dp = origin - self.target.translation.vector;
        let dr = (t.rotation * self.target.rotation.inverse()).scaled_axis();
        let r = DVector::from_iterator(
            6,
            dp.iter().copied().chain((dr * self.lever).iter().copied()),
        );
        Ok(NormalEquations {
            jtj: j.transpose() * &j,
            jtr: j.transpose() * &r,
            cost: self.cost_of(&dp, &dr),
        })
    }

    fn trial_cost(&self, q: &Vec<f64>) -> Option<f64> {
        self.error(q).map(|(dp, dr, _)| self.cost_of(&dp, &dr))
    }

    fn apply(&self, q: &Vec<f64>, step: &DVector<f64>) -> Vec<f64> {
        q.iter().zip(step.iter()).map(|(a, b)| a + b).collect()
    }
}

/// Joint readings (radians) that put `t_flange_tool` at `t_base_tool`, starting from `start`,
/// within `[joint_min_rad, joint_max_rad]`. The solution is the one the iteration reaches from
/// `start` (the nearest branch in practice), never a guess between branches.
pub fn solve_ik(
    robot: &RobotModel,
    t_flange_tool: &Iso3,
    t_base_tool: &Iso3,
    start: &[f64],
    joint_min_rad: &[f64],
    joint_max_rad: &[f64],
    settings: &IkSettings,
) -> Result<Vec<f64>, IkError> {
    let n = robot.joint_count();
    if joint_min_rad.len() != n
        || joint_max_rad.len() != n
        || joint_min_rad
            .iter()
            .zip(joint_max_rad)
            .any(|(a, b)| !(a.is_finite() && b.is_finite() && a <= b))
    {
        return Err(IkError::BadLimits);
    }
    robot.t_base_flange(start)?;
    let lever = if settings.lever_arm_mm.is_finite() && settings.lever_arm_mm > 0.0 {
        settings.lever_arm_mm
    } else {
        200.0
    };
    let mut problem = IkProblem {
        robot,
        t_flange_tool,
        target: t_base_tool,
        lever,
    };
    let kernel = LsqSettings {
        damping: Damping::Marquardt,
        initial_lambda: 1e-3,
        max_iterations: settings.max_iterations.max(1),
        cost_tolerance: 1e-24,
        max_rejections: 40,
        ..LsqSettings::default()
    };
    let out = lsq::minimize(&mut problem, start.to_vec(), &kernel)?;
    let q = out.point;
    let Some((dp, dr, _)) = problem.error(&q) else {
        return Err(IkError::NotReached {
            position_mm: f64::INFINITY,
            rotation_deg: f64::INFINITY,
        });
    };
    if dp.norm() > settings.max_position_error_mm || dr.norm() > settings.max_rotation_error_rad {
        return Err(IkError::NotReached {
            position_mm: dp.norm(),
            rotation_deg: dr.norm().to_degrees(),
        });
    }
    for (i, v) in q.iter().enumerate() {
        if *v < joint_min_rad[i] || *v > joint_max_rad[i] {
            return Err(IkError::OutsideLimits {
                joint: i + 1,
                value_deg: v.to_degrees(),
            });
        }
    }
    Ok(q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::identify::testkit::test_robot;
    use crate::core::pose::Pose6;
    use rand::{RngExt, SeedableRng};

    fn limits() -> (Vec<f64>, Vec<f64>) {
        (vec![-3.0; 6], vec![3.0; 6])
    }

    #[test]
    fn reaches_poses_near_the_start_and_respects_limits() {
        let robot = test_robot();
        let tool = Pose6 {
            x: -17.0,
            y: -76.0,
            z: 117.0,
            rx: 0.0,
            ry: 0.0,
            rz: 20.0,
        }
        .to_isometry();
        let taught: Vec<f64> = [-30.0, 10.0, -5.0, 0.0, -60.0, 0.0]
            .iter()
            .map(|d: &f64| d.to_radians())
            .collect();
        let (lo, hi) = limits();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for _ in 0..20 {
            let q_true: Vec<f64> = taught
                .iter()
                .map(|q| q + rng.random_range(-0.3..0.3))
                .collect();
            let target = robot.t_base_flange(&q_true).unwrap() * tool;
            let q = solve_ik(
                &robot,
                &tool,
                &target,
                &taught,
                &lo,
                &hi,
                &IkSettings::default(),
            )
            .unwrap();
            let reached = robot.t_base_flange(&q).unwrap() * tool;
            assert!((reached.translation.vector - target.translation.vector).norm() < 1e-5);
        }
        // The same target with a limit that excludes the solution: refused, by joint.
        let target = robot.t_base_flange(&taught).unwrap() * tool;
        let mut hi2 = hi.clone();
        hi2[4] = -1.2;
        let e = solve_ik(
            &robot,
            &tool,
            &target,
            &taught,
            &lo,
            &hi2,
            &IkSettings::default(),
        )
        .unwrap_err();
        assert!(matches!(e, IkError::OutsideLimits { joint: 5, .. }), "{e}");
    }

    #[test]
    fn unreachable_poses_and_bad_inputs_are_errors() {
        let robot = test_robot();
        let tool = Iso3::identity();
        let (lo, hi) = limits();
        let far = Iso3::translation(10_000.0, 0.0, 0.0);
        let start = vec![0.1; 6];
        assert!(matches!(
            solve_ik(
                &robot,
                &tool,
                &far,
                &start,
                &lo,
                &hi,
                &IkSettings::default()
            ),
            Err(IkError::NotReached { .. })
        ));
        assert!(matches!(
            solve_ik(
                &robot,
                &tool,
                &far,
                &start,
                &lo[..5],
                &hi,
                &IkSettings::default()
            ),
            Err(IkError::BadLimits)
        ));
        assert!(solve_ik(
            &robot,
            &tool,
            &far,
            &[0.0; 5],
            &lo,
            &hi,
            &IkSettings::default()
        )
        .is_err());
    }
}
