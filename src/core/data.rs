//! Calibration data as the core sees it: what a dataset file holds, in core units.
//!
//! [`crate::format::dataset`] converts the file (mm, degrees) to and from this; the simulator
//! produces it; the estimators consume it.

use super::jig::{FivePoints, Jig};
use super::pose::PoseParams;
use super::robot::RobotModel;

/// One robot configuration and what the sensor saw there.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Stable identifier, e.g. `A-01`.
    pub id: String,
    /// Index into [`CalibrationData::placements`].
    pub placement: usize,
    /// Joint readings, radians.
    pub joints_rad: Vec<f64>,
    /// The five string crossings `(y, z)` in `{P}`, mm, by [`super::jig::StringId::index`].
    pub points: FivePoints,
}

/// Everything an identification needs, self-contained.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationData {
    /// The nominal robot model (the one the controller believes).
    pub robot_nominal: RobotModel,
    /// The jig as designed or as measured.
    pub jig: Jig,
    /// Nominal sensor pose on the flange, `t_flange_sensor` (mm, radians).
    pub t_flange_sensor_nominal: PoseParams,
    /// Names of the jig placements, in order of first appearance.
    pub placements: Vec<String>,
    pub samples: Vec<Sample>,
}

impl CalibrationData {
    /// Samples of one placement, in file order.
    pub fn samples_of(&self, placement: usize) -> impl Iterator<Item = &Sample> {
        self.samples
            .iter()
            .filter(move |s| s.placement == placement)
    }

    /// A copy without the samples of one placement (for leave-one-placement-out validation).
    pub fn without_placement(&self, placement: usize) -> CalibrationData {
        let mut d = self.clone();
        d.samples.retain(|s| s.placement != placement);
        d
    }
}
