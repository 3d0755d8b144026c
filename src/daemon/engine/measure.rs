//! The measuring step: move to a pose, trigger, extract the five points, pass the quality
//! gate, append the sample to the campaign's journal (`protocol/journal.md`), its flush left
//! to run behind the next move (`pending`: the sample is reported once it is on disk); and
//! what a pose that keeps failing the gate leads to.

use super::current::Current;
use super::error::{Fault, GateRefusal, StepError};
use super::health::{DeviceHealth, Health};
use super::motion::{after_failed_settle, move_may_be_on_its_way, stop_with_retry, Outstanding};
use super::pending::{Flushed, Pending};
use super::persist::Persist;
use super::{Devices, Next};
use crate::core::data::Sample;
use crate::core::jig::FivePoints;
use crate::core::profile::{extract_five_points, label_reported_points};
use crate::daemon::api::{Event, Phase};
use crate::daemon::config::Settings;
use crate::daemon::store::SkippedPose;
use crate::devices::robot::{MoveTarget, RobotController, RobotError};
use crate::devices::sensor::link::SensorTemperatures;
use crate::devices::sensor::{LineSensor, Measurement};
use crate::format::dataset::{SampleExtras, SampleFile, SensorTemperaturesFile};
use crate::format::journal;
use crate::solve::SamplePose;
use tokio::sync::broadcast;

/// Moves to `q_deg`, waits until settled, reads the joints. If the move failed in a way that
/// leaves the robot possibly moving with nobody watching, a STOP is attempted and retried
/// while it does not get through (never the move again), its outcome part of the fault, and
/// `own` notes the motion as the daemon's until it is seen stopped or a later move settles.
pub async fn move_to_pose<R: RobotController, S>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    settings: &Settings,
    own: &mut Option<Outstanding>,
    q_deg: &[f64],
) -> Result<Vec<f64>, Fault> {
    let target = MoveTarget {
        joints_deg: q_deg.to_vec(),
        speed_pct: settings.speed_percent,
    };
    // Noted before the MOVE goes out, so that a step dropped while the robot moves (abort,
    // stop, shutdown) leaves the motion marked as the daemon's.
    let before = own.replace(Outstanding::Cancelled);
    if let Err(e) = devices.robot.move_to(&target).await {
        if !move_may_be_on_its_way(&e) {
            // Refused or never sent: nothing new moves.
            *own = before;
            return health.robot(Err(e));
        }
        *own = Some(Outstanding::UnconfirmedMove {
            error: e.to_string(),
        });
        return Err(stopped(devices, health, e).await);
    }
    match devices.robot.wait_settled(&target.joints_deg).await {
        Ok(_) => *own = None,
        Err(e) => match after_failed_settle(&e) {
            None => {
                // The implementation's own STOP was acknowledged (or, to a controller that
                // answers nothing, written): nothing is left moving.
                *own = None;
                return health.robot(Err(e));
            }
            Some(outstanding) => {
                // Still the daemon's even if the STOP now gets through: preflight checks
                // that the robot stands still before anything else moves.
                *own = Some(outstanding);
                return Err(stopped(devices, health, e).await);
            }
        },
    }
    health.robot(devices.robot.read_joints().await)
}

/// STOP (retried) after a move that failed and may have left the robot moving.
async fn stopped<R: RobotController, S>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    e: RobotError,
) -> Fault {
    let stop = stop_with_retry(&mut devices.robot, |_| {}).await;
    health.robot = DeviceHealth::Error(e.to_string());
    Fault::Stopped {
        fault: Box::new(e),
        stop,
    }
}

/// One trigger: the five points it gave (or why it failed the extraction), and where it
/// came from.
pub struct Reading {
    pub points: Result<FivePoints, GateRefusal>,
    /// The sensor's frame counter.
    pub sensor_frame: u64,
    /// When the host received the profile, Unix time in seconds (the sensor's own clock has
    /// an arbitrary epoch, `protocol/sensor.md`).
    pub timestamp_unix_s: Option<f64>,
    /// The temperatures the sensor reported with the frame (the Gocator's last health
    /// message before it), `None` when it reports none.
    pub sensor_temperatures: Option<SensorTemperaturesFile>,
}

