//! The settings every robot link shares, validated: [`ClientSettings`] (timeouts, retries,
//! backoff, [`Settle`]) and [`ConfigError`], the error that names the offending field. Below
//! both the protocols, which take them, and `config.rs`, which names every protocol's link and
//! builds these from the file: so no protocol imports `config.rs`.

use crate::devices::backoff::{Backoff, BackoffError};
use std::time::Duration;
use thiserror::Error;

/// Why a config could not be built.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ConfigError {
    #[error("{field}: {reason}")]
    Invalid { field: &'static str, reason: String },
}

pub(crate) fn invalid(field: &'static str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field,
        reason: reason.into(),
    }
}

/// Longest delay any timing field may ask for; beyond this it is a typo.
const MAX_DURATION_MS: u64 = 3_600_000;

impl From<BackoffError> for ConfigError {
    fn from(e: BackoffError) -> Self {
        let field = match e.field {
            "initial_ms" => "backoff.initial_ms",
            "max_ms" => "backoff.max_ms",
            "factor" => "backoff.factor",
            "max_attempts" => "backoff.max_attempts",
            _ => "backoff",
        };
        ConfigError::Invalid {
            field,
            reason: e.reason,
        }
    }
}

/// Validated timing and completion settings for a client (everything but the endpoint).
#[derive(Debug, Clone, PartialEq)]
pub struct ClientSettings {
    pub request_timeout: Duration,
    pub connect_timeout: Duration,
    pub read_retries: u32,
    pub backoff: Backoff,
    pub settle: Settle,
}

/// Validated `[settle]` (`config::SettleConfig`).
#[derive(Debug, Clone, PartialEq)]
pub struct Settle {
    pub tolerance_deg: f64,
    pub consecutive_reads: u32,
    pub poll_interval: Duration,
    pub deadline: Duration,
}

pub(crate) fn millis(field: &'static str, ms: u64) -> Result<Duration, ConfigError> {
    if (1..=MAX_DURATION_MS).contains(&ms) {
        Ok(Duration::from_millis(ms))
    } else {
        Err(invalid(
            field,
            format!("{ms} ms is outside 1..={MAX_DURATION_MS}"),
        ))
    }
}
