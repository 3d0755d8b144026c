//! The campaign's identification: the same [`crate::solve`] call as `scpcal solve` on the
//! campaign's dataset, handed the jig poses the quality gate already found. The dataset on
//! disk states the configured noise figures, so `scpcal solve dataset.json` replays the
//! result offline.

use super::config::Settings;
use super::records::ResultFile;
use crate::format::dataset::Dataset;
use crate::solve::{self, SamplePose, SolveError, SolveOptions};

/// The solve options of the configuration; the report names the dataset `dataset_label`
/// (the campaign's `dataset.json`).
pub fn options(settings: &Settings, dataset_label: &str) -> SolveOptions {
    SolveOptions {
        method: settings.method,
        params: settings.params.clone(),
        robust: settings.robust,
        estimate_jig: settings.estimate_jig,
        noise: Some(settings.noise_model()),
        kinematics: settings.kinematics,
        priors: settings.priors.clone(),
        dataset_label: dataset_label.to_string(),
    }
}

/// Identifies from the campaign's samples (`poses[i]`: sample `i`'s jig pose when known) and
/// judges the result against `[acceptance]`.
pub fn identify(
    settings: &Settings,
    campaign: &str,
    dataset_label: &str,
    dataset: &Dataset,
    poses: &[Option<SamplePose>],
) -> Result<ResultFile, SolveError> {
    let mut report =
        solve::solve_with_poses(dataset, poses, &options(settings, dataset_label))?.report;
    // Every stored result carries its verdict against the configured `[acceptance]`.
    report.judge(&settings.acceptance);
    Ok(ResultFile::new(campaign.to_string(), report))
}
