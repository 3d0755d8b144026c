//! KUKA KR C4 / KR C5 controllers (KSS 8.x), two ways (`protocol/kuka.md`, `docs/kuka.md`):
//!
//! - **EthernetKRL** (the KUKA.EthernetKRL option): `deploy/kuka/eki/scpcal_eki.src` runs on
//!   the controller and serves one TCP channel (`ScpCal.xml`, port 54600); scpcal sends one
//!   `<ScpCmd>` PTP target at a time or `<ScpStop/>`, the program sends `<ScpState>` every
//!   20 ms. [`xml`] cuts the stream into documents, [`eki`] holds the one list of tags.
//! - **KUKAVARPROXY** (a free server on the controller's Windows side, TCP 7000):
//!   `deploy/kuka/kvp/scpcal_kvp.src` executes the target scpcal writes into `$config.dat`
//!   globals; scpcal reads the program's `SCP_STATE` and the system variables. [`kvp`] is the
//!   framing, [`krl_value`] the KRL value syntax, [`vars`] the one list of variable names.
//!
//! Both programs share one command semantics ([`state`]): a sequence number that must be the
//! last one plus one, a velocity in percent, an answer with a reason, a STOP interrupt that
//! brakes and discards the target, a stop on a lost connection. [`KukaEkiWire`] and
//! [`KukaKvpWire`] are the two [`crate::devices::robot::guard::RobotWire`]s; [`answer`] reads
//! the program's answer the same way for both.

pub mod answer;
pub mod config;
pub mod eki;
pub mod eki_wire;
pub mod krl_value;
pub mod kvp;
pub mod kvp_wire;
pub mod state;
pub mod vars;
mod wire_common;
pub mod xml;

pub use config::{KukaEkiLink, KukaKvpLink};
pub use eki_wire::KukaEkiWire;
pub use kvp_wire::KukaKvpWire;
