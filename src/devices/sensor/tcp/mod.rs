//! The sensor protocol of `protocol/sensor.md` over TCP: our own sensor bridge and the mock.
//!
//! - [`message`]: the messages as values, millimetres to counts and back.
//! - [`codec`]: the wire format (length-checked binary frames with a CRC, resynchronising on
//!   loss of sync).
//! - [`TcpWire`]: the protocol as a [`crate::devices::sensor::link::SensorWire`];
//!   [`TcpLineSensor`] is the link skeleton over it.

pub mod codec;
pub mod message;
mod wire;

pub use wire::{TcpFrame, TcpWire};

use crate::devices::sensor::link::{LinkSettings, SensorLink};
use crate::devices::sensor::{SensorError, SensorLinkConfig};

/// A line sensor over TCP (`protocol/sensor.md`). Connects on first use.
pub type TcpLineSensor = SensorLink<TcpWire>;

impl SensorLink<TcpWire> {
    /// A link with a checked configuration; it connects on the first request.
    pub fn new(config: SensorLinkConfig) -> Result<Self, SensorError> {
        config.validate()?;
        let wire = TcpWire::new(config.address.clone(), config.mode);
        Ok(SensorLink::with_wire(
            wire,
            LinkSettings::from_config(&config),
        ))
    }
}
