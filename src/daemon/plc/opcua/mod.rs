//! OPC UA for the cell's PLC, SCADA or MES (`protocol/opcua.md`), on `async-opcua`'s server,
//! behind the cargo feature `opcua` (off by default: it costs more build time and binary
//! than the rest of the daemon's network code together; the closing note of stop 21 has the
//! figures).
//!
//! - [`settings`]: the `[opcua]` section, validated in every build (a build without the
//!   feature refuses an enabled section by name).
//! - [`address_space`]: the variables and methods as data, pure, in every build.
//! - `auth` (feature): who may read and who may call.
//! - `node_manager` (feature): the nodes, the reads and the methods (engine commands).
//! - `server` (feature): the listener, the endpoints, the certificate, the publisher and
//!   the state-change event.
//! - `client` (feature): the PLC's end (`scpcal demo --via opcua`).
pub mod address_space;
pub mod settings;

#[cfg(feature = "opcua")]
mod auth;
#[cfg(feature = "opcua")]
pub mod client;
#[cfg(feature = "opcua")]
mod node_manager;
#[cfg(feature = "opcua")]
mod server;

#[cfg(feature = "opcua")]
pub use server::{serve, APPLICATION_URI};
pub use settings::{OpcuaConfig, OpcuaConfigError, OpcuaSettings};
