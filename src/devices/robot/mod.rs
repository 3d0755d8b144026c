//! The robot controller link: the [`RobotController`] seam, the one guard that keeps its
//! contract, and one wire per controller protocol.
//!
//! The campaign engine depends on [`RobotController`] and on nothing below it. Every protocol
//! sits behind the same guard, [`guard::Guarded`]: joint limits, readiness, the speed cap,
//! `MoveUnconfirmed`, settling, the STOP policy, connection backoff and the link statistics
//! are written there once. A protocol implements only [`guard::RobotWire`] (connect, read,
//! send a move, send a stop, identify, and what it can and cannot confirm); adding a
//! controller is a wire and its mock (`src/mock/`), one variant in [`any::AnyWire`], one kind
//! in [`config::LinkConfig`].
//!
//! - [`guard`]: [`guard::Guarded`] and [`guard::RobotWire`]; the limit check
//!   (`guard/motion.rs`), the settle loop (`guard/settle.rs`), the STOP policy
//!   (`guard/stop.rs`), connecting and repeating (`guard/link.rs`).
//! - [`seam`]: the types every protocol shares: [`SettleReport`], [`SetupError`].
//! - [`settings`]: the validated settings every link shares ([`ClientSettings`], its
//!   [`settings::Settle`]) and [`settings::ConfigError`], below the protocols and `config`.
//! - [`error`]: the error type, [`error::RobotError`], and what forbids a move.
//! - [`limits`]: [`limits::MotionLimits`] and [`limits::MoveTarget`].
//! - [`config`]: [`config::RobotLinkConfig`] (serde): the link kinds, timeouts, retries,
//!   backoff ([`crate::devices::backoff`]'s, re-exported), settling.
//! - [`any`]: [`AnyRobot`], the guarded link a configuration names.
//! - [`line`]: the line protocol of `protocol/robot.md` (RS-232 or TCP, a small program on
//!   the controller); its framing, messages, transports and wire. Re-exported at the old
//!   paths ([`crc`], [`message`], [`codec`], [`transport`]).
//! - [`simple_message`]: ROS-Industrial simple_message (ABB, Fanuc, Motoman, Stäubli server
//!   programs), `protocol/simple-message.md`.
//! - [`ur`]: Universal Robots: URScript moves on the secondary interface, state over RTDE
//!   (`protocol/ur.md`).
//! - [`kuka`]: KUKA KR C4/KR C5 over EthernetKRL or KUKAVARPROXY, with the KRL programs of
//!   `deploy/kuka/` (`protocol/kuka.md`).

pub mod any;
pub mod config;
pub mod error;
pub mod guard;
pub mod kuka;
pub mod limits;
pub mod line;
pub mod seam;
pub mod settings;
pub mod simple_message;
pub mod ur;

pub use line::{codec, crc, message, transport};

pub use any::{AnyRobot, AnyWire};
pub use config::{Backoff, ClientSettings, LinkConfig, RobotLinkConfig};
pub use error::{Fault, NotReady, RobotError, StopOutcome};
pub use guard::{Guarded, LinkStats, RobotWire, StopReport, STOP_RETRY_WINDOW};
pub use limits::{LimitError, MotionLimits, MoveTarget};
pub use line::RobotClient;
pub use message::{ControllerMode, ControllerState, Identity};
pub use seam::{SettleReport, SetupError};
pub use ur::UrLinkConfig;

use std::future::Future;

/// A robot controller as the calibration campaign needs it. Joints in degrees, speed in
/// percent of the controller maximum.
///
/// Contract (kept by [`guard::Guarded`] for every protocol):
/// - `move_to` checks the target against the caller's [`MotionLimits`] before anything
///   reaches the wire, then checks servo on, no e-stop, no fault, not in motion;
/// - a move is never sent again by the implementation (after a timeout or a reconnect the
///   caller reads the state and decides);
/// - completion means not in motion and every joint within tolerance of the target on
///   several consecutive reads; past a deadline the implementation sends STOP and reports.
pub trait RobotController: Send {
    fn identify(&mut self) -> impl Future<Output = Result<Identity, RobotError>> + Send;

    fn state(&mut self) -> impl Future<Output = Result<ControllerState, RobotError>> + Send;

    fn read_joints(&mut self) -> impl Future<Output = Result<Vec<f64>, RobotError>> + Send;

    /// Starts a move; returns once the controller accepted it (not when it arrived).
    fn move_to(
        &mut self,
        target: &MoveTarget,
    ) -> impl Future<Output = Result<(), RobotError>> + Send;

    /// Waits until the robot has settled at `target_deg`, or fails (with STOP sent) on
    /// deadline, e-stop or fault.
    fn wait_settled(
        &mut self,
        target_deg: &[f64],
    ) -> impl Future<Output = Result<SettleReport, RobotError>> + Send;

    /// STOP under the one policy (`guard/stop.rs`); `Ok` once it got through.
    fn stop(&mut self) -> impl Future<Output = Result<(), RobotError>> + Send;

    /// STOP under the one policy, telling `first_failed` at once when the first try fails.
    fn stop_reporting(
        &mut self,
        first_failed: impl FnOnce(&RobotError) + Send,
    ) -> impl Future<Output = StopReport> + Send;

    /// `move_to` then `wait_settled`.
    fn move_and_settle(
        &mut self,
        target: &MoveTarget,
    ) -> impl Future<Output = Result<SettleReport, RobotError>> + Send {
        async move {
            self.move_to(target).await?;
            self.wait_settled(&target.joints_deg).await
        }
    }
}
