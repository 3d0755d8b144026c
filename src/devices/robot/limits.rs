//! Host-side motion limits: every move target is checked here before anything is sent.
//!
//! The controller has its own limits, but a calibration campaign runs unattended and a bad
//! plan (a typo in a pose file, a planner bug) must be stopped by the host with a named
//! error, not discovered as a controller fault after the robot has started moving.

use super::message::{as_sent, JOINT_DECIMALS, MAX_AXES, SPEED_DECIMALS};
use thiserror::Error;

/// A joint-space target: degrees per axis, speed in percent of the controller's maximum
/// joint speed (the unit `MOVE` uses on the wire).
#[derive(Debug, Clone, PartialEq)]
pub struct MoveTarget {
    pub joints_deg: Vec<f64>,
    pub speed_pct: f64,
}

impl MoveTarget {
    /// The target as the controller will read it: `MOVE` rounds to its decimals, which can
    /// carry a target a hair inside a limit to a hair outside it. The limits are checked on
    /// this too.
    pub fn as_sent(&self) -> MoveTarget {
        MoveTarget {
            joints_deg: self
                .joints_deg
                .iter()
                .map(|j| as_sent(*j, JOINT_DECIMALS))
                .collect(),
            speed_pct: as_sent(self.speed_pct, SPEED_DECIMALS),
        }
    }
}

/// Joint limits and a speed cap supplied by the caller (from the cell configuration).
#[derive(Debug, Clone, PartialEq)]
pub struct MotionLimits {
    /// Lowest allowed reading per axis, degrees.
    pub joint_min_deg: Vec<f64>,
    /// Highest allowed reading per axis, degrees.
    pub joint_max_deg: Vec<f64>,
    /// Highest speed a move may request, percent of the controller maximum, in (0, 100].
    pub max_speed_pct: f64,
}

/// Why a move target or a set of limits was refused (joints numbered from 1, as on a
/// teach pendant).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LimitError {
    #[error(
        "limits list {min} minimum(s) and {max} maximum(s); they must match, 1..={MAX_AXES} axes"
    )]
    LimitsShape { min: usize, max: usize },
    #[error("joint {joint}: limits [{min_deg}, {max_deg}] deg are not an increasing finite range")]
    LimitsRange {
        joint: usize,
        min_deg: f64,
        max_deg: f64,
    },
    #[error("speed cap {0} % is outside (0, 100]")]
    SpeedCap(f64),
    #[error("target has {got} joint values, the robot has {expected} axes")]
    JointCount { expected: usize, got: usize },
    #[error(
        "joint {joint}: target {value_deg} deg is outside the limits [{min_deg}, {max_deg}] deg"
    )]
    JointOutOfRange {
        joint: usize,
        value_deg: f64,
        min_deg: f64,
        max_deg: f64,
    },
    #[error("speed {speed_pct} % is outside (0, {max_pct}] %")]
    SpeedOutOfRange { speed_pct: f64, max_pct: f64 },
}

impl MotionLimits {
    /// The number of axes these limits describe.
    pub fn axis_count(&self) -> usize {
        self.joint_min_deg.len()
    }

