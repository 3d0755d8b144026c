//! Link configuration: the serde shape the daemon's config file embeds, and its validation.
//!
//! Two stages, as elsewhere in the project: [`RobotLinkConfig`] mirrors the file (integers in
//! ms, unknown keys refused), [`RobotLinkConfig::validate`] turns it into [`ClientSettings`]
//! (durations, checked ranges) and names the offending field when it cannot.
//!
//! ```toml
//! request_timeout_ms = 500
//! [link]
//! kind = "serial"
//! port = "/dev/serial/by-id/usb-FTDI_FT232R-if00-port0"
//! baud = 115200
//! parity = "none"
//! [settle]
//! tolerance_deg = 0.01
//! ```

pub use super::line::config::{DataBits, FlowControl, Parity, StopBits};
pub(crate) use super::settings::{invalid, millis};
pub use super::settings::{ClientSettings, ConfigError, Settle};
pub use super::ur::UrLinkConfig;
pub use crate::devices::backoff::{Backoff, BackoffConfig, BackoffError};
use serde::{Deserialize, Serialize};

/// The robot link section of a config file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotLinkConfig {
    /// Where the robot-side program listens.
    pub link: LinkConfig,
    /// How long one request may wait for its reply.
    #[serde(default = "defaults::request_timeout_ms")]
    pub request_timeout_ms: u64,
    /// How long one connection attempt (TCP connect or opening the port) may take.
    #[serde(default = "defaults::connect_timeout_ms")]
    pub connect_timeout_ms: u64,
    /// Extra attempts for requests that are safe to repeat (ID, STATE, JOINTS, STOP). A MOVE
    /// is never repeated.
    #[serde(default = "defaults::read_retries")]
    pub read_retries: u32,
    /// Delays between reconnection attempts.
    #[serde(default)]
    pub backoff: Backoff,
    /// When a move counts as finished.
    #[serde(default)]
    pub settle: SettleConfig,
}

/// TCP or serial, with what each needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum LinkConfig {
    /// `host:port` of the robot-side program.
    Tcp { address: String },
    /// An RS-232 port; use a stable path (`/dev/serial/by-id/...`) so a reconnect after
    /// an adapter replug finds the same device.
    Serial {
        port: String,
        baud: u32,
        #[serde(default)]
        data_bits: DataBits,
        #[serde(default)]
        parity: Parity,
        #[serde(default)]
        stop_bits: StopBits,
        #[serde(default)]
        flow_control: FlowControl,
    },
    /// A ROS-Industrial simple_message server program (`protocol/simple-message.md`).
    #[serde(rename = "simple-message")]
    SimpleMessage(super::simple_message::SimpleMessageLink),
    /// A Universal Robots controller: URScript on the secondary interface, state over RTDE
    /// (`protocol/ur.md`); nothing installed on the robot.
    #[serde(rename = "ur")]
    Ur(super::ur::UrLinkConfig),
    /// A KUKA controller running `deploy/kuka/eki/scpcal_eki.src` (KUKA.EthernetKRL,
    /// `protocol/kuka.md`).
    #[serde(rename = "kuka-eki")]
    KukaEki(super::kuka::KukaEkiLink),
    /// A KUKA controller running `deploy/kuka/kvp/scpcal_kvp.src` behind KUKAVARPROXY
    /// (`protocol/kuka.md`).
    #[serde(rename = "kuka-kvp")]
    KukaKvp(super::kuka::KukaKvpLink),
}

/// Completion criteria for a move, as in the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SettleConfig {
    /// Every joint within this of the target counts as arrived, degrees.
    pub tolerance_deg: f64,
    /// Arrived and not in motion on this many consecutive polls.
    pub consecutive_reads: u32,
    /// Pause between polls.
    pub poll_interval_ms: u64,
    /// Give up (and send STOP) after this long.
    pub deadline_ms: u64,
}

