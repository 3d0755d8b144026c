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
use crate::devices::robot::{MotionLimits as RobotLimits, MoveTarget, RobotController};
use crate::devices::sensor::{LineSensor, Measurement};
use crate::format::dataset::Dataset;
use serde_json::{json, Value};
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{broadcast, mpsc};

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

pub struct Engine<R, S> {
    settings: Arc<Settings>,
    config_text: String,
    store: Store,
    devices: Devices<R, S>,
    current: Option<Current>,
    robot_status: String,
    sensor_status: String,
    /// Bumped while the loop is alive; the service pings systemd's watchdog only when it moves.
    heartbeat: Arc<AtomicU64>,
}

/// How often the engine's loop proves it is alive.
const HEARTBEAT: Duration = Duration::from_millis(500);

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
            robot_status: "not checked".into(),
            sensor_status: "not checked".into(),
            heartbeat: Arc::new(AtomicU64::new(0)),
        };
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

    fn status(&self) -> Status {
        Status {
            robot: self.robot_status.clone(),
            sensor: self.sensor_status.clone(),
            campaign: self.current.as_ref().map(|c| c.status()),
            active_calibration: self.store.active().ok().flatten().map(|c| c.id),
        }
    }

    fn publish(&self, inbox: &EngineInbox) {
        let _ = inbox.status.send(self.status());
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
                    _ = &mut shutdown => { self.shut_down(&inbox).await; return; }
                    done = self.work(&mut inbox) => if done { continue },
                }
            } else {
                tokio::select! {
                    biased;
                    _ = &mut shutdown => { self.shut_down(&inbox).await; return; }
                    _ = beat.tick() => { self.heartbeat.fetch_add(1, Ordering::Relaxed); }
                    req = inbox.commands.recv() => match req {
                        Some(req) => self.handle(req, &inbox).await,
                        None => { self.shut_down(&inbox).await; return; }
                    },
                }
            }
        }
    }

    async fn shut_down(&mut self, inbox: &EngineInbox) {
        if let Some(c) = &self.current {
            if matches!(c.record.phase, Phase::Preflight | Phase::Measuring) {
                let _ = self.devices.robot.stop().await;
            }
        }
        if let Some(c) = self.current.as_mut() {
            if matches!(
                c.record.phase,
                Phase::Preflight | Phase::Measuring | Phase::Identifying
            ) {
                c.record.phase = Phase::Interrupted;
                c.record.reason = Some("the daemon was stopped".into());
                let _ = self.store.save_record(&c.record);
            }
        }
        self.publish(inbox);
    }

    /// One unit of campaign work (a preflight, one pose, an identification), raced against
    /// the command queue. Returns when the unit is done or an abort cancelled it.
    async fn work(&mut self, inbox: &mut EngineInbox) -> bool {
        let Some(cur) = self.current.as_mut() else {
            return true;
        };
        let passive = Passive {
            store: &self.store,
            heartbeat: &self.heartbeat,
            status: Status {
                robot: self.robot_status.clone(),
                sensor: self.sensor_status.clone(),
                campaign: Some(cur.status()),
                active_calibration: self.store.active().ok().flatten().map(|c| c.id),
            },
        };
        let settings = self.settings.clone();
        let events = inbox.events.clone();
        let outcome = match cur.record.phase {
            Phase::Preflight => {
                race(
                    preflight(&mut self.devices, &settings, cur),
                    &mut inbox.commands,
                    &passive,
                )
                .await
            }
            Phase::Measuring => match cur.next_pose() {
                Some(k) => {
                    let step =
                        measure_pose(&mut self.devices, &settings, &self.store, cur, k, &events);
                    race(step, &mut inbox.commands, &passive).await
                }
                None => Raced::Done(Ok(end_of_placement(cur))),
            },
            Phase::Identifying => {
                let job = identify_job(settings.clone(), self.store.dataset_path(&cur.record.id));
                race(job, &mut inbox.commands, &passive).await
            }
            _ => return true,
        };
        match outcome {
            Raced::Done(Ok(next)) => self.apply(next, &inbox.events),
            Raced::Done(Err(reason)) => self.transition(Phase::Paused, Some(reason), &inbox.events),
            Raced::Abort(req) => {
                // The step was dropped above (inside `race`); stop whatever motion it started.
                let stop = self.devices.robot.stop().await;
                self.transition(
                    Phase::Aborted,
                    Some("aborted by the operator".into()),
                    &inbox.events,
                );
                let _ = req.reply.send(match stop {
                    Ok(()) => Ok(json!({"aborted": true, "stop_sent": true})),
                    Err(e) => Ok(
                        json!({"aborted": true, "stop_sent": false, "stop_error": e.to_string()}),
                    ),
                });
            }
            Raced::Closed => {}
        }
        self.publish(inbox);
        true
    }

    /// Applies the result of a unit of work.
    fn apply(&mut self, next: Next, events: &broadcast::Sender<Event>) {
        match next {
            Next::Stay => {}
            Next::Phase(phase, reason) => self.transition(phase, reason, events),
            Next::Identified(out) => {
                let Some(cur) = self.current.as_mut() else {
                    return;
                };
                match self
                    .store
                    .save_result(&cur.record.id, &out.result, &out.report)
                {
                    Ok(()) => {
                        let _ = events.send(Event::Result {
                            campaign: cur.record.id.clone(),
                            summary: out.summary.clone(),
                        });
                        self.transition(Phase::AwaitingDecision, None, events);
                    }
                    Err(e) => self.transition(
                        Phase::Paused,
                        Some(format!("cannot save the result: {e}")),
                        events,
                    ),
                }
            }
        }
    }

    /// Moves the campaign to `phase`, persisting before announcing.
    fn transition(
        &mut self,
        phase: Phase,
        reason: Option<String>,
        events: &broadcast::Sender<Event>,
    ) {
        let Some(cur) = self.current.as_mut() else {
            return;
        };
        cur.record.phase = phase;
        cur.record.reason = reason.clone();
        let (phase, reason) = match self.store.save_record(&cur.record) {
            Ok(()) => (phase, reason),
            Err(e) => {
                // The state directory refused the write: keep going in memory as paused, so
                // nothing moves until an operator has looked.
                cur.record.phase = Phase::Paused;
                cur.record.reason = Some(format!("cannot persist the campaign: {e}"));
                (Phase::Paused, cur.record.reason.clone())
            }
        };
        let _ = events.send(Event::Phase {
            campaign: cur.record.id.clone(),
            phase,
            reason,
        });
    }

    async fn handle(&mut self, req: Request, inbox: &EngineInbox) {
        let answer = self.execute(req.command, inbox).await;
        let _ = req.reply.send(answer);
        self.publish(inbox);
    }

    async fn execute(
        &mut self,
        command: Command,
        inbox: &EngineInbox,
    ) -> Result<Value, EngineError> {
        let events = &inbox.events;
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
                self.transition(Phase::Preflight, None, events);
                Ok(json!({"campaign": id}))
            }
            Command::Continue => {
                let cur = self.expect_phase(&[Phase::WaitingForJig])?;
                cur.record.placement += 1;
                self.transition(Phase::Measuring, None, events);
                Ok(json!({"placement": self.current.as_ref().map(|c| c.status().placement_name)}))
            }
            Command::Resume => {
                let cur = self.expect_phase(&[Phase::Paused, Phase::Interrupted])?;
                let next = if cur.dataset.data.samples.is_empty() {
                    Phase::Preflight
                } else {
                    Phase::Measuring
                };
                self.transition(next, None, events);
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
                    events,
                );
                Ok(json!({"aborted": true, "stop_sent": stop.is_ok()}))
            }
            Command::Accept => {
                let cur = self.expect_phase(&[Phase::AwaitingDecision])?;
                let id = cur.record.id.clone();
                let result = self
                    .store
                    .load_result(&id)
                    .map_err(storage)?
                    .ok_or_else(|| EngineError::NotFound(format!("result of campaign {id}")))?;
                let record = calibration_record(&self.store, &id, &result)?;
                let record = self.store.accept(record).map_err(storage)?;
                self.transition(Phase::Accepted, None, events);
                Ok(json!({"calibration": record.id, "t_flange_sensor": record.t_flange_sensor}))
            }
            Command::Reject => {
                self.expect_phase(&[Phase::AwaitingDecision])?;
                self.transition(
                    Phase::Rejected,
                    Some("rejected by the operator".into()),
                    events,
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
            Command::Verify => self.verify(inbox).await,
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
    /// calibration makes the jig stand still.
    async fn verify(&mut self, inbox: &EngineInbox) -> Result<Value, EngineError> {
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
        let poses: Vec<Vec<f64>> = plan[placement].poses_deg.iter().take(3).cloned().collect();
        let t_flange_sensor = active.t_flange_sensor.to_isometry();
        let mut origins = Vec::new();
        for q in &poses {
            let (joints, points) = move_and_measure(&mut self.devices, &self.settings, q)
                .await
                .map_err(EngineError::Device)?;
            let (t_sensor_jig, _) = gate(&self.settings, &points).map_err(EngineError::Device)?;
            let t_base_flange = self
                .settings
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
        let spread = origins
            .iter()
            .map(|o| (o - mean).norm())
            .fold(0.0, f64::max);
        let _ = inbox;
        Ok(json!({"calibration": active.id, "poses": poses.len(), "max_deviation_mm": spread}))
    }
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

/// Device state before the first move: reachable, servo on, no e-stop, no fault; every planned
/// pose inside the limits. The first pose's measurement then proves the jig is in view.
async fn preflight<R: RobotController, S: LineSensor>(
    devices: &mut Devices<R, S>,
    settings: &Settings,
    cur: &mut Current,
) -> Result<Next, String> {
    let identity = devices
        .robot
        .identify()
        .await
        .map_err(|e| format!("preflight: robot controller: {e}"))?;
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
    let state = devices
        .robot
        .state()
        .await
        .map_err(|e| format!("preflight: robot state: {e}"))?;
    if let Some(problem) = state_problem(&state) {
        return Err(format!("preflight: {problem}"));
    }
    devices
        .sensor
        .ping()
        .await
        .map_err(|e| format!("preflight: sensor: {e}"))?;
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
    Ok(Next::Phase(Phase::Measuring, None))
}

fn state_problem(state: &crate::devices::robot::ControllerState) -> Option<String> {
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

/// Moves to `q_deg`, waits until settled, reads the joints and triggers the sensor.
async fn move_and_measure<R: RobotController, S: LineSensor>(
    devices: &mut Devices<R, S>,
    settings: &Settings,
    q_deg: &[f64],
) -> Result<(Vec<f64>, Result<FivePoints, String>), String> {
    let target = MoveTarget {
        joints_deg: q_deg.to_vec(),
        speed_pct: settings.speed_percent,
    };
    devices
        .robot
        .move_and_settle(&target)
        .await
        .map_err(|e| format!("robot: {e}"))?;
    let joints = devices
        .robot
        .read_joints()
        .await
        .map_err(|e| format!("robot: {e}"))?;
    let points = read_five_points(devices, settings).await;
    Ok((joints, points))
}

/// One trigger, extracted to five points. A device failure is an `Err` of the outer
/// function in the caller; a measurement that fails the extraction is `Err` here (retaken).
async fn read_five_points<R, S: LineSensor>(
    devices: &mut Devices<R, S>,
    settings: &Settings,
) -> Result<FivePoints, String> {
    let reading = devices
        .sensor
        .trigger()
        .await
        .map_err(|e| format!("sensor: {e}"))?;
    let extraction = match &reading {
        Measurement::Profile(p) => extract_five_points(p, &settings.jig, &settings.extraction),
        Measurement::FivePoints(r) => label_reported_points(r, &settings.jig, &settings.extraction),
    };
    extraction
        .map(|e| e.points)
        .map_err(|e| format!("profile {}: {e}", reading.frame_counter()))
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

/// Measures pose `k` of the current placement: retakes up to the configured count, then skips.
async fn measure_pose<R: RobotController, S: LineSensor>(
    devices: &mut Devices<R, S>,
    settings: &Settings,
    store: &Store,
    cur: &mut Current,
    k: usize,
    events: &broadcast::Sender<Event>,
) -> Result<Next, String> {
    let p = cur.record.placement;
    let id = cur.record.sample_id(p, k);
    let q = cur.record.plan[p].poses_deg[k].clone();
    let state = devices
        .robot
        .state()
        .await
        .map_err(|e| format!("robot: {e}"))?;
    if let Some(problem) = state_problem(&state) {
        return Err(problem);
    }
    let (joints_deg, mut points) = move_and_measure(devices, settings, &q).await?;
    let mut last_reason = String::new();
    for attempt in 0..=settings.raw.campaign.retakes {
        if attempt > 0 {
            points = read_five_points(devices, settings).await;
        }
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
                let _ = events.send(Event::Sample {
                    campaign: cur.record.id.clone(),
                    id,
                    samples: cur.dataset.data.samples.len(),
                    planned: cur.record.planned(),
                });
                return Ok(Next::Stay);
            }
            Err(reason) => last_reason = reason,
        }
    }
    if p == 0 && cur.dataset.data.samples.is_empty() && k == 0 {
        return Ok(Next::Phase(
            Phase::Failed,
            Some(format!(
                "preflight: the first pose does not see the jig: {last_reason}"
            )),
        ));
    }
    let skipped = SkippedPose {
        id: id.clone(),
        reason: last_reason.clone(),
    };
    cur.record.skipped.push(skipped);
    store
        .save_record(&cur.record)
        .map_err(|e| format!("cannot record the skip of {id}: {e}"))?;
    let _ = events.send(Event::Skipped {
        campaign: cur.record.id.clone(),
        pose: id,
        reason: last_reason,
    });
    Ok(Next::Stay)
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
