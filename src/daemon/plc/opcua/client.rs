//! The PLC's end of the OPC UA address space (`protocol/opcua.md`), on `async-opcua`'s
//! client: connect with a user, read the job's variables by node id, call the methods.
//! `scpcal demo --via opcua` drives its campaign with it; the independent check is the
//! Python `asyncua` client (`tests/it/plc/opcua_python.rs`).
//!
//! Security policy `None` only: the demo and the tests run on loopback, where the server
//! offers it when `allow_security_none` is set.

use super::address_space::{self as spec, NAMESPACE_URI};
use opcua::client::{ClientBuilder, IdentityToken, Password, Session};
use opcua::crypto::SecurityPolicy;
use opcua::types::{
    AttributeId, CallMethodRequest, MessageSecurityMode, NodeId, ReadValueId, StatusCode,
    TimestampsToReturn, UserTokenPolicy, VariableId, Variant,
};
use std::path::Path;
use std::sync::Arc;

/// The types a caller of this client handles.
pub use opcua::types::{StatusCode as UaStatus, Variant as UaVariant};

/// The OPC UA built-in type's name of a value (`protocol/opcua.md`'s "type" column).
pub fn type_name(v: &Variant) -> &'static str {
    match v {
        Variant::String(_) => "String",
        Variant::Boolean(_) => "Boolean",
        Variant::UInt16(_) => "UInt16",
        Variant::UInt32(_) => "UInt32",
        Variant::Int32(_) => "Int32",
        Variant::Int64(_) => "Int64",
        Variant::Double(_) => "Double",
        Variant::Empty => "Empty",
        _ => "other",
    }
}

/// The text of a `String` value.
pub fn as_text(v: &Variant) -> Option<&str> {
    match v {
        Variant::String(s) => Some(s.as_ref()),
        _ => None,
    }
}

#[derive(Debug, thiserror::Error)]
pub enum OpcuaClientError {
    #[error("opcua client: {0}")]
    Setup(String),
    #[error("opcua: {0}")]
    Status(StatusCode),
    #[error("opcua: the server has no namespace {NAMESPACE_URI}")]
    NoNamespace,
    #[error("opcua: {node} is not a {want}")]
    Type { node: String, want: &'static str },
}

impl From<opcua::types::Error> for OpcuaClientError {
    fn from(e: opcua::types::Error) -> Self {
        OpcuaClientError::Status(e.status())
    }
}

/// How long a connection (channel and session) may take.
const CONNECT_LIMIT: std::time::Duration = std::time::Duration::from_secs(10);

/// A session with the scpcal server, its namespace index looked up.
pub struct JobSession {
    session: Arc<Session>,
    event_loop: tokio::task::JoinHandle<StatusCode>,
    namespace: u16,
}

impl JobSession {
    /// Connects to `url` (`opc.tcp://host:port/`) as `user` (anonymous when `None`), with
    /// security `None`; `pki` is where the client keeps its (unused) certificate store.
    pub async fn connect(
        url: &str,
        user: Option<(&str, &str)>,
        pki: &Path,
    ) -> Result<JobSession, OpcuaClientError> {
        let mut client = ClientBuilder::new()
            .application_name("scpcal PLC client")
            .application_uri("urn:scpcal:plc-client")
            .product_uri("urn:scpcal")
            .pki_dir(pki)
            .create_sample_keypair(false)
            .trust_server_certs(true)
            .session_retry_limit(0)
            .client()
            .map_err(|e| OpcuaClientError::Setup(e.join(", ")))?;
        let (identity, policy) = match user {
            Some((name, password)) => (
                IdentityToken::UserName(name.to_string(), Password::new(password)),
                UserTokenPolicy::anonymous(),
            ),
            None => (IdentityToken::Anonymous, UserTokenPolicy::anonymous()),
        };
        let endpoint = (
            url,
            SecurityPolicy::None.to_uri(),
            MessageSecurityMode::None,
            policy,
        );
        let (session, event_loop) = client
            .connect_to_matching_endpoint(endpoint, identity)
            .await?;
        let event_loop = event_loop.spawn();
        match tokio::time::timeout(CONNECT_LIMIT, session.wait_for_connection()).await {
            Ok(true) => {}
            Ok(false) => {
                // The event loop ends with the reason: a refused identity, an untrusted
                // certificate, no server.
                let status = event_loop.await.unwrap_or(StatusCode::BadNotConnected);
                return Err(OpcuaClientError::Status(status));
            }
            Err(_) => {
                event_loop.abort();
                return Err(OpcuaClientError::Status(StatusCode::BadTimeout));
            }
        }
        let namespaces = read_values(&session, &[VariableId::Server_NamespaceArray.into()])
            .await?
            .remove(0);
        let namespace = match namespaces {
            Variant::Array(a) => a
                .values
                .iter()
                .position(|v| matches!(v, Variant::String(s) if s.as_ref() == NAMESPACE_URI)),
            _ => None,
        }
        .ok_or(OpcuaClientError::NoNamespace)?;
        Ok(JobSession {
            session,
            event_loop,
            namespace: u16::try_from(namespace).map_err(|_| OpcuaClientError::NoNamespace)?,
        })
    }