impl Default for SettleConfig {
    fn default() -> Self {
        SettleConfig {
            tolerance_deg: 0.01,
            consecutive_reads: 3,
            poll_interval_ms: 20,
            deadline_ms: 60_000,
        }
    }
}

mod defaults {
    pub fn request_timeout_ms() -> u64 {
        500
    }
    pub fn connect_timeout_ms() -> u64 {
        2_000
    }
    pub fn read_retries() -> u32 {
        2
    }
}

impl Default for ClientSettings {
    fn default() -> Self {
        RobotLinkConfig {
            link: LinkConfig::Tcp {
                address: String::new(),
            },
            request_timeout_ms: defaults::request_timeout_ms(),
            connect_timeout_ms: defaults::connect_timeout_ms(),
            read_retries: defaults::read_retries(),
            backoff: Backoff::default(),
            settle: SettleConfig::default(),
        }
        .timing()
        .unwrap_or_else(|e| unreachable!("defaults are valid: {e}"))
    }
}

impl RobotLinkConfig {
    /// Checks every field and returns the client settings.
    pub fn validate(&self) -> Result<ClientSettings, ConfigError> {
        match &self.link {
            LinkConfig::Tcp { address } => {
                if address.trim().is_empty() || !address.contains(':') {
                    return Err(invalid("link.address", "expected host:port"));
                }
            }
            LinkConfig::Serial { port, baud, .. } => {
                if port.trim().is_empty() {
                    return Err(invalid("link.port", "must name a device path"));
                }
                if !(50..=4_000_000).contains(baud) {
                    return Err(invalid(
                        "link.baud",
                        format!("{baud} is outside 50..=4000000"),
                    ));
                }
            }
            LinkConfig::SimpleMessage(link) => {
                link.validate()?;
            }
            LinkConfig::Ur(ur) => ur.validate()?,
            LinkConfig::KukaEki(link) => link.validate()?,
            LinkConfig::KukaKvp(link) => link.validate()?,
        }
        self.timing()
    }

