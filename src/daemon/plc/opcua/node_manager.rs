//! The node manager of the `urn:scpcal:plc` namespace: the nodes of
//! [`address_space`](super::address_space), reads from memory (the publisher in `server.rs`
//! writes every change there), and the methods, each one engine command through the same
//! [`EngineHandle::call`] the operator port uses.
//!
//! A method:
//! - reaches this code only for a user (`auth.rs`; anonymous gets `BadUserAccessDenied`);
//! - is refused with `BadInvalidState` when the job state does not allow it ([`Job::allows`],
//!   checked on the engine's published status; the engine checks again and is the authority);
//! - runs on a task of its own, so a client that drops its connection cancels nothing (the
//!   engine goes on; a lost PLC pauses nothing), and `Stop`/`Abort` are never refused here.

use super::address_space::{self as spec, MethodSpec, NodeValue};
use crate::daemon::api::{EngineError, Reply};
use crate::daemon::handle::EngineHandle;
use crate::daemon::job::{Job, JobCommand};
use async_trait::async_trait;
use opcua::nodes::{
    AccessLevel, EventNotifier, MethodBuilder, ObjectBuilder, ObjectTypeBuilder, VariableBuilder,
};
use opcua::server::address_space::AddressSpace;
use opcua::server::diagnostics::NamespaceMetadata;
use opcua::server::node_manager::memory::{InMemoryNodeManager, InMemoryNodeManagerImpl};
use opcua::server::node_manager::{MethodCall, ParsedReadValueId, RequestContext, ServerContext};
use opcua::server::CreateMonitoredItem;
use opcua::sync::RwLock;
use opcua::types::{
    DataTypeId, DataValue, NodeId, ObjectId, ObjectTypeId, QualifiedName, StatusCode,
    TimestampsToReturn, VariableTypeId, Variant,
};
use std::time::Duration;

pub type ScpcalNodeManager = InMemoryNodeManager<ScpcalNodes>;

pub struct ScpcalNodes {
    namespace_index: u16,
    engine: EngineHandle,
    command_timeout: Duration,
}

impl ScpcalNodes {
    pub fn new(namespace_index: u16, engine: EngineHandle, command_timeout: Duration) -> Self {
        ScpcalNodes {
            namespace_index,
            engine,
            command_timeout,
        }
    }

    pub fn node_id(&self, id: &str) -> NodeId {
        NodeId::new(self.namespace_index, id)
    }

    pub fn namespace_index(&self) -> u16 {
        self.namespace_index
    }

    /// One method call, answered with its outputs or the status code `protocol/opcua.md`
    /// documents.
    async fn run(
        &self,
        method: &MethodSpec,
        args: &[Variant],
        user: &str,
    ) -> Result<Vec<Variant>, StatusCode> {
        let campaign = match method.command {
            JobCommand::Start => match args.first() {
                Some(Variant::String(s)) => {
                    let s = s.as_ref().trim();
                    (!s.is_empty()).then(|| s.to_string())
                }
                Some(Variant::Empty) | None => None,
                Some(_) => return Err(StatusCode::BadTypeMismatch),
            },
            _ => None,
        };
        let job = Job::of(&self.engine.status());
        if !job.allows(method.command) {
            tracing::info!(
                user,
                command = method.command.name(),
                state = job.state.name(),
                "opcua method refused: not in this state"
            );
            return Err(StatusCode::BadInvalidState);
        }
        tracing::info!(user, command = method.command.name(), "opcua method");
        let engine = self.engine.clone();
        let command = method.command.to_command(campaign);
        // Detached on purpose: dropping the call (a client gone) must not cancel it.
        let task = tokio::spawn(async move { engine.call(command).await });
        let reply = match tokio::time::timeout(self.command_timeout, task).await {
            Err(_) => return Err(StatusCode::BadTimeout),
            Ok(Err(_)) => return Err(StatusCode::BadInternalError),
            Ok(Ok(reply)) => reply,
        };
        match reply {
            Ok(Reply::Started(started)) => Ok(vec![Variant::from(started.campaign)]),
            Ok(_) if !method.outputs.is_empty() => Err(StatusCode::BadInternalError),
            Ok(_) => Ok(Vec::new()),
            Err(e) => {
                tracing::info!(
                    user,
                    command = method.command.name(),
                    "opcua method refused by the engine: {e}"
                );
                Err(engine_status(&e))
            }
        }
    }
}

