//! The campaign engine: one task that owns the devices and the current campaign.
//!
//! A campaign goes preflight → (measuring → waiting for the jig)* → identifying → awaiting
//! decision → accepted | rejected, and can be paused (a fault), aborted (operator) or found
//! interrupted (the daemon died). Every transition is written to `campaign.json` before it is
//! announced, and every sample to `dataset.json` before the next move, so the disk always holds
//! at least what was reported.
//!
//! Safety rules, enforced here and nowhere else:
//! - the robot moves only inside a `start`, `continue`, `resume` or `verify` that an operator
//!   sent; the engine never moves at start-up, after a reconnect or after a restart;
//! - `abort` drops the running step at once and sends STOP;
//! - every target passes the configured joint limits and speed cap in the robot client before
//!   it reaches the wire.

use super::api::{CampaignStatus, Command, EngineError, Event, Phase, Status};
use super::config::{PoseSource, Settings};
use super::handle::{EngineInbox, Request};
use super::store::{
    CalibrationRecord, CampaignRecord, PlannedPlacement, SkippedPose, Store, StoreError,
};
use crate::core::data::{CalibrationData, Sample};
use crate::core::five_point::{jig_pose_from_five_points, FivePointTolerances, Labelling};
use crate::core::jig::FivePoints;
use crate::core::pose::{Iso3, Pose6};
use crate::core::profile::{extract_five_points, label_reported_points};
use crate::devices::robot::{
    ControllerState, MotionLimits as RobotLimits, MoveTarget, RobotController, RobotError,
};
use crate::devices::sensor::{LineSensor, Measurement, SensorError};
use crate::format::dataset::Dataset;
use serde_json::{json, Value};
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;

/// The devices the engine drives.
pub struct Devices<R, S> {
    pub robot: R,
    pub sensor: S,
}

/// The campaign in memory: its record and its samples (mirrors of the two files).
struct Current {
    record: CampaignRecord,
    dataset: Dataset,
}

impl Current {
    fn has_sample(&self, id: &str) -> bool {
        self.dataset.data.samples.iter().any(|s| s.id == id)
    }

    fn is_done(&self, id: &str) -> bool {
        self.has_sample(id) || self.record.skipped.iter().any(|s| s.id == id)
    }

    /// Whether the current placement is generated, has its taught pose measured, and still
    /// lacks the poses the planner adds (`daemon::plan`).
    fn needs_plan(&self, settings: &Settings) -> bool {
        let p = self.record.placement;
        let Some(PoseSource::Generated(g)) = settings
            .campaigns
            .get(&self.record.name)
            .and_then(|c| c.get(p))
            .map(|s| &s.poses)
        else {
            return false;
        };
        self.record
            .plan
            .get(p)
            .is_some_and(|pl| pl.poses_deg.len() < g.count)
            && self.dataset.data.samples_of(p).next().is_some()
    }

    /// The next pose of the current placement not yet measured or skipped.
    fn next_pose(&self) -> Option<usize> {
        let p = self.record.placement;
        (0..self.record.plan.get(p)?.poses_deg.len())
            .find(|k| !self.is_done(&self.record.sample_id(p, *k)))
    }

    fn status(&self) -> CampaignStatus {
        let r = &self.record;
        CampaignStatus {
            id: r.id.clone(),
            name: r.name.clone(),
            phase: r.phase,
            placement: r.placement,
            placement_name: r
                .plan
                .get(r.placement)
                .map(|p| p.name.clone())
                .unwrap_or_default(),
            placements: r.plan.len(),
            samples: self.dataset.data.samples.len(),
            planned: r.planned(),
            reason: r.reason.clone(),
        }
    }
}

/// What `status` says about each device, from the outcome of the last call the engine made:
/// `connected`, `reconnecting` (the last call failed and the next one reopens the link) or
/// `error: <why the last call failed>`.
#[derive(Debug, Clone, PartialEq)]
struct Health {
    robot: String,
    sensor: String,
}

const CONNECTED: &str = "connected";

/// Records a device call's outcome in its health slot: `connected`, or `error: why`; a
/// failure becomes a reason naming the device.
fn note<T, E: std::fmt::Display>(
    slot: &mut String,
    device: &str,
    outcome: Result<T, E>,
) -> Result<T, String> {
    match outcome {
        Ok(v) => {
            *slot = CONNECTED.into();
            Ok(v)
        }
        Err(e) => {
            *slot = format!("error: {e}");
            Err(format!("{device}: {e}"))
        }
    }
}
const RECONNECTING: &str = "reconnecting";

impl Health {
    /// Notes the outcome of a robot call; a failure becomes a reason naming the robot.
    fn robot<T>(&mut self, outcome: Result<T, RobotError>) -> Result<T, String> {
        note(&mut self.robot, "robot", outcome)
    }

    /// Notes a STATE reading: the robot's health then says whether the controller can move
    /// (`connected`, or `connected: the controller is e-stopped`, ...), and a controller that
    /// cannot becomes the reason.
    fn robot_ready(
        &mut self,
        outcome: Result<ControllerState, RobotError>,
    ) -> Result<ControllerState, String> {
        let state = self.robot(outcome)?;
        match state_problem(&state) {
            None => Ok(state),
            Some(problem) => {
                self.robot = format!("{CONNECTED}: {problem}");
                Err(problem)
            }
        }
    }

