//! The sample whose journal line is being flushed while the robot moves on
//! (`protocol/journal.md`, "The flush behind the next move").
//!
//! A pose's sample is appended to the journal and `fdatasync`ed on the blocking pool, and the
//! engine sends the next move without waiting for the flush: its latency (a fraction of a
//! millisecond to tens of milliseconds on a busy disk) hides behind the motion. What reports the
//! sample, or builds on it, waits for the flush:
//! - the sample's `Event::Sample` and the status's `samples` count, published when the flush
//!   ends (by `race`, while the next pose's step runs; or by `Engine::settle_pending`);
//! - the next sample's line, appended only after this one is on disk (`measure`);
//! - every other step (a plan, a prediction, the end of a placement, the identification, whose
//!   `dataset.json` holds only flushed samples), a pause, a stop, an abort and a shutdown.
//!
//! So the disk still holds at least what was reported. A power loss during the move can lose
//! the one sample not yet reported; the campaign is then found interrupted and the operator's
//! `resume` measures that pose again (nothing moves on the daemon's own initiative).

use crate::daemon::api::Event;
use futures::future::{BoxFuture, Shared};

/// The outcome of a write started on the blocking pool, which any number of parties may await
/// (the error as text: the same failure is told to each of them).
pub type Flushed = Shared<BoxFuture<'static, Result<(), String>>>;

/// A sample kept in memory (`Current`) whose journal line is not known to be on disk yet.
pub struct Pending {
    /// The sample's id (`A-03`).
    pub id: String,
    /// What subscribers are told once it is on disk.
    pub event: Event,
    /// The append and its `fdatasync`.
    pub flushed: Flushed,
}
