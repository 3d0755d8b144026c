//! `[links.robot] link = { kind = "simple-message", profile = ..., host = ... }`: the file
//! form and its validation against what the profile's server program can do.
//!
//! ```toml
//! [links.robot]
//! link = { kind = "simple-message", profile = "abb", host = "192.168.125.1", max_joint_speed_deg_s = 150.0 }
//! ```

use super::frame::{ByteOrder, RealBytes, WireFormat};
use super::profile::Profile;
use crate::devices::robot::settings::ConfigError;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The link fields after `kind = "simple-message"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimpleMessageLink {
    pub profile: Profile,
    /// The controller's address (name or IP), without a port.
    pub host: String,
    /// Default: the profile's (11000, Motoman 50240).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion_port: Option<u16>,
    /// Default: the profile's (11002, Motoman 50241).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_port: Option<u16>,
    /// Default: the profile's (Fanuc big, the others little).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub byte_order: Option<ByteOrder>,
    /// 4 (every known server program) or 8.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub real_bytes: Option<RealBytes>,
    /// abb, motoman: the joint speed at 100 % (deg/s, the slowest axis), from which the
    /// segment duration of a move is computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_joint_speed_deg_s: Option<f64>,
    /// fanuc: the speed in percent that register R[1] holds on the controller (ros_movesm
    /// moves at `R[1]%` whatever the message says).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_register_pct: Option<f64>,
    /// No state message for this long is a lost link (the servers stream at about 10 Hz).
    #[serde(default = "default_state_timeout_ms")]
    pub state_timeout_ms: u64,
}

fn default_state_timeout_ms() -> u64 {
    1000
}

/// Validated [`SimpleMessageLink`].
#[derive(Debug, Clone, PartialEq)]
pub struct SimpleMessageSettings {
    pub profile: Profile,
    pub motion_address: String,
    pub state_address: String,
    pub format: WireFormat,
    pub max_joint_speed_deg_s: Option<f64>,
    pub speed_register_pct: Option<f64>,
    pub state_timeout: Duration,
}

fn invalid(field: &'static str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field,
        reason: reason.into(),
    }
}

impl SimpleMessageLink {
    /// A link with the profile's defaults.
    pub fn new(profile: Profile, host: impl Into<String>) -> Self {
        SimpleMessageLink {
            profile,
            host: host.into(),
            motion_port: None,
            state_port: None,
            byte_order: None,
            real_bytes: None,
            max_joint_speed_deg_s: None,
            speed_register_pct: None,
            state_timeout_ms: default_state_timeout_ms(),
        }
    }

    pub fn validate(&self) -> Result<SimpleMessageSettings, ConfigError> {
        let p = self.profile;
        let name = p.name();
        let host = self.host.trim();
        if host.is_empty() || host.contains(char::is_whitespace) {
            return Err(invalid("link.host", "must name the controller (no port)"));
        }
        if host.contains(':') && !host.starts_with('[') {
            return Err(invalid(
                "link.host",
                "give the ports as motion_port / state_port, not in host (IPv6: [addr])",
            ));
        }
        let (default_motion, default_state) = p.default_ports();
        let motion_port = self.motion_port.unwrap_or(default_motion);
        let state_port = self.state_port.unwrap_or(default_state);
        if motion_port == 0 {
            return Err(invalid("link.motion_port", "must be 1..=65535"));
        }
        if state_port == 0 {
            return Err(invalid("link.state_port", "must be 1..=65535"));
        }
        if motion_port == state_port {
            return Err(invalid(
                "link.state_port",
                format!("{state_port} is also the motion port: the servers are two sockets"),
            ));
        }
        let mut format = p.default_format();
        if let Some(order) = self.byte_order {
            let ok = match order {
                ByteOrder::Big => p.allows_big_endian(),
                ByteOrder::Little => p.allows_little_endian(),
            };
            if !ok {
                return Err(invalid(
                    "link.byte_order",
                    format!(
                        "the {name} server program only speaks {:?}-endian",
                        format.byte_order
                    )
                    .to_lowercase(),
                ));
            }
            format.byte_order = order;
        }
        if let Some(real) = self.real_bytes {
            if real != format.real_bytes {
                return Err(invalid(
                    "link.real_bytes",
                    format!("the {name} server program packs 4-byte reals"),
                ));
            }
        }
        match (p.needs_joint_speed(), self.max_joint_speed_deg_s) {
            (true, None) => {
                return Err(invalid(
                    "link.max_joint_speed_deg_s",
                    format!("the {name} server moves by segment time, so scpcal needs the joint speed at 100 % (deg/s) to compute it"),
                ))
            }
            (true, Some(v)) if !(v.is_finite() && v > 0.0 && v <= 10_000.0) => {
                return Err(invalid(
                    "link.max_joint_speed_deg_s",
                    format!("{v} is outside (0, 10000] deg/s"),
                ))
            }
            (false, Some(_)) => {
                return Err(invalid(
                    "link.max_joint_speed_deg_s",
                    format!("applies to abb and motoman only; the {name} server takes a speed fraction or its own register"),
                ))
            }
            _ => {}
        }
        match (p == Profile::Fanuc, self.speed_register_pct) {
            (true, None) => {
                return Err(invalid(
                    "link.speed_register_pct",
                    "the fanuc server moves at register R[1]% whatever scpcal asks: state the value R[1] holds",
                ))
            }
            (true, Some(v)) if !(v > 0.0 && v <= 100.0) => {
                return Err(invalid(
                    "link.speed_register_pct",
                    format!("{v} is outside (0, 100] %"),
                ))
            }
            (false, Some(_)) => {
                return Err(invalid(
                    "link.speed_register_pct",
                    "applies to the fanuc profile only",
                ))
            }
            _ => {}
        }
        if !(50..=60_000).contains(&self.state_timeout_ms) {
            return Err(invalid(
                "link.state_timeout_ms",
                format!("{} ms is outside 50..=60000", self.state_timeout_ms),
            ));
        }
        Ok(SimpleMessageSettings {
            profile: p,
            motion_address: format!("{host}:{motion_port}"),
            state_address: format!("{host}:{state_port}"),
            format,
            max_joint_speed_deg_s: self.max_joint_speed_deg_s,
            speed_register_pct: self.speed_register_pct,
            state_timeout: Duration::from_millis(self.state_timeout_ms),
        })
    }
}
