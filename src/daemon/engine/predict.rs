//! The accuracy prediction of a campaign with listed (fixed) poses, made again once the first
//! sample of each placement has located its jig: the preflight's prediction had to assume
//! where the jigs stand (the simulated cell's placements, say), this one uses this cell's.
//! (Generated placements get theirs from the planner, `preflight::plan_placement`.)
//!
//! The poses are listed and cannot change, so a prediction that misses the target does not
//! stop the campaign: it is shown in `status` and the `prediction` event, with its warning,
//! for the operator's decision on the result.

use super::current::Current;
use super::error::StepError;
use super::persist::Persist;
use super::Next;
use crate::daemon::api::Prediction;
use crate::daemon::config::Settings;
use std::sync::Arc;

/// Predicts the campaign from every jig located so far, stores the plan file and keeps the
/// prediction for the status. A prediction that cannot be made is logged, not a fault.
pub async fn predict_from_measured(
    settings: Arc<Settings>,
    persist: &Persist,
    cur: &mut Current,
) -> Result<Next, StepError> {
    let p = cur.record.placement;
    cur.predicted.insert(p);
    let Some(first) = cur.dataset.data.samples_of(p).next().map(|s| s.id.clone()) else {
        return Ok(Next::Stay);
    };
    let name = cur.record.name.clone();
    let poses = cur.planned_poses_deg();
    let data = cur.dataset.data.clone();
    let s = settings.clone();
    let stage = format!("after {first}");
    let job = tokio::task::spawn_blocking(move || {
        crate::daemon::plan::predict_campaign(&s, &name, &poses, &data, &stage)
    });
    let planned = match job.await {
        Ok(Ok(planned)) => planned,
        Ok(Err(e)) => {
            tracing::warn!(
                campaign = %cur.record.id,
                "no prediction from the jig located by {first}: {e}"
            );
            return Ok(Next::Stay);
        }
        Err(e) => return Err(StepError::PlannerCrashed(e.to_string())),
    };
    let (id, file) = (cur.record.id.clone(), planned.file.clone());
    persist
        .write(move |s| s.save_plan(&id, &file))
        .await
        .map_err(StepError::persist("save the plan"))?;
    let prediction = Prediction::of_plan(&planned.file);
    match &prediction.warning {
        Some(w) => {
            tracing::warn!(campaign = %cur.record.id, "{} ({}): {w}", prediction.stage, prediction.basis)
        }
        None => tracing::info!(
            campaign = %cur.record.id,
            "predicted SCP origin std {:?} mm ({}, {})",
            prediction.sensor_origin_std_mm,
            prediction.stage,
            prediction.basis
        ),
    }
    cur.prediction = Some(prediction);
    Ok(Next::Stay)
}