    fn timing(&self) -> Result<ClientSettings, ConfigError> {
        let s = &self.settle;
        if !(s.tolerance_deg > 0.0 && s.tolerance_deg <= 10.0) {
            return Err(invalid(
                "settle.tolerance_deg",
                "must be in (0, 10] degrees",
            ));
        }
        if !(1..=100).contains(&s.consecutive_reads) {
            return Err(invalid("settle.consecutive_reads", "must be 1..=100"));
        }
        if self.read_retries > 10 {
            return Err(invalid("read_retries", "must be 0..=10"));
        }
        Ok(ClientSettings {
            request_timeout: millis("request_timeout_ms", self.request_timeout_ms)?,
            connect_timeout: millis("connect_timeout_ms", self.connect_timeout_ms)?,
            read_retries: self.read_retries,
            backoff: self.backoff,
            settle: Settle {
                tolerance_deg: s.tolerance_deg,
                consecutive_reads: s.consecutive_reads,
                poll_interval: millis("settle.poll_interval_ms", s.poll_interval_ms)?,
                deadline: millis("settle.deadline_ms", s.deadline_ms)?,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn module_doc_example_parses() {
        let text = r#"
request_timeout_ms = 500
[link]
kind = "serial"
port = "/dev/serial/by-id/usb-FTDI_FT232R-if00-port0"
baud = 115200
parity = "none"
[settle]
tolerance_deg = 0.01
"#;
        let c: RobotLinkConfig = toml::from_str(text).unwrap();
        assert_eq!(
            c.link,
            LinkConfig::Serial {
                port: "/dev/serial/by-id/usb-FTDI_FT232R-if00-port0".into(),
                baud: 115200,
                data_bits: DataBits::Eight,
                parity: Parity::None,
                stop_bits: StopBits::One,
                flow_control: FlowControl::None,
            }
        );
        let s = c.validate().unwrap();
        assert_eq!(s.request_timeout, Duration::from_millis(500));
        assert_eq!(s.settle.consecutive_reads, 3);
    }

    #[test]
    fn tcp_with_every_field_round_trips() {
        let text = r#"
request_timeout_ms = 200
connect_timeout_ms = 1000
read_retries = 1
link = { kind = "tcp", address = "127.0.0.1:7000" }
backoff = { initial_ms = 10, max_ms = 100, factor = 1.5, max_attempts = 3 }
settle = { tolerance_deg = 0.05, consecutive_reads = 2, poll_interval_ms = 5, deadline_ms = 1000 }
"#;
        let c: RobotLinkConfig = toml::from_str(text).unwrap();
        let again: RobotLinkConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
        assert_eq!(again, c);
        assert_eq!(c.validate().unwrap().backoff.max_attempts(), 3);
    }

    #[test]
    fn unknown_and_invalid_fields_are_named() {
        let err = |t: &str| {
            toml::from_str::<RobotLinkConfig>(t)
                .unwrap_err()
                .to_string()
        };
        assert!(err("link = { kind = \"tcp\", address = \"a:1\", speed = 3 }").contains("speed"));
        assert!(err("typo = 1\nlink = { kind = \"tcp\", address = \"a:1\" }").contains("typo"));
        assert!(err("link = { kind = \"usb\" }").contains("usb"));
        assert!(
            err("link = { kind = \"serial\", port = \"p\", baud = 9600, data_bits = 9 }")
                .contains("data_bits must be 5, 6, 7 or 8")
        );
        assert!(err("link = { kind = \"tcp\", address = \"a:1\" }\nbackoff = { initial_ms = 10, max_ms = 5, factor = 2, max_attempts = 3 }")
            .contains("backoff.max_ms"));
        let invalid = |t: &str| {
            toml::from_str::<RobotLinkConfig>(t)
                .unwrap()
                .validate()
                .unwrap_err()
        };
        assert!(matches!(
            invalid("link = { kind = \"serial\", port = \"p\", baud = 0 }"),
            ConfigError::Invalid {
                field: "link.baud",
                ..
            }
        ));
        assert!(matches!(
            invalid("request_timeout_ms = 0\nlink = { kind = \"tcp\", address = \"a:1\" }"),
            ConfigError::Invalid {
                field: "request_timeout_ms",
                ..
            }
        ));
        assert!(matches!(
            invalid("link = { kind = \"tcp\", address = \"nohost\" }"),
            ConfigError::Invalid {
                field: "link.address",
                ..
            }
        ));
    }

    #[test]
    fn a_ur_link_takes_its_defaults_and_names_bad_fields() {
        let c: RobotLinkConfig =
            toml::from_str("link = { kind = \"ur\", host = \"10.0.0.5\" }").unwrap();
        assert_eq!(c.link, LinkConfig::Ur(UrLinkConfig::new("10.0.0.5")));
        c.validate().unwrap();
        let again: RobotLinkConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
        assert_eq!(again, c);
        let field = |t: &str| match toml::from_str::<RobotLinkConfig>(t).unwrap().validate() {
            Err(ConfigError::Invalid { field, .. }) => field,
            Ok(_) => "accepted",
        };
        assert_eq!(
            field("link = { kind = \"ur\", host = \"h\", frequency_hz = 1000 }"),
            "link.frequency_hz"
        );
        assert_eq!(
            field("link = { kind = \"ur\", host = \"h\", rtde_port = 0 }"),
            "link.rtde_port"
        );
        assert_eq!(field("link = { kind = \"ur\", host = \" \" }"), "link.host");
        assert_eq!(
            field("link = { kind = \"ur\", host = \"h\", max_joint_speed_deg_s = nan }"),
            "link.max_joint_speed_deg_s"
        );
        assert!(toml::from_str::<RobotLinkConfig>(
            "link = { kind = \"ur\", host = \"h\", port = 1 }"
        )
        .unwrap_err()
        .to_string()
        .contains("port"));
    }
}
