//! [`SensorError`]: why a sensor link gave no answer, naming the device and what happened.

use super::SensorConfigError;

/// Why the link gave no answer.
#[derive(Debug, thiserror::Error)]
pub enum SensorError {
    #[error(transparent)]
    Config(#[from] SensorConfigError),
    #[error("sensor link kind `{kind}` is not built into this binary: {how}")]
    NotBuiltIn {
        kind: &'static str,
        how: &'static str,
    },
    #[error("the sensor device {device}: {reason}")]
    Device { device: String, reason: String },
    #[error("no new profile from the GenICam device {device} after {attempts} attempts of {timeout_ms} ms each: {missed} timed out, {lost} link losses, {rejected} buffers rejected (last: {last_rejection}), {repeated} repeated frames")]
    NoProfile {
        device: String,
        attempts: u32,
        timeout_ms: u64,
        missed: u32,
        lost: u32,
        rejected: u32,
        repeated: u32,
        last_rejection: String,
    },
    #[error("cannot connect to the sensor at {address} ({attempts} attempts): {source}")]
    Connect {
        address: String,
        attempts: u32,
        #[source]
        source: std::io::Error,
    },
    #[error("no new measurement from the sensor at {address} after {attempts} triggers of {timeout_ms} ms each: {missed} unanswered, {lost} link losses, {repeated} repeated frames, {stale} stale frames")]
    NoMeasurement {
        address: String,
        attempts: u32,
        timeout_ms: u64,
        missed: u32,
        lost: u32,
        repeated: u32,
        /// Frames acquired before the trigger (a sensor sending only old frames).
        stale: u32,
    },
    #[error("the sensor at {address} answered a {expected} trigger with a {got} message: its mode does not match the link's `mode`")]
    WrongReply {
        address: String,
        expected: &'static str,
        got: &'static str,
    },
    #[error("the sensor at {address} did not answer a ping within {timeout_ms} ms")]
    PingTimeout { address: String, timeout_ms: u64 },
    #[error("the link to the sensor at {address} was lost")]
    LinkLost { address: String },
}
