//! `verify`: a short check of the active calibration against the jig where the last campaign
//! left it. Moves the robot, so the loop races it against `abort` like campaign work.

use super::error::Fault;
use super::health::Health;
use super::measure::{gate, move_to_pose, read_five_points};
use super::motion::Outstanding;
use super::{race, Devices, Engine, Passive, Raced};
use crate::core::pose::Iso3;
use crate::daemon::api::Reply;
use crate::daemon::api::{EngineError, Phase};
use crate::daemon::config::Settings;
use crate::daemon::handle::{EngineInbox, Request};
use crate::daemon::store::{CampaignRecord, PlannedPlacement};
use crate::devices::robot::RobotController;
use crate::devices::sensor::LineSensor;

/// Poses verify measures at most.
pub const VERIFY_POSES: usize = 3;

/// What verify measures.
struct VerifyPlan {
    calibration: String,
    t_flange_sensor: Iso3,
    poses: Vec<Vec<f64>>,
}

impl<R: RobotController, S: LineSensor> Engine<R, S> {
    /// Measures the first poses of the placement the jig is at and reports how well the active
    /// calibration makes the jig stand still. `abort` drops it at once and sends STOP (a
    /// campaign, if any, is left as it was).
    pub(super) async fn verify(&mut self, req: Request, inbox: &mut EngineInbox) {
        let plan = match self.verify_plan() {
            Ok(plan) => plan,
            Err(e) => {
                let _ = req.reply.send(Err(e));
                return;
            }
        };
        let passive = Passive {
            store: self.persist.store(),
            heartbeat: &self.heartbeat,
            status: self.status(),
        };
        let job = verify_job(
            &mut self.devices,
            &mut self.health,
            &self.settings,
            &mut self.own_motion,
            &plan.poses,
            &plan.t_flange_sensor,
        );
        match race(job, &mut inbox.commands, &passive).await {
            Raced::Done(outcome) => {
                let _ = req.reply.send(
                    outcome
                        .map(|spread| {
                            let criteria = &self.settings.acceptance;
                            let verdict =
                                crate::report::verdict::judge_verify(spread, criteria).verdict;
                            Reply::Verified(crate::daemon::api::Verified {
                                calibration: plan.calibration,
                                poses: plan.poses.len(),
                                max_deviation_mm: spread,
                                threshold_mm: criteria.max_verify_deviation_mm,
                                verdict,
                            })
                        })
                        .map_err(|e| EngineError::Device(e.to_string())),
                );
            }
            Raced::Abort(abort) => {
                let stop = self.stop_robot(inbox).await;
                let _ = req.reply.send(Err(EngineError::WrongPhase(
                    "verify was aborted by the operator".into(),
                )));
                let _ = abort.reply.send(Ok(Reply::aborted(super::delivery(&stop))));
            }
            Raced::Stop(stop_req) => {
                let stop = self.stop_robot(inbox).await;
                let _ = req.reply.send(Err(EngineError::WrongPhase(
                    "verify was stopped by the operator".into(),
                )));
                let _ = stop_req
                    .reply
                    .send(Ok(Reply::stopped(super::delivery(&stop), false)));
            }
            Raced::Closed => {}
        }
        self.publish(inbox);
    }

    fn verify_plan(&self) -> Result<VerifyPlan, EngineError> {
        if let Some(p) = self
            .current
            .as_ref()
            .map(|c| c.record.phase)
            .filter(|p| matches!(p, Phase::Preflight | Phase::Measuring | Phase::Identifying))
        {
            return Err(EngineError::WrongPhase(format!(
                "a campaign is {}",
                super::phase_name(p)
            )));
        }
        let store = self.persist.store();
        let active = store
            .active()
            .map_err(super::storage)?
            .ok_or_else(|| EngineError::NotFound("active calibration (accept one first)".into()))?;
        let from_disk;
        let campaign = match &self.current {
            Some(c) => Some(&c.record),
            None => {
                from_disk = store.load_record(&active.campaign).ok();
                from_disk.as_ref()
            }
        };
        let configured = self.plan(&self.settings.campaign.default)?;
        Ok(VerifyPlan {
            calibration: active.id,
            t_flange_sensor: active.t_flange_sensor.to_isometry(),
            poses: verify_poses(campaign, &configured)?,
        })
    }
}

