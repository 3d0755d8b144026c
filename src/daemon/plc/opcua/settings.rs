//! The `[opcua]` configuration section (`protocol/opcua.md`, "Security"): off by default;
//! validated whether or not this build has the `opcua` feature, so `check-config` refuses
//! an enabled section on a build without it by name, and a build with it accepts exactly the
//! files the service starts with.
//!
//! The rules, as the operator port's (`[operator]`):
//! - an anonymous session may at most browse, read and subscribe (`anonymous = "read"`), or
//!   is refused (`"none"`); every method (they move the robot or change the active
//!   calibration) needs a user: a name and password from `users_file` (mode 0600, refused
//!   by name when looser) or a certificate listed in `user_certificates`;
//! - security policy `None` is offered only when `allow_security_none = true` and `listen` is
//!   a loopback address (a local test); otherwise every endpoint signs and encrypts.

use crate::daemon::operator::settings::is_loopback;
use crate::daemon::operator::token::constant_time_eq;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::io::Read;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// OPC UA's registered port.
pub const DEFAULT_PORT: u16 = 4840;
/// A users file longer than this is refused before it is read whole.
pub const MAX_USERS_FILE_BYTES: u64 = 64 * 1024;
/// Shorter passwords are refused: the same floor as the operator token.
pub const MIN_PASSWORD_CHARS: usize = 12;

/// What an anonymous session may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnonymousAccess {
    /// Refused at `ActivateSession`.
    None,
    /// Browse, read, subscribe (variables and events); no method.
    Read,
}

/// A security policy offered with both `Sign` and `SignAndEncrypt`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SecurityPolicyName {
    Basic256sha256,
    Aes128sha256rsaoaep,
    Aes256sha256rsapss,
}

impl SecurityPolicyName {
    /// The name OPC UA gives it (the policy URI's last part).
    pub fn uri_name(self) -> &'static str {
        match self {
            SecurityPolicyName::Basic256sha256 => "Basic256Sha256",
            SecurityPolicyName::Aes128sha256rsaoaep => "Aes128_Sha256_RsaOaep",
            SecurityPolicyName::Aes256sha256rsapss => "Aes256_Sha256_RsaPss",
        }
    }
}

/// `[opcua]` as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpcuaConfig {
    /// Serve the address space at all (needs a build with the `opcua` feature).
    pub enabled: bool,
    /// Address and port, an IP literal.
    pub listen: SocketAddr,
    /// The secured endpoints offered, each with `Sign` and `SignAndEncrypt`.
    pub security_policies: Vec<SecurityPolicyName>,
    /// Also offer security policy `None`: only with `listen` on loopback.
    pub allow_security_none: bool,
    /// What an anonymous session may do: `"none"` or `"read"`.
    pub anonymous: AnonymousAccess,
    /// `name:password` a line (`#` starts a comment), mode 0600: the users who may call the
    /// methods.
    pub users_file: Option<PathBuf>,
    /// X.509 certificates (DER) whose holders may call the methods; the user is the file's
    /// stem.
    pub user_certificates: Vec<PathBuf>,
    /// The server's application certificate (DER) and private key (PEM): both or neither.
    /// Neither: a self-signed pair is created in `<state>/opcua/pki` on first start.
    pub certificate: Option<PathBuf>,
    pub private_key: Option<PathBuf>,
    /// Simultaneous sessions.
    pub max_sessions: usize,
    /// How long a method waits for the engine's answer before `BadTimeout`, ms.
    pub command_timeout_ms: u64,
}

impl Default for OpcuaConfig {
    fn default() -> Self {
        OpcuaConfig {
            enabled: false,
            listen: SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), DEFAULT_PORT),
            security_policies: vec![
                SecurityPolicyName::Basic256sha256,
                SecurityPolicyName::Aes128sha256rsaoaep,
                SecurityPolicyName::Aes256sha256rsapss,
            ],
            allow_security_none: false,
            anonymous: AnonymousAccess::Read,
            users_file: None,
            user_certificates: Vec::new(),
            certificate: None,
            private_key: None,
            max_sessions: 8,
            command_timeout_ms: 30_000,
        }
    }
}

