//! The seed paper's path: each sample's jig pose (the paper's, unrefined) into the seed's
//! differencing, and its Fig. 5 before and after.

use super::report::{BeforeAfter, SolveReport};
use super::select::Selection;
use super::{Solution, SolveError, SolveOptions};
use crate::core::data::CalibrationData;
use crate::core::identify::evaluation::evaluate;
use crate::core::identify::seed::{self, SeedOptions};
use crate::core::pose::Iso3;

pub(super) fn solve(
    data: &CalibrationData,
    sel: Selection,
    opts: &SolveOptions,
) -> Result<Solution, SolveError> {
    let used = &sel.with_pose;
    if used.samples.is_empty() {
        return Err(SolveError::NoUsableSamples {
            skipped: sel.without_pose.len(),
        });
    }
    // The seed is kept as a faithful baseline: it gets the paper's pose, not the refined one.
    let poses: Vec<Iso3> = sel.poses.iter().map(|p| p.t_sensor_jig_seed).collect();
    let result = seed::identify(used, &poses, &opts.params, &SeedOptions::default())?;
    let before = evaluate(
        used,
        &used.robot_nominal,
        &used.t_flange_sensor_nominal,
        &poses,
    )?;
    let after = evaluate(used, &result.robot, &result.t_flange_sensor, &poses)?;
    let report = SolveReport::from_seed(
        opts.dataset_label.clone(),
        used,
        data.samples.len(),
        sel.without_pose,
        &result,
        BeforeAfter { before, after },
    );
    Ok(Solution { report, ml: None })
}
