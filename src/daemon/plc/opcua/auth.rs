//! Who may do what on the OPC UA server (`protocol/opcua.md`, "Security"), as on the
//! operator port: an anonymous session reads at most (`anonymous = "read"`) or is refused;
//! a user (a name and password from the users file, or a listed certificate) may also call
//! the methods. Every variable is read-only for everyone, so the only gate is method
//! execution, and it is this [`AuthManager::is_user_executable`]: the server refuses the
//! call with `BadUserAccessDenied` before it reaches the node manager.

use super::settings::{AnonymousAccess, OpcuaSettings, OpcuaUser};
use async_trait::async_trait;
use opcua::crypto::{SecurityPolicy, Thumbprint, X509};
use opcua::server::authenticator::{
    user_pass_security_policy_id, AuthManager, Password, UserToken,
};
use opcua::server::ServerEndpoint;
use opcua::types::{Error, NodeId, StatusCode, UAString, UserTokenPolicy, UserTokenType};

/// The policy ids `async-opcua` checks the presented tokens against (its own constants are
/// crate-private; the values are those of `opcua_server::identity_token`).
const POLICY_ID_ANONYMOUS: &str = "anonymous";
const POLICY_ID_X509: &str = "x509";

/// A user's token is `user:<name>`; anonymous sessions carry `async-opcua`'s own id.
const USER_PREFIX: &str = "user:";

pub struct ScpcalAuth {
    anonymous: AnonymousAccess,
    users: Vec<OpcuaUser>,
    certificates: Vec<(String, Thumbprint)>,
}

impl ScpcalAuth {
    /// Reads the user certificates (their thumbprints are what a session presents).
    pub fn new(settings: &OpcuaSettings) -> Result<ScpcalAuth, String> {
        let mut certificates = Vec::new();
        for (name, path) in &settings.user_certificates {
            let der = std::fs::read(path)
                .map_err(|e| format!("opcua.user_certificates: {}: {e}", path.display()))?;
            let cert = X509::from_der(&der).map_err(|e| {
                format!(
                    "opcua.user_certificates: {}: not a DER X.509 certificate: {e}",
                    path.display()
                )
            })?;
            certificates.push((name.clone(), cert.thumbprint()));
        }
        Ok(ScpcalAuth {
            anonymous: settings.anonymous,
            users: settings.users.clone(),
            certificates,
        })
    }

    /// The user behind a session's token, `None` for anonymous.
    pub fn user_name(token: &UserToken) -> Option<&str> {
        token.0.strip_prefix(USER_PREFIX)
    }
}

fn denied(why: &str) -> Error {
    // One answer for an unknown name and a wrong password: nothing to tell a guesser.
    Error::new(StatusCode::BadUserAccessDenied, why.to_string())
}

#[async_trait]
impl AuthManager for ScpcalAuth {
    async fn authenticate_anonymous_token(&self, _endpoint: &ServerEndpoint) -> Result<(), Error> {
        match self.anonymous {
            AnonymousAccess::Read => Ok(()),
            AnonymousAccess::None => Err(Error::new(
                StatusCode::BadIdentityTokenRejected,
                "anonymous sessions are refused (opcua.anonymous = \"none\")",
            )),
        }
    }

    async fn authenticate_username_identity_token(
        &self,
        _endpoint: &ServerEndpoint,
        username: &str,
        password: &Password,
    ) -> Result<UserToken, Error> {
        // Every user is compared, so the time taken does not tell which names exist.
        let mut found = None;
        for user in &self.users {
            if user.matches(username, password.get()) {
                found = Some(user.name.clone());
            }
        }
        match found {
            Some(name) => {
                tracing::info!(user = %name, "opcua session authenticated");
                Ok(UserToken(format!("{USER_PREFIX}{name}")))
            }
            None => {
                tracing::warn!("opcua user name or password refused");
                Err(denied("user name or password refused"))
            }
        }
    }

    async fn authenticate_x509_identity_token(
        &self,
        _endpoint: &ServerEndpoint,
        signing_thumbprint: &Thumbprint,
    ) -> Result<UserToken, Error> {
        self.certificates
            .iter()
            .find(|(_, t)| t == signing_thumbprint)
            .map(|(name, _)| UserToken(format!("{USER_PREFIX}{name}")))
            .ok_or_else(|| denied("user certificate not listed in opcua.user_certificates"))
    }

    fn is_user_executable(&self, token: &UserToken, _method_id: &NodeId) -> bool {
        Self::user_name(token).is_some()
    }

    fn user_token_policies(&self, endpoint: &ServerEndpoint) -> Vec<UserTokenPolicy> {
        let mut policies = Vec::new();
        if self.anonymous == AnonymousAccess::Read {
            policies.push(UserTokenPolicy {
                policy_id: UAString::from(POLICY_ID_ANONYMOUS),
                token_type: UserTokenType::Anonymous,
                issued_token_type: UAString::null(),
                issuer_endpoint_url: UAString::null(),
                security_policy_uri: UAString::null(),
            });
        }
        if !self.users.is_empty() {
            // On a secured endpoint the password is encrypted with the server's key (the
            // endpoint's policy); on `None` (loopback only) it travels as it is.
            policies.push(UserTokenPolicy {
                policy_id: user_pass_security_policy_id(endpoint),
                token_type: UserTokenType::UserName,
                issued_token_type: UAString::null(),
                issuer_endpoint_url: UAString::null(),
                security_policy_uri: UAString::null(),
            });
        }
        if !self.certificates.is_empty() {
            let policy = match endpoint.security_policy() {
                SecurityPolicy::None => SecurityPolicy::Basic256Sha256,
                p => p,
            };
            policies.push(UserTokenPolicy {
                policy_id: UAString::from(POLICY_ID_X509),
                token_type: UserTokenType::Certificate,
                issued_token_type: UAString::null(),
                issuer_endpoint_url: UAString::null(),
                security_policy_uri: UAString::from(policy.to_uri()),
            });
        }
        policies
    }
}