/// One user of the users file. `Debug` never shows the password.
#[derive(Clone, PartialEq, Eq)]
pub struct OpcuaUser {
    pub name: String,
    password: String,
}

impl OpcuaUser {
    /// Whether `name` and `password` are this user's, the password compared in constant time.
    pub fn matches(&self, name: &str, password: &str) -> bool {
        self.name == name && constant_time_eq(self.password.as_bytes(), password.as_bytes())
    }
}

impl fmt::Debug for OpcuaUser {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "OpcuaUser({}, <password redacted>)", self.name)
    }
}

/// Validated `[opcua]`, present only when enabled.
#[derive(Debug, Clone, PartialEq)]
pub struct OpcuaSettings {
    pub listen: SocketAddr,
    pub security_policies: Vec<SecurityPolicyName>,
    pub allow_security_none: bool,
    pub anonymous: AnonymousAccess,
    pub users: Vec<OpcuaUser>,
    /// The certificate users: (name, DER file).
    pub user_certificates: Vec<(String, PathBuf)>,
    /// The server's own certificate and key, when configured.
    pub certificate: Option<(PathBuf, PathBuf)>,
    pub max_sessions: usize,
    pub command_timeout: Duration,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum OpcuaConfigError {
    #[error(
        "[opcua] is enabled but this scpcal was built without the `opcua` feature \
         (cargo build --release --features opcua), so it cannot serve OPC UA"
    )]
    FeatureMissing,
    #[error(
        "opcua.allow_security_none needs opcua.listen on a loopback address ({listen} is not): \
         without security the passwords and commands cross the network in clear"
    )]
    NoneBeyondLoopback { listen: SocketAddr },
    #[error("opcua.security_policies is empty and allow_security_none is false: no endpoint")]
    NoEndpoint,
    #[error(
        "opcua.anonymous = \"none\" and no users_file or user_certificates: nobody could connect"
    )]
    NobodyAdmitted,
    #[error("opcua.certificate and opcua.private_key go together: set both or neither")]
    HalfAKeyPair,
    #[error(
        "opcua.users_file {path} has mode {mode:04o}: it must not be accessible to group or \
         others (chmod 600)"
    )]
    UsersFilePermissions { path: PathBuf, mode: u32 },
    #[error("opcua.users_file {path}: {problem}")]
    UsersFile { path: PathBuf, problem: String },
    #[error("opcua.user_certificates: {path}: {problem}")]
    UserCertificate { path: PathBuf, problem: String },
    #[error("opcua.{field} = {value}: must be between {min} and {max}")]
    OutOfRange {
        field: &'static str,
        value: u64,
        min: u64,
        max: u64,
    },
}

fn in_range(field: &'static str, value: u64, min: u64, max: u64) -> Result<u64, OpcuaConfigError> {
    if (min..=max).contains(&value) {
        Ok(value)
    } else {
        Err(OpcuaConfigError::OutOfRange {
            field,
            value,
            min,
            max,
        })
    }
}

