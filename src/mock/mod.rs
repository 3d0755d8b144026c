//! Mock devices: the far end of each device link's wire, serving a simulated cell, with
//! scriptable faults. Tests and the demo cell talk to them over real sockets or a
//! pseudo-terminal; nothing in the product calls into a mock directly.
pub mod cell;
pub mod follow;
pub mod genicam;
pub mod gocator;
pub mod kuka;
pub mod mount;
pub mod robot;
pub mod sensor;
pub mod simple_message;
pub mod ur;
