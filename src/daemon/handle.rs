//! The channel between the operator server (many clients) and the campaign engine (one task).
//!
//! The engine owns the devices and the campaign; everyone else talks to it through an
//! [`EngineHandle`]: a bounded command queue with a reply per command, a broadcast of events for
//! subscribers (a slow subscriber loses old events, it never slows the engine), and a watch of
//! the latest status (reading status never waits for the engine).

use super::api::{Command, EngineError, Event, Reply, Status};
use tokio::sync::{broadcast, mpsc, oneshot, watch};

/// One command with the place to put its answer.
#[derive(Debug)]
pub struct Request {
    pub command: Command,
    pub reply: oneshot::Sender<Result<Reply, EngineError>>,
}

/// The cheap, cloneable handle the operator server holds.
#[derive(Debug, Clone)]
pub struct EngineHandle {
    commands: mpsc::Sender<Request>,
    events: broadcast::Sender<Event>,
    status: watch::Receiver<Status>,
}

/// The engine's end of the channel.
#[derive(Debug)]
pub struct EngineInbox {
    pub commands: mpsc::Receiver<Request>,
    pub events: broadcast::Sender<Event>,
    pub status: watch::Sender<Status>,
}

/// How many events a subscriber may lag behind before it loses the oldest.
pub const EVENT_BUFFER: usize = 1024;

impl EngineHandle {
    pub fn channel(command_capacity: usize) -> (EngineHandle, EngineInbox) {
        let (ctx, crx) = mpsc::channel(command_capacity.max(1));
        let (etx, _) = broadcast::channel(EVENT_BUFFER);
        let (stx, srx) = watch::channel(Status::default());
        (
            EngineHandle {
                commands: ctx,
                events: etx.clone(),
                status: srx,
            },
            EngineInbox {
                commands: crx,
                events: etx,
                status: stx,
            },
        )
    }

    /// Sends a command and waits for its answer.
    pub async fn call(&self, command: Command) -> Result<Reply, EngineError> {
        let (reply, answer) = oneshot::channel();
        self.commands
            .send(Request { command, reply })
            .await
            .map_err(|_| EngineError::ShuttingDown)?;
        answer.await.map_err(|_| EngineError::ShuttingDown)?
    }

    pub fn subscribe(&self) -> broadcast::Receiver<Event> {
        self.events.subscribe()
    }

    /// The latest status, without waiting for the engine.
    pub fn status(&self) -> Status {
        self.status.borrow().clone()
    }

    /// A receiver that wakes when the status changes.
    pub fn watch_status(&self) -> watch::Receiver<Status> {
        self.status.clone()
    }
}