/// One trigger, extracted to five points. The `Err` is a device failure (the campaign
/// pauses); a measurement that fails the extraction is in [`Reading::points`] (it is retaken).
pub async fn read_five_points<R, S: LineSensor>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    settings: &Settings,
) -> Result<Reading, Fault> {
    let reading = health.sensor(devices.sensor.trigger().await)?;
    let timestamp_unix_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .ok()
        .map(|d| d.as_secs_f64());
    let sensor_temperatures = devices
        .sensor
        .last_frame()
        .and_then(|f| f.temperatures)
        .and_then(temperatures_file);
    Ok(Reading {
        points: extract(settings, &reading),
        sensor_frame: reading.frame_counter(),
        timestamp_unix_s,
        sensor_temperatures,
    })
}

/// The stored form of a frame's temperatures; `None` when the sensor reported none of them.
fn temperatures_file(t: SensorTemperatures) -> Option<SensorTemperaturesFile> {
    (t.internal_c.is_some() || t.laser_c.is_some()).then_some(SensorTemperaturesFile {
        internal_c: t.internal_c,
        laser_c: t.laser_c,
    })
}

/// The five points of one reading, as the campaign finds them.
pub fn extract(settings: &Settings, reading: &Measurement) -> Result<FivePoints, GateRefusal> {
    let extraction = match reading {
        Measurement::Profile(p) => extract_five_points(p, &settings.jig, &settings.extraction),
        Measurement::FivePoints(r) => label_reported_points(r, &settings.jig, &settings.extraction),
    };
    extraction
        .map(|e| e.points)
        .map_err(|source| GateRefusal::Extraction {
            frame: reading.frame_counter(),
            source,
        })
}

/// The quality gate (`core::five_point::QualityGate`, as `[campaign]` configures it): a jig
/// pose from the five points whose two `h1` agree; the points come back labelled as the jig
/// has them.
pub fn gate(
    settings: &Settings,
    points: &Result<FivePoints, GateRefusal>,
) -> Result<(SamplePose, FivePoints), GateRefusal> {
    let points = points.as_ref().map_err(|e| e.clone())?;
    let (est, labelled) = settings
        .campaign
        .quality_gate()
        .check(&settings.jig, points)?;
    Ok((SamplePose::from(&est), labelled))
}

/// Where a measured pose goes: the store (through the blocking pool) and the event stream.
pub struct Outputs<'a> {
    pub persist: &'a Persist,
    pub events: &'a broadcast::Sender<Event>,
    /// The flush of the previous sample's journal line, if it may still be running: this
    /// pose's line is appended after it ends.
    pub previous: Option<Flushed>,
}

/// Measures pose `k` of the current placement: retakes up to the configured count (each one
/// announced with an `Event::Retake` and logged), then skips or pauses (see [`gate_failure`]). Refuses to move unless the controller's state has just
/// been read and allows motion.
pub async fn measure_pose<R: RobotController, S: LineSensor>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    settings: &Settings,
    out: Outputs<'_>,
    cur: &mut Current,
    own: &mut Option<Outstanding>,
    k: usize,
) -> Result<Next, StepError> {
    let Outputs {
        persist,
        events,
        previous,
    } = out;
    let p = cur.record.placement;
    let id = cur.record.sample_id(p, k);
    let q = cur.record.plan[p].poses_deg[k].clone();
    let at = |fault| StepError::AtPose {
        pose: id.clone(),
        fault,
    };
    health
        .robot_ready(devices.robot.state().await)
        .map_err(at)?;
    let joints_deg = move_to_pose(devices, health, settings, own, &q)
        .await
        .map_err(at)?;
    let mut last_reason = String::new();
    let retakes = settings.campaign.retakes;
    for attempt in 0..=retakes {
        let reading = read_five_points(devices, health, settings)
            .await
            .map_err(at)?;
        match gate(settings, &reading.points) {
            Ok((pose, labelled)) => {
                let sample = Sample {
                    id: id.clone(),
                    placement: p,
                    joints_rad: joints_deg.iter().map(|v| v.to_radians()).collect(),
                    points: labelled,
                };
                let extras = SampleExtras {
                    timestamp: reading.timestamp_unix_s,
                    sensor_frame: Some(reading.sensor_frame),
                    sensor_temperatures: reading.sensor_temperatures,
                    ..SampleExtras::default()
                };
                let placement = cur.record.plan[p].name.clone();
                let file = SampleFile::from_sample(&sample, placement, extras.clone());
                let line = journal::encode_sample(&file).map_err(|e| StepError::Encode {
                    id: id.clone(),
                    message: e.to_string(),
                })?;
                // The previous line first: the journal holds the samples in their order, and
                // a sample is appended only after every earlier one is on disk.
                if let Some(previous) = previous {
                    previous.await.map_err(|e| StepError::Flush {
                        what: "the previous sample".into(),
                        error: e,
                    })?;
                }
                // One line appended and flushed (the cost does not grow with the campaign),
                // the flush running while the robot moves to the next pose.
                let campaign = cur.record.id.clone();
                let flushed = persist.start(move |store| store.append_sample(&campaign, &line));
                cur.push_sample(sample, extras);
                cur.push_pose(pose);
                let event = Event::Sample {
                    campaign: cur.record.id.clone(),
                    id: id.clone(),
                    samples: cur.dataset.data.samples.len(),
                    planned: cur.record.planned(),
                };
                return Ok(Next::Saving(Pending { id, event, flushed }));
            }
            Err(reason) => {
                last_reason = reason.to_string();
                if attempt < retakes {
                    announce_retake(events, cur, &id, attempt + 1, retakes, &reason);
                }
            }
        }
    }
    if let Some(pause) = gate_failure(cur, k, &last_reason) {
        let record = cur.record.clone();
        return match persist.write(move |s| s.save_record(&record)).await {
            Ok(()) => Ok(Next::Phase(Phase::Paused, Some(pause))),
            Err(source) => Err(StepError::PauseNotPersisted { pause, source }),
        };
    }
    cur.record.skipped.push(SkippedPose {
        id: id.clone(),
        reason: last_reason.clone(),
    });
    let record = cur.record.clone();
    persist
        .write(move |s| s.save_record(&record))
        .await
        .map_err(StepError::persist(format!("record the skip of {id}")))?;
    Ok(Next::Announce(Event::Skipped {
        campaign: cur.record.id.clone(),
        pose: id,
        reason: last_reason,
    }))
}