/// The status code for an engine refusal (`protocol/opcua.md`, "Method results").
pub fn engine_status(e: &EngineError) -> StatusCode {
    match e {
        EngineError::WrongPhase(_) => StatusCode::BadInvalidState,
        EngineError::NotFound(_) => StatusCode::BadNotFound,
        EngineError::Invalid(_) => StatusCode::BadInvalidArgument,
        EngineError::Device(_) => StatusCode::BadDeviceFailure,
        EngineError::Storage(_) => StatusCode::BadInternalError,
        EngineError::ShuttingDown => StatusCode::BadShutdown,
    }
}

/// The OPC UA value of a [`NodeValue`], and its data type.
pub fn variant(value: &NodeValue) -> (Variant, DataTypeId) {
    match value {
        NodeValue::String(s) => (Variant::from(s.clone()), DataTypeId::String),
        NodeValue::Boolean(b) => (Variant::from(*b), DataTypeId::Boolean),
        NodeValue::UInt16(v) => (Variant::from(*v), DataTypeId::UInt16),
        NodeValue::UInt32(v) => (Variant::from(*v), DataTypeId::UInt32),
        NodeValue::Int32(v) => (Variant::from(*v), DataTypeId::Int32),
        NodeValue::Int64(v) => (Variant::from(*v), DataTypeId::Int64),
        NodeValue::Double(v) => (Variant::from(*v), DataTypeId::Double),
    }
}

fn data_type(name: &str) -> DataTypeId {
    match name {
        "Boolean" => DataTypeId::Boolean,
        "UInt16" => DataTypeId::UInt16,
        "UInt32" => DataTypeId::UInt32,
        "Int32" => DataTypeId::Int32,
        "Int64" => DataTypeId::Int64,
        "Double" => DataTypeId::Double,
        _ => DataTypeId::String,
    }
}

#[async_trait]
impl InMemoryNodeManagerImpl for ScpcalNodes {
    /// Builds the nodes; the type tree learns the event type after this.
    async fn init(&self, address_space: &mut AddressSpace, _context: ServerContext) {
        let id = |s: &str| self.node_id(s);
        // Browse names in our namespace, as clients ask for them (`<ns>:Start`).
        let name = |s: &str| QualifiedName::new(self.namespace_index, s);
        let root = id(spec::ROOT);
        ObjectBuilder::new(&root, name(spec::ROOT), spec::ROOT)
            .description("SCP calibration: the job state machine, its result, verify and the active calibration")
            .organized_by(ObjectId::ObjectsFolder)
            .has_type_definition(ObjectTypeId::BaseObjectType)
            .event_notifier(EventNotifier::SUBSCRIBE_TO_EVENTS)
            .insert(address_space);
        for object in spec::OBJECTS {
            // In our namespace like every other browse name, so that a browse path
            // (`<ns>:Scpcal/<ns>:Job/<ns>:State`) resolves as the document writes it.
            ObjectBuilder::new(
                &id(object),
                name(spec::browse_name(object)),
                spec::browse_name(object),
            )
            .component_of(root.clone())
            .has_type_definition(ObjectTypeId::BaseObjectType)
            .insert(address_space);
        }
        let initial = spec::variables(&Job::of(&self.engine.status()), 0);
        for (node, value) in &initial {
            let (value, data_type) = variant(value);
            VariableBuilder::new(
                &id(node),
                name(spec::browse_name(node)),
                spec::browse_name(node),
            )
            .data_type(data_type)
            .value(value)
            .access_level(AccessLevel::CURRENT_READ)
            .user_access_level(AccessLevel::CURRENT_READ)
            .component_of(id(spec::parent(node)))
            .has_type_definition(VariableTypeId::BaseDataVariableType)
            .insert(address_space);
        }
        for method in spec::METHODS {
            let args = |list: &[(&str, &str)]| {
                list.iter()
                    .map(|(name, ty)| (*name, data_type(ty)).into())
                    .collect::<Vec<_>>()
            };
            let method_name = spec::browse_name(method.node_id);
            let mut builder =
                MethodBuilder::new(&id(method.node_id), name(method_name), method_name)
                    .component_of(root.clone())
                    .executable(true)
                    .user_executable(true);
            if !method.inputs.is_empty() {
                builder = builder.input_args(
                    address_space,
                    &id(&format!("{}.InputArguments", method.node_id)),
                    &args(method.inputs),
                );
            }
            if !method.outputs.is_empty() {
                builder = builder.output_args(
                    address_space,
                    &id(&format!("{}.OutputArguments", method.node_id)),
                    &args(method.outputs),
                );
            }
            builder.insert(address_space);
        }
        let event_type = id(spec::EVENT_TYPE);
        let event_name = spec::browse_name(spec::EVENT_TYPE);
        ObjectTypeBuilder::new(&event_type, name(event_name), event_name)
            .is_abstract(false)
            .subtype_of(ObjectTypeId::BaseEventType)
            .insert(address_space);
        for (field, ty) in spec::EVENT_FIELDS {
            VariableBuilder::new(
                &id(&format!("{}.{field}", spec::EVENT_TYPE)),
                name(field),
                field,
            )
            .data_type(data_type(ty))
            .property_of(event_type.clone())
            .has_type_definition(VariableTypeId::PropertyType)
            .has_modelling_rule(ObjectId::ModellingRule_Mandatory)
            .insert(address_space);
        }
    }