    /// The `async-opcua` session itself, for what this client does not wrap (the tests'
    /// event subscriptions).
    pub fn ua_session(&self) -> &Arc<Session> {
        &self.session
    }

    pub fn node(&self, id: &str) -> NodeId {
        NodeId::new(self.namespace, id)
    }

    /// The values of the variables `ids` (node ids of `protocol/opcua.md`), in order.
    pub async fn read(&self, ids: &[&str]) -> Result<Vec<Variant>, OpcuaClientError> {
        let nodes: Vec<NodeId> = ids.iter().map(|id| self.node(id)).collect();
        read_values(&self.session, &nodes).await
    }

    pub async fn read_string(&self, id: &str) -> Result<String, OpcuaClientError> {
        as_text(&self.read(&[id]).await?.remove(0))
            .map(str::to_string)
            .ok_or_else(|| OpcuaClientError::Type {
                node: id.into(),
                want: "String",
            })
    }

    /// Calls the method `id` (`Scpcal.Start`, ...) on the `Scpcal` object: its outputs, or
    /// the status code it answered.
    pub async fn call(
        &self,
        id: &str,
        args: Vec<Variant>,
    ) -> Result<Vec<Variant>, OpcuaClientError> {
        let result = self
            .session
            .call_one(CallMethodRequest {
                object_id: self.node(spec::ROOT),
                method_id: self.node(id),
                input_arguments: Some(args),
            })
            .await?;
        if result.status_code.is_good() {
            Ok(result.output_arguments.unwrap_or_default())
        } else {
            Err(OpcuaClientError::Status(result.status_code))
        }
    }

    /// Closes the session and the connection.
    pub async fn close(self) {
        let _ = self.session.disconnect().await;
        let _ = self.event_loop.await;
    }
}

async fn read_values(
    session: &Session,
    nodes: &[NodeId],
) -> Result<Vec<Variant>, OpcuaClientError> {
    let ids: Vec<ReadValueId> = nodes
        .iter()
        .map(|n| ReadValueId {
            node_id: n.clone(),
            attribute_id: AttributeId::Value as u32,
            ..Default::default()
        })
        .collect();
    let values = session.read(&ids, TimestampsToReturn::Neither, 0.0).await?;
    values
        .into_iter()
        .map(|dv| match dv.status {
            Some(s) if !s.is_good() => Err(OpcuaClientError::Status(s)),
            _ => Ok(dv.value.unwrap_or(Variant::Empty)),
        })
        .collect()
}

impl JobSession {
    /// Drops the connection as a pulled cable would: no `CloseSession`, the socket just
    /// closes (the fault rows use it).
    pub fn drop_connection(self) {
        self.event_loop.abort();
    }
}
