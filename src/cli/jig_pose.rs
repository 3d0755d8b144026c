//! The jig pose from one sample's five points, as the seed's estimator uses it.

use crate::core::five_point::{jig_pose_from_five_points, FivePointTolerances, Labelling};
use crate::core::jig::{FivePoints, Jig};
use crate::core::pose::Iso3;

/// The jig's pose in the sensor frame, `t_sensor_jig`, as the seed paper computes it (Section
/// 3: closed form and rigid fit, no refinement), or why it cannot be computed. The seed
/// estimator is kept as a faithful baseline, so it gets the paper's pose, not ours. The
/// dataset's labels are taken as given (a dataset stores labelled points).
pub(crate) fn jig_pose(jig: &Jig, points: &FivePoints) -> Result<Iso3, String> {
    jig_pose_from_five_points(
        jig,
        points,
        Labelling::Known,
        &FivePointTolerances::default(),
    )
    .map(|e| e.t_sensor_jig_seed)
    .map_err(|e| e.to_string())
}
