//! Device links: the adapters between the pure core and the cell's hardware. Each speaks a
//! documented protocol (`protocol/*.md`) over TCP or a serial line, with timeouts everywhere,
//! and sits behind a trait so other vendors' protocols can be added beside it.
pub mod robot;
pub mod sensor;
