//! The guard in front of every robot protocol: [`Guarded<W>`] implements
//! [`super::RobotController`] once, for any [`wire::RobotWire`]. Everything the contract
//! promises is here and nowhere else:
//!
//! - joint limits and the speed cap, on the target and on the target as the wire carries it,
//!   before anything reaches the wire; readiness (servo on, no e-stop, no fault, not moving,
//!   and whatever the wire adds) on a reading taken just before the MOVE ([`motion`]);
//! - a MOVE sent once; a lost reply is [`RobotError::MoveUnconfirmed`] ([`motion`]);
//! - settling: tolerance, consecutive readings, the deadline, STOP at the deadline, on a fault,
//!   on a late refusal, on a link the controller stops for, on an arm that stopped short; the
//!   link watched throughout ([`settle`]);
//! - the STOP policy: every STOP (deadline, fault, refusal, operator, shutdown) is tried,
//!   reconnecting once per try without backoff, until it gets through or
//!   [`stop::STOP_RETRY_WINDOW`] has passed; what it reports ([`stop`]);
//! - connecting with the configured [`Backoff`](crate::devices::backoff::Backoff), repeating
//!   safe reads `read_retries` times, dropping a link after a timeout, EOF, I/O error or
//!   desynchronised reply ([`link`]);
//! - the link statistics, [`LinkStats`], with one meaning for every protocol (its doc).
//!
//! - [`wire`]: the [`wire::RobotWire`] trait, what a protocol implements and declares.

pub mod link;
pub mod motion;
pub mod settle;
pub mod stop;
pub mod wire;

pub use stop::{StopReport, STOP_RETRY_WINDOW};
pub use wire::{Capabilities, MoveError, Reading, RobotWire, WireCounters, WireTimeouts};

use super::error::{NotReady, RobotError};
use super::limits::{LimitError, MotionLimits, MoveTarget};
use super::message::{ControllerState, Identity};
use super::seam::{SettleReport, SetupError};
use super::settings::ClientSettings;

/// What a link went through, with one meaning whatever the protocol; the counters only grow.
///
/// The guard counts the link's life: `connects` is a connection that became usable (every
/// socket open and the handshake done), `connect_failures` an attempt that did not,
/// `disconnects` a usable link lost (closed after a timeout, EOF, I/O error or
/// desynchronised reply, or found closed), `retries` a safe request (a reading, an identify,
/// a STOP) made again. The wire counts what it saw on the wire ([`WireCounters`]): requests
/// written, replies not received in time, frames rejected, stale replies skipped, links closed
/// as desynchronised, BUSY re-sends.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    pub connects: u64,
    pub connect_failures: u64,
    pub disconnects: u64,
    pub retries: u64,
    pub requests: u64,
    pub timeouts: u64,
    pub frames_rejected: u64,
    pub stale_replies: u64,
    pub desyncs: u64,
    pub busy_resends: u64,
}

impl LinkStats {
    /// Connections after the first.
    pub fn reconnects(&self) -> u64 {
        self.connects.saturating_sub(1)
    }
}

/// The guard's own counters (the wire's are added when [`Guarded::stats`] is read).
#[derive(Debug, Clone, Copy, Default)]
struct LinkLife {
    connects: u64,
    connect_failures: u64,
    disconnects: u64,
    retries: u64,
}

/// A robot link: the contract of [`super::RobotController`] around one protocol's wire.
pub struct Guarded<W: RobotWire> {
    wire: W,
    settings: ClientSettings,
    limits: MotionLimits,
    identity: Option<Identity>,
    life: LinkLife,
    /// Set by an accepted move, taken by the settle that follows.
    move_in_flight: Option<motion::MoveInFlight>,
}

impl<W: RobotWire> Guarded<W> {
    /// Validates the limits (and asks the wire whether it can carry them); does not connect
    /// yet: the first request does.
    pub fn with_wire(
        wire: W,
        settings: ClientSettings,
        limits: MotionLimits,
    ) -> Result<Self, SetupError> {
        limits.validate()?;
        wire.check_limits(&limits)?;
        Ok(Guarded {
            wire,
            settings,
            limits,
            identity: None,
            life: LinkLife::default(),
            move_in_flight: None,
        })
    }