    fn name(&self) -> &str {
        "scpcal"
    }

    fn namespaces(&self) -> Vec<NamespaceMetadata> {
        vec![NamespaceMetadata {
            is_namespace_subset: Some(false),
            namespace_uri: spec::NAMESPACE_URI.to_owned(),
            namespace_index: self.namespace_index,
            ..Default::default()
        }]
    }

    async fn read_values(
        &self,
        context: &RequestContext,
        address_space: &RwLock<AddressSpace>,
        nodes: &[&ParsedReadValueId],
        max_age: f64,
        timestamps_to_return: TimestampsToReturn,
    ) -> Vec<DataValue> {
        let address_space = address_space.read();
        nodes
            .iter()
            .map(|n| address_space.read(context, n, max_age, timestamps_to_return))
            .collect()
    }

    async fn create_value_monitored_items(
        &self,
        context: &RequestContext,
        address_space: &RwLock<AddressSpace>,
        items: &mut [&mut &mut CreateMonitoredItem],
    ) {
        let to_read: Vec<_> = items.iter().map(|r| r.item_to_monitor()).collect();
        let values = self
            .read_values(
                context,
                address_space,
                &to_read,
                0.0,
                TimestampsToReturn::Both,
            )
            .await;
        for (value, node) in values.into_iter().zip(items.iter_mut()) {
            if value.status() != StatusCode::BadAttributeIdInvalid {
                node.set_initial_value(value);
            }
            node.set_status(StatusCode::Good);
        }
    }

    async fn call(
        &self,
        context: &RequestContext,
        _address_space: &RwLock<AddressSpace>,
        methods_to_call: &mut [&mut &mut MethodCall],
    ) -> Result<(), StatusCode> {
        let user = super::auth::ScpcalAuth::user_name(&context.token)
            .unwrap_or("anonymous")
            .to_string();
        for call in methods_to_call {
            let spec = match call.method_id() {
                NodeId {
                    namespace,
                    identifier: opcua::types::Identifier::String(s),
                } if *namespace == self.namespace_index => spec::method(s.as_ref()),
                _ => None,
            };
            let Some(spec) = spec else {
                call.set_status(StatusCode::BadMethodInvalid);
                continue;
            };
            match self.run(spec, call.arguments(), &user).await {
                Ok(outputs) => {
                    call.set_outputs(outputs);
                    call.set_status(StatusCode::Good);
                }
                Err(status) => call.set_status(status),
            }
        }
        Ok(())
    }
}
