//! Identification: which parameters are estimated, and the estimators.
//!
//! Both estimators name their unknowns with [`ParamId`]: the six SCP numbers
//! (`t_flange_sensor` in the `trans-rz-ry-rx` convention) and any kinematic parameter.

pub mod evaluation;
pub mod seed;
#[cfg(test)]
pub(crate) mod testkit;

use super::robot::{KinParam, RobotModel};
use std::fmt;

/// One identifiable robot-or-sensor parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ParamId {
    /// Component `i` of the SCP in [`crate::core::pose::Pose6::NAMES`] order (`x y z rx ry rz`).
    Sensor(usize),
    Kin(KinParam),
}

impl ParamId {
    pub const SENSOR_ALL: [ParamId; 6] = [
        ParamId::Sensor(0),
        ParamId::Sensor(1),
        ParamId::Sensor(2),
        ParamId::Sensor(3),
        ParamId::Sensor(4),
        ParamId::Sensor(5),
    ];

    /// Angles are reported in degrees, lengths in mm.
    pub fn is_angle(self) -> bool {
        match self {
            ParamId::Sensor(i) => i >= 3,
            ParamId::Kin(k) => k.kind.is_angle(),
        }
    }

    /// The unit at the edge.
    pub fn unit(self) -> &'static str {
        if self.is_angle() {
            "deg"
        } else {
            "mm"
        }
    }

    /// Parses `x y z rx ry rz` (sensor) or `theta4`, `d1`, `a2`, `alpha3`.
    pub fn parse(s: &str, robot: &RobotModel) -> Result<ParamId, String> {
        if let Some(i) = crate::core::pose::Pose6::NAMES.iter().position(|n| *n == s) {
            return Ok(ParamId::Sensor(i));
        }
        KinParam::parse(s, robot.joint_count()).map(ParamId::Kin)
    }
}

impl fmt::Display for ParamId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamId::Sensor(i) => write!(f, "sensor.{}", crate::core::pose::Pose6::NAMES[*i]),
            ParamId::Kin(k) => write!(f, "{k}"),
        }
    }
}

pub mod ml;
pub mod noise_scale;
pub mod observability;
pub mod prior;
pub mod selection;
pub mod unknowns;
pub mod validation;
