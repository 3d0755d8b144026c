//! The operator interface: the wire (`protocol/operator.md`), its examples, the events a
//! campaign tells its operator, slow and hostile clients.

pub mod campaign_events;
pub mod hostile;
pub mod operator_doc;
pub mod session;
pub mod slow_subscriber;
pub mod state_doc;
