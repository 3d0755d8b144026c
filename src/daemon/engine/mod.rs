//! The campaign engine: one task that owns the devices and the current campaign.
//!
//! A campaign goes preflight → (measuring → waiting for the jig)* → identifying → awaiting
//! decision → accepted | rejected, and can be paused (a fault), aborted (operator) or found
//! interrupted (the daemon died). Every transition is written to `campaign.json` before it is
//! announced, and every sample appended to the journal (`samples.jsonl`) and flushed before
//! it is announced (the flush runs while the robot moves to the next pose: [`pending`]), so
//! the disk always holds at least what was reported; `dataset.json` is written once, when the
//! identification starts.
//!
//! Safety rules of the campaign, enforced here (the robot link's own contract, limits,
//! readiness, settling and the STOP policy, is the robot guard's, `devices/robot/guard`):
//! - the robot moves only inside a `start`, `continue`, `resume` or `verify` that an operator
//!   sent, or a scheduled check (`scheduled`) where `[verify] unattended = true` allows one
//!   and the robot is idle; the engine never moves at start-up, after a reconnect or after a
//!   restart;
//! - `abort` drops the running step at once and sends STOP; `stop` does the same and pauses
//!   the campaign; a STOP that does not get through is retried for a few seconds (the guard's
//!   one STOP policy), and the operator is told at once;
//! - a motion the daemon may have started and not seen end ([`motion::Outstanding`]) is
//!   stopped by preflight before anything else moves; a motion it did not start is never
//!   stopped on its own initiative (preflight pauses and says so);
//! - every target passes the configured joint limits and speed cap in the robot guard before
//!   it reaches the wire (the configuration check refuses a campaign that leaves them).
//!
//! Where each concern lives: this file, the loop; `race`, the racing of a step against the
//! operator's commands and the identification on a blocking thread; `dataset`, the campaign's
//! dataset as the engine builds it;
//! [`health`], the devices' state as `status` shows it; `commands`, the operator's commands;
//! `preflight`, the checks before motion and the planning glue; `predict`, the
//! prediction again from each placement's measured jig pose (listed poses); `measure`, a pose's
//! measurement and its retakes (the quality gate itself is the core's
//! `core::five_point::QualityGate`); `verify`; `scheduled`, the checks `[verify] every` / `at`
//! run on their own; `check` (devices read, one trigger, no
//! motion); [`motion`], the motion the daemon may have outstanding and the STOP it asks the
//! guard for; [`persist`], every store write on the blocking
//! pool; [`pending`], the sample flushed behind the next move; [`error`], why a step stops; `current`, the campaign in memory and its decisions.

mod check;
pub use check::ambiguity_warning;
mod commands;
mod current;
mod dataset;
pub mod error;
pub mod health;
mod measure;
pub mod motion;
pub mod pending;
pub mod persist;
mod predict;
mod preflight;
mod race;
mod scheduled;
#[cfg(test)]
mod tests;
mod verify;

use self::current::Current;
use self::health::{DeviceHealth, Health};
use self::motion::{Outstanding, StopReport, STOP_RETRY_WINDOW};
use self::pending::Pending;
use self::persist::Persist;
use self::race::{identify_job, race, race_flushing, Flushing, Passive, Raced};
use super::api::{
    Command, EngineError, Event, Outcomes, Phase, Prediction, Reply, ResultFigures, Status,
    StopDelivery,
};
use super::clock::Clock;
use super::config::Settings;
use super::handle::{EngineInbox, Request};
use super::store::{ResultFile, Store, StoreError};
use crate::devices::robot::RobotController;
use crate::devices::sensor::LineSensor;
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The devices the engine drives.
pub struct Devices<R, S> {
    pub robot: R,
    pub sensor: S,
}

pub struct Engine<R, S> {
    settings: Arc<Settings>,
    config_text: String,
    persist: Persist,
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
    /// A motion the daemon commanded that may still be going on (see [`motion`]).
    own_motion: Option<Outstanding>,
    /// The last sample of `current`, while its journal line is being flushed ([`pending`]):
    /// not counted in the status nor announced yet.
    pending: Option<Pending>,
    /// The key figures the job state shows (`daemon::job`), kept as they happen.
    outcomes: Outcomes,
    /// The time stored verifications carry and scheduled checks come due by.
    clock: Clock,
    /// The clock's reading when the engine was made: the periodic schedule counts from it
    /// (not from the loop's start, which a caller cannot observe).
    started_unix_ms: u64,
}

