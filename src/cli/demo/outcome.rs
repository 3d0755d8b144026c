//! What the demo's parts hand each other: its error, and what the operator's session ends
//! with. A leaf below `demo/mod.rs` (which runs the campaign), `modbus.rs` (the PLC's way of
//! driving it) and `verify.rs` (`--bump-sensor`), so those import it and not each other.
//!
//! Poses are `trans-rz-ry-rx` (`T = Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`), mm and degrees.

use crate::cli::EXIT_FAILURE;
use crate::core::pose::Pose6;
use crate::daemon::api::Verified;

#[derive(Debug, thiserror::Error)]
#[error("demo: {0}")]
pub struct DemoError(String);

impl DemoError {
    pub fn new(message: String) -> Self {
        DemoError(message)
    }

    pub fn exit_code(&self) -> u8 {
        EXIT_FAILURE
    }
}

pub(super) fn err(e: impl std::fmt::Display) -> DemoError {
    DemoError(e.to_string())
}

/// What the operator's session ends with: the result and the acceptance reply.
pub(super) struct Finished {
    pub(super) result: serde_json::Value,
    pub(super) accepted: serde_json::Value,
    pub(super) sensor: Pose6,
    /// The campaign's wall-clock time, start to result, seconds.
    pub(super) campaign_s: f64,
    /// `--bump-sensor`: the verification after the bump.
    pub(super) verify: Option<BumpVerified>,
}

/// What the verification after the bump gave.
pub struct BumpVerified {
    pub bump: Pose6,
    /// The `verify` reply's `result`.
    pub reply: serde_json::Value,
    pub typed: Verified,
    /// Wall-clock time of `verify`, seconds.
    pub verify_s: f64,
}