    /// Notes the outcome of a sensor call; a failure becomes a reason naming the sensor.
    fn sensor<T>(&mut self, outcome: Result<T, SensorError>) -> Result<T, String> {
        note(&mut self.sensor, "sensor", outcome)
    }

    /// The operator resumes: devices in error get another chance.
    fn retrying(&mut self) {
        for status in [&mut self.robot, &mut self.sensor] {
            if status.starts_with("error") {
                *status = RECONNECTING.into();
            }
        }
    }
}

pub struct Engine<R, S> {
    settings: Arc<Settings>,
    config_text: String,
    store: Store,
    devices: Devices<R, S>,
    current: Option<Current>,
    health: Health,
    /// The device states last announced with an `Event::Device`.
    announced: Health,
    /// Bumped while the loop is alive; the service pings systemd's watchdog only when it moves.
    heartbeat: Arc<AtomicU64>,
    /// The active calibration's id as the store last said, so that publishing the status (at
    /// every pose) reads no file; refreshed after every command, the only way it changes.
    active_calibration: Option<String>,
}

/// How often the engine's loop proves it is alive, ms.
pub const HEARTBEAT_MS: u64 = 500;
const HEARTBEAT: Duration = Duration::from_millis(HEARTBEAT_MS);

fn storage(e: StoreError) -> EngineError {
    EngineError::Storage(e.to_string())
}

impl<R: RobotController, S: LineSensor> Engine<R, S> {
    /// Opens the engine on a state directory and finds an unfinished campaign, which is marked
    /// interrupted: nothing moves until an operator resumes it.
    pub fn new(
        settings: Arc<Settings>,
        config_text: String,
        store: Store,
        devices: Devices<R, S>,
    ) -> Result<Self, StoreError> {
        let mut engine = Engine {
            settings,
            config_text,
            store,
            devices,
            current: None,
            health: Health {
                robot: "not checked".into(),
                sensor: "not checked".into(),
            },
            announced: Health {
                robot: "not checked".into(),
                sensor: "not checked".into(),
            },
            heartbeat: Arc::new(AtomicU64::new(0)),
            active_calibration: None,
        };
        engine.refresh_active_calibration();
        if let Some(id) = engine.store.campaign_ids()?.pop() {
            let mut record = engine.store.load_record(&id)?;
            if !record.phase.is_terminal() {
                let dataset = match engine.store.load_dataset_text(&id)? {
                    Some(text) => {
                        Dataset::from_json_str(&text).map_err(|e| StoreError::Corrupt {
                            path: engine.store.dataset_path(&id),
                            message: e.to_string(),
                        })?
                    }
                    None => Dataset::new(engine.empty_data(&record)),
                };
                if matches!(
                    record.phase,
                    Phase::Preflight | Phase::Measuring | Phase::Identifying | Phase::Paused
                ) {
                    let was = record.phase;
                    record.phase = Phase::Interrupted;
                    record.reason = Some(format!(
                        "the daemon stopped while the campaign was {}; {} samples are on disk",
                        phase_name(was),
                        dataset.data.samples.len()
                    ));
                    engine.store.save_record(&record)?;
                }
                engine.current = Some(Current { record, dataset });
            }
        }
        Ok(engine)
    }

    fn empty_data(&self, record: &CampaignRecord) -> CalibrationData {
        let s = &self.settings;
        CalibrationData {
            robot_nominal: s.robot_nominal.clone(),
            jig: s.jig.clone(),
            t_flange_sensor_nominal: s.t_flange_sensor_nominal,
            placements: record.plan.iter().map(|p| p.name.clone()).collect(),
            samples: Vec::new(),
        }
    }

    /// The counter the engine's loop bumps while it is alive.
    pub fn heartbeat(&self) -> Arc<AtomicU64> {
        self.heartbeat.clone()
    }

    /// The status `status` answers with (the service publishes it before READY, so the
    /// operator port never shows an empty status).
    pub fn status(&self) -> Status {
        Status {
            robot: self.health.robot.clone(),
            sensor: self.health.sensor.clone(),
            campaign: self.current.as_ref().map(|c| c.status()),
            active_calibration: self.active_calibration.clone(),
        }
    }

    fn refresh_active_calibration(&mut self) {
        self.active_calibration = match self.store.active() {
            Ok(active) => active.map(|c| c.id),
            Err(e) => {
                tracing::warn!("cannot read the active calibration: {e}");
                None
            }
        };
    }

    /// Publishes the status, and an `Event::Device` when a device's state changed.
    fn publish(&mut self, inbox: &EngineInbox) {
        if self.health != self.announced {
            self.announced = self.health.clone();
            let _ = inbox.events.send(Event::Device {
                robot: self.health.robot.clone(),
                sensor: self.health.sensor.clone(),
            });
        }
        // Only a real change wakes the subscribers.
        let status = self.status();
        inbox.status.send_if_modified(|published| {
            let changed = *published != status;
            if changed {
                *published = status;
            }
            changed
        });
    }