/// How often the engine's loop proves it is alive, ms.
pub const HEARTBEAT_MS: u64 = 500;
const HEARTBEAT: Duration = Duration::from_millis(HEARTBEAT_MS);

fn storage(e: StoreError) -> EngineError {
    EngineError::Storage(e.to_string())
}

fn phase_name(p: Phase) -> String {
    serde_json::to_value(p)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
        .replace('_', " ")
}

/// What a unit of work leads to.
enum Next {
    Stay,
    /// Something happened that subscribers are told of (a pose skipped).
    Announce(Event),
    /// A sample appended to the journal, its flush under way ([`pending`]).
    Saving(Pending),
    Phase(Phase, Option<String>),
    Identified(Box<ResultFile>),
}

impl<R: RobotController, S: LineSensor> Engine<R, S> {
    /// Opens the engine on a state directory and finds an unfinished campaign, which is marked
    /// interrupted: nothing moves until an operator resumes it. (Start-up: the store is used
    /// directly, before the loop and its watchdog run.)
    pub fn new(
        settings: Arc<Settings>,
        config_text: String,
        store: Store,
        devices: Devices<R, S>,
    ) -> Result<Self, StoreError> {
        let mut engine = Engine {
            settings,
            config_text,
            persist: Persist::new(store.clone()),
            devices,
            current: None,
            health: Health::default(),
            announced: Health::default(),
            heartbeat: Arc::new(AtomicU64::new(0)),
            active_calibration: None,
            own_motion: None,
            pending: None,
            outcomes: Outcomes::default(),
            clock: Clock::wall(),
            started_unix_ms: 0,
        };
        // Nothing writes yet: what a killed writer left half-written is nobody's now.
        match super::atomic::remove_stale_temporaries(store.root()) {
            Ok(removed) => {
                for path in removed {
                    tracing::warn!(path = %path.display(), "removed a stale temporary file");
                }
            }
            Err(e) => tracing::warn!("cannot clean up stale temporary files: {e}"),
        }
        engine.started_unix_ms = engine.clock.unix_ms();
        engine.outcomes.unattended.allowed = engine.settings.verify_schedule.unattended;
        engine.refresh_active_calibration();
        engine.outcomes.result = latest_result(&store);
        if let Some(id) = store.campaign_ids()?.pop() {
            let mut record = store.load_record(&id)?;
            if !record.phase.is_terminal() {
                let (dataset, torn) = engine.dataset_on_disk(&store, &record)?;
                if matches!(
                    record.phase,
                    Phase::Preflight | Phase::Measuring | Phase::Identifying | Phase::Paused
                ) {
                    let was = record.phase;
                    record.phase = Phase::Interrupted;
                    record.reason = Some(format!(
                        "the daemon stopped while the campaign was {}; {} samples are on disk{}",
                        phase_name(was),
                        dataset.data.samples.len(),
                        torn.map(|t| format!(
                            " (the journal's last line, {} bytes written when the daemon \
                             stopped, was torn and is dropped)",
                            t.bytes
                        ))
                        .unwrap_or_default()
                    ));
                    store.save_record(&record)?;
                }
                engine.current = Some(Current::new(record, dataset));
            }
        }
        Ok(engine)
    }

    /// The engine on `clock` instead of the wall clock (tests drive a manual one: the
    /// engine's own runtime never sees a test's paused time).
    pub fn with_clock(mut self, clock: Clock) -> Self {
        self.started_unix_ms = clock.unix_ms();
        self.clock = clock;
        self
    }

    /// The counter the engine's loop bumps while it is alive.
    pub fn heartbeat(&self) -> Arc<AtomicU64> {
        self.heartbeat.clone()
    }

    /// The status `status` answers with (the service publishes it before READY, so the
    /// operator port never shows an empty status).
    pub fn status(&self) -> Status {
        Status {
            robot: self.health.robot.to_string(),
            sensor: self.health.sensor.to_string(),
            campaign: self.current.as_ref().map(|c| shown(c, &self.pending)),
            active_calibration: self.active_calibration.clone(),
            outcomes: Box::new(self.outcomes.clone()),
        }
    }

    /// Waits for the flush of the pending sample ([`pending`]) and announces it; if it failed,
    /// takes the sample back (its pose is measured again) and says why.
    async fn settle_pending(&mut self, inbox: &EngineInbox) -> Result<(), String> {
        let Some(pending) = self.pending.take() else {
            return Ok(());
        };
        match pending.flushed.await {
            Ok(()) => {
                self.announce(pending.event, inbox);
                Ok(())
            }
            Err(error) => {
                if let Some(cur) = self.current.as_mut() {
                    cur.drop_unsaved(&pending.id);
                }
                Err(format!(
                    "cannot save sample {} to the journal: {error}; resume measures it again",
                    pending.id
                ))
            }
        }
    }

