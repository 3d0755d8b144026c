//! The line protocol of `protocol/robot.md`: a small program on the controller answering
//! CRC-checked text lines over RS-232 or TCP, for controllers without an open motion API.
//! Behind the guard as [`wire::LineWire`]; [`RobotClient`] is that guarded link.
//!
//! - [`crc`]: CRC-16/CCITT-FALSE, hand-written.
//! - [`message`]: requests, replies and their text form (and the state types the seam shares:
//!   [`message::ControllerState`], [`message::Identity`]).
//! - [`codec`]: line framing with CRC, length cap and resynchronisation (tokio-util codec).
//! - [`transport`]: opening TCP, serial or in-memory streams ([`transport::Connector`]).
//! - [`config`]: the serial line settings.
//! - [`wire`]: [`wire::LineWire`], the protocol as a [`crate::devices::robot::guard::RobotWire`].

pub mod codec;
pub mod config;
pub mod crc;
pub mod message;
pub mod transport;
pub mod wire;

pub use wire::LineWire;

use crate::devices::robot::guard::{Guarded, WireTimeouts};
use crate::devices::robot::limits::MotionLimits;
use crate::devices::robot::seam::SetupError;
use crate::devices::robot::settings::ClientSettings;
use transport::Connector;

/// The line protocol behind the guard.
pub type RobotClient<C> = Guarded<LineWire<C>>;

impl<C: Connector> RobotClient<C> {
    /// Does not connect yet: the first request does.
    pub fn new(
        connector: C,
        settings: ClientSettings,
        limits: MotionLimits,
    ) -> Result<Self, SetupError> {
        let wire = LineWire::new(connector, WireTimeouts::of(&settings));
        Guarded::with_wire(wire, settings, limits)
    }
}