    /// Checks that the limits themselves make sense.
    pub fn validate(&self) -> Result<(), LimitError> {
        let (min, max) = (self.joint_min_deg.len(), self.joint_max_deg.len());
        if min != max || !(1..=MAX_AXES).contains(&min) {
            return Err(LimitError::LimitsShape { min, max });
        }
        for (i, (&lo, &hi)) in self
            .joint_min_deg
            .iter()
            .zip(&self.joint_max_deg)
            .enumerate()
        {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(LimitError::LimitsRange {
                    joint: i + 1,
                    min_deg: lo,
                    max_deg: hi,
                });
            }
        }
        // Written so that NaN fails too.
        if !(self.max_speed_pct > 0.0 && self.max_speed_pct <= 100.0) {
            return Err(LimitError::SpeedCap(self.max_speed_pct));
        }
        Ok(())
    }

    /// Checks a target against these limits (which must be valid).
    pub fn check(&self, target: &MoveTarget) -> Result<(), LimitError> {
        self.validate()?;
        if target.joints_deg.len() != self.axis_count() {
            return Err(LimitError::JointCount {
                expected: self.axis_count(),
                got: target.joints_deg.len(),
            });
        }
        let bounds = self.joint_min_deg.iter().zip(&self.joint_max_deg);
        for (i, (&value_deg, (&min_deg, &max_deg))) in
            target.joints_deg.iter().zip(bounds).enumerate()
        {
            if !(value_deg >= min_deg && value_deg <= max_deg) {
                return Err(LimitError::JointOutOfRange {
                    joint: i + 1,
                    value_deg,
                    min_deg,
                    max_deg,
                });
            }
        }
        if !(target.speed_pct > 0.0 && target.speed_pct <= self.max_speed_pct) {
            return Err(LimitError::SpeedOutOfRange {
                speed_pct: target.speed_pct,
                max_pct: self.max_speed_pct,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> MotionLimits {
        MotionLimits {
            joint_min_deg: vec![-170.0, -90.0],
            joint_max_deg: vec![170.0, 90.0],
            max_speed_pct: 30.0,
        }
    }

    fn target(joints_deg: Vec<f64>, speed_pct: f64) -> MoveTarget {
        MoveTarget {
            joints_deg,
            speed_pct,
        }
    }

    #[test]
    fn inside_passes_and_edges_are_inclusive() {
        assert_eq!(limits().check(&target(vec![0.0, 0.0], 10.0)), Ok(()));
        assert_eq!(limits().check(&target(vec![-170.0, 90.0], 30.0)), Ok(()));
    }

    #[test]
    fn each_violation_is_named() {
        let l = limits();
        assert_eq!(
            l.check(&target(vec![0.0, 90.5], 10.0)),
            Err(LimitError::JointOutOfRange {
                joint: 2,
                value_deg: 90.5,
                min_deg: -90.0,
                max_deg: 90.0
            })
        );
        assert!(matches!(
            l.check(&target(vec![f64::NAN, 0.0], 10.0)),
            Err(LimitError::JointOutOfRange { joint: 1, .. })
        ));
        assert_eq!(
            l.check(&target(vec![0.0], 10.0)),
            Err(LimitError::JointCount {
                expected: 2,
                got: 1
            })
        );
        for speed in [0.0, -1.0, 30.01, f64::NAN] {
            assert!(matches!(
                l.check(&target(vec![0.0, 0.0], speed)),
                Err(LimitError::SpeedOutOfRange { .. })
            ));
        }
    }

    #[test]
    fn the_rounded_wire_value_is_what_counts() {
        let l = MotionLimits {
            joint_min_deg: vec![0.0],
            joint_max_deg: vec![210.349362],
            max_speed_pct: 25.006,
        };
        let inside = target(vec![210.349362], 25.0);
        assert_eq!(l.check(&inside), Ok(()));
        // 210.349362 goes out as 210.3494, above the limit.
        assert!(matches!(
            l.check(&inside.as_sent()),
            Err(LimitError::JointOutOfRange { value_deg, .. }) if value_deg == 210.3494
        ));
        // 25.006 % goes out as 25.01 %, above the cap.
        let fast = target(vec![1.0], 25.006);
        assert_eq!(l.check(&fast), Ok(()));
        assert!(l.check(&fast.as_sent()).is_err());
        assert_eq!(
            target(vec![1.23456], 10.0).as_sent().joints_deg,
            vec![1.2346]
        );
    }

    #[test]
    fn bad_limits_are_refused() {
        let mut l = limits();
        l.joint_max_deg.pop();
        assert!(matches!(l.validate(), Err(LimitError::LimitsShape { .. })));
        let mut l = limits();
        l.joint_min_deg[1] = 95.0;
        assert!(matches!(
            l.validate(),
            Err(LimitError::LimitsRange { joint: 2, .. })
        ));
        let mut l = limits();
        l.max_speed_pct = 150.0;
        assert_eq!(l.validate(), Err(LimitError::SpeedCap(150.0)));
    }
}