    /// Runs until `shutdown` resolves; then stops any motion and persists.
    pub async fn run(mut self, mut inbox: EngineInbox, shutdown: impl Future<Output = ()>) {
        tokio::pin!(shutdown);
        self.publish(&inbox);
        let mut beat = tokio::time::interval(HEARTBEAT);
        loop {
            let phase = self.current.as_ref().map(|c| c.record.phase);
            let busy = matches!(
                phase,
                Some(Phase::Preflight | Phase::Measuring | Phase::Identifying)
            );
            if busy {
                tokio::select! {
                    biased;
                    _ = &mut shutdown => {
                        // The step was dropped mid-way: the robot may be moving.
                        let moving = matches!(phase, Some(Phase::Preflight | Phase::Measuring));
                        self.shut_down(&inbox, moving).await;
                        return;
                    }
                    _ = self.work(&mut inbox) => {}
                }
                continue;
            }
            let req = tokio::select! {
                biased;
                _ = &mut shutdown => { self.shut_down(&inbox, false).await; return; }
                _ = beat.tick() => { self.heartbeat.fetch_add(1, Ordering::Relaxed); continue; }
                req = inbox.commands.recv() => req,
            };
            let Some(req) = req else {
                self.shut_down(&inbox, false).await;
                return;
            };
            if matches!(req.command, Command::Verify) {
                // Verify moves the robot: raced like campaign work, so abort and SIGTERM stop it.
                tokio::select! {
                    biased;
                    _ = &mut shutdown => { self.shut_down(&inbox, true).await; return; }
                    _ = self.verify(req, &mut inbox) => {}
                }
            } else {
                self.handle(req, &inbox).await;
            }
        }
    }

    /// SIGTERM: STOP if the robot may be moving, then persist the campaign as interrupted.
    async fn shut_down(&mut self, inbox: &EngineInbox, stop_motion: bool) {
        let stop = if stop_motion {
            Some(match self.devices.robot.stop().await {
                Ok(()) => "STOP was sent".to_string(),
                Err(e) => format!("STOP could not be delivered: {e}"),
            })
        } else {
            None
        };
        if let Some(c) = self.current.as_mut() {
            let was = c.record.phase;
            if matches!(
                was,
                Phase::Preflight | Phase::Measuring | Phase::Identifying
            ) {
                c.record.phase = Phase::Interrupted;
                c.record.reason = Some(format!(
                    "the daemon was stopped while the campaign was {}{}; {} samples are on disk",
                    phase_name(was),
                    stop.map(|s| format!(" ({s})")).unwrap_or_default(),
                    c.dataset.data.samples.len()
                ));
                if let Err(e) = self.store.save_record(&c.record) {
                    tracing::error!("cannot persist the interrupted campaign: {e}");
                }
            }
        }
        self.publish(inbox);
    }

    /// One unit of campaign work (a preflight, one pose, an identification), raced against
    /// the command queue. Returns when the unit is done or an abort cancelled it.
    async fn work(&mut self, inbox: &mut EngineInbox) {
        let Some(cur) = self.current.as_mut() else {
            return;
        };
        let passive = Passive {
            store: &self.store,
            heartbeat: &self.heartbeat,
            status: Status {
                robot: self.health.robot.clone(),
                sensor: self.health.sensor.clone(),
                campaign: Some(cur.status()),
                active_calibration: self.active_calibration.clone(),
            },
        };
        let settings = self.settings.clone();
        let health = &mut self.health;
        let outcome = match cur.record.phase {
            Phase::Preflight => {
                let step = preflight(&mut self.devices, health, &settings, &self.store, cur);
                race(step, &mut inbox.commands, &passive).await
            }
            Phase::Measuring if cur.needs_plan(&settings) => {
                let step = plan_placement(settings.clone(), &self.store, cur);
                race(step, &mut inbox.commands, &passive).await
            }
            Phase::Measuring => match cur.next_pose() {
                Some(k) => {
                    let step =
                        measure_pose(&mut self.devices, health, &settings, &self.store, cur, k);
                    race(step, &mut inbox.commands, &passive).await
                }
                None => Raced::Done(Ok(end_of_placement(cur))),
            },
            Phase::Identifying => {
                let job = identify_job(settings.clone(), self.store.dataset_path(&cur.record.id));
                race(job, &mut inbox.commands, &passive).await
            }
            _ => return,
        };
        match outcome {
            Raced::Done(Ok(next)) => self.apply(next, inbox),
            Raced::Done(Err(reason)) => self.transition(Phase::Paused, Some(reason), inbox),
            Raced::Abort(req) => {
                // The step was dropped above (inside `race`); stop whatever motion it started.
                let stop = self.devices.robot.stop().await;
                self.transition(
                    Phase::Aborted,
                    Some("aborted by the operator".into()),
                    inbox,
                );
                let _ = req.reply.send(Ok(abort_reply(&stop)));
            }
            Raced::Closed => {}
        }
        self.publish(inbox);
    }

    /// Applies the result of a unit of work.
    fn apply(&mut self, next: Next, inbox: &EngineInbox) {
        match next {
            Next::Stay => {}
            Next::Announce(event) => self.announce(event, inbox),
            Next::Phase(phase, reason) => self.transition(phase, reason, inbox),
            Next::Identified(out) => {
                let Some(cur) = self.current.as_mut() else {
                    return;
                };
                match self
                    .store
                    .save_result(&cur.record.id, &out.result, &out.report)
                {
                    Ok(()) => {
                        let _ = inbox.events.send(Event::Result {
                            campaign: cur.record.id.clone(),
                            summary: out.summary.clone(),
                        });
                        self.transition(Phase::AwaitingDecision, None, inbox);
                    }
                    Err(e) => self.transition(
                        Phase::Paused,
                        Some(format!("cannot save the result: {e}")),
                        inbox,
                    ),
                }
            }
        }
    }