    fn refresh_active_calibration(&mut self) {
        let active = match self.persist.store().active() {
            Ok(active) => active,
            Err(e) => {
                tracing::warn!("cannot read the active calibration: {e}");
                None
            }
        };
        self.outcomes.calibration_accepted_unix_s = active.as_ref().map(|c| c.accepted_unix_s);
        self.active_calibration = active.map(|c| c.id);
    }

    /// Publishes the status, and an `Event::Device` when a device's state changed.
    fn publish(&mut self, inbox: &EngineInbox) {
        if self.health != self.announced {
            self.announced = self.health.clone();
            let _ = inbox.events.send(Event::Device {
                robot: self.health.robot.to_string(),
                sensor: self.health.sensor.to_string(),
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
        let mut schedule = scheduled::Due::start(
            self.settings.verify_schedule,
            self.clock.clone(),
            self.started_unix_ms,
        );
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
            let mut scheduled = false;
            let req = tokio::select! {
                biased;
                _ = &mut shutdown => { self.shut_down(&inbox, false).await; return; }
                _ = beat.tick() => { self.heartbeat.fetch_add(1, Ordering::Relaxed); continue; }
                req = inbox.commands.recv() => req,
                _ = schedule.wait() => {
                    schedule.ran();
                    match self.scheduled_refusal().await {
                        Some(reason) => {
                            self.scheduled_skipped(reason);
                            self.publish(&inbox);
                            continue;
                        }
                        None => {
                            // Runs as the command would; its reply goes to the log.
                            scheduled = true;
                            let (reply, _) = tokio::sync::oneshot::channel();
                            Some(Request { command: Command::Verify, reply })
                        }
                    }
                }
            };
            let Some(req) = req else {
                self.shut_down(&inbox, false).await;
                return;
            };
            if matches!(req.command, Command::Verify) {
                // Verify moves the robot: raced like campaign work, so abort and SIGTERM stop it.
                // Its answer passes through here on its way to the caller, so that the job
                // state shows it running and then its figures.
                let (reply, answer) = tokio::sync::oneshot::channel();
                let (command, caller) = (req.command, req.reply);
                self.outcomes.verifying = true;
                self.publish(&inbox);
                tokio::select! {
                    biased;
                    _ = &mut shutdown => { self.shut_down(&inbox, true).await; return; }
                    _ = self.verify(Request { command, reply }, &mut inbox) => {}
                }
                let answer = answer.await.unwrap_or(Err(EngineError::ShuttingDown));
                self.outcomes.verifying = false;
                if let Ok(Reply::Verified(v)) = &answer {
                    self.outcomes.verify = Some(v.clone());
                }
                if scheduled {
                    self.scheduled_ran(&answer);
                }
                self.publish(&inbox);
                let _ = caller.send(answer);
            } else {
                self.handle(req, &inbox).await;
            }
        }
    }

    /// SIGTERM: STOP if the robot may be moving, then persist the campaign as interrupted.
    async fn shut_down(&mut self, inbox: &EngineInbox, stop_motion: bool) {
        let stop = if stop_motion {
            if self.own_motion.is_none() {
                self.own_motion = Some(Outstanding::Cancelled);
            }
            Some(self.stop_robot(inbox).await)
        } else {
            None
        };
        if let Err(e) = self.settle_pending(inbox).await {
            tracing::error!("{e}");
        }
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
                let record = c.record.clone();
                if let Err(e) = self.persist.write(move |s| s.save_record(&record)).await {
                    tracing::error!("cannot persist the interrupted campaign: {e}");
                }
            }
        }
        self.publish(inbox);
    }

