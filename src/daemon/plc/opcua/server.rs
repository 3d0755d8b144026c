//! The OPC UA server: `async-opcua`'s, with the endpoints and certificate `[opcua]` asks for,
//! the [`ScpcalAuth`] gate and the [`ScpcalNodes`] namespace; and the publisher, which
//! writes the job's variables whenever the engine publishes a new status (and once a second,
//! for the calibration's age) and sends the state-change event.
//!
//! Certificates live in `<state>/opcua/pki` (`async-opcua`'s layout): `own/cert.der` and
//! `private/private.pem` are created self-signed on first start when `[opcua]` names none;
//! a client application's certificate is accepted once an operator moves it from
//! `rejected/` to `trusted/` (no certificate is trusted on its own).

use super::address_space::{self as spec, NodeValue};
use super::auth::ScpcalAuth;
use super::node_manager::{variant, ScpcalNodeManager, ScpcalNodes};
use super::settings::OpcuaSettings;
use crate::daemon::handle::EngineHandle;
use crate::daemon::job::{Job, JobState, ResultCode};
use opcua::crypto::SecurityPolicy;
use opcua::nodes::{BaseEventType, Event};
use opcua::server::address_space::add_namespaces;
use opcua::server::node_manager::memory::InMemoryNodeManagerBuilder;
use opcua::server::{ServerBuilder, ServerEndpoint, ANONYMOUS_USER_TOKEN_ID};
use opcua::types::{
    AttributeId, ByteString, DataValue, DateTime, LocalizedText, MessageSecurityMode, NumericRange,
    ObjectTypeId, QualifiedName, UAString, Variant,
};
use std::collections::HashMap;
use std::future::Future;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;

/// The application URI (the self-signed certificate carries it).
pub const APPLICATION_URI: &str = "urn:scpcal:server";

/// Builds the server (an error here is a configuration the service must not start with:
/// an unreadable certificate, one that cannot be created) and returns it serving the address
/// space on `listener` until `shutdown` resolves.
pub fn serve(
    listener: TcpListener,
    settings: OpcuaSettings,
    state_dir: &Path,
    engine: EngineHandle,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<impl Future<Output = Result<(), String>> + Send, String> {
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    let auth = Arc::new(ScpcalAuth::new(&settings)?);
    let pki = state_dir.join("opcua").join("pki");
    let host = addr.ip().to_string();
    let url = format!("opc.tcp://{host}:{}/", addr.port());
    let command_timeout = settings.command_timeout;
    let node_engine = engine.clone();
    let nodes = InMemoryNodeManagerBuilder::new(
        move |context: opcua::server::node_manager::ServerContext,
              address_space: &mut opcua::server::address_space::AddressSpace| {
            let ns = add_namespaces(&context, address_space, &[spec::NAMESPACE_URI])[0];
            ScpcalNodes::new(ns, node_engine, command_timeout)
        },
    );
    let mut builder = ServerBuilder::new()
        .application_name("scpcal")
        .application_uri(APPLICATION_URI)
        .product_uri("urn:scpcal")
        .pki_dir(&pki)
        .host(host)
        .port(addr.port())
        .discovery_urls(vec![url.clone()])
        .max_sessions(settings.max_sessions)
        .diagnostics_enabled(false)
        .with_authenticator(auth)
        .with_node_manager(nodes);
    builder = match &settings.certificate {
        Some((cert, key)) => builder
            .create_sample_keypair(false)
            .certificate_path(cert)
            .private_key_path(key),
        None => builder
            .create_sample_keypair(true)
            .certificate_path("own/cert.der")
            .private_key_path("private/private.pem"),
    };
    let tokens = [ANONYMOUS_USER_TOKEN_ID.to_string()];
    if settings.allow_security_none {
        builder = builder.add_endpoint("none", ServerEndpoint::new_none("/", &tokens));
    }
    for policy in &settings.security_policies {
        let p = match policy.uri_name() {
            "Basic256Sha256" => SecurityPolicy::Basic256Sha256,
            "Aes128_Sha256_RsaOaep" => SecurityPolicy::Aes128Sha256RsaOaep,
            _ => SecurityPolicy::Aes256Sha256RsaPss,
        };
        for mode in [
            MessageSecurityMode::Sign,
            MessageSecurityMode::SignAndEncrypt,
        ] {
            builder = builder.add_endpoint(
                format!("{}_{mode}", policy.uri_name()),
                ServerEndpoint::new("/", p, mode, &tokens),
            );
        }
    }
    let (server, handle) = builder.build().map_err(|e| format!("opcua server: {e}"))?;
    let secured = !settings.security_policies.is_empty();
    if secured
        && (handle.info().server_certificate.is_none() || handle.info().server_pkey.is_none())
    {
        return Err(match &settings.certificate {
            Some((cert, key)) => format!(
                "opcua: cannot read the certificate {} or its key {}",
                cert.display(),
                key.display()
            ),
            None => format!(
                "opcua: cannot create a self-signed certificate in {}",
                pki.display()
            ),
        });
    }
    let manager = handle
        .node_managers()
        .get_of_type::<ScpcalNodeManager>()
        .ok_or("opcua server: the scpcal node manager is missing")?;
    let subscriptions = handle.subscriptions().clone();
    let cancel = handle.token().clone();
    Ok(async move {
        tracing::info!(%url, "opcua server listening");
        let publisher = tokio::spawn(publish(manager, subscriptions, engine, cancel.clone()));
        let stopper = tokio::spawn(async move {
            shutdown.await;
            cancel.cancel();
        });
        let result = server.run_with(listener).await;
        stopper.abort();
        publisher.abort();
        result.map_err(|e| format!("opcua server: {e}"))
    })
}

/// Whether two values are the same for a subscriber (NaN is NaN).
fn same(a: &NodeValue, b: &NodeValue) -> bool {
    match (a, b) {
        (NodeValue::Double(x), NodeValue::Double(y)) => x.to_bits() == y.to_bits(),
        _ => a == b,
    }
}

fn now_unix_s() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// Writes every changed variable, and sends the event on each change of state or result
/// code, until cancelled.
async fn publish(
    manager: Arc<ScpcalNodeManager>,
    subscriptions: Arc<opcua::server::SubscriptionCache>,
    engine: EngineHandle,
    cancel: tokio_util::sync::CancellationToken,
) {
    let nodes = manager.inner();
    let mut status = engine.watch_status();
    let mut last: HashMap<&'static str, NodeValue> = HashMap::new();
    let mut last_state: Option<(JobState, ResultCode)> = None;
    let mut events = 0u64;
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let job = Job::of(&status.borrow_and_update().clone());
        let changed: Vec<_> = spec::variables(&job, now_unix_s())
            .into_iter()
            .filter(|(id, v)| last.get(id).is_none_or(|old| !same(old, v)))
            .collect();
        if !changed.is_empty() {
            let ids: Vec<_> = changed.iter().map(|(id, _)| nodes.node_id(id)).collect();
            let now = DateTime::now();
            let values = changed.iter().zip(&ids).map(|((_, v), id)| {
                let value = DataValue {
                    value: Some(variant(v).0),
                    source_timestamp: Some(now),
                    server_timestamp: Some(now),
                    ..DataValue::null()
                };
                (id, None, value)
            });
            if let Err(e) = manager.set_values(&subscriptions, values) {
                tracing::warn!("opcua: variables not updated: {e}");
            }
            for (id, v) in changed {
                last.insert(id, v);
            }
        }
        let state = (job.state, job.result_code);
        if last_state != Some(state) {
            if last_state.is_some() {
                events += 1;
                let event = JobStateChanged::new(&job, nodes.namespace_index(), events);
                let root = nodes.node_id(spec::ROOT);
                // Raised at `Scpcal` only: async-opcua hands an event of any source to the
                // `Server` object's subscribers too (`SubscriptionEventNotifier::notify_for`),
                // so raising it at `Server` as well sent those subscribers every event twice.
                subscriptions.notify_events([(&event as &dyn Event, &root)].into_iter());
            }
            last_state = Some(state);
        }
        tokio::select! {
            _ = cancel.cancelled() => return,
            changed = status.changed() => if changed.is_err() { return },
            _ = tick.tick() => {}
        }
    }
}

