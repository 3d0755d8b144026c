//! `verify`: a short check of the active calibration against the jig where the last campaign
//! left it: the jig origin's spread against a fixed threshold, and the statistical test of
//! `core::verify` (the SCP fitted to these poses against the same fit on the calibration's
//! own samples at them, else against the calibration's uncertainty). Moves the robot, so the
//! loop races it against `abort` like campaign work.

use super::error::Fault;
use super::health::Health;
use super::measure::{gate, move_to_pose, read_five_points};
use super::motion::Outstanding;
use super::{race, Devices, Engine, Passive, Raced};
use crate::core::data::{CalibrationData, Sample};
use crate::core::robot::{KinParam, RobotModel};
use crate::core::verify::trend::{trend, Trend};
use crate::core::verify::{
    covariance_from_std, fit_change_fixed_jig, fit_scp, judge, judge_change, Baseline,
    CalibratedCell, ChangeEstimate, Observation, SpreadCheck, VerifyTest,
};
use crate::daemon::api::{EngineError, Phase, Reply, Verified};
use crate::daemon::config::Settings;
use crate::daemon::handle::{EngineInbox, Request};
use crate::daemon::store::StoreError;
use crate::daemon::store::{CalibrationRecord, CampaignRecord, PlannedPlacement};
use crate::daemon::verifications::{self, VerificationRecord};
use crate::devices::robot::RobotController;
use crate::devices::sensor::LineSensor;
use crate::format::dataset::Dataset;

/// Poses verify measures at most.
pub const VERIFY_POSES: usize = crate::core::verify::VERIFY_POSES;

/// A verify pose and a reference sample are the same pose when no joint differs by more
/// than this, degrees (the controllers' repeatability is about 0.01°).
pub const SAME_POSE_DEG: f64 = 0.05;

/// What verify measures, and what it compares with.
struct VerifyPlan {
    calibration: String,
    cell: CalibratedCell,
    poses: Vec<Vec<f64>>,
    /// Where the test's baseline comes from.
    baseline: BaselineSource,
}

/// The baseline before anything is measured: the calibration's own samples at the verify
/// poses, or the calibration's uncertainty (or why there is none).
enum BaselineSource {
    /// The reference samples, the jig standing still since; the calibration's covariance
    /// as the prior of the SCP at the reference.
    FixedJig {
        reference: Vec<Observation>,
        prior: nalgebra::Matrix6<f64>,
    },
    Reference(Vec<Observation>),
    Prior(Result<nalgebra::Matrix6<f64>, String>),
}

