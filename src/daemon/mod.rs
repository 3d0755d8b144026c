//! The daemon: configuration, the campaign engine, persistence and the operator interface.
//!
//! - [`api`]: commands, status, events and errors of the campaign engine.
//! - [`clock`]: the calendar time verifications are dated and scheduled checks come due by
//!   (the wall clock; a manual one in tests).
//! - [`handle`]: the channel between the operator server and the engine.
//! - [`engine`]: the campaign engine: phases, one pose at a time, retakes, pauses, STOP on
//!   every abort and fault; the only caller of the robot and sensor links.
//! - [`identify`]: the campaign's identification (the same `solve` as `scpcal solve`).
//! - [`operator`]: the operator port (`protocol/operator.md`): server, client, token.
//! - [`service`]: `scpcal serve`, the process skeleton (start-up order, systemd, SIGTERM).
//! - [`config`]: the TOML configuration, parsed then validated.
//! - [`store`]: the state directory: campaigns (progress record, journal, dataset, result),
//!   calibrations, the active calibration.
//! - [`records`]: the typed records it keeps (campaign, result, calibration).
//! - [`verifications`]: every `verify` made, the trend's input.
//! - [`atomic`]: crash-safe file replacement, used by every persisted file but the campaign
//!   journal (appended, its torn last line dropped on reading).
//! - [`job`]: the job state machine every interface shows (derived from the status).
//! - [`plc`]: the cell PLC's interfaces to the job (Modbus TCP, `protocol/modbus.md`).
//! - [`plan`]: the pose planner on a configured campaign (`scpcal plan`, preflight, generated poses).

pub mod api;
pub mod atomic;
pub mod clock;
pub mod config;
pub mod engine;
pub mod handle;
pub mod identify;
pub mod job;
pub mod operator;
pub mod plan;
pub mod plc;
pub mod records;
pub mod service;
pub mod store;
pub mod verifications;
