//! The types every robot protocol shares, whatever wire is behind the guard: the link
//! statistics ([`LinkStats`], one meaning for every protocol), how a settle went
//! ([`SettleReport`]) and why a link could not be built from a config ([`SetupError`]).

use super::limits::LimitError;
use super::settings::ConfigError;
use std::time::Duration;
use thiserror::Error;

/// How a successful `wait_settled` went.
#[derive(Debug, Clone, PartialEq)]
pub struct SettleReport {
    /// Readings (state and joints) taken while waiting.
    pub polls: u32,
    pub elapsed: Duration,
    /// Largest `|joint - target|` on the last reading, degrees.
    pub max_error_deg: f64,
    /// The joints on the last reading, degrees.
    pub joints_deg: Vec<f64>,
    /// Connections made while waiting ([`LinkStats::connects`] during the wait; the move
    /// itself was not resent).
    pub reconnects: u64,
}

/// Why a robot link could not be built from a config.
#[derive(Debug, Error)]
pub enum SetupError {
    #[error("robot link config: {0}")]
    Config(#[from] ConfigError),
    #[error("motion limits: {0}")]
    Limits(#[from] LimitError),
}
