//! The jig pose from one sample's five points, as the solve command uses it.

use crate::core::five_point::{jig_pose_from_five_points, FivePointTolerances, Labelling};
use crate::core::jig::{FivePoints, Jig};
use crate::core::pose::Iso3;

/// The jig's pose in the sensor frame, `t_sensor_jig`, or why it cannot be computed. The
/// dataset's labels are taken as given (a dataset stores labelled points).
pub(crate) fn jig_pose(jig: &Jig, points: &FivePoints) -> Result<Iso3, String> {
    jig_pose_from_five_points(
        jig,
        points,
        Labelling::Known,
        &FivePointTolerances::default(),
    )
    .map(|e| e.t_sensor_jig)
    .map_err(|e| e.to_string())
}