    /// Publishes the status, then sends `event`: whoever hears an event and asks for the
    /// status sees what the event announced.
    fn announce(&mut self, event: Event, inbox: &EngineInbox) {
        self.publish(inbox);
        let _ = inbox.events.send(event);
    }

    /// Moves the campaign to `phase`, persisting and publishing the status before announcing.
    fn transition(&mut self, phase: Phase, reason: Option<String>, inbox: &EngineInbox) {
        let Some(cur) = self.current.as_mut() else {
            return;
        };
        cur.record.phase = phase;
        cur.record.reason = reason.clone();
        let (phase, reason) = match self.store.save_record(&cur.record) {
            Ok(()) => (phase, reason),
            Err(e) => {
                // The state directory refused the write: keep going in memory as paused, so
                // nothing moves until an operator has looked. The reason keeps what happened.
                cur.record.phase = Phase::Paused;
                let cannot = format!("cannot persist the campaign: {e}");
                cur.record.reason = Some(match reason {
                    Some(r) => format!("{r}; {cannot}"),
                    None => cannot,
                });
                (Phase::Paused, cur.record.reason.clone())
            }
        };
        let event = Event::Phase {
            campaign: cur.record.id.clone(),
            phase,
            reason,
        };
        self.announce(event, inbox);
    }

    async fn handle(&mut self, req: Request, inbox: &EngineInbox) {
        let answer = self.execute(req.command, inbox).await;
        // Published before the answer: whoever reads the status after the reply sees the
        // command's effect.
        self.refresh_active_calibration();
        self.publish(inbox);
        let _ = req.reply.send(answer);
    }