/// The event sent on each state change: `BaseEventType`'s fields (the message says the
/// state and, while waiting for the jig, the placement) and its own [`spec::EVENT_FIELDS`].
struct JobStateChanged {
    base: BaseEventType,
    namespace_index: u16,
    state: String,
    state_code: u16,
    result_code: u16,
    job_id: String,
}

impl JobStateChanged {
    fn new(job: &Job, namespace_index: u16, sequence: u64) -> Self {
        let mut message = format!("{} ({})", job.state.name(), job.result_code.name());
        if job.state == JobState::WaitingForJig {
            if let (Some(p), Some(name)) = (job.placement, job.placement_name.as_deref()) {
                message.push_str(&format!(": move the jig to placement {p} ({name})"));
            }
        }
        let severity = match job.state {
            JobState::Error | JobState::Aborted => 600,
            _ => 100,
        };
        let mut id = sequence.to_be_bytes().to_vec();
        id.extend(now_unix_s().to_be_bytes());
        let mut base = BaseEventType::new_now(
            opcua::types::NodeId::new(namespace_index, spec::EVENT_TYPE),
            ByteString::from(id),
            LocalizedText::from(message.as_str()),
        );
        base.source_node = opcua::types::NodeId::new(namespace_index, spec::ROOT);
        base.source_name = UAString::from(spec::ROOT);
        base.severity = severity;
        JobStateChanged {
            base,
            namespace_index,
            state: job.state.name().to_string(),
            state_code: job.state_code,
            result_code: job.result_code_number,
            job_id: job.job_id.clone().unwrap_or_default(),
        }
    }
}

impl opcua::server::EventField for JobStateChanged {
    fn get_value(
        &self,
        attribute_id: AttributeId,
        index_range: &NumericRange,
        remaining_path: &[QualifiedName],
    ) -> Variant {
        if let [field] = remaining_path {
            if field.namespace_index == self.namespace_index && attribute_id == AttributeId::Value {
                return match field.name.as_ref() {
                    "State" => Variant::from(self.state.clone()),
                    "StateCode" => Variant::from(self.state_code),
                    "ResultCode" => Variant::from(self.result_code),
                    "JobId" => Variant::from(self.job_id.clone()),
                    _ => Variant::Empty,
                };
            }
        }
        self.base
            .get_value(attribute_id, index_range, remaining_path)
    }
}

impl Event for JobStateChanged {
    fn get_field(
        &self,
        type_definition_id: &opcua::types::NodeId,
        attribute_id: AttributeId,
        index_range: &NumericRange,
        browse_path: &[QualifiedName],
    ) -> Variant {
        // Clients name a field by the type that declares it, or by `BaseEventType` (Part 4:
        // the browse path alone counts then), as asyncua does for every field.
        let ours = opcua::types::NodeId::new(self.namespace_index, spec::EVENT_TYPE);
        if type_definition_id == &ObjectTypeId::BaseEventType || type_definition_id == &ours {
            opcua::server::EventField::get_value(self, attribute_id, index_range, browse_path)
        } else {
            Variant::Empty
        }
    }

    fn time(&self) -> &DateTime {
        &self.base.time
    }

    fn event_type_id(&self) -> &opcua::types::NodeId {
        &self.base.event_type
    }
}