impl OpcuaConfig {
    /// `None` when disabled. `feature_built`: whether this build can serve OPC UA
    /// (`cfg!(feature = "opcua")`; a parameter so both answers are tested in every build).
    pub fn validate(&self, feature_built: bool) -> Result<Option<OpcuaSettings>, OpcuaConfigError> {
        if !self.enabled {
            return Ok(None);
        }
        if !feature_built {
            return Err(OpcuaConfigError::FeatureMissing);
        }
        let max_sessions = in_range("max_sessions", self.max_sessions as u64, 1, 64)?;
        let command = in_range(
            "command_timeout_ms",
            self.command_timeout_ms,
            100,
            3_600_000,
        )?;
        if self.allow_security_none && !is_loopback(&self.listen) {
            return Err(OpcuaConfigError::NoneBeyondLoopback {
                listen: self.listen,
            });
        }
        if self.security_policies.is_empty() && !self.allow_security_none {
            return Err(OpcuaConfigError::NoEndpoint);
        }
        let certificate = match (&self.certificate, &self.private_key) {
            (Some(c), Some(k)) => Some((c.clone(), k.clone())),
            (None, None) => None,
            _ => return Err(OpcuaConfigError::HalfAKeyPair),
        };
        let users = match &self.users_file {
            Some(path) => load_users(path)?,
            None => Vec::new(),
        };
        let mut user_certificates = Vec::new();
        for path in &self.user_certificates {
            let problem = |problem: String| OpcuaConfigError::UserCertificate {
                path: path.clone(),
                problem,
            };
            let meta = std::fs::metadata(path).map_err(|e| problem(e.to_string()))?;
            if !meta.is_file() {
                return Err(problem("not a regular file".into()));
            }
            let name = path
                .file_stem()
                .and_then(|s| s.to_str())
                .filter(|s| valid_user_name(s))
                .ok_or_else(|| {
                    problem("its file name is not a user name ([A-Za-z0-9_.-])".into())
                })?;
            user_certificates.push((name.to_string(), path.clone()));
        }
        if self.anonymous == AnonymousAccess::None
            && users.is_empty()
            && user_certificates.is_empty()
        {
            return Err(OpcuaConfigError::NobodyAdmitted);
        }
        let mut security_policies = self.security_policies.clone();
        security_policies.dedup();
        Ok(Some(OpcuaSettings {
            listen: self.listen,
            security_policies,
            allow_security_none: self.allow_security_none,
            anonymous: self.anonymous,
            users,
            user_certificates,
            certificate,
            max_sessions: max_sessions as usize,
            command_timeout: Duration::from_millis(command),
        }))
    }
}

fn valid_user_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_.-".contains(&b))
}

/// Reads the users file: refused when group or others can access it, or when a line is not
/// `name:password`; the problem names the line.
pub fn load_users(path: &Path) -> Result<Vec<OpcuaUser>, OpcuaConfigError> {
    let fail = |problem: String| OpcuaConfigError::UsersFile {
        path: path.to_path_buf(),
        problem,
    };
    let file = std::fs::File::open(path).map_err(|e| fail(e.to_string()))?;
    let meta = file.metadata().map_err(|e| fail(e.to_string()))?;
    if !meta.is_file() {
        return Err(fail("not a regular file".into()));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = meta.permissions().mode() & 0o7777;
        if mode & 0o077 != 0 {
            return Err(OpcuaConfigError::UsersFilePermissions {
                path: path.to_path_buf(),
                mode,
            });
        }
    }
    let mut raw = Vec::new();
    file.take(MAX_USERS_FILE_BYTES + 1)
        .read_to_end(&mut raw)
        .map_err(|e| fail(e.to_string()))?;
    if raw.len() as u64 > MAX_USERS_FILE_BYTES {
        return Err(fail(format!("larger than {MAX_USERS_FILE_BYTES} bytes")));
    }
    let text = std::str::from_utf8(&raw)
        .map_err(|e| fail(format!("not UTF-8 after byte {}", e.valid_up_to())))?;
    parse_users(text).map_err(fail)
}

