//! The other end of the GenICam sensor link (`protocol/genicam.md`).
//!
//! - [`encode`]: sheet points to `Coord3D_*` payloads with a device's axes and calibration
//!   (pure; the inverse of the link's decoders).
//! - `peer` (cargo feature `genicam`): `GenicamPeer`, aravis's own GigE Vision device
//!   emulator serving the simulated cell's profiles on 127.0.0.1.

pub mod encode;
#[cfg(feature = "genicam")]
pub mod peer;

#[cfg(feature = "genicam")]
pub use peer::{GenicamPeer, GenicamPeerConfig, GenicamPeerError, PeerUnit};