/// The poses verify measures: the first [`VERIFY_POSES`] of the placement the jig was left at
/// by the current campaign (or the one the active calibration came from), as that campaign
/// planned them; else of the default campaign's first placement as configured. A spread needs
/// two poses at least: a placement that has fewer (a generated one not planned yet) is refused
/// rather than reported as a spread of zero.
pub fn verify_poses(
    campaign: Option<&CampaignRecord>,
    configured: &[PlannedPlacement],
) -> Result<Vec<Vec<f64>>, EngineError> {
    let placement = match campaign {
        Some(c) => c.plan.get(c.placement.min(c.plan.len().saturating_sub(1))),
        None => configured.first(),
    };
    let Some(placement) = placement else {
        return Err(EngineError::Invalid(
            "verify: no placement to measure at".into(),
        ));
    };
    if placement.poses_deg.len() < 2 {
        return Err(EngineError::Invalid(format!(
            "verify needs at least 2 poses at placement {}, which has {} (generated poses are \
             planned by a campaign: run one there first)",
            placement.name,
            placement.poses_deg.len()
        )));
    }
    Ok(placement
        .poses_deg
        .iter()
        .take(VERIFY_POSES)
        .cloned()
        .collect())
}

/// Why verify could not measure.
#[derive(Debug, thiserror::Error)]
enum VerifyError {
    #[error(transparent)]
    Fault(#[from] Fault),
    #[error("{0}")]
    Refused(String),
}

/// Verify's measurements: the spread of the jig origin in the base frame, mm.
async fn verify_job<R: RobotController, S: LineSensor>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    settings: &Settings,
    own: &mut Option<Outstanding>,
    poses: &[Vec<f64>],
    t_flange_sensor: &Iso3,
) -> Result<f64, VerifyError> {
    let mut origins = Vec::new();
    for q in poses {
        health.robot_ready(devices.robot.state().await)?;
        let joints = move_to_pose(devices, health, settings, own, q).await?;
        let reading = read_five_points(devices, health, settings).await?;
        let (pose, _) =
            gate(settings, &reading.points).map_err(|e| VerifyError::Refused(e.to_string()))?;
        let radians: Vec<f64> = joints.iter().map(|v| v.to_radians()).collect();
        let t_base_flange = settings
            .robot_nominal
            .t_base_flange(&radians)
            .map_err(|e| VerifyError::Refused(e.to_string()))?;
        origins.push(
            (t_base_flange * t_flange_sensor * pose.t_sensor_jig)
                .translation
                .vector,
        );
    }
    let mean = origins.iter().sum::<nalgebra::Vector3<f64>>() / origins.len().max(1) as f64;
    Ok(origins
        .iter()
        .map(|o| (o - mean).norm())
        .fold(0.0, f64::max))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn placement(name: &str, poses: usize) -> PlannedPlacement {
        PlannedPlacement {
            name: name.into(),
            poses_deg: (0..poses).map(|k| vec![k as f64; 6]).collect(),
        }
    }

    fn campaign(plan: Vec<PlannedPlacement>, at: usize) -> CampaignRecord {
        CampaignRecord {
            format: CampaignRecord::FORMAT.into(),
            id: "000001-default".into(),
            name: "default".into(),
            created_unix_s: 0,
            phase: Phase::Accepted,
            reason: None,
            placement: at,
            plan,
            skipped: vec![],
            gate_paused: vec![],
        }
    }

    #[test]
    fn verify_measures_where_the_campaign_left_the_jig_as_it_planned_it() {
        let configured = [placement("A", 1), placement("B", 1)];
        let c = campaign(vec![placement("A", 7), placement("B", 7)], 1);
        let poses = verify_poses(Some(&c), &configured).unwrap();
        assert_eq!(poses, placement("B", 3).poses_deg);
        let explicit = [placement("A", 2)];
        assert_eq!(verify_poses(None, &explicit).unwrap().len(), 2);
    }

    #[test]
    fn verify_with_too_few_poses_is_refused_not_reported_as_zero() {
        // A generated placement that no campaign planned: its taught pose alone.
        let configured = [placement("A", 1)];
        let e = verify_poses(None, &configured).unwrap_err();
        assert!(
            matches!(&e, EngineError::Invalid(m) if m.contains("at least 2 poses at placement A")),
            "{e}"
        );
        let aborted_early = campaign(vec![placement("A", 1)], 0);
        assert!(verify_poses(Some(&aborted_early), &configured).is_err());
        assert!(verify_poses(None, &[]).is_err());
    }
}
