//! Universal Robots without anything installed on the robot (`protocol/ur.md`): URScript
//! programs on the secondary interface (TCP 30002) move the arm, RTDE (TCP 30004) streams its
//! state.
//!
//! - [`rtde`]: RTDE framing and control packages, both directions (pure).
//! - [`recipe`]: variable types and the layout of data packages (pure).
//! - [`state`]: the variables this link reads and what they mean to the engine (pure).
//! - [`script`]: the `movej` / `stopj` programs (pure).
//! - [`client`]: [`UrClient`], the [`super::RobotController`] over both sockets.
//!
//! Limits of this path (also in `protocol/ur.md` and the `check-config` output): an e-Series
//! controller in local control refuses programs from the network (remote control must be on),
//! and the secondary interface acknowledges nothing, so a program counts as accepted only
//! when RTDE shows it running; otherwise the move is reported unconfirmed and never re-sent.

pub mod client;
pub mod recipe;
pub mod rtde;
pub mod script;
pub mod state;

pub use client::{UrClient, UrLinkStats, UR_AXES};