impl<R: RobotController, S: LineSensor> Engine<R, S> {
    /// Measures the first poses of the placement the jig is at and reports how well the active
    /// calibration makes the jig stand still, and whether the SCP has changed since the
    /// calibration (`core::verify`). `abort` drops it at once and sends STOP (a campaign, if
    /// any, is left as it was).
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
            false_alarm_rate: self.settings.verify.false_alarm_rate,
            status: self.status(),
        };
        let job = verify_job(
            &mut self.devices,
            &mut self.health,
            &self.settings,
            &mut self.own_motion,
            &plan.poses,
            &plan.cell,
        );
        match race(job, &mut inbox.commands, &passive).await {
            Raced::Done(outcome) => {
                let reply = match outcome {
                    Ok(measured) => {
                        let mut v = verified(&self.settings, plan, measured);
                        v.trend = self.keep_verification(&v).await.map(Box::new);
                        if let Some(t) = v.trend.as_ref().filter(|t| !t.creeping.is_empty()) {
                            tracing::warn!(
                                calibration = %v.calibration,
                                "verify: the trend over {} verifications flags a creep of {}",
                                t.verifications,
                                t.creeping.join(", ")
                            );
                        }
                        Ok(Reply::Verified(v))
                    }
                    Err(e) => Err(EngineError::Device(e.to_string())),
                };
                let _ = req.reply.send(reply);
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

    /// Stores the verification in the state directory (`daemon::verifications`) and returns
    /// the trend over this calibration's stored verifications; a failure is logged, the reply
    /// goes out anyway.
    async fn keep_verification(&self, v: &Verified) -> Option<Trend> {
        let unix_ms = self.clock.unix_ms();
        let record = VerificationRecord {
            format: VerificationRecord::FORMAT.into(),
            calibration: v.calibration.clone(),
            unix_s: unix_ms / 1000,
            unix_ms: Some(unix_ms),
            poses: v.poses,
            max_deviation_mm: v.max_deviation_mm,
            threshold_mm: v.threshold_mm,
            test: v.test.clone(),
            test_error: v.test_error.clone(),
            sensor_temperature_c: v.sensor_temperature_c,
        };
        let rate = self.settings.verify.false_alarm_rate;
        let saved = self
            .persist
            .write(move |store| {
                verifications::save(store.root(), &record).map_err(StoreError::from)?;
                let all = verifications::load_all(store.root());
                Ok(trend(
                    &verifications::trend_points(&all, &record.calibration),
                    rate,
                ))
            })
            .await;
        match saved {
            Ok(t) => t,
            Err(e) => {
                tracing::warn!("verify: the verification was not stored: {e}");
                None
            }
        }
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
        let poses = verify_poses(campaign, &configured)?;
        let robot = calibrated_robot(&self.settings.robot_nominal, &active)
            .map_err(EngineError::Invalid)?;
        let cell = CalibratedCell {
            robot,
            t_flange_sensor: active.t_flange_sensor.to_params(),
            jig: self.settings.jig.clone(),
            noise: self.settings.noise_model(),
        };
        // The calibration's own samples at these poses, from its campaign's dataset.
        let reference = match store.load_dataset_text(&active.campaign) {
            Ok(Some(text)) => match Dataset::from_json_str(&text) {
                Ok(dataset) => reference_observations(&dataset.data, &poses),
                Err(e) => {
                    tracing::warn!(campaign = %active.campaign, "verify: the calibration's dataset cannot be read ({e}); judging against its uncertainty");
                    Vec::new()
                }
            },
            _ => Vec::new(),
        };
        let prior = active.t_flange_sensor_std.as_ref().map(covariance_from_std);
        let baseline = match prior {
            Some(prior) if self.settings.verify.jig_fixed && !reference.is_empty() => {
                BaselineSource::FixedJig { reference, prior }
            }
            _ if reference.len() >= 2 => BaselineSource::Reference(reference),
            _ => BaselineSource::Prior(prior.ok_or_else(|| {
                "the calibration has no uncertainty and its campaign no samples at the verify \
                 poses"
                    .to_string()
            })),
        };
        Ok(VerifyPlan {
            calibration: active.id,
            cell,
            poses,
            baseline,
        })
    }
}

/// The nominal robot with every kinematic parameter the calibration identified applied.
pub fn calibrated_robot(
    nominal: &RobotModel,
    calibration: &CalibrationRecord,
) -> Result<RobotModel, String> {
    let mut robot = nominal.clone();
    for p in calibration.robot.iter().flatten() {
        let k = KinParam::parse(&p.name, robot.joint_count()).map_err(|e| {
            format!(
                "calibration {}: kinematic parameter {}: {e}",
                calibration.id, p.name
            )
        })?;
        let value = if k.kind.is_angle() {
            p.value.to_radians()
        } else {
            p.value
        };
        if !value.is_finite() {
            return Err(format!(
                "calibration {}: kinematic parameter {} is not a number",
                calibration.id, p.name
            ));
        }
        *robot.param_mut(k) = value;
    }
    Ok(robot)
}

/// The samples of `data` taken at the verify poses (each joint within [`SAME_POSE_DEG`]),
/// all at one placement (the first matched one's), in the verify poses' order.
pub fn reference_observations(data: &CalibrationData, poses_deg: &[Vec<f64>]) -> Vec<Observation> {
    let same = |s: &Sample, q: &[f64]| {
        s.joints_rad.len() == q.len()
            && s.joints_rad
                .iter()
                .zip(q)
                .all(|(a, b)| (a.to_degrees() - b).abs() <= SAME_POSE_DEG)
    };
    let mut placement = None;
    let mut out = Vec::new();
    for q in poses_deg {
        let found = data
            .samples
            .iter()
            .find(|s| same(s, q) && placement.is_none_or(|p| p == s.placement));
        if let Some(s) = found {
            placement = Some(s.placement);
            out.push(Observation {
                joints_rad: s.joints_rad.clone(),
                points: s.points,
            });
        }
    }
    out
}

/// The reply: the spread against its threshold, and the test (or why it could not be made).
fn verified(settings: &Settings, plan: VerifyPlan, measured: Measured) -> Verified {
    let criteria = &settings.acceptance;
    let spread = measured.max_deviation_mm;
    let verdict = crate::report::verdict::judge_verify(spread, criteria).verdict;
    let test = judge_measured(settings, &plan, &measured);
    if let Err(e) = &test {
        tracing::warn!(calibration = %plan.calibration, "verify: no test: {e}");
    }
    let (test, test_error) = match test {
        Ok(t) => (Some(t), None),
        Err(e) => (None, Some(e)),
    };
    Verified {
        calibration: plan.calibration,
        poses: measured.observations.len(),
        skipped: measured.skipped.clone(),
        max_deviation_mm: spread,
        threshold_mm: criteria.max_verify_deviation_mm,
        verdict,
        test,
        test_error,
        trend: None,
        sensor_temperature_c: measured.sensor_temperature_c,
    }
}

/// The statistical test on the measured poses against the plan's baseline.
fn judge_measured(
    settings: &Settings,
    plan: &VerifyPlan,
    measured: &Measured,
) -> Result<VerifyTest, String> {
    let spread = SpreadCheck {
        max_deviation_mm: measured.max_deviation_mm,
        threshold_mm: settings.acceptance.max_verify_deviation_mm,
    };
    let new = || fit_scp(&plan.cell, &measured.observations).map_err(|e| e.to_string());
    // The reference at the poses measured (a pose left out leaves its reference out too, so
    // that what the SCP-only model leaves still cancels).
    let measured_poses: Vec<Vec<f64>> = measured
        .observations
        .iter()
        .map(|o| o.joints_rad.iter().map(|v| v.to_degrees()).collect())
        .collect();
    let at_measured = |reference: &[Observation]| -> Vec<Observation> {
        reference
            .iter()
            .filter(|r| {
                measured_poses.iter().any(|q| {
                    q.len() == r.joints_rad.len()
                        && q.iter()
                            .zip(&r.joints_rad)
                            .all(|(a, b)| (a - b.to_degrees()).abs() <= SAME_POSE_DEG)
                })
            })
            .cloned()
            .collect()
    };
    let (new, baseline) = match &plan.baseline {
        BaselineSource::FixedJig { reference, prior } => {
            let reference = at_measured(reference);
            let fit = fit_change_fixed_jig(&plan.cell, prior, &reference, &measured.observations)
                .map_err(|e| e.to_string())?;
            let change = ChangeEstimate::of_fixed_jig(&fit, &plan.cell.t_flange_sensor);
            return judge_change(&change, Some(spread), &settings.verify)
                .map_err(|e| e.to_string());
        }
        BaselineSource::Reference(obs) => (
            new()?,
            Baseline::Reference(
                fit_scp(&plan.cell, &at_measured(obs))
                    .map_err(|e| format!("the reference samples: {e}"))?,
            ),
        ),
        BaselineSource::Prior(cov) => (
            new()?,
            Baseline::Prior {
                t_flange_sensor: plan.cell.t_flange_sensor,
                covariance: *cov.as_ref().map_err(Clone::clone)?,
            },
        ),
    };
    judge(&new, &baseline, Some(spread), &settings.verify).map_err(|e| e.to_string())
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

/// What verify measured: the samples, and the spread of the jig origin in the base frame.
struct Measured {
    observations: Vec<Observation>,
    /// The poses left out (every reading refused by the gate), why, one line each.
    skipped: Vec<String>,
    /// °C, when the sensor reports it.
    sensor_temperature_c: Option<f64>,
    /// Largest distance of the jig origin from its mean over the poses, mm.
    max_deviation_mm: f64,
}

/// Verify's measurements, with the calibrated robot and SCP.
async fn verify_job<R: RobotController, S: LineSensor>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    settings: &Settings,
    own: &mut Option<Outstanding>,
    poses: &[Vec<f64>],
    cell: &CalibratedCell,
) -> Result<Measured, VerifyError> {
    let t_flange_sensor = cell.t_flange_sensor.to_isometry();
    let mut origins = Vec::new();
    let mut observations = Vec::new();
    let mut skipped = Vec::new();
    for (k, q) in poses.iter().enumerate() {
        health.robot_ready(devices.robot.state().await)?;
        let joints = move_to_pose(devices, health, settings, own, q).await?;
        // Retaken as the campaign retakes a pose, then left out (the test needs two poses).
        let mut refusal = String::new();
        let mut gated = None;
        for _ in 0..=settings.campaign.retakes {
            let reading = read_five_points(devices, health, settings).await?;
            match gate(settings, &reading.points) {
                Ok(g) => {
                    gated = Some(g);
                    break;
                }
                Err(e) => refusal = e.to_string(),
            }
        }
        let Some((pose, labelled)) = gated else {
            tracing::warn!(pose = k + 1, "verify: pose left out: {refusal}");
            skipped.push(format!("pose {}: {refusal}", k + 1));
            continue;
        };
        let radians: Vec<f64> = joints.iter().map(|v| v.to_radians()).collect();
        let t_base_flange = cell
            .robot
            .t_base_flange(&radians)
            .map_err(|e| VerifyError::Refused(e.to_string()))?;
        origins.push(
            (t_base_flange * t_flange_sensor * pose.t_sensor_jig)
                .translation
                .vector,
        );
        observations.push(Observation {
            joints_rad: radians,
            points: labelled,
        });
    }
    if observations.len() < 2 {
        return Err(VerifyError::Refused(format!(
            "verify measured {} of {} poses, at least 2 are needed: {}",
            observations.len(),
            poses.len(),
            skipped.join("; ")
        )));
    }
    let mean = origins.iter().sum::<nalgebra::Vector3<f64>>() / origins.len().max(1) as f64;
    // The internal temperature the sensor reported with its last frame (the Gocator's
    // health channel), when it reports one.
    let sensor_temperature_c = devices
        .sensor
        .last_frame()
        .and_then(|f| f.temperatures)
        .and_then(|t| t.internal_c);
    Ok(Measured {
        sensor_temperature_c,
        skipped,
        observations,
        max_deviation_mm: origins
            .iter()
            .map(|o| (o - mean).norm())
            .fold(0.0, f64::max),
    })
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
