//! What both KUKA wires do alike before the protocol starts: the axis count they carry and
//! opening the TCP connection.
//!
//! `check_limits` is no second limit check (the guard owns the limits and checks every
//! target before the wire): it refuses, once at set-up, limits whose shape the KRL programs
//! cannot carry. Both programs take exactly A1..A6 (`E6AXIS` without the external axes), so
//! limits for another axis count are a configuration error, named before anything connects.
//! The controller's own software limits (`$SOFTN_END`/`$SOFTP_END`) are the KRL program's
//! refusal reason 1, answered after sending (`protocol/kuka.md`).

use super::state::KUKA_AXES;
use crate::devices::robot::error::RobotError;
use crate::devices::robot::limits::{LimitError, MotionLimits};
use crate::devices::robot::seam::SetupError;
use std::time::Duration;
use tokio::net::TcpStream;
use tokio::time::timeout;

/// Refuses limits for other than the six axes the KRL programs carry.
pub(super) fn six_axes(limits: &MotionLimits) -> Result<(), SetupError> {
    if limits.axis_count() != KUKA_AXES {
        return Err(SetupError::Limits(LimitError::LimitsShape {
            min: limits.joint_min_deg.len(),
            max: limits.joint_max_deg.len(),
        }));
    }
    Ok(())
}

/// One TCP connection attempt to `address` within `limit`, without Nagle's delay; the error
/// names `endpoint`.
pub(super) async fn connect(
    address: &str,
    limit: Duration,
    endpoint: impl FnOnce() -> String,
) -> Result<TcpStream, RobotError> {
    let source = match timeout(limit, TcpStream::connect(address)).await {
        Ok(Ok(stream)) => {
            let _ = stream.set_nodelay(true);
            return Ok(stream);
        }
        Ok(Err(source)) => source,
        Err(_) => std::io::Error::new(std::io::ErrorKind::TimedOut, "connect timed out"),
    };
    Err(RobotError::Connect {
        endpoint: endpoint(),
        attempts: 1,
        source,
    })
}
