//! `link = { kind = "kuka-eki", host = "...", port = 54600 }` and
//! `link = { kind = "kuka-kvp", host = "...", port = 7000 }`: where the controller is.

use crate::devices::robot::settings::ConfigError;
use serde::{Deserialize, Serialize};

fn eki_port() -> u16 {
    super::eki::DEFAULT_PORT
}

fn kvp_port() -> u16 {
    super::kvp::DEFAULT_PORT
}

/// The EthernetKRL channel of `deploy/kuka/eki/ScpCal.xml`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KukaEkiLink {
    /// The controller's KLI address (the channel's `<IP>`), without a port.
    pub host: String,
    /// The channel's `<PORT>`, 54600..=54615.
    #[serde(default = "eki_port")]
    pub port: u16,
}

/// KUKAVARPROXY on the controller's Windows side.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KukaKvpLink {
    /// The controller's Windows address, without a port.
    pub host: String,
    /// KUKAVARPROXY's port (7000).
    #[serde(default = "kvp_port")]
    pub port: u16,
}

fn check_host(host: &str) -> Result<(), ConfigError> {
    if host.trim().is_empty() || host.contains(char::is_whitespace) || host.contains(':') {
        return Err(ConfigError::Invalid {
            field: "link.host",
            reason: "must name the controller (no port, no spaces)".into(),
        });
    }
    Ok(())
}

impl KukaEkiLink {
    pub fn new(host: impl Into<String>) -> Self {
        KukaEkiLink {
            host: host.into(),
            port: eki_port(),
        }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        check_host(&self.host)?;
        if self.port == 0 {
            return Err(ConfigError::Invalid {
                field: "link.port",
                reason: "must be 1..=65535 (EthernetKRL channels use 54600..=54615)".into(),
            });
        }
        Ok(())
    }

    pub fn address(&self) -> String {
        format!("{}:{}", self.host, self.port)
    }
}

impl KukaKvpLink {
    pub fn new(host: impl Into<String>) -> Self {
        KukaKvpLink {
            host: host.into(),
            port: kvp_port(),
        }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        check_host(&self.host)?;
        if self.port == 0 {
            return Err(ConfigError::Invalid {
                field: "link.port",
                reason: "must be 1..=65535 (KUKAVARPROXY listens on 7000)".into(),
            });
        }
        Ok(())
    }

    pub fn address(&self) -> String {
        format!("{}:{}", self.host, self.port)
    }
}
