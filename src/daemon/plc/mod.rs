//! The cell PLC's interfaces to the job state machine ([`crate::daemon::job`]).
//!
//! - [`modbus`]: a Modbus TCP server with the register map of `protocol/modbus.md`.
//! - [`opcua`]: an OPC UA server with the address space of `protocol/opcua.md` (the server
//!   itself behind the cargo feature `opcua`; its `[opcua]` section is checked in every build).
//!
//! Every command a PLC sends becomes the same engine [`Command`](crate::daemon::api::Command)
//! an operator's would, through the same [`EngineHandle`](crate::daemon::handle::EngineHandle):
//! the engine's checks (phase, limits, preflight) are the ones that apply; the PLC side only
//! refuses early what the job state already forbids.
pub mod modbus;
pub mod opcua;
