//! LMI Gocator line profilers (firmware 4.x-6.x) over the Gocator Protocol
//! (`protocol/gocator.md`): control on TCP 3190, data on 3196, health on 3194, little-endian.
//!
//! - [`control`]: command and reply framing, the commands a calibration needs.
//! - [`gdp`]: the Gocator Data Protocol's framing, shared by the data and health channels:
//!   header, type ids, bounds.
//! - [`data`]: the data channel's messages: stamps, profile point clouds, uniform profiles.
//! - [`health`]: the health channel's messages: indicators, temperatures among them.
//! - [`stream`]: reading either channel: the framing decoder and grouping by the
//!   last-of-group flag.
//! - [`frame`]: the Gocator's `X`/`Z` onto the sheet `(y, z)` of `{P}`.
//! - [`config`]: the `[links.sensor.gocator]` section.
//! - [`GocatorWire`] (`wire`): the protocol as a [`crate::devices::sensor::link::SensorWire`];
//!   [`GocatorLineSensor`] is the link skeleton over it.
//!
//! Everything here is pure and bounded; no system library is needed. GoPxL firmware (REST
//! control on 3600, its own data protocol on 3601) is a different protocol and is refused by
//! name.

pub mod config;
pub mod control;
pub mod data;
pub mod frame;
pub mod gdp;
pub mod health;
mod le;
pub mod stream;
mod wire;

pub use config::{GocatorAcquisition, GocatorConfig};
pub use frame::GocatorFrame;
pub use wire::{GocatorFrameData, GocatorWire};

use crate::devices::sensor::link::{LinkSettings, SensorLink};
use crate::devices::sensor::{SensorError, SensorLinkConfig};

/// A Gocator line sensor (`protocol/gocator.md`). Connects on first use.
pub type GocatorLineSensor = SensorLink<GocatorWire>;

impl SensorLink<GocatorWire> {
    /// A link with a checked `kind = "gocator"` configuration; it connects on first use.
    pub fn new(config: SensorLinkConfig) -> Result<Self, SensorError> {
        config.validate()?;
        let gocator =
            config
                .gocator
                .clone()
                .ok_or_else(|| crate::devices::sensor::SensorConfigError {
                    field: "gocator".into(),
                    reason: "is required for kind = \"gocator\"".into(),
                })?;
        let wire = GocatorWire::new(config.address.clone(), gocator);
        Ok(SensorLink::with_wire(
            wire,
            LinkSettings::from_config(&config),
        ))
    }
}
