//! The operator interface: the wire (`protocol/operator.md`), its examples, the events a
//! campaign tells its operator, slow and hostile clients.

pub mod campaign_events;
pub mod commands;
pub mod ctl;
pub mod hostile;
pub mod hostile_input;
pub mod operator_doc;
pub mod slow_subscriber;
pub mod state_doc;
pub mod subscription;
pub mod transcripts;