    /// One unit of campaign work (a preflight, one pose, an identification), raced against
    /// the command queue. Returns when the unit is done or an abort cancelled it.
    async fn work(&mut self, inbox: &mut EngineInbox) {
        let Some(cur) = self.current.as_ref() else {
            return;
        };
        // Only the next pose's measurement runs while the last sample is flushed: anything
        // else builds on the samples on disk, or reports them.
        let next_measures = cur.record.phase == Phase::Measuring
            && !cur.needs_plan(&self.settings)
            && !cur.needs_prediction(&self.settings)
            && cur.next_pose().is_some();
        if !next_measures {
            if let Err(reason) = self.settle_pending(inbox).await {
                self.transition(Phase::Paused, Some(reason), inbox).await;
                return;
            }
        }
        let Some(cur) = self.current.as_mut() else {
            return;
        };
        let passive = Passive {
            store: self.persist.store(),
            heartbeat: &self.heartbeat,
            false_alarm_rate: self.settings.verify.false_alarm_rate,
            status: Status {
                robot: self.health.robot.to_string(),
                sensor: self.health.sensor.to_string(),
                campaign: Some(shown(cur, &self.pending)),
                active_calibration: self.active_calibration.clone(),
                outcomes: Box::new(self.outcomes.clone()),
            },
        };
        let prediction_before = cur.prediction.clone();
        let settings = self.settings.clone();
        let health = &mut self.health;
        let persist = &self.persist;
        let own = &mut self.own_motion;
        let outcome = match cur.record.phase {
            Phase::Preflight => {
                let step =
                    preflight::preflight(&mut self.devices, health, &settings, persist, cur, own);
                race(step, &mut inbox.commands, &passive).await
            }
            Phase::Measuring if cur.needs_plan(&settings) => {
                let step = preflight::plan_placement(settings.clone(), persist, cur);
                race(step, &mut inbox.commands, &passive).await
            }
            Phase::Measuring if cur.needs_prediction(&settings) => {
                let step = predict::predict_from_measured(settings.clone(), persist, cur);
                race(step, &mut inbox.commands, &passive).await
            }
            Phase::Measuring => match cur.next_pose() {
                Some(k) => {
                    let previous = self.pending.as_ref().map(|p| p.flushed.clone());
                    let step = measure::measure_pose(
                        &mut self.devices,
                        health,
                        &settings,
                        measure::Outputs {
                            persist,
                            events: &inbox.events,
                            previous,
                        },
                        cur,
                        own,
                        k,
                    );
                    let flushing = Flushing {
                        pending: &mut self.pending,
                        events: &inbox.events,
                        status: &inbox.status,
                    };
                    race_flushing(step, &mut inbox.commands, &passive, Some(flushing)).await
                }
                None => Raced::Done(Ok(measure::end_of_placement(cur))),
            },
            Phase::Identifying => {
                let job = identify_job(settings.clone(), persist, cur);
                race(job, &mut inbox.commands, &passive).await
            }
            _ => return,
        };
        match outcome {
            Raced::Done(Ok(next)) => match self.settle_pending(inbox).await {
                Ok(()) => self.apply(next, inbox).await,
                Err(reason) => {
                    // Only a new sample's step ends well after a failed flush: it waited for it.
                    if let Next::Saving(unsaved) = next {
                        self.pending = Some(unsaved);
                    }
                    self.transition(Phase::Paused, Some(reason), inbox).await
                }
            },
            Raced::Done(Err(reason)) => {
                let reason = match self.settle_pending(inbox).await {
                    Ok(()) => reason.to_string(),
                    // The step failed on that flush: the settle names the sample.
                    Err(unsaved) if matches!(reason, error::StepError::Flush { .. }) => unsaved,
                    Err(unsaved) => format!("{reason}; {unsaved}"),
                };
                self.transition(Phase::Paused, Some(reason), inbox).await
            }
            Raced::Abort(req) => {
                // The step was dropped above (inside `race`); stop whatever motion it started,
                // then wait for the last sample's flush.
                let stop = self.stop_robot(inbox).await;
                if let Err(e) = self.settle_pending(inbox).await {
                    tracing::error!("{e}");
                }
                self.transition(
                    Phase::Aborted,
                    Some("aborted by the operator".into()),
                    inbox,
                )
                .await;
                let _ = req.reply.send(Ok(Reply::aborted(delivery(&stop))));
            }
            Raced::Stop(req) => {
                let was = self.current.as_ref().map(|c| c.record.phase);
                let stop = self.stop_robot(inbox).await;
                let unsaved = self.settle_pending(inbox).await.err();
                let reason = format!(
                    "stopped by the operator while {} ({stop}); {}resume to go on",
                    was.map(phase_name).unwrap_or_default(),
                    unsaved.map(|e| format!("{e}; ")).unwrap_or_default()
                );
                self.transition(Phase::Paused, Some(reason), inbox).await;
                let _ = req.reply.send(Ok(Reply::stopped(delivery(&stop), true)));
            }
            Raced::Closed => {
                let _ = self.settle_pending(inbox).await;
            }
        }
        self.publish(inbox);
        self.announce_new_prediction(prediction_before, inbox);
    }

