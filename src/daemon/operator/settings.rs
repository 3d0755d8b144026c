//! The `[operator]` section of the daemon configuration: a raw serde form that mirrors the
//! file, and the validated settings the server runs with.
//!
//! Validation is where the security rule lives: a listener beyond loopback without a token is
//! a configuration error, not a warning, because anyone who can reach the port could otherwise
//! move the robot.

use super::token::{Token, TokenError};
use serde::{Deserialize, Serialize};
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;
use std::time::Duration;

/// The operator port when the configuration names none.
pub const DEFAULT_PORT: u16 = 7411;

/// `[operator]` as written in the configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OperatorConfig {
    /// Address and port to listen on, e.g. `"127.0.0.1:7411"` (IP literal, no host names).
    pub listen: SocketAddr,
    /// File holding the operator token; required when `listen` is not a loopback address.
    pub token_file: Option<PathBuf>,
    /// Simultaneous connections; further ones get a `busy` line and are closed.
    pub max_connections: usize,
    /// Longest request line, bytes.
    pub max_line_bytes: usize,
    /// A connection that completes no request line for this long is closed, ms.
    pub idle_timeout_ms: u64,
    /// A reply or event that cannot be written for this long closes the connection, ms.
    pub write_timeout_ms: u64,
    /// How long a command may wait for the engine's answer, ms.
    pub engine_timeout_ms: u64,
    /// Bad requests (malformed or unauthorized) one connection may send before it is closed.
    pub max_bad_requests: u32,
    /// Shortest time between two writes of routine progress (samples, status changes) to one
    /// subscriber, ms: what arrives meanwhile goes out together in the next write, every event
    /// and the latest status; any other event goes out at once and takes it along. 0 writes
    /// everything at once.
    pub stream_interval_ms: u64,
}

impl Default for OperatorConfig {
    fn default() -> Self {
        OperatorConfig {
            listen: SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), DEFAULT_PORT),
            token_file: None,
            // Room for the load bench's 200 subscribers plus operators.
            max_connections: 256,
            max_line_bytes: 64 * 1024,
            idle_timeout_ms: 60_000,
            write_timeout_ms: 10_000,
            engine_timeout_ms: 30_000,
            max_bad_requests: 16,
            // A progress display needs no more than 20 updates a second, and 200 subscribers
            // then cost a bounded share of the CPU however fast the campaign runs.
            stream_interval_ms: 50,
        }
    }
}

/// Validated operator settings.
#[derive(Debug, Clone)]
pub struct OperatorSettings {
    pub listen: SocketAddr,
    /// Where the token came from (for messages), and the token itself.
    pub token_file: Option<PathBuf>,
    pub token: Option<Token>,
    pub max_connections: usize,
    pub max_line_bytes: usize,
    pub idle_timeout: Duration,
    pub write_timeout: Duration,
    pub engine_timeout: Duration,
    pub max_bad_requests: u32,
    pub stream_interval: Duration,
}

/// A configuration the daemon must refuse to start with. The service maps every variant to its
/// configuration-error exit code.
#[derive(Debug, thiserror::Error)]
pub enum OperatorConfigError {
    #[error(
        "operator.listen = {listen} is not a loopback address: set operator.token_file (remote \
         clients could otherwise move the robot)"
    )]
    NonLoopbackWithoutToken { listen: SocketAddr },
    #[error("operator.token_file: {0}")]
    Token(#[from] TokenError),
    #[error("operator.{field} = {value}: must be between {min} and {max}")]
    OutOfRange {
        field: &'static str,
        value: u64,
        min: u64,
        max: u64,
    },
}

fn in_range(
    field: &'static str,
    value: u64,
    min: u64,
    max: u64,
) -> Result<u64, OperatorConfigError> {
    if (min..=max).contains(&value) {
        Ok(value)
    } else {
        Err(OperatorConfigError::OutOfRange {
            field,
            value,
            min,
            max,
        })
    }
}

/// Whether only this machine can reach `addr`.
pub fn is_loopback(addr: &SocketAddr) -> bool {
    addr.ip().to_canonical().is_loopback()
}

