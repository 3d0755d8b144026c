//! Preflight and the planning glue. Preflight runs before the first move and on every resume:
//! reachable, servo on, no e-stop, no fault, not moving (a motion that is the daemon's own is
//! stopped first, one that is not is left alone and paused on: see `motion`); the sensor
//! answers (a connection gone stale while idle is reopened once); every planned pose inside
//! the limits; the predicted accuracy of the plan reaches the target. Pose
//! planning (`daemon::plan`) runs on a blocking thread: the a-priori plan at preflight, and
//! the poses of each generated placement once its taught pose has located the jig.

use super::current::Current;
use super::error::StepError;
use super::health::{DeviceHealth, Health};
use super::motion::{stop_and_wait_standstill, Outstanding};
use super::persist::Persist;
use super::{Devices, Next};
use crate::daemon::api::{Phase, Prediction};
use crate::daemon::config::Settings;
use crate::devices::robot::{MoveTarget, RobotController};
use crate::devices::sensor::{LineSensor, SensorError};
use std::sync::Arc;

/// Device state and limits before anything moves (see the module's note). The first pose's
/// measurement then proves the jig is in view.
pub async fn preflight<R: RobotController, S: LineSensor>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    settings: &Arc<Settings>,
    persist: &Persist,
    cur: &mut Current,
    own: &mut Option<Outstanding>,
) -> Result<Next, StepError> {
    let identity = health
        .robot(devices.robot.identify().await)
        .map_err(StepError::Preflight)?;
    if identity.axis_count != settings.robot_nominal.joint_count() {
        return Ok(Next::Phase(
            Phase::Failed,
            Some(format!(
                "preflight: the controller has {} axes, the configuration {}",
                identity.axis_count,
                settings.robot_nominal.joint_count()
            )),
        ));
    }
    let state = health
        .robot_ready(devices.robot.state().await)
        .map_err(StepError::Preflight)?;
    if state.in_motion {
        let Some(was) = own.clone() else {
            return Err(StepError::MovingNotOurs);
        };
        // The daemon's own motion: stopped here, never moved on from while it runs.
        match stop_and_wait_standstill(&mut devices.robot).await {
            Ok(stop) => {
                tracing::warn!(%was, %stop, "preflight stopped a motion the daemon had started");
                *own = None;
            }
            Err(error) => {
                health.robot = DeviceHealth::Error(error.to_string());
                return Err(StepError::OwnMotionNotStopped { was, error });
            }
        }
    }
    let ping = match devices.sensor.ping().await {
        // A connection that went stale while the daemon was idle (the sensor restarted) shows
        // only now; the link reopens it on the next call, so one more try tells a stale link
        // from a lost sensor.
        Err(SensorError::LinkLost { .. }) => devices.sensor.ping().await,
        first => first,
    };
    health.sensor(ping).map_err(StepError::Preflight)?;
    for (p, placement) in cur.record.plan.iter().enumerate() {
        for (k, q) in placement.poses_deg.iter().enumerate() {
            let target = MoveTarget {
                joints_deg: q.clone(),
                speed_pct: settings.speed_percent,
            };
            if let Err(e) = settings.limits.check(&target) {
                return Ok(Next::Phase(
                    Phase::Failed,
                    Some(format!(
                        "preflight: pose {}: {e}",
                        cur.record.sample_id(p, k)
                    )),
                ));
            }
        }
    }
    if let Some(reason) = preflight_plan(settings.clone(), persist, cur).await? {
        return Ok(Next::Phase(
            Phase::Failed,
            Some(format!("preflight: {reason}")),
        ));
    }
    Ok(Next::Phase(Phase::Measuring, None))
}

/// Plans the whole campaign with the assumed jig poses and stores it as `plan.json`; returns a
/// reason to refuse the campaign when the prediction misses `estimator.target_sensor_std_mm`
/// (or cannot be made while a target is set), unless `estimator.allow_poor_plan`.
async fn preflight_plan(
    settings: Arc<Settings>,
    persist: &Persist,
    cur: &mut Current,
) -> Result<Option<String>, StepError> {
    let name = cur.record.name.clone();
    let poses = cur.planned_poses_deg();
    let s = settings.clone();
    // Placements measured before a pause or restart are predicted where they were measured.
    let data = cur.dataset.data.clone();
    let job = tokio::task::spawn_blocking(move || {
        crate::daemon::plan::predict_campaign(&s, &name, &poses, &data, "preflight")
    });
    let strict = settings.target_sensor_std_mm.is_some() && !settings.allow_poor_plan;
    match job.await {
        Ok(Ok(planned)) => {
            let (id, file) = (cur.record.id.clone(), planned.file.clone());
            persist
                .write(move |s| s.save_plan(&id, &file))
                .await
                .map_err(StepError::persist("save the plan"))?;
            cur.prediction = Some(Prediction::of_plan(&planned.file));
            Ok(planned.refusal(&settings))
        }
        // Without a target the a-priori plan is information only: the jig poses it assumes
        // are guesses, and the real plan is made once each taught pose has been measured.
        Ok(Err(e)) if strict => Ok(Some(format!(
            "cannot predict whether the poses reach the target accuracy: {e}"
        ))),
        Ok(Err(_)) => Ok(None),
        Err(e) => Err(StepError::PlannerCrashed(e.to_string())),
    }
}

/// Chooses the remaining poses of the current (generated) placement from its measured taught
/// pose, appends them to the record and stores the plan; fails the campaign when no plan can
/// be made or it misses the target accuracy (unless allowed).
pub async fn plan_placement(
    settings: Arc<Settings>,
    persist: &Persist,
    cur: &mut Current,
) -> Result<Next, StepError> {
    let p = cur.record.placement;
    let name = cur.record.name.clone();
    let poses = cur.planned_poses_deg();
    let data = cur.dataset.data.clone();
    let s = settings.clone();
    let job = tokio::task::spawn_blocking(move || {
        crate::daemon::plan::plan_after_first_sample(&s, &name, &poses, &data, p)
    });
    let placement = cur.record.plan[p].name.clone();
    let (planned, new_poses) = match job.await {
        Ok(Ok(out)) => out,
        Ok(Err(e)) => {
            return Ok(Next::Phase(
                Phase::Failed,
                Some(format!("plan of placement {placement}: {e}")),
            ))
        }
        Err(e) => return Err(StepError::PlannerCrashed(e.to_string())),
    };
    let (id, file) = (cur.record.id.clone(), planned.file.clone());
    persist
        .write(move |s| s.save_plan(&id, &file))
        .await
        .map_err(StepError::persist("save the plan"))?;
    cur.prediction = Some(Prediction::of_plan(&planned.file));
    if let Some(reason) = planned.refusal(&settings) {
        return Ok(Next::Phase(
            Phase::Failed,
            Some(format!("plan of placement {placement}: {reason}")),
        ));
    }
    let mut record = cur.record.clone();
    record.plan[p].poses_deg.extend(new_poses);
    let saved = record.clone();
    persist
        .write(move |s| s.save_record(&saved))
        .await
        .map_err(StepError::persist(format!(
            "save the plan of placement {placement}"
        )))?;
    cur.record = record;
    Ok(Next::Stay)
}
