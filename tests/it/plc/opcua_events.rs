//! The state-change events (`protocol/opcua.md`, "Events") with `async-opcua`'s own client:
//! an `OfType` where clause and an empty one each deliver every state change of a job once, in
//! order, with the event type's own fields selected by that type and `Severity`, to an
//! anonymous session (it may subscribe, not call). An `EventType InList` clause (asyncua's
//! default) still delivers none: async-opcua 0.19 compares no NodeIds in a where clause
//! (`protocol/opcua.md`, "Events"). When that assertion fails after an upgrade, the defect is
//! fixed upstream: drop the paragraph in the document and turn the assertion around.

use crate::harness::{config, start_cell, RobotLink, PATIENCE};
use crate::plc::opcua::{OpcuaDaemon, PASSWORD, USER};
use opcua::client::{EventCallback, MonitoredItem};
use opcua::types::{
    AttributeId, ContentFilter, ContentFilterBuilder, EventFilter, ExtensionObject, LiteralOperand,
    MonitoredItemCreateRequest, MonitoringMode, MonitoringParameters, NodeId, NumericRange,
    ObjectTypeId, QualifiedName, ReadValueId, SimpleAttributeOperand, TimestampsToReturn, Variant,
};
use scpcal::daemon::plc::opcua::address_space as spec;
use scpcal::daemon::plc::opcua::settings::AnonymousAccess;
use std::time::Duration;
use tokio::sync::mpsc;

const OF_TYPE: u32 = 1;
const IN_LIST: u32 = 2;
const NO_WHERE: u32 = 3;

fn field(type_id: &NodeId, namespace: u16, name: &str) -> SimpleAttributeOperand {
    SimpleAttributeOperand {
        type_definition_id: type_id.clone(),
        browse_path: Some(vec![QualifiedName::new(namespace, name)]),
        attribute_id: AttributeId::Value as u32,
        index_range: NumericRange::None,
    }
}

fn item(
    source: NodeId,
    handle: u32,
    select: Vec<SimpleAttributeOperand>,
    filter: ContentFilter,
) -> MonitoredItemCreateRequest {
    MonitoredItemCreateRequest {
        item_to_monitor: ReadValueId {
            node_id: source,
            attribute_id: AttributeId::EventNotifier as u32,
            ..Default::default()
        },
        monitoring_mode: MonitoringMode::Reporting,
        requested_parameters: MonitoringParameters {
            client_handle: handle,
            sampling_interval: 0.0,
            queue_size: 50,
            discard_oldest: false,
            filter: ExtensionObject::new(EventFilter {
                select_clauses: Some(select),
                where_clause: filter,
            }),
        },
    }
}

/// `State` of each event each monitored item saw, in order.
struct Seen {
    events: mpsc::UnboundedReceiver<(u32, Vec<Variant>)>,
    by_item: Vec<(u32, Vec<Variant>)>,
}

impl Seen {
    /// Waits until the `OfType` and the unfiltered items have seen an event with `State == state`.
    async fn until_both_saw(&mut self, state: &str) {
        let saw = |by_item: &[(u32, Vec<Variant>)], handle: u32| {
            by_item.iter().any(|(h, fields)| {
                *h == handle
                    && matches!(fields.get(1), Some(Variant::String(s)) if s.as_ref() == state)
            })
        };
        tokio::time::timeout(PATIENCE, async {
            while !(saw(&self.by_item, OF_TYPE) && saw(&self.by_item, NO_WHERE)) {
                let event = self.events.recv().await.expect("the subscription lives");
                self.by_item.push(event);
            }
        })
        .await
        .unwrap_or_else(|_| panic!("no `{state}` event on both items: {:?}", self.by_item));
    }