/// The users file's text: `name:password` a line; blank lines and `#` comments skipped.
pub fn parse_users(text: &str) -> Result<Vec<OpcuaUser>, String> {
    let mut users: Vec<OpcuaUser> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((name, password)) = line.split_once(':') else {
            return Err(format!("line {n} is not `name:password`"));
        };
        if !valid_user_name(name) {
            return Err(format!(
                "line {n}: the user name must be 1 to 64 of [A-Za-z0-9_.-]"
            ));
        }
        if password.chars().count() < MIN_PASSWORD_CHARS {
            return Err(format!(
                "line {n}: user {name}'s password is shorter than {MIN_PASSWORD_CHARS} characters"
            ));
        }
        if users.iter().any(|u| u.name == name) {
            return Err(format!("line {n}: user {name} is listed twice"));
        }
        users.push(OpcuaUser {
            name: name.to_string(),
            password: password.to_string(),
        });
    }
    Ok(users)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> OpcuaConfig {
        toml::from_str(text).expect("parses")
    }

    fn users_file(dir: &Path, text: &str, mode: u32) -> PathBuf {
        let path = dir.join("opcua-users");
        std::fs::write(&path, text).unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).unwrap();
        }
        path
    }

    #[test]
    fn off_by_default_and_unknown_keys_refused() {
        assert_eq!(parse("").validate(true), Ok(None));
        assert_eq!(parse("").validate(false), Ok(None));
        assert!(toml::from_str::<OpcuaConfig>("enable = true").is_err());
    }

    #[test]
    fn enabled_without_the_feature_names_it() {
        let err = parse("enabled = true")
            .validate(false)
            .expect_err("no feature");
        assert_eq!(err, OpcuaConfigError::FeatureMissing);
        assert!(err.to_string().contains("`opcua` feature"), "{err}");
    }

    #[test]
    fn security_none_only_on_loopback() {
        let open = parse("enabled = true\nlisten = \"0.0.0.0:4840\"\nallow_security_none = true");
        assert!(matches!(
            open.validate(true),
            Err(OpcuaConfigError::NoneBeyondLoopback { .. })
        ));
        let local = parse("enabled = true\nallow_security_none = true")
            .validate(true)
            .expect("valid")
            .expect("on");
        assert!(local.allow_security_none);
        let none = parse("enabled = true\nsecurity_policies = []");
        assert_eq!(none.validate(true), Err(OpcuaConfigError::NoEndpoint));
    }

    #[test]
    fn a_users_file_others_can_read_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = users_file(dir.path(), "plc:correct-horse-battery\n", 0o644);
        let config = OpcuaConfig {
            enabled: true,
            users_file: Some(path.clone()),
            ..OpcuaConfig::default()
        };
        let err = config.validate(true).expect_err("0644");
        #[cfg(unix)]
        assert!(
            err.to_string().contains(&path.display().to_string())
                && err.to_string().contains("0644"),
            "{err}"
        );
        let path = users_file(
            dir.path(),
            "# the line PLC\nplc:correct-horse-battery\n",
            0o600,
        );
        let settings = OpcuaConfig {
            users_file: Some(path),
            ..config
        }
        .validate(true)
        .expect("valid")
        .expect("on");
        assert_eq!(settings.users.len(), 1);
        assert!(settings.users[0].matches("plc", "correct-horse-battery"));
        assert!(!settings.users[0].matches("plc", "correct-horse-batterx"));
        assert!(!format!("{:?}", settings.users[0]).contains("horse"));
    }

    #[test]
    fn users_file_lines_are_checked() {
        assert!(parse_users("plc\n").unwrap_err().contains("line 1"));
        assert!(parse_users("plc:short\n").unwrap_err().contains("shorter"));
        assert!(parse_users("p lc:correct-horse-battery\n")
            .unwrap_err()
            .contains("user name"));
        assert!(
            parse_users("a:correct-horse-battery\na:correct-horse-battery")
                .unwrap_err()
                .contains("twice")
        );
        // A colon in the password is the password's.
        let users = parse_users("plc:a:b:c:d:e:f:g:h:i\n").unwrap();
        assert!(users[0].matches("plc", "a:b:c:d:e:f:g:h:i"));
    }

    #[test]
    fn nobody_admitted_and_half_a_key_pair_refused() {
        assert_eq!(
            parse("enabled = true\nanonymous = \"none\"").validate(true),
            Err(OpcuaConfigError::NobodyAdmitted)
        );
        assert_eq!(
            parse("enabled = true\ncertificate = \"/x.der\"").validate(true),
            Err(OpcuaConfigError::HalfAKeyPair)
        );
        let err = parse("enabled = true\nmax_sessions = 0")
            .validate(true)
            .expect_err("zero");
        assert!(err.to_string().contains("opcua.max_sessions = 0"), "{err}");
    }
}
