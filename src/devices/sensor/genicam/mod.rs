//! GenICam 3D laser line profilers over GigE Vision (`protocol/genicam.md`).
//!
//! - [`payload`]: pure decoders of the `Coord3D_*` payloads, multipart parts and chunk data.
//! - [`profile`]: pure mapping of device coordinates to the sheet `(y, z)` of `{P}`, the
//!   median of several profiles, a frame counter across 16-bit frame-id wraps.
//! - [`config`]: the `[links.sensor.genicam]` section.
//! - `link` (cargo feature `genicam`): `GenicamLineSensor`, the [`super::LineSensor`] over
//!   the system library libaravis 0.8.
//!
//! Everything but `link` builds without libaravis, so the decoders are tested and fuzzed in
//! the default build.

pub mod config;
#[cfg(feature = "genicam")]
pub mod link;
pub mod payload;
pub mod profile;

pub use config::{Acquisition, DeviceSelector, GenicamConfig, GenicamConfigError};
#[cfg(feature = "genicam")]
pub use link::GenicamLineSensor;