    fn states(&self, handle: u32) -> Vec<String> {
        self.by_item
            .iter()
            .filter(|(h, _)| *h == handle)
            .map(|(_, fields)| {
                let text = |i: usize| match fields.get(i) {
                    Some(Variant::String(s)) => s.as_ref().to_string(),
                    Some(Variant::UInt16(n)) => n.to_string(),
                    other => format!("{other:?}"),
                };
                format!("{} {} {} {}", text(1), text(2), text(3), text(4))
            })
            .collect()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn of_type_and_empty_where_clauses_deliver_every_state_change_in_list_none() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = OpcuaDaemon::start(
        config(&cell, dir.path(), RobotLink::Tcp),
        AnonymousAccess::Read,
    )
    .await;
    let plc = daemon.session(Some((USER, PASSWORD))).await.unwrap();
    // Anonymous may subscribe to the events (`anonymous = "read"`); the user calls.
    let watcher = daemon.session(None).await.unwrap();
    let ns = watcher.node(spec::ROOT).namespace;
    let event_type = watcher.node(spec::EVENT_TYPE);
    let (tx, events) = mpsc::unbounded_channel();
    let session = watcher.ua_session();
    let subscription = session
        .create_subscription(
            Duration::from_millis(50),
            100,
            20,
            1000,
            0,
            true,
            EventCallback::new(move |fields: Option<Vec<Variant>>, item: &MonitoredItem| {
                let _ = tx.send((item.client_handle(), fields.unwrap_or_default()));
            }),
        )
        .await
        .unwrap();
    let select = vec![
        field(&ObjectTypeId::BaseEventType.into(), 0, "EventType"),
        field(&event_type, ns, "State"),
        field(&event_type, ns, "StateCode"),
        field(&event_type, ns, "ResultCode"),
        field(&ObjectTypeId::BaseEventType.into(), 0, "Severity"),
    ];
    let event_type_field = field(&ObjectTypeId::BaseEventType.into(), 0, "EventType");
    let created = session
        .create_monitored_items(
            subscription,
            TimestampsToReturn::Neither,
            vec![
                item(
                    watcher.node(spec::ROOT),
                    OF_TYPE,
                    select.clone(),
                    ContentFilterBuilder::new()
                        .of_type(LiteralOperand::from(event_type.clone()))
                        .build(),
                ),
                item(
                    watcher.node(spec::ROOT),
                    NO_WHERE,
                    select.clone(),
                    ContentFilter::default(),
                ),
                item(
                    watcher.node(spec::ROOT),
                    IN_LIST,
                    select,
                    ContentFilterBuilder::new()
                        .in_list(
                            event_type_field,
                            vec![LiteralOperand::from(event_type.clone())],
                        )
                        .build(),
                ),
            ],
        )
        .await
        .unwrap();
    for c in &created {
        assert!(c.result.status_code.is_good(), "{:?}", c.result);
    }
    let mut seen = Seen {
        events,
        by_item: Vec::new(),
    };

    plc.call("Scpcal.Start", vec!["default".into()])
        .await
        .expect("start");
    seen.until_both_saw("running").await;
    plc.call("Scpcal.Abort", vec![]).await.expect("abort");
    seen.until_both_saw("aborted").await;
    // State, StateCode, ResultCode, Severity (600 for aborted and error).
    let want = ["preparing 1 1 100", "running 2 1 100", "aborted 7 30 600"];
    assert_eq!(seen.states(OF_TYPE), want, "{:?}", seen.by_item);
    assert_eq!(seen.states(NO_WHERE), want, "{:?}", seen.by_item);
    // Events of one subscription go out in the same publish response, so by now an `InList`
    // item that matched would have had its `aborted` too.
    assert_eq!(
        seen.states(IN_LIST),
        Vec::<String>::new(),
        "async-opcua now matches NodeIds in a where clause: update protocol/opcua.md"
    );
    for (_, fields) in &seen.by_item {
        assert_eq!(
            fields.first(),
            Some(&Variant::from(event_type.clone())),
            "EventType"
        );
    }
    watcher.close().await;
    plc.close().await;
    daemon.stop().await;
}