    async fn execute(
        &mut self,
        command: Command,
        inbox: &EngineInbox,
    ) -> Result<Value, EngineError> {
        let phase = self.current.as_ref().map(|c| c.record.phase);
        match command {
            Command::Status => to_value(&self.status()),
            Command::Result { campaign } => {
                passive_result(&self.store, campaign, self.current.as_ref())
            }
            Command::History => passive_history(&self.store),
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
                let name = campaign.unwrap_or_else(|| self.settings.raw.campaign.default.clone());
                let plan = self.plan(&name)?;
                let record = self
                    .store
                    .create_campaign(&name, &self.config_text, plan)
                    .map_err(storage)?;
                let dataset = Dataset::new(self.empty_data(&record));
                let id = record.id.clone();
                self.current = Some(Current { record, dataset });
                self.transition(Phase::Preflight, None, inbox);
                Ok(json!({"campaign": id}))
            }
            Command::Continue => {
                let cur = self.expect_phase(&[Phase::WaitingForJig])?;
                cur.record.placement += 1;
                self.transition(Phase::Measuring, None, inbox);
                Ok(json!({"placement": self.current.as_ref().map(|c| c.status().placement_name)}))
            }
            Command::Resume => {
                let cur = self.expect_phase(&[Phase::Paused, Phase::Interrupted])?;
                // The controller's state is unknown after a fault or a restart: check it all
                // again (preflight) before anything moves. Only a campaign with nothing left
                // to measure goes straight back to its identification.
                let last = cur.record.placement + 1 >= cur.record.plan.len();
                let next = if last && cur.next_pose().is_none() {
                    Phase::Identifying
                } else {
                    Phase::Preflight
                };
                self.health.retrying();
                self.transition(next, None, inbox);
                Ok(json!({"phase": next}))
            }
            Command::Abort => {
                let Some(p) = phase.filter(|p| !p.is_terminal()) else {
                    return Err(EngineError::WrongPhase("no campaign is running".into()));
                };
                let stop = self.devices.robot.stop().await;
                self.transition(
                    Phase::Aborted,
                    Some(format!("aborted by the operator while {}", phase_name(p))),
                    inbox,
                );
                Ok(abort_reply(&stop))
            }
            Command::Accept => {
                let cur = self.expect_phase(&[Phase::AwaitingDecision])?;
                let id = cur.record.id.clone();
                let result = self
                    .store
                    .load_result(&id)
                    .map_err(storage)?
                    .ok_or_else(|| EngineError::NotFound(format!("result of campaign {id}")))?;
                // An accept cut short (power loss between the calibration file and the
                // campaign record) already stored this campaign's calibration: make that one
                // active rather than adding a second copy to the history.
                let earlier = self
                    .store
                    .history()
                    .map_err(storage)?
                    .into_iter()
                    .find(|c| c.campaign == id);
                let record = match earlier {
                    Some(c) => self.store.rollback(&c.id).map_err(storage)?,
                    None => {
                        let record = calibration_record(&self.store, &id, &result)?;
                        self.store.accept(record).map_err(storage)?
                    }
                };
                self.transition(Phase::Accepted, None, inbox);
                Ok(json!({"calibration": record.id, "t_flange_sensor": record.t_flange_sensor}))
            }
            Command::Reject => {
                self.expect_phase(&[Phase::AwaitingDecision])?;
                self.transition(
                    Phase::Rejected,
                    Some("rejected by the operator".into()),
                    inbox,
                );
                Ok(json!({"rejected": true}))
            }
            Command::Rollback { calibration } => {
                let record = self.store.rollback(&calibration).map_err(|e| match e {
                    StoreError::NotFound { .. } => {
                        EngineError::NotFound(format!("calibration {calibration}"))
                    }
                    e => storage(e),
                })?;
                Ok(json!({"active": record.id, "t_flange_sensor": record.t_flange_sensor}))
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
                let mut taught = self.store.taught().map_err(storage)?;
                taught.insert(placement.clone(), joints.clone());
                self.store.save_taught(&taught).map_err(storage)?;
                Ok(json!({"placement": placement, "joints_deg": joints}))
            }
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
    fn plan(&self, name: &str) -> Result<Vec<PlannedPlacement>, EngineError> {
        let placements = self.settings.campaigns.get(name).ok_or_else(|| {
            EngineError::NotFound(format!("campaign `{name}` in the configuration"))
        })?;
        let taught = self.store.taught().map_err(storage)?;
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

    /// Measures the first poses of the current placement and reports how well the active
    /// calibration makes the jig stand still. Raced against the command queue like campaign
    /// work: `abort` drops it at once and sends STOP (a campaign, if any, is left as it was).
    async fn verify(&mut self, req: Request, inbox: &mut EngineInbox) {
        let (calibration, t_flange_sensor, poses) = match self.verify_plan() {
            Ok(plan) => plan,
            Err(e) => {
                let _ = req.reply.send(Err(e));
                return;
            }
        };
        let passive = Passive {
            store: &self.store,
            heartbeat: &self.heartbeat,
            status: self.status(),
        };
        let job = verify_job(
            &mut self.devices,
            &mut self.health,
            &self.settings,
            &poses,
            &t_flange_sensor,
        );
        match race(job, &mut inbox.commands, &passive).await {
            Raced::Done(outcome) => {
                let _ = req.reply.send(outcome.map(|spread| {
                    json!({"calibration": calibration, "poses": poses.len(), "max_deviation_mm": spread})
                }));
            }
            Raced::Abort(abort) => {
                let stop = self.devices.robot.stop().await;
                let _ = req.reply.send(Err(EngineError::WrongPhase(
                    "verify was aborted by the operator".into(),
                )));
                let _ = abort.reply.send(Ok(abort_reply(&stop)));
            }
            Raced::Closed => {}
        }
        self.publish(inbox);
    }

    /// What verify measures: the active calibration and the first three poses of the current
    /// placement of the default campaign.
    fn verify_plan(&self) -> Result<(String, Iso3, Vec<Vec<f64>>), EngineError> {
        if let Some(p) = self
            .current
            .as_ref()
            .map(|c| c.record.phase)
            .filter(|p| matches!(p, Phase::Preflight | Phase::Measuring | Phase::Identifying))
        {
            return Err(EngineError::WrongPhase(format!(
                "a campaign is {}",
                phase_name(p)
            )));
        }
        let active =
            self.store.active().map_err(storage)?.ok_or_else(|| {
                EngineError::NotFound("active calibration (accept one first)".into())
            })?;
        let default = self.settings.raw.campaign.default.clone();
        let plan = self.plan(&default)?;
        let placement = self
            .current
            .as_ref()
            .map_or(0, |c| c.record.placement.min(plan.len().saturating_sub(1)));
        let poses = plan
            .get(placement)
            .map(|p| p.poses_deg.iter().take(3).cloned().collect())
            .unwrap_or_default();
        Ok((active.id, active.t_flange_sensor.to_isometry(), poses))
    }
}

/// The answer to `abort`: whether the STOP reached the controller.
fn abort_reply(stop: &Result<(), RobotError>) -> Value {
    match stop {
        Ok(()) => json!({"aborted": true, "stop_sent": true}),
        Err(e) => json!({"aborted": true, "stop_sent": false, "stop_error": e.to_string()}),
    }
}

/// Verify's measurements: the spread of the jig origin in the base frame, mm.
async fn verify_job<R: RobotController, S: LineSensor>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    settings: &Settings,
    poses: &[Vec<f64>],
    t_flange_sensor: &Iso3,
) -> Result<f64, EngineError> {
    let mut origins = Vec::new();
    for q in poses {
        health
            .robot_ready(devices.robot.state().await)
            .map_err(EngineError::Device)?;
        let joints = move_to_pose(devices, health, settings, q)
            .await
            .map_err(EngineError::Device)?;
        let points = read_five_points(devices, health, settings)
            .await
            .map_err(EngineError::Device)?;
        let (t_sensor_jig, _) = gate(settings, &points).map_err(EngineError::Device)?;
        let t_base_flange = settings
            .robot_nominal
            .t_base_flange(&joints.iter().map(|v| v.to_radians()).collect::<Vec<_>>())
            .map_err(|e| EngineError::Device(e.to_string()))?;
        origins.push(
            (t_base_flange * t_flange_sensor * t_sensor_jig)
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

/// What the engine can answer while a unit of work runs.
struct Passive<'a> {
    store: &'a Store,
    heartbeat: &'a AtomicU64,
    status: Status,
}

enum Raced<T> {
    Done(T),
    Abort(Request),
    Closed,
}

/// Runs `fut` while answering commands that do not need the devices. `abort` cancels it
/// (the future is dropped before this returns, so the caller can send STOP at once).
async fn race<T>(
    fut: impl Future<Output = T>,
    commands: &mut mpsc::Receiver<Request>,
    passive: &Passive<'_>,
) -> Raced<T> {
    tokio::pin!(fut);
    let mut beat = tokio::time::interval(HEARTBEAT);
    loop {
        tokio::select! {
            biased;
            _ = beat.tick() => { passive.heartbeat.fetch_add(1, Ordering::Relaxed); }
            req = commands.recv() => match req {
                None => return Raced::Closed,
                Some(req) if matches!(req.command, Command::Abort) => return Raced::Abort(req),
                Some(req) => {
                    let answer = match &req.command {
                        Command::Status => to_value(&passive.status),
                        Command::Result { campaign } => passive_result(passive.store, campaign.clone(), None),
                        Command::History => passive_history(passive.store),
                        other => Err(EngineError::WrongPhase(format!(
                            "`{}` is not possible while the campaign is busy (abort first)",
                            other.name()
                        ))),
                    };
                    let _ = req.reply.send(answer);
                }
            },
            out = &mut fut => return Raced::Done(out),
        }
    }
}

/// What a unit of work leads to.
enum Next {
    Stay,
    /// Something happened that subscribers are told of (a sample saved, a pose skipped).
    Announce(Event),
    Phase(Phase, Option<String>),
    Identified(super::identify::IdentifyOutput),
}

fn to_value<T: serde::Serialize>(v: &T) -> Result<Value, EngineError> {
    serde_json::to_value(v).map_err(|e| EngineError::Invalid(e.to_string()))
}

fn passive_result(
    store: &Store,
    campaign: Option<String>,
    current: Option<&Current>,
) -> Result<Value, EngineError> {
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
        Ok(Some(r)) => Ok(json!({"campaign": id, "result": r})),
        Ok(None) => Err(EngineError::NotFound(format!(
            "result of campaign {id} (not identified yet)"
        ))),
        Err(e) => Err(storage(e)),
    }
}

fn passive_history(store: &Store) -> Result<Value, EngineError> {
    let active = store.active().map_err(storage)?.map(|c| c.id);
    let history = store.history().map_err(storage)?;
    Ok(json!({"active": active, "calibrations": history}))
}

fn calibration_record(
    store: &Store,
    campaign: &str,
    result: &Value,
) -> Result<CalibrationRecord, EngineError> {
    let pose =
        |key: &str| -> Option<Pose6> { serde_json::from_value(result.get(key)?.clone()).ok() };
    let t_flange_sensor = pose("sensor")
        .ok_or_else(|| EngineError::Invalid("the result has no `sensor` pose".into()))?;
    Ok(CalibrationRecord {
        format: CalibrationRecord::FORMAT.into(),
        id: store.next_calibration_id().map_err(storage)?,
        campaign: campaign.into(),
        accepted_unix_s: 0,
        pose_convention: crate::core::pose::POSE_CONVENTION.into(),
        t_flange_sensor,
        t_flange_sensor_std: pose("sensor_std"),
        robot: result.get("robot").cloned(),
        method: result
            .get("method")
            .and_then(|m| m.as_str())
            .unwrap_or("unknown")
            .into(),
        summary: result.get("summary").cloned().unwrap_or(Value::Null),
    })
}

/// Device state before the first move, and again on every resume: reachable, servo on, no
/// e-stop, no fault, not moving; the sensor answers; every planned pose inside the limits; the
/// predicted accuracy of the plan reaches the target. The first pose's measurement then proves
/// the jig is in view.
async fn preflight<R: RobotController, S: LineSensor>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    settings: &Arc<Settings>,
    store: &Store,
    cur: &mut Current,
) -> Result<Next, String> {
    let identity = health
        .robot(devices.robot.identify().await)
        .map_err(|e| format!("preflight: {e}"))?;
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
        .map_err(|e| format!("preflight: {e}"))?;
    if state.in_motion {
        return Err(
            "preflight: the robot is still moving (wait until it stops, then resume)".into(),
        );
    }
    health
        .sensor(devices.sensor.ping().await)
        .map_err(|e| format!("preflight: {e}"))?;
    let limits = robot_limits(settings);
    for (p, placement) in cur.record.plan.iter().enumerate() {
        for (k, q) in placement.poses_deg.iter().enumerate() {
            let target = MoveTarget {
                joints_deg: q.clone(),
                speed_pct: settings.speed_percent,
            };
            if let Err(e) = limits.check(&target) {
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
    if let Some(reason) = preflight_plan(settings.clone(), store, cur).await? {
        return Ok(Next::Phase(
            Phase::Failed,
            Some(format!("preflight: {reason}")),
        ));
    }
    Ok(Next::Phase(Phase::Measuring, None))
}

// ---------------------------------------------------------------------------------------------
// Pose planning (`daemon::plan`): the a-priori plan at preflight, and the poses of each
// generated placement once its taught pose has located the jig. Both run on a blocking thread.

/// Plans the whole campaign with the assumed jig poses and stores it as `plan.json`; returns a
/// reason to refuse the campaign when the prediction misses `estimator.target_sensor_std_mm`
/// (or cannot be made while a target is set), unless `estimator.allow_poor_plan`.
async fn preflight_plan(
    settings: Arc<Settings>,
    store: &Store,
    cur: &Current,
) -> Result<Option<String>, String> {
    let name = cur.record.name.clone();
    let poses: Vec<Vec<Vec<f64>>> = cur
        .record
        .plan
        .iter()
        .map(|p| p.poses_deg.clone())
        .collect();
    let s = settings.clone();
    let job = tokio::task::spawn_blocking(move || {
        super::plan::plan_campaign(&s, &name, Some(&poses), None, "preflight")
    });
    let strict = settings.raw.estimator.target_sensor_std_mm.is_some()
        && !settings.raw.estimator.allow_poor_plan;
    match job.await {
        Ok(Ok(planned)) => {
            store
                .save_plan(&cur.record.id, &planned.file)
                .map_err(|e| format!("cannot save the plan: {e}"))?;
            Ok(planned.refusal(&settings))
        }
        // Without a target the a-priori plan is information only: the jig poses it assumes
        // are guesses, and the real plan is made once each taught pose has been measured.
        Ok(Err(e)) if strict => Ok(Some(format!(
            "cannot predict whether the poses reach the target accuracy: {e}"
        ))),
        Ok(Err(_)) => Ok(None),
        Err(e) => Err(format!("the planner crashed: {e}")),
    }
}

/// Chooses the remaining poses of the current (generated) placement from its measured taught
/// pose, appends them to the record and stores the plan; fails the campaign when no plan can
/// be made or it misses the target accuracy (unless allowed).
async fn plan_placement(
    settings: Arc<Settings>,
    store: &Store,
    cur: &mut Current,
) -> Result<Next, String> {
    let p = cur.record.placement;
    let name = cur.record.name.clone();
    let poses: Vec<Vec<Vec<f64>>> = cur
        .record
        .plan
        .iter()
        .map(|p| p.poses_deg.clone())
        .collect();
    let data = cur.dataset.data.clone();
    let s = settings.clone();
    let job = tokio::task::spawn_blocking(move || {
        super::plan::plan_after_first_sample(&s, &name, &poses, &data, p)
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
        Err(e) => return Err(format!("the planner crashed: {e}")),
    };
    store
        .save_plan(&cur.record.id, &planned.file)
        .map_err(|e| format!("cannot save the plan: {e}"))?;
    if let Some(reason) = planned.refusal(&settings) {
        return Ok(Next::Phase(
            Phase::Failed,
            Some(format!("plan of placement {placement}: {reason}")),
        ));
    }
    let mut record = cur.record.clone();
    record.plan[p].poses_deg.extend(new_poses);
    store
        .save_record(&record)
        .map_err(|e| format!("cannot save the plan of placement {placement}: {e}"))?;
    cur.record = record;
    Ok(Next::Stay)
}

fn state_problem(state: &ControllerState) -> Option<String> {
    if state.estop {
        Some("the controller is e-stopped".into())
    } else if !state.servo_on {
        Some("the servos are off".into())
    } else if state.fault_code != 0 {
        Some(format!("the controller reports fault {}", state.fault_code))
    } else {
        None
    }
}

fn robot_limits(settings: &Settings) -> RobotLimits {
    RobotLimits {
        joint_min_deg: settings.limits.joint_min_deg.clone(),
        joint_max_deg: settings.limits.joint_max_deg.clone(),
        max_speed_pct: settings.limits.max_speed_pct,
    }
}

/// Whether the robot may still be moving after a failed move: the MOVE may have arrived and
/// the link went quiet. (A refused or limit-checked move never started; a settle deadline or
/// a fault during the move already sent STOP.)
fn may_still_move(e: &RobotError) -> bool {
    matches!(
        e,
        RobotError::MoveUnconfirmed { .. }
            | RobotError::Timeout { .. }
            | RobotError::Disconnected { .. }
            | RobotError::Connect { .. }
    )
}

/// Moves to `q_deg`, waits until settled, reads the joints. If the move failed in a way that
/// leaves the robot possibly moving with nobody watching, a STOP is attempted (never the move
/// again) and its outcome added to the reason.
async fn move_to_pose<R: RobotController, S>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    settings: &Settings,
    q_deg: &[f64],
) -> Result<Vec<f64>, String> {
    let target = MoveTarget {
        joints_deg: q_deg.to_vec(),
        speed_pct: settings.speed_percent,
    };
    let moved = devices.robot.move_and_settle(&target).await;
    if let Err(e) = &moved {
        if may_still_move(e) {
            let stop = match devices.robot.stop().await {
                Ok(()) => "STOP was sent".to_string(),
                Err(s) => format!("STOP could not be delivered: {s}"),
            };
            let reason = health.robot(moved).err().unwrap_or_default();
            return Err(format!("{reason}; {stop}"));
        }
    }
    health.robot(moved)?;
    health.robot(devices.robot.read_joints().await)
}

/// One trigger, extracted to five points. The outer `Err` is a device failure (the campaign
/// pauses); the inner one a measurement that fails the extraction (it is retaken).
async fn read_five_points<R, S: LineSensor>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    settings: &Settings,
) -> Result<Result<FivePoints, String>, String> {
    let reading = health.sensor(devices.sensor.trigger().await)?;
    let extraction = match &reading {
        Measurement::Profile(p) => extract_five_points(p, &settings.jig, &settings.extraction),
        Measurement::FivePoints(r) => label_reported_points(r, &settings.jig, &settings.extraction),
    };
    Ok(extraction
        .map(|e| e.points)
        .map_err(|e| format!("profile {}: {e}", reading.frame_counter())))
}

/// The quality gate: a jig pose from the five points whose two `h1` agree.
fn gate(
    settings: &Settings,
    points: &Result<FivePoints, String>,
) -> Result<(Iso3, FivePoints), String> {
    let points = points.as_ref().map_err(|e| e.clone())?;
    let tol = FivePointTolerances {
        max_h1_disagreement_mm: settings.raw.campaign.max_h1_disagreement_mm,
        ..FivePointTolerances::default()
    };
    let est = jig_pose_from_five_points(&settings.jig, points, Labelling::Unknown, &tol)
        .map_err(|e| e.to_string())?;
    let labelled = if est.mirrored {
        mirror(points)
    } else {
        *points
    };
    Ok((est.t_sensor_jig, labelled))
}

/// The same five points with B/C and B'/C' swapped.
fn mirror(p: &FivePoints) -> FivePoints {
    use crate::core::jig::StringId as S;
    let mut m = *p;
    m.swap(S::B.index(), S::C.index());
    m.swap(S::Bp.index(), S::Cp.index());
    m
}

/// Measures pose `k` of the current placement: retakes up to the configured count, then skips
/// or pauses (see [`gate_failure`]). Refuses to move unless the controller's state has just
/// been read and allows motion.
async fn measure_pose<R: RobotController, S: LineSensor>(
    devices: &mut Devices<R, S>,
    health: &mut Health,
    settings: &Settings,
    store: &Store,
    cur: &mut Current,
    k: usize,
) -> Result<Next, String> {
    let p = cur.record.placement;
    let id = cur.record.sample_id(p, k);
    let q = cur.record.plan[p].poses_deg[k].clone();
    let at = |e: String| format!("pose {id}: {e}");
    health
        .robot_ready(devices.robot.state().await)
        .map_err(at)?;
    let joints_deg = move_to_pose(devices, health, settings, &q)
        .await
        .map_err(at)?;
    let mut last_reason = String::new();
    for _attempt in 0..=settings.raw.campaign.retakes {
        let points = read_five_points(devices, health, settings)
            .await
            .map_err(at)?;
        match gate(settings, &points) {
            Ok((_, labelled)) => {
                let sample = Sample {
                    id: id.clone(),
                    placement: p,
                    joints_rad: joints_deg.iter().map(|v| v.to_radians()).collect(),
                    points: labelled,
                };
                let mut next = cur.dataset.clone();
                next.data.samples.push(sample);
                let json = next
                    .to_json_string()
                    .map_err(|e| format!("sample {id}: {e}"))?;
                // The write's two fsyncs block for a millisecond or (on a busy disk) far
                // more: on the blocking pool, so the runtime's workers keep serving operators
                // and subscribers meanwhile. Awaited, so the sample is on disk before the
                // next move. (An abort during the write lets it finish in the background:
                // the file may then hold one sample more than was announced, never fewer.)
                let (store, campaign) = (store.clone(), cur.record.id.clone());
                tokio::task::spawn_blocking(move || store.save_dataset(&campaign, &json))
                    .await
                    .map_err(|e| format!("cannot save sample {id}: {e}"))?
                    .map_err(|e| format!("cannot save sample {id}: {e}"))?;
                cur.dataset = next;
                return Ok(Next::Announce(Event::Sample {
                    campaign: cur.record.id.clone(),
                    id,
                    samples: cur.dataset.data.samples.len(),
                    planned: cur.record.planned(),
                }));
            }
            Err(reason) => last_reason = reason,
        }
    }
    if let Some(pause) = gate_failure(cur, k, &last_reason) {
        store
            .save_record(&cur.record)
            .map_err(|e| format!("{pause}; cannot persist the campaign: {e}"))?;
        return Ok(Next::Phase(Phase::Paused, Some(pause)));
    }
    let skipped = SkippedPose {
        id: id.clone(),
        reason: last_reason.clone(),
    };
    cur.record.skipped.push(skipped);
    store
        .save_record(&cur.record)
        .map_err(|e| format!("cannot record the skip of {id}: {e}"))?;
    Ok(Next::Announce(Event::Skipped {
        campaign: cur.record.id.clone(),
        pose: id,
        reason: last_reason,
    }))
}

/// Pose `k` failed the quality gate on every retake. One bad view is skipped, but a pattern
/// that points at the cell pauses the campaign for the operator: the first pose of a placement
/// (is the jig in place?) or a second pose in a row (is a string broken, the sensor dirty?).
/// The pose before is then withdrawn from the skipped list so both are retaken on resume.
/// Each pose pauses a campaign at most once: if it fails again after the operator has looked,
/// it is skipped. Returns the pause reason, with the record updated.
fn gate_failure(cur: &mut Current, k: usize, reason: &str) -> Option<String> {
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
fn end_of_placement(cur: &Current) -> Next {
    if cur.record.placement + 1 < cur.record.plan.len() {
        Next::Phase(Phase::WaitingForJig, None)
    } else {
        Next::Phase(Phase::Identifying, None)
    }
}

/// The identification on a blocking thread. Dropping the returned future (abort) abandons
/// the result; the thread finishes its few milliseconds of arithmetic and is discarded.
async fn identify_job(
    settings: Arc<Settings>,
    dataset: std::path::PathBuf,
) -> Result<Next, String> {
    let job = tokio::task::spawn_blocking(move || super::identify::identify(&settings, &dataset));
    match job.await {
        Ok(Ok(out)) => Ok(Next::Identified(out)),
        Ok(Err(reason)) => Ok(Next::Phase(
            Phase::Failed,
            Some(format!("identification: {reason}")),
        )),
        Err(e) => Ok(Next::Phase(
            Phase::Failed,
            Some(format!("identification crashed: {e}")),
        )),
    }
}

fn phase_name(p: Phase) -> String {
    serde_json::to_value(p)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
        .replace('_', " ")
}