impl OperatorConfig {
    /// Checks the ranges, loads the token and applies the loopback rule.
    pub fn validate(&self) -> Result<OperatorSettings, OperatorConfigError> {
        let max_connections = in_range("max_connections", self.max_connections as u64, 1, 4096)?;
        let max_line_bytes = in_range("max_line_bytes", self.max_line_bytes as u64, 256, 16 << 20)?;
        let idle = in_range("idle_timeout_ms", self.idle_timeout_ms, 100, 86_400_000)?;
        let write = in_range("write_timeout_ms", self.write_timeout_ms, 100, 600_000)?;
        let engine = in_range("engine_timeout_ms", self.engine_timeout_ms, 100, 3_600_000)?;
        let max_bad = in_range("max_bad_requests", self.max_bad_requests.into(), 1, 10_000)?;
        let stream_interval = in_range("stream_interval_ms", self.stream_interval_ms, 0, 10_000)?;
        let token = match &self.token_file {
            Some(path) => Some(Token::load_file(path)?),
            None => None,
        };
        if token.is_none() && !is_loopback(&self.listen) {
            return Err(OperatorConfigError::NonLoopbackWithoutToken {
                listen: self.listen,
            });
        }
        // The ranges above fit every integer type used below.
        Ok(OperatorSettings {
            listen: self.listen,
            token_file: self.token_file.clone(),
            token,
            max_connections: max_connections as usize,
            max_line_bytes: max_line_bytes as usize,
            idle_timeout: Duration::from_millis(idle),
            write_timeout: Duration::from_millis(write),
            engine_timeout: Duration::from_millis(engine),
            max_bad_requests: max_bad as u32,
            stream_interval: Duration::from_millis(stream_interval),
        })
    }
}

impl OperatorSettings {
    /// The defaults on `listen`, without a token (what tests and the demo start from).
    pub fn loopback(listen: SocketAddr) -> Self {
        let defaults = OperatorConfig::default();
        OperatorSettings {
            listen,
            token_file: None,
            token: None,
            max_connections: defaults.max_connections,
            max_line_bytes: defaults.max_line_bytes,
            idle_timeout: Duration::from_millis(defaults.idle_timeout_ms),
            write_timeout: Duration::from_millis(defaults.write_timeout_ms),
            engine_timeout: Duration::from_millis(defaults.engine_timeout_ms),
            max_bad_requests: defaults.max_bad_requests,
            stream_interval: Duration::from_millis(defaults.stream_interval_ms),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn from_toml(text: &str) -> Result<OperatorConfig, toml::de::Error> {
        toml::from_str(text)
    }

    #[test]
    fn an_empty_section_is_the_loopback_default() {
        let settings = from_toml("").expect("empty").validate().expect("valid");
        assert!(is_loopback(&settings.listen));
        assert_eq!(settings.listen.port(), DEFAULT_PORT);
        assert!(settings.token.is_none());
        assert_eq!(settings.max_line_bytes, 65536);
    }

    #[test]
    fn unknown_keys_are_refused() {
        let err = from_toml("max_conections = 3").expect_err("typo");
        assert!(err.to_string().contains("max_conections"), "{err}");
    }

    #[test]
    fn listening_beyond_loopback_needs_a_token() {
        for listen in ["0.0.0.0:7411", "192.168.1.5:7411", "[::]:7411"] {
            let config = from_toml(&format!("listen = \"{listen}\"")).expect("parses");
            assert!(
                matches!(
                    config.validate(),
                    Err(OperatorConfigError::NonLoopbackWithoutToken { .. })
                ),
                "{listen}"
            );
        }
        for listen in ["127.0.0.1:1", "[::1]:1", "[::ffff:127.0.0.1]:1"] {
            let config = from_toml(&format!("listen = \"{listen}\"")).expect("parses");
            config.validate().expect(listen);
        }
    }

    #[test]
    fn a_remote_listener_with_a_private_token_file_is_accepted() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("token");
        std::fs::write(&path, "abcdefghijklmnopqrstuvwxyz\n").expect("write");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).expect("chmod");
        }
        let config = OperatorConfig {
            listen: "0.0.0.0:7411".parse().expect("addr"),
            token_file: Some(path),
            ..OperatorConfig::default()
        };
        let settings = config.validate().expect("valid");
        assert!(settings
            .token
            .expect("token")
            .matches("abcdefghijklmnopqrstuvwxyz"));
    }

    #[test]
    fn out_of_range_numbers_name_their_field() {
        let err = from_toml("max_connections = 0")
            .expect("parses")
            .validate()
            .expect_err("zero");
        assert!(
            err.to_string().contains("operator.max_connections"),
            "{err}"
        );
        let err = from_toml("max_line_bytes = 10")
            .expect("parses")
            .validate()
            .expect_err("tiny");
        assert!(err.to_string().contains("max_line_bytes"), "{err}");
        let err = from_toml("stream_interval_ms = 60000")
            .expect("parses")
            .validate()
            .expect_err("a minute between progress lines");
        assert!(
            err.to_string()
                .contains("operator.stream_interval_ms = 60000: must be between 0 and 10000"),
            "{err}"
        );
    }
}
