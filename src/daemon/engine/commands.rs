//! The operator's commands that the engine answers between units of work (`verify` is in
//! `verify`, racing like work; `status`, `result` and `history` also answer while busy).

use super::current::Current;
use super::{phase_name, storage, Engine};
use crate::daemon::api::{
    Activated, CampaignResult, Command, Continued, EngineError, History, Phase, Rejected, Reply,
    Resumed, RolledBack, Started, Taught,
};
use crate::daemon::config::PoseSource;
use crate::daemon::handle::EngineInbox;
use crate::daemon::store::{CalibrationRecord, PlannedPlacement, Store, StoreError};
use crate::devices::robot::RobotController;
use crate::devices::sensor::LineSensor;

impl<R: RobotController, S: LineSensor> Engine<R, S> {
    pub(super) async fn execute(
        &mut self,
        command: Command,
        inbox: &EngineInbox,
    ) -> Result<Reply, EngineError> {
        let phase = self.current.as_ref().map(|c| c.record.phase);
        match command {
            Command::Status => Ok(Reply::Status(self.status())),
            Command::Unattended { allow } => Ok(Reply::Unattended(self.set_unattended(allow))),
            Command::Result { campaign } => {
                passive_result(self.persist.store(), campaign, self.current.as_ref())
            }
            Command::History => {
                passive_history(self.persist.store(), self.settings.verify.false_alarm_rate)
            }
            Command::Start { campaign } => {
                if let Some(p) = phase.filter(|p| !p.is_terminal()) {
                    return Err(EngineError::WrongPhase(format!(
                        "campaign {} is {}: abort it or finish it first",
                        self.current
                            .as_ref()
                            .map(|c| c.record.id.as_str())
                            .unwrap_or(""),
                        phase_name(p)
                    )));
                }
                let name = campaign.unwrap_or_else(|| self.settings.campaign.default.clone());
                let plan = self.plan(&name)?;
                let config_text = self.config_text.clone();
                let record = self
                    .persist
                    .write(move |s| s.create_campaign(&name, &config_text, plan))
                    .await
                    .map_err(|e| EngineError::Storage(e.to_string()))?;
                let dataset = self.empty_dataset(&record);
                let id = record.id.clone();
                self.current = Some(Current::new(record, dataset));
                self.transition(Phase::Preflight, None, inbox).await;
                Ok(Reply::Started(Started { campaign: id }))
            }
            Command::Continue => {
                let cur = self.expect_phase(&[Phase::WaitingForJig])?;
                cur.record.placement += 1;
                self.transition(Phase::Measuring, None, inbox).await;
                Ok(Reply::Continued(Continued {
                    placement: self.current.as_ref().map(|c| c.status().placement_name),
                }))
            }
            Command::Resume => {
                let cur = self.expect_phase(&[Phase::Paused, Phase::Interrupted])?;
                let next = cur.resume_phase();
                self.health.retrying();
                self.transition(next, None, inbox).await;
                Ok(Reply::Resumed(Resumed { phase: next }))
            }
            Command::Abort => {
                let Some(p) = phase.filter(|p| !p.is_terminal()) else {
                    return Err(EngineError::WrongPhase("no campaign is running".into()));
                };
                let stop = self.stop_robot(inbox).await;
                self.transition(
                    Phase::Aborted,
                    Some(format!("aborted by the operator while {}", phase_name(p))),
                    inbox,
                )
                .await;
                Ok(Reply::aborted(super::delivery(&stop)))
            }
            Command::Stop => {
                // Nothing runs between units of work: the campaign (if any) stays as it is.
                let stop = self.stop_robot(inbox).await;
                Ok(Reply::stopped(super::delivery(&stop), false))
            }
            Command::Accept { force } => {
                let cur = self.expect_phase(&[Phase::AwaitingDecision])?;
                let id = cur.record.id.clone();
                let store = self.persist.store();
                let mut result = store
                    .load_result(&id)
                    .map_err(storage)?
                    .ok_or_else(|| EngineError::NotFound(format!("result of campaign {id}")))?;
                // A result stored before verdicts were kept is judged now.
                if result.report.verdict.is_none() {
                    result.report.judge(&self.settings.acceptance);
                }
                let verdict = result.report.verdict.clone();
                let failed = verdict.as_ref().is_some_and(|v| !v.passed());
                if failed && !force {
                    let reasons = verdict.map(|v| v.reasons.join("; ")).unwrap_or_default();
                    return Err(EngineError::Invalid(format!(
                        "the result of campaign {id} fails its verdict ({reasons}); \
                         `reject` it, or `accept --force` to use it anyway (the history records that)"
                    )));
                }
                // An accept cut short (power loss between the calibration file and the
                // campaign record) already stored this campaign's calibration: make that one
                // active rather than adding a second copy to the history.
                let earlier = store
                    .history()
                    .map_err(storage)?
                    .into_iter()
                    .find(|c| c.campaign == id);
                let record = match earlier {
                    Some(c) => self.persist.write(move |s| s.rollback(&c.id)).await,
                    None => {
                        let cal_id = store.next_calibration_id().map_err(storage)?;
                        let mut record = CalibrationRecord::from_result(cal_id, &result);
                        record.forced = failed;
                        self.persist.write(move |s| s.accept(record)).await
                    }
                }
                .map_err(|e| EngineError::Storage(e.to_string()))?;
                self.transition(Phase::Accepted, None, inbox).await;
                Ok(Reply::Accepted(Activated {
                    calibration: record.id,
                    t_flange_sensor: record.t_flange_sensor,
                }))
            }
            Command::Reject => {
                self.expect_phase(&[Phase::AwaitingDecision])?;
                self.transition(
                    Phase::Rejected,
                    Some("rejected by the operator".into()),
                    inbox,
                )
                .await;
                Ok(Reply::Rejected(Rejected { rejected: true }))
            }
            Command::Rollback { calibration } => {
                let wanted = calibration.clone();
                let record = self
                    .persist
                    .write(move |s| s.rollback(&wanted))
                    .await
                    .map_err(|e| match e {
                        super::persist::PersistError::Store(StoreError::NotFound { .. }) => {
                            EngineError::NotFound(format!("calibration {calibration}"))
                        }
                        e => EngineError::Storage(e.to_string()),
                    })?;
                Ok(Reply::RolledBack(RolledBack {
                    active: record.id,
                    t_flange_sensor: record.t_flange_sensor,
                }))
            }
            Command::Teach { placement } => {
                if placement.trim().is_empty() || placement.len() > 64 {
                    return Err(EngineError::Invalid(
                        "placement name must be 1-64 characters".into(),
                    ));
                }
                let joints = self
                    .devices
                    .robot
                    .read_joints()
                    .await
                    .map_err(|e| EngineError::Device(e.to_string()))?;
                let mut taught = self.persist.store().taught().map_err(storage)?;
                taught.insert(placement.clone(), joints.clone());
                self.persist
                    .write(move |s| s.save_taught(&taught))
                    .await
                    .map_err(|e| EngineError::Storage(e.to_string()))?;
                Ok(Reply::Taught(Taught {
                    placement,
                    joints_deg: joints,
                }))
            }
            Command::Check => self.check().await,
            Command::Verify => {
                // `run` hands verify to `Engine::verify`, which races it against abort.
                Err(EngineError::Invalid(
                    "verify is handled by the engine loop".into(),
                ))
            }
        }
    }