/// Says, as an event and a log line, that pose `id` is triggered again and why.
fn announce_retake(
    events: &broadcast::Sender<Event>,
    cur: &Current,
    id: &str,
    retake: u32,
    retakes: u32,
    reason: &GateRefusal,
) {
    let kind = reason.kind();
    tracing::info!(
        campaign = %cur.record.id,
        pose = id,
        "retake {retake} of {retakes} at pose {id} ({kind:?}): {reason}"
    );
    // No subscriber is not an error: the event is for whoever listens.
    let _ = events.send(Event::Retake {
        campaign: cur.record.id.clone(),
        pose: id.to_string(),
        retake,
        retakes,
        reason: kind,
        message: reason.to_string(),
    });
}

/// Pose `k` failed the quality gate on every retake. One bad view is skipped, but a pattern
/// that points at the cell pauses the campaign for the operator: the first pose of a placement
/// (is the jig in place?) or a second pose in a row (is a string broken, the sensor dirty?).
/// The pose before is then withdrawn from the skipped list so both are retaken on resume.
/// Each pose pauses a campaign at most once: if it fails again after the operator has looked,
/// it is skipped. Returns the pause reason, with the record updated.
pub fn gate_failure(cur: &mut Current, k: usize, reason: &str) -> Option<String> {
    let p = cur.record.placement;
    let id = cur.record.sample_id(p, k);
    if cur.record.gate_paused.contains(&id) {
        return None;
    }
    let name = cur.record.plan[p].name.clone();
    let placement_seen = cur.dataset.data.samples.iter().any(|s| s.placement == p);
    let previous = (k > 0)
        .then(|| cur.record.sample_id(p, k - 1))
        .filter(|prev| {
            !cur.record.gate_paused.contains(prev)
                && cur.record.skipped.iter().any(|s| &s.id == prev)
        });
    let why = match (&previous, placement_seen) {
        (_, false) => format!(
            "pose {id}: the first pose of placement {name} does not see the jig ({reason}); \
             check the jig and the sensor, then resume"
        ),
        (Some(prev), true) => format!(
            "poses {prev} and {id} failed the quality gate in a row ({reason}); check the jig \
             and the sensor, then resume (both are retaken)"
        ),
        (None, true) => return None,
    };
    if let Some(prev) = previous {
        cur.record.skipped.retain(|s| s.id != prev);
        cur.record.gate_paused.push(prev);
    }
    cur.record.gate_paused.push(id);
    Some(why)
}

/// The current placement has no pose left: wait for the jig, or identify.
pub fn end_of_placement(cur: &Current) -> Next {
    if cur.record.placement + 1 < cur.record.plan.len() {
        Next::Phase(Phase::WaitingForJig, None)
    } else {
        Next::Phase(Phase::Identifying, None)
    }
}