    pub fn stats(&self) -> LinkStats {
        let w = self.wire.counters();
        LinkStats {
            connects: self.life.connects,
            connect_failures: self.life.connect_failures,
            disconnects: self.life.disconnects,
            retries: self.life.retries,
            requests: w.requests,
            timeouts: w.timeouts,
            frames_rejected: w.frames_rejected,
            stale_replies: w.stale_replies,
            desyncs: w.desyncs,
            busy_resends: w.busy_resends,
        }
    }

    /// The protocol's wire (its own accessors: last frame error, controller version...).
    pub fn wire(&self) -> &W {
        &self.wire
    }

    pub fn limits(&self) -> &MotionLimits {
        &self.limits
    }

    pub fn settings(&self) -> &ClientSettings {
        &self.settings
    }

    /// What the controller said on the last handshake.
    pub fn identity(&self) -> Option<&Identity> {
        self.identity.as_ref()
    }

    pub fn is_connected(&self) -> bool {
        self.wire.is_connected()
    }

    pub fn endpoint(&self) -> String {
        self.wire.endpoint()
    }

    pub fn protocol(&self) -> &'static str {
        self.wire.protocol()
    }

    /// Closes the link; the next request reopens it.
    pub fn disconnect(&mut self) {
        self.wire.disconnect();
    }

    /// What forbids a move on `reading`, the fault code named in words where the wire knows it.
    fn not_ready(&self, reading: &Reading, moving_is_ok: bool) -> Option<NotReady> {
        let reason = NotReady::of_controller(&reading.state)
            .or(reading.blocked)
            .or((!moving_is_ok && reading.state.in_motion).then_some(NotReady::InMotion))?;
        Some(self.named(reason))
    }

    fn named(&self, reason: NotReady) -> NotReady {
        match reason {
            NotReady::Fault(mut fault) if fault.name.is_none() => {
                fault.name = self.wire.fault_name(fault.code);
                NotReady::Fault(fault)
            }
            other => other,
        }
    }

    pub async fn identify(&mut self) -> Result<Identity, RobotError> {
        let identity = self.identify_repeatable().await?;
        self.identity = Some(identity.clone());
        Ok(identity)
    }

    pub async fn state(&mut self) -> Result<ControllerState, RobotError> {
        Ok(self.read_repeatable().await?.state)
    }

    pub async fn read_joints(&mut self) -> Result<Vec<f64>, RobotError> {
        Ok(self.read_repeatable().await?.joints_deg)
    }

    /// The joint count of a reading against the limits.
    fn checked(&self, reading: Reading) -> Result<Reading, RobotError> {
        let expected = self.limits.axis_count();
        if reading.joints_deg.len() != expected {
            return Err(RobotError::JointCount {
                expected,
                got: reading.joints_deg.len(),
            });
        }
        Ok(reading)
    }

    /// A target with the wrong number of joints, refused before anything else.
    fn joint_count(&self, target_deg: &[f64]) -> Result<(), RobotError> {
        if target_deg.len() != self.limits.axis_count() {
            return Err(LimitError::JointCount {
                expected: self.limits.axis_count(),
                got: target_deg.len(),
            }
            .into());
        }
        Ok(())
    }
}

impl<W: RobotWire> super::RobotController for Guarded<W> {
    async fn identify(&mut self) -> Result<Identity, RobotError> {
        Guarded::identify(self).await
    }

    async fn state(&mut self) -> Result<ControllerState, RobotError> {
        Guarded::state(self).await
    }

    async fn read_joints(&mut self) -> Result<Vec<f64>, RobotError> {
        Guarded::read_joints(self).await
    }

    async fn move_to(&mut self, target: &MoveTarget) -> Result<(), RobotError> {
        Guarded::move_to(self, target).await
    }

    async fn wait_settled(&mut self, target_deg: &[f64]) -> Result<SettleReport, RobotError> {
        Guarded::wait_settled(self, target_deg).await
    }

    async fn stop(&mut self) -> Result<(), RobotError> {
        Guarded::stop(self).await
    }

    async fn stop_reporting(
        &mut self,
        first_failed: impl FnOnce(&RobotError) + Send,
    ) -> StopReport {
        Guarded::stop_reporting(self, first_failed).await
    }
}
