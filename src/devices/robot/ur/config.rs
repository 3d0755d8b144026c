//! `link = { kind = "ur", host = "..." }`: where a Universal Robots controller is and what the
//! arm can do; validated here, beside its wire.

use crate::devices::robot::settings::{invalid, millis, ConfigError};
use serde::{Deserialize, Serialize};

/// `link = { kind = "ur", host = "...", ... }`: where the controller is and what the arm can do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UrLinkConfig {
    /// The controller's address (name or IP), without a port.
    pub host: String,
    /// RTDE, the state stream (UR: 30004).
    #[serde(default = "defaults::rtde_port")]
    pub rtde_port: u16,
    /// The secondary interface, where URScript programs are sent (UR: 30002).
    #[serde(default = "defaults::script_port")]
    pub script_port: u16,
    /// RTDE output rate, Hz: at most 125 on CB3 (controller major version 3), 500 on e-Series.
    #[serde(default = "defaults::frequency_hz")]
    pub frequency_hz: f64,
    /// The arm's joint speed at 100 %, deg/s (the robot's maximum as the integrator states it;
    /// UR e-Series data sheets give 180 deg/s for the large joints).
    #[serde(default = "defaults::max_joint_speed_deg_s")]
    pub max_joint_speed_deg_s: f64,
    /// The joint acceleration at 100 %, deg/s^2 (URScript's `movej` default is 1.4 rad/s^2).
    #[serde(default = "defaults::max_joint_accel_deg_s2")]
    pub max_joint_accel_deg_s2: f64,
    /// A sent program counts as accepted when RTDE shows it running within this long; else the
    /// move is reported unconfirmed (the secondary interface acknowledges nothing).
    #[serde(default = "defaults::accept_timeout_ms")]
    pub accept_timeout_ms: u64,
    /// Every joint slower than this counts as standing still, deg/s.
    #[serde(default = "defaults::standstill_deg_s")]
    pub standstill_deg_s: f64,
}

mod defaults {
    pub fn rtde_port() -> u16 {
        30004
    }
    pub fn script_port() -> u16 {
        30002
    }
    pub fn frequency_hz() -> f64 {
        125.0
    }
    pub fn max_joint_speed_deg_s() -> f64 {
        180.0
    }
    pub fn max_joint_accel_deg_s2() -> f64 {
        80.0
    }
    pub fn accept_timeout_ms() -> u64 {
        1_000
    }
    pub fn standstill_deg_s() -> f64 {
        0.05
    }
}

/// Highest RTDE output rate any controller serves (e-Series; CB3 stops at 125 Hz).
pub const UR_MAX_FREQUENCY_HZ: f64 = 500.0;

impl UrLinkConfig {
    /// A link to `host` on the standard ports with every default.
    pub fn new(host: impl Into<String>) -> Self {
        UrLinkConfig {
            host: host.into(),
            rtde_port: defaults::rtde_port(),
            script_port: defaults::script_port(),
            frequency_hz: defaults::frequency_hz(),
            max_joint_speed_deg_s: defaults::max_joint_speed_deg_s(),
            max_joint_accel_deg_s2: defaults::max_joint_accel_deg_s2(),
            accept_timeout_ms: defaults::accept_timeout_ms(),
            standstill_deg_s: defaults::standstill_deg_s(),
        }
    }

    /// Checks every field; the error names the first one that is wrong.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.host.trim().is_empty() || self.host.contains(char::is_whitespace) {
            return Err(invalid("link.host", "must name the controller (no port)"));
        }
        if self.rtde_port == 0 {
            return Err(invalid("link.rtde_port", "must be 1..=65535"));
        }
        if self.script_port == 0 {
            return Err(invalid("link.script_port", "must be 1..=65535"));
        }
        if !(self.frequency_hz >= 1.0 && self.frequency_hz <= UR_MAX_FREQUENCY_HZ) {
            return Err(invalid(
                "link.frequency_hz",
                format!(
                    "{} is outside [1, {UR_MAX_FREQUENCY_HZ}] Hz",
                    self.frequency_hz
                ),
            ));
        }
        // Generous caps: real arms stay far below them, the simulated cell may go faster.
        if !(self.max_joint_speed_deg_s > 0.0 && self.max_joint_speed_deg_s <= 10_000.0) {
            return Err(invalid(
                "link.max_joint_speed_deg_s",
                "must be in (0, 10000] deg/s",
            ));
        }
        if !(self.max_joint_accel_deg_s2 > 0.0 && self.max_joint_accel_deg_s2 <= 100_000.0) {
            return Err(invalid(
                "link.max_joint_accel_deg_s2",
                "must be in (0, 100000] deg/s^2",
            ));
        }
        millis("link.accept_timeout_ms", self.accept_timeout_ms)?;
        if !(self.standstill_deg_s > 0.0 && self.standstill_deg_s <= 10.0) {
            return Err(invalid("link.standstill_deg_s", "must be in (0, 10] deg/s"));
        }
        Ok(())
    }

    /// `host:rtde_port`.
    pub fn rtde_address(&self) -> String {
        format!("{}:{}", self.host, self.rtde_port)
    }

    /// `host:script_port`.
    pub fn script_address(&self) -> String {
        format!("{}:{}", self.host, self.script_port)
    }
}
