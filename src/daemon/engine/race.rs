//! Racing a unit of work against the operator's commands: while a step runs (a pose, a
//! preflight, the identification), `status`, `result` and `history` are answered from what
//! the engine already knows, `abort` and `stop` cancel the step, anything else is refused as
//! busy. And the identification itself, on a blocking thread.

use super::commands;
use super::current::Current;
use super::error::StepError;
use super::pending::Pending;
use super::persist::Persist;
use super::{Next, HEARTBEAT};
use crate::daemon::api::{Command, EngineError, Event, Phase, Reply, Status};
use crate::daemon::config::Settings;
use crate::daemon::handle::Request;
use crate::daemon::store::Store;
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use tokio::sync::{broadcast, mpsc, watch};

/// What the engine can answer while a unit of work runs.
pub(super) struct Passive<'a> {
    pub(super) store: &'a Store,
    pub(super) heartbeat: &'a AtomicU64,
    pub(super) status: Status,
    /// `[verify] false_alarm_rate`, for the trend `history` shows.
    pub(super) false_alarm_rate: f64,
}

pub(super) enum Raced<T> {
    Done(T),
    Abort(Request),
    /// `stop`: like abort, the step is dropped, but the campaign is paused rather than ended.
    Stop(Request),
    Closed,
}

/// Runs `fut` while answering commands that do not need the devices. `abort` cancels it
/// (the future is dropped before this returns, so the caller can send STOP at once).
pub(super) async fn race<T>(
    fut: impl Future<Output = T>,
    commands: &mut mpsc::Receiver<Request>,
    passive: &Passive<'_>,
) -> Raced<T> {
    race_flushing(fut, commands, passive, None).await
}

/// The previous sample, flushed while the next pose's step runs (`pending`): announced here as
/// soon as it is on disk.
pub(super) struct Flushing<'a> {
    pub(super) pending: &'a mut Option<Pending>,
    pub(super) events: &'a broadcast::Sender<Event>,
    pub(super) status: &'a watch::Sender<Status>,
}

/// [`race`], and, with `flushing`, the previous sample announced once its flush ends: the
/// status that counts it is published, then its `Event::Sample` sent. A failed flush is left
/// pending: the step fails on it before it appends its own line, and the engine then takes
/// the sample back.
pub(super) async fn race_flushing<T>(
    fut: impl Future<Output = T>,
    commands: &mut mpsc::Receiver<Request>,
    passive: &Passive<'_>,
    mut flushing: Option<Flushing<'_>>,
) -> Raced<T> {
    tokio::pin!(fut);
    let mut beat = tokio::time::interval(HEARTBEAT);
    // The status as announced since the step began (with the flushed sample counted).
    let mut shown: Option<Status> = None;
    let mut watching = flushing.as_ref().is_some_and(|f| f.pending.is_some());
    loop {
        let flush = flushing
            .as_ref()
            .and_then(|f| f.pending.as_ref())
            .map(|p| p.flushed.clone());
        tokio::select! {
            biased;
            _ = beat.tick() => { passive.heartbeat.fetch_add(1, Ordering::Relaxed); }
            req = commands.recv() => match req {
                None => return Raced::Closed,
                Some(req) if matches!(req.command, Command::Abort) => return Raced::Abort(req),
                Some(req) if matches!(req.command, Command::Stop) => return Raced::Stop(req),
                Some(req) => {
                    let answer = match &req.command {
                        Command::Status => {
                            Ok(Reply::Status(shown.as_ref().unwrap_or(&passive.status).clone()))
                        }
                        Command::Result { campaign } => {
                            commands::passive_result(passive.store, campaign.clone(), None)
                        }
                        Command::History => {
                            commands::passive_history(passive.store, passive.false_alarm_rate)
                        }
                        other => Err(EngineError::WrongPhase(format!(
                            "`{}` is not possible while the campaign is busy (abort first)",
                            other.name()
                        ))),
                    };
                    let _ = req.reply.send(answer);
                }
            },
            // Before the step: a step that waits on the same flush sees it announced.
            flushed = async { flush?.await.ok() }, if watching => {
                watching = false;
                if let (Some(()), Some(f)) = (flushed, flushing.as_mut()) {
                    if let Some(p) = f.pending.take() {
                        let mut status = shown.take().unwrap_or_else(|| passive.status.clone());
                        if let Some(c) = status.campaign.as_mut() {
                            c.samples += 1;
                        }
                        f.status.send_replace(status.clone());
                        shown = Some(status);
                        let _ = f.events.send(p.event);
                    }
                }
            }
            out = &mut fut => return Raced::Done(out),
        }
    }
}

/// The identification on a blocking thread, on the campaign's samples in memory and the jig
/// poses the gate found. First the campaign's data are complete: `dataset.json` is written
/// (atomically) from them, the file the result names and `scpcal solve` replays. Dropping the
/// returned future (abort) abandons the result; the thread finishes its few milliseconds of
/// arithmetic and is discarded.
pub(super) async fn identify_job(
    settings: Arc<Settings>,
    persist: &Persist,
    cur: &Current,
) -> Result<Next, StepError> {
    let (campaign, dataset, mut poses) = (
        cur.record.id.clone(),
        cur.dataset.clone(),
        cur.poses.clone(),
    );
    let json = dataset.to_json_string().map_err(|e| StepError::Encode {
        id: "(the dataset)".into(),
        message: e.to_string(),
    })?;
    let dataset_label = persist
        .store()
        .dataset_path(&campaign)
        .display()
        .to_string();
    let id = campaign.clone();
    persist
        .write(move |store| store.save_dataset(&id, &json))
        .await
        .map_err(StepError::persist("save the dataset"))?;
    poses.resize(dataset.data.samples.len(), None);
    let job = tokio::task::spawn_blocking(move || {
        crate::daemon::identify::identify(&settings, &campaign, &dataset_label, &dataset, &poses)
    });
    Ok(match job.await {
        Ok(Ok(result)) => Next::Identified(Box::new(result)),
        Ok(Err(reason)) => Next::Phase(Phase::Failed, Some(format!("identification: {reason}"))),
        Err(e) => Next::Phase(Phase::Failed, Some(format!("identification crashed: {e}"))),
    })
}