    fn expect_phase(&mut self, allowed: &[Phase]) -> Result<&mut Current, EngineError> {
        match self.current.as_mut() {
            Some(c) if allowed.contains(&c.record.phase) => Ok(c),
            Some(c) => Err(EngineError::WrongPhase(format!(
                "campaign {} is {}; this needs it {}",
                c.record.id,
                phase_name(c.record.phase),
                allowed
                    .iter()
                    .map(|p| phase_name(*p))
                    .collect::<Vec<_>>()
                    .join(" or ")
            ))),
            None => Err(EngineError::WrongPhase("no campaign".into())),
        }
    }

    /// The poses of a configured campaign. Generated placements start with their taught pose
    /// alone; the rest is planned once that pose has located the jig.
    pub(super) fn plan(&self, name: &str) -> Result<Vec<PlannedPlacement>, EngineError> {
        let placements = self.settings.campaigns.get(name).ok_or_else(|| {
            EngineError::NotFound(format!("campaign `{name}` in the configuration"))
        })?;
        let taught = self.persist.store().taught().map_err(storage)?;
        Ok(placements
            .iter()
            .map(|p| PlannedPlacement {
                name: p.name.clone(),
                poses_deg: match &p.poses {
                    PoseSource::Explicit(poses) => poses.clone(),
                    PoseSource::Generated(g) => vec![taught
                        .get(&p.name)
                        .cloned()
                        .unwrap_or_else(|| g.taught_deg.clone())],
                },
            })
            .collect())
    }
}

/// `result`: the stored result of the named campaign, else the current one, else the latest.
pub(super) fn passive_result(
    store: &Store,
    campaign: Option<String>,
    current: Option<&Current>,
) -> Result<Reply, EngineError> {
    let id = match campaign {
        Some(id) => id,
        None => match current {
            Some(c) => c.record.id.clone(),
            None => store
                .campaign_ids()
                .map_err(storage)?
                .pop()
                .ok_or_else(|| EngineError::NotFound("campaign (none has run yet)".into()))?,
        },
    };
    if !id
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(EngineError::Invalid(format!("`{id}` is not a campaign id")));
    }
    match store.load_result(&id) {
        Ok(Some(result)) => Ok(Reply::Result(Box::new(CampaignResult {
            report_text: store.load_report_text(&id).map_err(storage)?,
            campaign: id,
            result,
        }))),
        Ok(None) => Err(EngineError::NotFound(format!(
            "result of campaign {id} (not identified yet)"
        ))),
        Err(e) => Err(storage(e)),
    }
}

/// `history`: every accepted calibration and which is active.
pub(super) fn passive_history(store: &Store, false_alarm_rate: f64) -> Result<Reply, EngineError> {
    use crate::daemon::verifications;
    let active = store.active().map_err(storage)?.map(|c| c.id);
    let calibrations = store.history().map_err(storage)?;
    let mut mine: Vec<_> = verifications::load_all(store.root())
        .into_iter()
        .filter(|r| Some(&r.calibration) == active.as_ref())
        .collect();
    let verification_trend = active.as_ref().and_then(|id| {
        crate::core::verify::trend::trend(&verifications::trend_points(&mine, id), false_alarm_rate)
    });
    let keep = mine
        .len()
        .saturating_sub(crate::daemon::api::HISTORY_VERIFICATIONS);
    mine.drain(..keep);
    Ok(Reply::History(History {
        active,
        calibrations,
        verifications: mine,
        verification_trend,
    }))
}