    /// Sends an `Event::Prediction` when the unit of work made a new prediction (after the
    /// status that shows it was published).
    fn announce_new_prediction(&self, before: Option<Prediction>, inbox: &EngineInbox) {
        let Some(cur) = self.current.as_ref() else {
            return;
        };
        if let Some(prediction) = cur
            .prediction
            .as_ref()
            .filter(|p| Some(*p) != before.as_ref())
        {
            let _ = inbox.events.send(Event::Prediction {
                campaign: cur.record.id.clone(),
                prediction: prediction.clone(),
            });
        }
    }

    /// Applies the result of a unit of work.
    async fn apply(&mut self, next: Next, inbox: &EngineInbox) {
        match next {
            Next::Stay => {}
            Next::Announce(event) => self.announce(event, inbox),
            Next::Saving(pending) => self.pending = Some(pending),
            Next::Phase(phase, reason) => self.transition(phase, reason, inbox).await,
            Next::Identified(result) => {
                let summary = result.report.one_line();
                let campaign = result.campaign.clone();
                let figures = ResultFigures::of(&result);
                match self.persist.write(move |s| s.save_result(&result)).await {
                    Ok(()) => {
                        self.outcomes.result = Some(figures);
                        let _ = inbox.events.send(Event::Result { campaign, summary });
                        self.transition(Phase::AwaitingDecision, None, inbox).await;
                    }
                    Err(e) => {
                        self.transition(
                            Phase::Paused,
                            Some(format!("cannot save the result: {e}")),
                            inbox,
                        )
                        .await
                    }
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
    async fn transition(&mut self, phase: Phase, reason: Option<String>, inbox: &EngineInbox) {
        let Some(cur) = self.current.as_mut() else {
            return;
        };
        cur.record.phase = phase;
        cur.record.reason = reason.clone();
        let record = cur.record.clone();
        let (phase, reason) = match self.persist.write(move |s| s.save_record(&record)).await {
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

    /// STOP for an operator's command or a shutdown, retried for [`STOP_RETRY_WINDOW`] while
    /// it does not get through; subscribers hear at once when the first one did not, and how
    /// the retries ended.
    async fn stop_robot(&mut self, inbox: &EngineInbox) -> StopReport {
        let events = inbox.events.clone();
        let report = motion::stop_with_retry(&mut self.devices.robot, |e| {
            let _ = events.send(Event::StopNotDelivered {
                error: e.to_string(),
                retrying_ms: STOP_RETRY_WINDOW.as_millis() as u64,
            });
        })
        .await;
        match &report.outcome {
            // A controller that cannot move stays shown as such: a STOP says nothing of that.
            Ok(()) if matches!(self.health.robot, DeviceHealth::NotReady(_)) => {}
            Ok(()) => self.health.robot = DeviceHealth::Connected,
            Err(e) => self.health.robot = DeviceHealth::Error(e.to_string()),
        }
        if report.first_error.is_some() {
            self.publish(inbox);
            let _ = inbox.events.send(Event::StopRetried {
                delivered: report.delivered(),
                attempts: report.attempts,
                error: report.outcome.as_ref().err().map(|e| e.to_string()),
            });
        }
        report
    }

    async fn handle(&mut self, req: Request, inbox: &EngineInbox) {
        let answer = self.execute(req.command, inbox).await;
        // Published before the answer: whoever reads the status after the reply sees the
        // command's effect.
        self.refresh_active_calibration();
        self.publish(inbox);
        let _ = req.reply.send(answer);
    }
}

/// The campaign's status as it may be told: a sample whose flush is pending is not counted.
fn shown(cur: &Current, pending: &Option<Pending>) -> super::api::CampaignStatus {
    let mut status = cur.status();
    if pending.is_some() {
        status.samples = status.samples.saturating_sub(1);
    }
    status
}

/// The key figures of the newest campaign that has a result (among the last few: a result
/// older than that many campaigns is not the one a PLC is waiting for).
fn latest_result(store: &Store) -> Option<ResultFigures> {
    const LOOK_BACK: usize = 32;
    let ids = store.campaign_ids().ok()?;
    ids.iter()
        .rev()
        .take(LOOK_BACK)
        .find_map(|id| match store.load_result(id) {
            Ok(Some(result)) => Some(ResultFigures::of(&result)),
            _ => None,
        })
}

/// A STOP's outcome as the operator's reply states it.
fn delivery(stop: &StopReport) -> StopDelivery {
    StopDelivery {
        stop_sent: stop.delivered(),
        stop_attempts: stop.attempts,
        first_stop_error: stop.first_error.clone(),
        stop_error: stop.outcome.as_ref().err().map(|e| e.to_string()),
    }
}
